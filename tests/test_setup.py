"""The setup script: idempotent, and clear about a missing Python 3.12."""

from pathlib import Path
import shutil
import subprocess

REPO = Path(__file__).resolve().parents[1]
SETUP = REPO / 'scripts' / 'setup_venv.sh'


def test_second_setup_run_installs_nothing():
    # the suite itself runs after a setup, so this call must find everything current
    result = subprocess.run(['bash', str(SETUP)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'installing' not in result.stdout


def _stub_path(tmp_path, python312=None) -> dict:
    """Return an environment whose PATH holds only the tools the script uses.

    No python3.12 unless ``python312`` gives a script for it, no pyenv: /bin and /usr/bin may hold
    a python3.12.
    """
    tools = tmp_path / 'bin'
    tools.mkdir()
    for tool in ('dirname', 'cat', 'sha256sum', 'cut', 'grep', 'sort', 'tail'):
        (tools / tool).symlink_to(shutil.which(tool))
    if python312 is not None:
        (tools / 'python3.12').write_text(python312)
        (tools / 'python3.12').chmod(0o755)
    return {'PATH': str(tools), 'HOME': str(tmp_path)}


def _which_python(env):
    return subprocess.run([shutil.which('bash'), str(SETUP), '--which-python'],
                          capture_output=True, text=True, env=env, timeout=60)


def test_missing_python_is_named(tmp_path):
    result = _which_python(_stub_path(tmp_path))
    assert result.returncode == 3
    assert 'Python 3.12 not found' in result.stderr
    assert 'pyenv install 3.12' in result.stderr


def test_python_without_venv_support_is_named(tmp_path):
    # Debian / Ubuntu's python3.12 without python3.12-venv: 'import ensurepip' fails
    result = _which_python(_stub_path(tmp_path, python312='#!/bin/sh\nexit 1\n'))
    assert result.returncode == 3
    assert 'cannot create a virtual environment' in result.stderr
    assert 'python3.12-venv' in result.stderr


def test_python_on_path_is_found(tmp_path):
    result = _which_python(_stub_path(tmp_path, python312='#!/bin/sh\nexit 0\n'))
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(tmp_path / 'bin' / 'python3.12')


def test_lock_pins_every_requirement_exactly():
    lines = [line.strip() for line in (REPO / 'requirements.lock').read_text().splitlines()
             if line.strip() and not line.startswith('#')]
    assert lines and all('==' in line for line in lines)
    pinned = {line.split('==')[0].lower().replace('_', '-') for line in lines}
    for requirement in (REPO / 'requirements.in').read_text().splitlines():
        name = requirement.split('#')[0].split('[')[0].strip().lower().replace('_', '-')
        if name:
            assert name in pinned, f'{name} is in requirements.in but not pinned'
