#!/usr/bin/env bash
# Create .venv (if missing) and install vfopt into it with the given extras (default "all"; e.g. "plot", "dev").
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-all}"
python="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$python" -m venv .venv
  .venv/bin/python -m pip install --quiet --upgrade pip
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -e ".[${extras}]"
if [ "$extras" = dev ]; then
  # The example plugin (examples/plugin, a planner and a backend found by entry points):
  # tests/test_example_plugin.py and the planner contract test run it.
  .venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -e examples/plugin
fi
# Bytecode for the editable install. Where PYTHONDONTWRITEBYTECODE is set (this workplace
# sets it), Python never writes __pycache__, so every process would compile each vfopt module
# it imports: a quarter of a `vfopt plan` process. Python checks a .pyc against its source's
# modification time and size, so a module edited later is compiled afresh, never read stale.
.venv/bin/python -m compileall -q vfopt
