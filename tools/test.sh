#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite: colcon build, colcon test,
# colcon test-result --verbose.  Exits non-zero on any failure.  This is what CI runs.
#
#   tools/test.sh                 # the full suite (extra arguments go to pytest)
#   tools/test.sh --fast [ARGS]   # edit-test loop: build, then pytest on the tests that
#                                 # start no ROS node and no DDS traffic, without lint
#                                 # and slow ones: -m "not ros and not slow and not linter"
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
fast=0
if [ "${1:-}" = "--fast" ]; then
  fast=1
  shift
fi
"$repo/tools/setup.sh"
# shellcheck disable=SC1091
source "$repo/tools/env.sh"
cd "$repo"
if [ "$fast" = 1 ]; then
  exec python -m pytest -q -p no:cacheprovider -m "not ros and not slow and not linter" \
    "$@" "$repo/test"
fi
# Our own DDS domain so that parallel runs on one machine do not see each other.
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 100 ))}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
rc=0
colcon test --base-paths "$repo" --build-base "$repo/build" --install-base "$repo/install" \
  --event-handlers console_direct+ --pytest-args "$@" || rc=$?
colcon test-result --test-result-base "$repo/build" --verbose || rc=$?
exit $rc
