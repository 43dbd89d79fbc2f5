#!/usr/bin/env bash
# The main job: plan the paper's Fig. 4 problem with the paper's settings, refine the plan
# (CasADi), execute it with the hybrid controller on the simulator (true geometry, slip and
# the other faults, a rendered camera with ArUco detection), write the plots, print the
# metrics. Sets up .venv on first use.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh "plot,optimize,vision"
mkdir -p out
.venv/bin/vfopt plan problems/fig4.toml --solver solvers/paper.toml --plot out/fig4.png
.venv/bin/vfopt run problems/fig4.toml --controller hybrid --solver solvers/paper.toml --refine \
  --plot out/fig4_run.png --video out/fig4_run.gif
