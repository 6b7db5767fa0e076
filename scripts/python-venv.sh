#!/usr/bin/env bash
# Makes (or reuses) a Python virtual environment of the project's and installs
# into it whatever of the given pip packages it lacks. Debian 12 refuses
# system-wide pip installs, so every script's Python runs from such a venv.
#
# Usage: scripts/python-venv.sh VENV_DIR PACKAGE...
set -euo pipefail

venv="$1"; shift
if [ ! -x "$venv/bin/python" ]; then
  echo "python-venv: creating $venv"
  python3 -m venv "$venv"
fi
if [ "$#" -gt 0 ] && ! "$venv/bin/python" - "$@" <<'PY' 2>/dev/null
import importlib.metadata, sys
for name in sys.argv[1:]:
    importlib.metadata.version(name)
PY
then
  echo "python-venv: installing $* into $venv"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check "$@"
fi
