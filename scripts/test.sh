#!/usr/bin/env bash
# The test command: installs everything lfd_ros needs from nothing (a fresh machine with
# Python 3.11, pip and gcc; no ROS) into ./.venv, then runs the test suite.
#   bash scripts/test.sh                # all tests (the README's and CI's command)
#   bash scripts/test.sh --fast         # the fast tier: no node processes, nothing slow
#   bash scripts/test.sh --fast -k dmp  # further pytest arguments pass through
# The tiers are pytest markers applied in test/conftest.py.
set -euo pipefail
cd "$(dirname "$0")/.."
tier=()
if [ "${1:-}" = "--fast" ]; then
    shift
    tier=(-m "not processes and not slow")
fi
LFD_EXTRAS="[test]" . scripts/venv.sh
if [ -f scripts/ci_system_deps.sh ]; then bash scripts/ci_system_deps.sh || echo "optional system deps not installed (rendering tests will skip)"; fi
exec python -m pytest -q -p no:cacheprovider "${tier[@]}" "$@"
