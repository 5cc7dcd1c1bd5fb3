"""--debug keeps the traceback, before or after the command; without it, one line."""

import pytest

from camchain.cli.main import main
from camchain.errors import ConfigError, FlexError


@pytest.mark.parametrize("argv", [["--debug", "run", "--length", "1e300"], ["run", "--length", "1e300", "--debug"]])
def test_debug_shows_the_real_error(argv):
    with pytest.raises(ConfigError, match="over the limit"):
        main(argv)


def test_debug_after_a_nested_command():
    with pytest.raises(FlexError):
        main(["flex", "forward", "--angles", "x", "--debug"])


def test_without_debug_it_is_one_line_and_exit_2(capsys):
    assert main(["run", "--length", "1e300"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("camchain: error:")
