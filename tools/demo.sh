#!/usr/bin/env bash
# Set up (if needed) and run the closed-loop demo on the simulated plant:
# linear PI against gain-scheduled PI, both presets, the paper's trajectories.
# Extra arguments go to the demo (e.g. --ros-args -p output_dir:=/tmp/demo).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$repo/tools/setup.sh"
# shellcheck disable=SC1091
source "$repo/tools/env.sh"
# A second run replaces the first one's results: the demo itself refuses an existing
# result in output_dir unless overwrite:=true, which this script passes.
exec "$repo/install/sma_control/lib/sma_control/demo" "$@" --ros-args -p overwrite:=true
