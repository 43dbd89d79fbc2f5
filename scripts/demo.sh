#!/usr/bin/env bash
# The main job: plan the paper's Fig. 4 problem with the paper's settings, write the plots,
# print the metrics. Sets up .venv on first use.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh plot
mkdir -p out
.venv/bin/vfopt plan problems/fig4.toml --solver solvers/paper.toml --plot out/fig4.png
