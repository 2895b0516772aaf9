#!/usr/bin/env bash
# The held-out simulated slot set of docs/perception.md: five generated lots (seeds never used
# while developing the detector), indoor with glare and outdoor, passenger and ride-on rigs,
# every bay type with and without base lines; 60 AVM frames each (300 in all).
#
#   src/valet/perception/eval_heldout.sh [OUT] [--render-only|--detect-only]
#
# Renders into OUT (default /tmp/valet-heldout), runs `valet detect slots` on every recording
# (passenger lots with --avm-scale 1.6: their aisles, sized by the car's turning circle, put the
# bays beyond PS2.0's 10 m AVM) and prints `valet eval slots` per lot and over all of them.
set -euo pipefail
VALET=${VALET:-build/valet}
OUT=${1:-/tmp/valet-heldout}
MODE=${2:-all}
ROOT=$(cd "$(dirname "$0")/../../.." && pwd)
# seed kind rig frames stride avm-scale
LOTS=(
  "101 indoor passenger 240 4 1.6"
  "102 indoor passenger 240 4 1.6"
  "201 outdoor passenger 240 4 1.6"
  "205 outdoor rideon 480 8 1"
  "301 indoor rideon 480 8 1"
)
mkdir -p "$OUT"
for lot in "${LOTS[@]}"; do
  read -r seed kind rig frames stride scale <<<"$lot"
  name=$kind-$rig-$seed
  if [ "$MODE" != --detect-only ]; then
    "$VALET" --quiet sim generate --seed "$seed" --kind "$kind" --rig "$ROOT/data/rigs/$rig.yaml" \
      --out "$OUT/$name.yaml"
    rm -rf "$OUT/$name"
    "$VALET" --quiet sim render --scenario "$OUT/$name.yaml" --out "$OUT/$name" \
      --frames "$frames" --stride "$stride"
  fi
  [ "$MODE" = --render-only ] && continue
  rm -rf "$OUT/$name-pred" "$OUT/all-pred/$name"
  "$VALET" --quiet detect slots --recording "$OUT/$name" --out "$OUT/$name-pred" --avm-scale "$scale"
  echo "== $name"
  "$VALET" eval slots --pred "$OUT/$name-pred" --gt "$OUT/$name" --json "$OUT/$name-eval.json"
done
[ "$MODE" = --render-only ] && exit 0
# Totals over the five lots.
python3 - "$OUT" <<'PY'
import json, sys, glob
t = dict(pt=0, pp=0, pg=0, st=0, sp=0, sg=0, ore=0, ero=0, n=0)
for f in sorted(glob.glob(sys.argv[1] + "/*-eval.json")):
    d = json.load(open(f))
    for p in d["per_image"]:
        t["n"] += 1
        t["pt"] += p["points"][0]; t["pp"] += p["points"][1]; t["pg"] += p["points"][2]
        t["st"] += p["slots"][0]; t["sp"] += p["slots"][1]; t["sg"] += p["slots"][2]
    t["ore"] += d["occupied_reported_empty"]; t["ero"] += d["empty_reported_occupied"]
r = lambda a, b: a / b if b else 1.0
print(f"== all: {t['n']} AVM frames")
print(f"marking points: precision {r(t['pt'], t['pp']):.4f} ({t['pt']}/{t['pp']})  recall {r(t['pt'], t['pg']):.4f} ({t['pt']}/{t['pg']})")
print(f"slots:          precision {r(t['st'], t['sp']):.4f} ({t['st']}/{t['sp']})  recall {r(t['st'], t['sg']):.4f} ({t['st']}/{t['sg']})")
print(f"occupied bays reported empty: {t['ore']}  empty bays reported occupied: {t['ero']}")
PY
