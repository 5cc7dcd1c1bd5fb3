"""`camchain report` and `camchain dataset check`: --help explains; no sub-command is a
usage error (their behaviour: tests/camchain/io/test_report.py, test_dataset_check.py)."""

import pytest

from camchain.cli.main import main


@pytest.mark.parametrize("argv, words", [
    (["report", "--help"], ["report.html", "camera × node", "--camera"]),
    (["dataset", "check", "--help"], ["length_m", "spacing_m", "images", "Exit code", "4:4:4"]),
])
def test_help_explains(argv, words, capsys):
    assert main(argv) == 0
    out = " ".join(capsys.readouterr().out.split())
    for word in words:
        assert word in out


def test_dataset_without_a_sub_command_is_a_usage_error(capsys):
    assert main(["dataset"]) == 2
    assert "check" in capsys.readouterr().out
