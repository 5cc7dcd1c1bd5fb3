"""Property: whatever a dataset folder holds — random JSON in any manifest field, random
bytes as dataset.json, the camera file or a node spec, random image files —
`load_dataset` either loads it or raises a `CamchainError` whose message names the
dataset's folder; never another exception."""

import json
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from camchain.errors import CamchainError
from camchain.io.dataset import load_dataset
from camchain.io.node_yaml import save_node_spec
from camchain.spec import default_node_spec

from test_dataset_safety import make_dataset, png_header  # noqa: E402  (tests/camchain/io is on sys.path)

SETTINGS = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FIELDS = ("schema", "length_m", "spacing_m", "camera", "world_from_base", "node_specs", "images")

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12),
    lambda children: st.lists(children, max_size=5) | st.dictionaries(st.text(max_size=6), children, max_size=5),
    max_leaves=20,
)
# Values near the valid ones reach deeper into the reader than arbitrary JSON does.
near_valid = {
    "world_from_base": st.lists(st.lists(st.floats(-2, 2), min_size=3, max_size=5), min_size=3, max_size=5),
    "node_specs": st.dictionaries(st.sampled_from(["0", "1", "3", "-1", "x", "01"]),
                                  st.sampled_from(["n.yaml", "camera.yaml", "images", "", ".", "n.yaml/"]),
                                  max_size=3),
    "length_m": st.floats(0, 5000) | st.integers(-5, 10**6),
    "spacing_m": st.floats(0, 5),
    "camera": st.sampled_from(["camera.yaml", "images", "dataset.json", "n.yaml", "images/node_000.png", "."]),
}


def check(root: Path) -> None:
    try:
        load_dataset(root)
    except CamchainError as exc:
        assert str(root) in str(exc), str(exc)


def _dataset(tmp: str, **changes) -> Path:
    root = make_dataset(Path(tmp) / "ds", **changes)
    save_node_spec(default_node_spec(1), root / "n.yaml")
    return root


@SETTINGS
@given(field=st.sampled_from(FIELDS), value=json_values)
def test_random_json_in_a_field(field, value):
    with tempfile.TemporaryDirectory() as tmp:
        check(_dataset(tmp, **{field: value}))


@SETTINGS
@given(data=st.data(), field=st.sampled_from(sorted(near_valid)))
def test_near_valid_values_in_a_field(data, field):
    with tempfile.TemporaryDirectory() as tmp:
        check(_dataset(tmp, **{field: data.draw(near_valid[field])}))


@SETTINGS
@given(target=st.sampled_from(["dataset.json", "camera.yaml", "n.yaml"]), payload=st.binary(max_size=300),
       as_text=st.booleans())
def test_random_bytes_as_a_file(target, payload, as_text):
    with tempfile.TemporaryDirectory() as tmp:
        root = _dataset(tmp, node_specs={"1": "n.yaml"})
        if as_text:  # text that parses as YAML / JSON of some other shape
            payload = json.dumps(payload.decode("latin-1")).encode() if payload[:1] != b"[" else payload
        (root / target).write_bytes(payload)
        check(root)


@SETTINGS
@given(node=st.integers(0, 4), payload=st.binary(max_size=200),
       header=st.sampled_from([None, (64, 48), (48, 64), (0, 0), (30000, 30000), (2**31, 1)]))
def test_random_image_files(node, payload, header):
    with tempfile.TemporaryDirectory() as tmp:
        root = _dataset(tmp)
        prefix = png_header(*header) if header else b""
        (root / "images" / f"node_{node:03d}.png").write_bytes(prefix + payload)
        check(root)


def test_the_property_tests_reach_a_loaded_dataset():
    """The base of every example is a dataset that loads (so the examples test the reader)."""
    with tempfile.TemporaryDirectory() as tmp:
        data = load_dataset(_dataset(tmp, node_specs={"1": "n.yaml"}))
        np.testing.assert_array_equal(data.chain.nodes[1].led_positions_in_node,
                                      default_node_spec(1).led_positions_in_node)
