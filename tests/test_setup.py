"""The setup script: idempotent, and clear about a missing Python 3.12."""

import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SETUP = REPO / 'scripts' / 'setup_venv.sh'


def test_second_setup_run_installs_nothing():
    # the suite itself runs after a setup, so this call must find everything current
    result = subprocess.run(['bash', str(SETUP)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'installing' not in result.stdout


def test_missing_python_is_named(tmp_path):
    env = {'PATH': f'{tmp_path}:/bin', 'HOME': str(tmp_path)}  # no python3.12, no pyenv
    result = subprocess.run(['bash', str(SETUP), '--which-python'], capture_output=True,
                            text=True, env=env, timeout=60)
    assert result.returncode == 3
    assert 'Python 3.12 not found' in result.stderr
    assert 'pyenv install 3.12' in result.stderr


def test_lock_pins_every_requirement_exactly():
    lines = [line.strip() for line in (REPO / 'requirements.lock').read_text().splitlines()
             if line.strip() and not line.startswith('#')]
    assert lines and all('==' in line for line in lines)
    pinned = {line.split('==')[0].lower().replace('_', '-') for line in lines}
    for requirement in (REPO / 'requirements.in').read_text().splitlines():
        name = requirement.split('#')[0].split('[')[0].strip().lower().replace('_', '-')
        if name:
            assert name in pinned, f'{name} is in requirements.in but not pinned'
