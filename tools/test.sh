#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite: colcon build, colcon test,
# colcon test-result --verbose.  Exits non-zero on any failure.  This is what CI runs.
#
#   tools/test.sh                 # the full suite (extra arguments go to pytest)
#   tools/test.sh --fast [ARGS]   # edit-test loop: build, then pytest on the tests that
#                                 # start no ROS node and no DDS traffic, without lint
#                                 # and slow ones: -m "not ros and not slow and not linter",
#                                 # the test files split over two pytest processes (one if
#                                 # ARGS are given, or SMA_FAST_JOBS=1); docs/cli.md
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
  fast_marks="not ros and not slow and not linter"
  jobs="${SMA_FAST_JOBS:-$(( $(nproc) >= 2 ? 2 : 1 ))}"
  if [ "$#" -gt 0 ] || [ "$jobs" -lt 2 ]; then
    exec python -m pytest -q -p no:cacheprovider -m "$fast_marks" "$@" "$repo/test"
  fi
  # two shards of test files, alternating in name order; each prints its own summary
  shards=("" "")
  i=0
  for f in "$repo"/test/test_*.py; do
    shards[$((i % 2))]+="$f "
    i=$((i + 1))
  done
  logs="$(mktemp -d)"
  pids=()
  for k in 0 1; do
    # shellcheck disable=SC2086
    python -m pytest -q -p no:cacheprovider -m "$fast_marks" ${shards[$k]} \
      >"$logs/$k.log" 2>&1 &
    pids+=($!)
  done
  rc=0
  for k in 0 1; do
    shard_rc=0
    wait "${pids[$k]}" || shard_rc=$?
    echo "--- shard $((k + 1)) of 2"
    cat "$logs/$k.log"
    # 5: no test selected in that shard, which is no failure
    if [ "$shard_rc" != 0 ] && [ "$shard_rc" != 5 ]; then rc=$shard_rc; fi
  done
  rm -rf "$logs"
  exit $rc
fi
# Our own DDS domain so that parallel runs on one machine do not see each other.
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 100 ))}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
rc=0
colcon test --base-paths "$repo" --build-base "$repo/build" --install-base "$repo/install" \
  --event-handlers console_direct+ --pytest-args "$@" || rc=$?
colcon test-result --test-result-base "$repo/build" --verbose || rc=$?
exit $rc
