#!/usr/bin/env bash
# Parking into bays the cameras find, on generated lots nobody tuned for: for each seed and kind,
# `valet sim generate` makes a lot, and `valet sim park --bay cameras --entry reverse` runs with
# the cameras starting to look after 0, 8 and 16 m of the route, so different bays and bay types
# are found. Prints one line per run and a summary. Reproducible: the seeds fix everything.
#   scripts/eval-camera-parking.sh [OUT_DIR] [FIRST_SEED] [COUNT] [RIGS...]
set -euo pipefail
VALET=${VALET:-build/valet}
OUT=${1:-out/camera-parking}
FIRST=${2:-201}
COUNT=${3:-10}
shift $(( $# < 3 ? $# : 3 ))
RIGS=("$@")
[ ${#RIGS[@]} -eq 0 ] && RIGS=(rideon passenger)
mkdir -p "$OUT"
runs=0 parked=0 occupied=0 nobay=0
: >"$OUT/runs.txt"
for rig in "${RIGS[@]}"; do
  for kind in indoor outdoor; do
    for seed in $(seq "$FIRST" $((FIRST + COUNT - 1))); do
      sc="$OUT/$rig-$kind-$seed.yaml"
      $VALET --quiet sim generate --seed "$seed" --kind "$kind" --rig "data/rigs/$rig.yaml" --out "$sc"
      for after in 0 8 16; do
        name="$rig-$kind-$seed-after$after"
        runs=$((runs + 1))
        if ! $VALET --quiet sim park --scenario "$sc" --bay cameras --entry reverse \
            --find-after "$after" --json "$OUT/$name.json" 2>"$OUT/$name.log"; then
          nobay=$((nobay + 1))
          echo "$name: $(tail -n 1 "$OUT/$name.log")" | tee -a "$OUT/runs.txt"
          continue
        fi
        line=$(tail -n 1 "$OUT/$name.log")
        case "$line" in *": parked"*) parked=$((parked + 1)) ;; esac
        case "$line" in *"occupied bay for empty"*) occupied=$((occupied + 1)) ;; esac
        err=$(grep -o '"corner_error_m": [0-9.e+-]*' "$OUT/$name.json" | awk '{print $2}' || true)
        echo "$name: $line; corner error ${err:-n/a} m" | tee -a "$OUT/runs.txt"
      done
    done
  done
done
{
  echo "runs $runs, parked $parked, no bay confirmed $nobay, occupied taken for empty $occupied"
  grep -o 'corner error [0-9][0-9.e+-]*' "$OUT/runs.txt" | awk '{print $3}' | sort -g |
    awk '{a[NR] = $1} END {
      if (NR == 0) exit
      p = int(0.9 * NR + 0.5); if (p < 1) p = 1
      printf "corner error median %.3f m, 90th percentile %.3f m, max %.3f m\n", a[int((NR + 1) / 2)], a[p], a[NR]
    }'
} | tee "$OUT/summary.txt"
