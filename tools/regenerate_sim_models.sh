#!/usr/bin/env bash
# Model the simulated rig the way a user models a real one: record the
# paper's PRS experiment with `excite` on `sim_plant` (paper_rig, lockstep on
# simulated time), then fit with `identify`.  Writes sim_tvp.yaml,
# sim_linear.yaml and report/ into OUT_DIR (default: a new temporary folder).
# Then the hysteresis models of both presets, from `excite -p design:=auto`
# recordings (seed 0 to fit, seed 1 to validate, tools/record_auto_bag.sh):
# sim_hysteresis.yaml (paper_rig), flexinol_hysteresis.yaml (flexinol_ht) and
# report_<preset>_hysteresis/.  Their poles [0.7, 0.8] are the ones measured
# best for the hysteresis law on both presets (docs/hysteresis-control.md).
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
kill -INT $plant 2>/dev/null || true   # one plant on the domain at a time
wait $plant 2>/dev/null || true
for preset in paper_rig flexinol_ht; do
  name=sim
  [ "$preset" = flexinol_ht ] && name=flexinol
  for seed in 0 1; do
    "$repo/tools/record_auto_bag.sh" "$preset" "$seed" "$work/${preset}_auto_$seed" \
      > "$work/${preset}_auto_$seed.log" 2>&1
  done
  origin="Simulated wire (sim_plant preset $preset, lockstep), excite design auto (seed 0; validated on seed 1); remake with tools/regenerate_sim_models.sh"
  "$lib/identify" --ros-args -p bag:="$work/${preset}_auto_0" -p model:=hysteresis \
    -p validation_bag:="$work/${preset}_auto_1" -p poles:=[0.7,0.8] -p comment:="$origin" \
    -p output:="$out/${name}_hysteresis.yaml" -p report:="$out/report_${preset}_hysteresis" \
    -p overwrite:=true
done
echo "wrote $out/sim_tvp.yaml, $out/sim_linear.yaml, $report, $out/sim_hysteresis.yaml," \
  "$out/flexinol_hysteresis.yaml and their reports"
