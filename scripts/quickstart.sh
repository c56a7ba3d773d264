#!/usr/bin/env bash
# The main job, from nothing: installs lfd_ros into ./.venv and runs the thesis' evaluation
# in simulation over ROS 2 (lfd-experiment all): the scripted teacher demonstrates each task
# 5 times in lfd_sim, lfd_recorder writes the bags, lfd_learner learns, lfd_playback and
# lfd_controller reproduce; results/<task>/{report.md, metrics.json, *.png} are written.
#   bash scripts/quickstart.sh                 # all tasks (~7-10 min on 2 cores with the install)
#   bash scripts/quickstart.sh watering        # one task; any lfd-experiment arguments
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh
# with no arguments: every task, and the results page docs/results.md written from them
if [ $# -eq 0 ]; then set -- all --results-md docs/results.md; fi
exec lfd-experiment "$@" --out "${OUT:-results}"
