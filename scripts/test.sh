#!/usr/bin/env bash
# The test command: installs everything lfd_ros needs from nothing (a fresh machine with
# Python 3.11, pip and gcc; no ROS) into ./.venv, then runs the test suite.
#   bash scripts/test.sh            # all tests
#   bash scripts/test.sh -k dmp     # pytest arguments pass through
set -euo pipefail
cd "$(dirname "$0")/.."
LFD_EXTRAS="[test]" . scripts/venv.sh
if [ -f scripts/ci_system_deps.sh ]; then bash scripts/ci_system_deps.sh || echo "optional system deps not installed (rendering tests will skip)"; fi
exec python -m pytest -q -p no:cacheprovider "$@"
