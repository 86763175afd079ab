"""flake8 over cdpr_control as ament_flake8 runs it, with the [flake8] section of setup.cfg."""

from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

PACKAGE = Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch):
    # ament_flake8 walks the working directory for folders to skip: the package's own
    monkeypatch.chdir(PACKAGE)
    rc, errors = main_with_errors(argv=['--config', 'setup.cfg', '.'])
    assert rc == 0, f'{len(errors)} flake8 errors:\n' + '\n'.join(errors)
