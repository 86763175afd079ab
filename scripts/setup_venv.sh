#!/usr/bin/env bash
# Create or refresh .venv/ (Python 3.12) with the pinned stack and our five packages (editable).
# Idempotent: when requirements.lock and the package manifests are unchanged, it returns at once.
# Usage: scripts/setup_venv.sh [--relock | --which-python]
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$repo/.venv"
packages=(cdpr_msgs_py cdpr_control cdpr_collision cdpr_hw_bridge cdpr_bringup)

# a Python 3.12 that can make a venv with pip (Debian and Ubuntu ship ensurepip apart, in
# python3.12-venv)
find_python() {
  local on_path=""
  if command -v python3.12 >/dev/null 2>&1; then
    on_path="$(command -v python3.12)"
    if "$on_path" -c 'import venv, ensurepip' >/dev/null 2>&1; then echo "$on_path"; return; fi
  fi
  if command -v pyenv >/dev/null 2>&1; then
    local v
    v="$(pyenv versions --bare 2>/dev/null | grep -E '^3\.12(\.[0-9]+)?$' | sort -V | tail -n 1 || true)"
    if [ -n "$v" ]; then echo "$(pyenv root)/versions/$v/bin/python3.12"; return; fi
  fi
  if [ -n "$on_path" ]; then
    echo "setup: $on_path cannot create a virtual environment (no venv / ensurepip module)." >&2
    echo "       Ubuntu 24.04: 'sudo apt install python3.12-venv'; or 'pyenv install 3.12'." >&2
    exit 3
  fi
  echo "setup: Python 3.12 not found. Install it (Ubuntu 24.04: 'sudo apt install python3.12-venv';" >&2
  echo "       or 'pyenv install 3.12') so that 'python3.12' is on PATH, then run this again." >&2
  exit 3
}

stamp_of() {
  cat "$repo/requirements.lock" "$repo/scripts/ament_python_setup.py" \
    "${packages[@]/%//setup.py}" "${packages[@]/%//setup.cfg}" "${packages[@]/%//package.xml}" \
    2>/dev/null | sha256sum | cut -d' ' -f1
}

cd "$repo"
if [ "${1:-}" = "--which-python" ]; then
  find_python
  exit 0
fi
if [ "${1:-}" = "--relock" ]; then
  # Resolve requirements.in afresh and pin every distribution pip would install.
  python="$(find_python)"
  "$python" -m venv "$repo/.venv-relock"
  "$repo/.venv-relock/bin/python" -m pip install -q --upgrade pip
  "$repo/.venv-relock/bin/python" -m pip install -q --dry-run --ignore-installed \
    --report "$repo/.venv-relock/report.json" -r requirements.in
  "$repo/.venv-relock/bin/python" - "$repo/.venv-relock/report.json" <<'PY' > requirements.lock
import json, sys
report = json.load(open(sys.argv[1]))
pins = sorted(((i['metadata']['name'], i['metadata']['version']) for i in report['install']),
              key=lambda p: p[0].lower())
print('# Exact pins for the whole stack (Python 3.12, ROS 2 Jazzy from PyPI), resolved from')
print('# requirements.in. Regenerate: scripts/setup_venv.sh --relock')
for name, version in pins:
    print(f'{name}=={version}')
PY
  rm -rf "$repo/.venv-relock"
fi

want="$(stamp_of)"
if [ -x "$venv/bin/python" ] && [ "$(cat "$venv/.cdpr-stamp" 2>/dev/null)" = "$want" ]; then
  exit 0
fi
if [ ! -x "$venv/bin/python" ]; then
  echo "setup: creating $venv"
  python="$(find_python)"
  "$python" -m venv "$venv"
fi
"$venv/bin/python" - <<'PY' || { echo "setup: .venv is not Python 3.12; remove .venv and run again" >&2; exit 3; }
import sys; sys.exit(sys.version_info[:2] != (3, 12))
PY
echo "setup: installing the pinned stack (requirements.lock)"
"$venv/bin/python" -m pip install -q --disable-pip-version-check --no-deps -r requirements.lock
echo "setup: installing our packages (editable)"
args=()
for p in "${packages[@]}"; do args+=(-e "./$p"); done
"$venv/bin/python" -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation "${args[@]}"
"$venv/bin/python" -m pip check >/dev/null || { "$venv/bin/python" -m pip check; exit 4; }
echo "$want" > "$venv/.cdpr-stamp"
echo "setup: ready ($venv)"
