#!/usr/bin/env bash
# Create the project virtual environment with pinned dependencies from PyPI.
# Usage: scripts/bootstrap_venv.sh PYTHON VENV_DIR
set -euo pipefail
python_bin=${1:-python3.11}
venv=${2:-.venv}
if ! command -v "$python_bin" >/dev/null 2>&1; then
  echo "error: $python_bin not found; install Python 3.11 (Debian: apt-get install python3.11)" >&2
  exit 1
fi
if ! "$python_bin" -m venv "$venv" 2>/dev/null; then
  # Debian splits ensurepip into python3.X-venv; install it when we may.
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    ver=$("$python_bin" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
    apt-get update -qq && apt-get install -y -qq "python${ver}-venv"
    rm -rf "$venv"
    "$python_bin" -m venv "$venv"
  else
    echo "error: '$python_bin -m venv' failed; on Debian install python3.11-venv" >&2
    exit 1
  fi
fi
"$venv/bin/python" -m pip install -q --upgrade "pip==26.3"
"$venv/bin/python" -m pip install -q -r requirements.txt -c constraints.txt
# The package itself, importable from the checkout (like an editable install, with no build).
site=$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
pwd > "$site/selfstab_ros_checkout.pth"
echo "venv ready: $venv"
