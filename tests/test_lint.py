"""flake8 (tests/flake8.cfg) and pep257 over tests/, scripts/, conftest.py as ament runs them."""

from pathlib import Path

from ament_flake8.main import main_with_errors
from ament_pep257.main import main as pep257_main
import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch):
    # ament_flake8 walks the working directory for folders to skip: tests/ only, not .venv/
    monkeypatch.chdir(REPO / 'tests')
    rc, errors = main_with_errors(argv=['--config', 'flake8.cfg', '.', '../scripts',
                                        '../conftest.py'])
    assert rc == 0, f'{len(errors)} flake8 errors:\n' + '\n'.join(errors)


@pytest.mark.pep257
@pytest.mark.linter
def test_pep257(monkeypatch):
    # ament_pep257 checks the paths it is given relative to the working directory
    monkeypatch.chdir(REPO / 'tests')
    # D213 (summary on the second line of a multi-line docstring) is not held: the summaries
    # here start on the first line, as flake8-docstrings (test_flake8) checks them
    rc = pep257_main(argv=['.', '../scripts', '../conftest.py', '--add-ignore', 'D213'])
    assert rc == 0, 'Found code style errors / warnings'
