#!/usr/bin/env bash
# Set up .venv with the development extras, then lint, type-check and run the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh dev
.venv/bin/ruff check vfopt tests benchmarks experiments examples
.venv/bin/mypy
VFOPT_REQUIRE_PLUGIN=1 .venv/bin/pytest -q "$@"  # the example plugin setup.sh dev installs must be there
