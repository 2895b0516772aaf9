#!/usr/bin/env bash
# The whole valet job (`valet sim mission`) on the shipped ride-on lots and on generated ones,
# one line per run with each stage's outcome and the judged figures, and a summary. Each run
# takes a few minutes (SLAM on every frame). Reproducible: seeds fix the lots, the sensor noise
# and SLAM.
#   scripts/eval-mission.sh [OUT_DIR] [EXPLORE] [SEEDS...]
#     EXPLORE: arrows (the paper's exploration) or driver (a driven mapping lap); default driver
#     SEEDS:   generated lots, each indoor and outdoor (default: 41 42)
set -euo pipefail
VALET=${VALET:-build/valet}
OUT=${1:-out/mission}
EXPLORE=${2:-driver}
shift $(( $# < 2 ? $# : 2 ))
SEEDS=("$@")
[ ${#SEEDS[@]} -eq 0 ] && SEEDS=(41 42)
mkdir -p "$OUT"
scenarios=(scenarios/rideon-indoor.yaml scenarios/rideon-outdoor.yaml)
for seed in "${SEEDS[@]}"; do
  for kind in indoor outdoor; do
    sc="$OUT/rideon-$kind-$seed.yaml"
    $VALET --quiet sim generate --seed "$seed" --kind "$kind" --rig data/rigs/rideon.yaml --out "$sc"
    scenarios+=("$sc")
  done
done
: >"$OUT/runs.txt"
for sc in "${scenarios[@]}"; do
  name=$(basename "$sc" .yaml)-$EXPLORE
  $VALET --quiet sim mission --scenario "$sc" --explore "$EXPLORE" --json "$OUT/$name.json" \
    --draw "$OUT/$name.png" 2>"$OUT/$name.log" || { echo "$name: $(tail -n 1 "$OUT/$name.log")"; continue; }
  python3 - "$OUT/$name.json" "$name" <<'EOF' | tee -a "$OUT/runs.txt"
import json, sys
j = json.load(open(sys.argv[1])); s = j["stages"]
e, b, p, r = s["explore"], s["bay"], s["park"], s["summon"]
def f(d, k, fmt="{:.2f}"):
    return fmt.format(d[k]) if k in d and d[k] is not None else "-"
print(f"{sys.argv[2]}: {j['final_state']}"
      f"{' (' + j['failure'] + ')' if j['failure'] else ''}; "
      f"loop {'frame ' + str(e['loop_frame']) if e['loop_closed'] else 'none'}, "
      f"lap mapped {e.get('lap_mapped')}, keyframe error rms {f(e, 'keyframe_error_rms_m')} m; "
      f"bay found {b['found']} correct {b.get('correct', '-')} empty {b.get('empty', '-')}; "
      f"parked (paper's rule) {p['success']}, border {f(p, 'min_border_distance_m', '{:.3f}')} m "
      f"(need {f(p, 'required_border_distance_m', '{:.3f}')}); "
      f"return {f(r, 'return_error_cm', '{:.1f}')} cm {f(r, 'return_heading_error_deg', '{:.1f}')} deg "
      f"(keyframes alone {f(r, 'keyframes_return_error_cm', '{:.1f}')} cm "
      f"{f(r, 'keyframes_return_heading_error_deg', '{:.1f}')} deg)")
EOF
done
echo "results in $OUT/runs.txt"
