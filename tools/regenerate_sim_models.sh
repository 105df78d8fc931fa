#!/usr/bin/env bash
# Model the simulated rig the way a user models a real one: record the
# paper's PRS experiment with `excite` on `sim_plant` (paper_rig, lockstep on
# simulated time), then fit with `identify`.  Writes sim_tvp.yaml,
# sim_linear.yaml and report/ into OUT_DIR (default: a new temporary folder).
#   tools/regenerate_sim_models.sh [OUT_DIR]
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$repo/tools/env.sh"
lib="$repo/install/sma_control/lib/sma_control"
work="$(mktemp -d)"
out="${1:-$work}"
mkdir -p "$out"
report="$out/report"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 100 ))}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
"$lib/sim_plant" --ros-args -p preset:=paper_rig -p seed:=0 -p lockstep:=true \
  -p use_sim_time:=true > "$work/sim_plant.log" 2>&1 &
plant=$!
trap 'kill -INT $plant 2>/dev/null || true; wait $plant 2>/dev/null || true' EXIT
"$lib/excite" --ros-args -p output:="$work/prs_bag" -p use_sim_time:=true
# (ROS parses a -p value as YAML: no ": " or leading quote in it)
origin="Simulated rig (sim_plant preset paper_rig, seed 0, lockstep), excite default PRS of 4047 samples at 20 Hz; remake with tools/regenerate_sim_models.sh"
"$lib/identify" --ros-args -p bag:="$work/prs_bag" -p model:=tvp -p input:=auto \
  -p a1_order:=2 -p comment:="$origin" -p output:="$out/sim_tvp.yaml" -p report:="$report" -p overwrite:=true
"$lib/identify" --ros-args -p bag:="$work/prs_bag" -p model:=linear -p input:=current \
  -p comment:="$origin" -p output:="$out/sim_linear.yaml" -p overwrite:=true
echo "wrote $out/sim_tvp.yaml, $out/sim_linear.yaml and $report"
