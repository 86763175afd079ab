"""flake8 over tests/, scripts/ and conftest.py as ament_flake8 runs it (tests/flake8.cfg)."""

from pathlib import Path

from ament_flake8.main import main_with_errors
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
