#!/usr/bin/env bash
# Record an `excite -p design:=auto` bag of a simulated wire, as one would on a
# rig: sim_plant (preset PRESET, noise seed SEED) in lockstep on simulated
# time, and excite's staircase followed by the PRS it designs (seed SEED).
# Any further arguments are excite parameters (-p NAME:=VALUE).
#   tools/record_auto_bag.sh PRESET SEED OUT_BAG [-p NAME:=VALUE ...]
#   e.g. tools/record_auto_bag.sh flexinol_ht 0 /tmp/flexinol_0 -p samples:=12000
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 PRESET SEED OUT_BAG [-p NAME:=VALUE ...]" >&2
  exit 2
fi
preset="$1" seed="$2" out="$3"
shift 3
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$repo/tools/env.sh"
lib="$repo/install/sma_control/lib/sma_control"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 100 ))}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
log="$(mktemp)"
"$lib/sim_plant" --ros-args -p preset:="$preset" -p seed:="$seed" -p lockstep:=true \
  -p use_sim_time:=true > "$log" 2>&1 &
plant=$!
trap 'kill -INT $plant 2>/dev/null || true; wait $plant 2>/dev/null || true; rm -f "$log"' EXIT
"$lib/excite" --ros-args -p output:="$out" -p use_sim_time:=true -p design:=auto \
  -p seed:="$seed" "$@"
