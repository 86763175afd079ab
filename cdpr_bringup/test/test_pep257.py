"""pydocstyle over cdpr_bringup as ament_pep257 runs it, with its ament convention but D213."""

from pathlib import Path

from ament_pep257.main import main
import pytest

PACKAGE = Path(__file__).resolve().parents[1]


@pytest.mark.pep257
@pytest.mark.linter
def test_pep257(monkeypatch):
    # ament_pep257 checks the paths it is given relative to the working directory
    monkeypatch.chdir(PACKAGE)
    # D213 (summary on the second line of a multi-line docstring) is not held: the summaries
    # here start on the first line, as flake8-docstrings (test_flake8.py) checks them
    rc = main(argv=['.', 'test', '--add-ignore', 'D213'])
    assert rc == 0, 'Found code style errors / warnings'
