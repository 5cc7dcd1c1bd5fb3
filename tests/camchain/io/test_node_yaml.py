import dataclasses

import pytest

from camchain.errors import ConfigError
from camchain.io.node_yaml import node_spec_from_dict, node_spec_to_dict, roundtrip
from camchain.spec import default_node_spec


@pytest.mark.parametrize("fmt", ["yaml", "json"])
def test_a_node_specs_stated_sigma_survives_its_file(fmt):
    spec = dataclasses.replace(default_node_spec(3), led_sigma_m=5e-4, mount_sigma_rad=0.0035, mount_sigma_m=5e-4,
                               focal_sigma_frac=0.003, principal_sigma_px=1.0)
    back = roundtrip(spec, fmt)
    assert (back.led_sigma_m, back.mount_sigma_rad, back.mount_sigma_m) == (5e-4, 0.0035, 5e-4)
    assert (back.focal_sigma_frac, back.principal_sigma_px) == (0.003, 1.0)


def test_an_older_file_without_sigma_gets_the_defaults_and_a_bad_sigma_is_refused():
    data = node_spec_to_dict(default_node_spec(3))
    for key in ("led_sigma_m", "mount_sigma_rad", "mount_sigma_m", "focal_sigma_frac", "principal_sigma_px"):
        del data[key]
    assert node_spec_from_dict(data).led_sigma_m == default_node_spec(3).led_sigma_m
    with pytest.raises(ConfigError, match="led_sigma_m"):
        node_spec_from_dict({**data, "led_sigma_m": "half a millimetre"})
    with pytest.raises(ConfigError, match=">= 0"):
        node_spec_from_dict({**data, "mount_sigma_rad": -1.0})
