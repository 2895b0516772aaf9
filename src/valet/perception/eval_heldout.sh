#!/usr/bin/env bash
# The held-out simulated slot set of docs/perception.md: five generated lots (seeds never used
# while developing the detector), indoor with glare and outdoor, passenger and ride-on rigs,
# every bay type with and without base lines; 60 AVM frames each (300 in all).
#
#   [SET=1|2|...|18] [TRACK=1] src/valet/perception/eval_heldout.sh [OUT] [--render-only|--detect-only]
#
# TRACK=1 runs the detector with --track (slots followed over each recording's frames, the ones
# a frame misses carried into it); without it every frame is judged on its own detections.
#
# SET=1 (default) is the set of the first three perception sessions; the fourth session
# developed on it, so SET=2 (seven more lots, the same kinds, not looked at while developing;
# the last two, 108 and 314, are the first seeds from 105 and 303 up whose generated paint
# wear is over 0.4, as worn as set 1's lots 102 and 301) was held out then. The next session
# developed on both, so SET=3 is the same recipe on the next unused seeds (110 and 323: the
# first from 109 and 315 up with wear over 0.4), held out from that session until its first
# run, which showed lot 110's worn rows; the session then developed on it too, so SET=4 (107,
# 109, 223, 211, 304, and 115 and 337: the first from 111 and 324 up with wear over 0.4) was
# held out from the seventh session until its first run; the eighth developed on it, so SET=5
# (111, 112, 224, 212, 305, and 118 and 344: the first from 116 and 338 up with wear over 0.4;
# 224, the next outdoor passenger seed, is worn 0.58 too) was held out from the eighth session
# until its first run; the ninth developed on it, so SET=6 (113, 114, 225, 213, 306, and 121 and
# 347: the first from 119 and 345 up with wear over 0.4) was held out until its first run in
# the ninth session. A change that session made from its lot 213 was run once on SET=7 (116 and
# 117, never drawn before, 226, 214, 307, and 138 and 354: the first from 122 and 348 up with
# wear over 0.4), then dropped; no code was developed on SET=7 in the ninth session. The tenth
# developed its tracker changes on sets 1-7, so SET=8 (119 and 120, never drawn before, 227,
# 215, 308, and 144 and 357: the first from 139 and 355 up with wear over 0.4) was held out
# until its first run. The eleventh to sixteenth sessions developed on sets 5-8, so SET=9 (122
# and 123, never drawn before, 228, 216, 309, and 146 and 359: the first from 145 and 358 up
# with wear over 0.4) was held out until its first run in the seventeenth session, which then
# developed on it; SET=10 (124 and 125, never drawn before, 229, 217, 310, and 151 and 363: the
# first from 147 and 360 up with wear over 0.4) was held out until its first run, after which
# one tracker rule was chosen on sets 5-10; SET=11 (126 and 127, never drawn before, 230, 218,
# 313, and 157 and 370: the first from 152 and 364 up with wear over 0.4) was held out until
# the session's final code. SET=12 (128 and 129, never drawn before, 234, 235, 315, and 164 and
# 383: the first from 158 and 371 up with wear over 0.4; outdoor seeds 219-233 skipped, used by
# the camera-parking and arrow runs) was held out in the eighteenth session until its first
# run, after which the tracker carried bays longer (chosen on sets 5-12); SET=13 (130 and 131,
# never drawn before, 236, 237, 316, and 165 and 390: the first from 165 and 384 up with wear
# over 0.4) was held out until its first run, which showed occupied bays reported empty (a car
# near the floor's colour); after the occupancy change that followed, SET=14 (132 and 133, never
# drawn before, 238, 239, 317, and 166 and 394: the first from 166 and 391 up with wear over
# 0.4) was held out until the session's final code. SET=15 (134 and 135, never drawn before,
# 240, 241, 318, and 167 and 399: the first from 167 and 395 up with wear over 0.4) and SET=16
# (136, 137, 242, 243, 319, and 168 and 401, the next such) were drawn up in the nineteenth
# session and held out from it until their first runs. SET=17 (139, 142, 244, 245, 320, and 177
# and 406: the first from 169 and 402 up with wear over 0.4) and SET=18 (140, 141, 246, 247, 321,
# and 180 and 414, the next such) were drawn up in the twentieth session.
#
# Renders into OUT (default /tmp/valet-heldout), runs `valet detect slots` on every recording
# (passenger lots with --avm-scale 1.6: their aisles, sized by the car's turning circle, put the
# bays beyond PS2.0's 10 m AVM) and prints `valet eval slots` per lot and over all of them:
# over all bays whose entrance is inside the AVM, and over the bays the AVM shows (the
# visibility rule of src/valet/surround/visibility.h, with each lot's scenario for its parked
# cars), with the missed bays by cause.
set -euo pipefail
VALET=${VALET:-build/valet}
OUT=${1:-/tmp/valet-heldout}
MODE=${2:-all}
ROOT=$(cd "$(dirname "$0")/../../.." && pwd)
# seed kind rig frames stride avm-scale
if [ "${SET:-1}" = 18 ]; then
  LOTS=(
    "140 indoor passenger 240 4 1.6"
    "141 indoor passenger 240 4 1.6"
    "246 outdoor passenger 240 4 1.6"
    "247 outdoor rideon 480 8 1"
    "321 indoor rideon 480 8 1"
    "180 indoor passenger 240 4 1.6"
    "414 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 17 ]; then
  LOTS=(
    "142 indoor passenger 240 4 1.6"
    "139 indoor passenger 240 4 1.6"
    "244 outdoor passenger 240 4 1.6"
    "245 outdoor rideon 480 8 1"
    "320 indoor rideon 480 8 1"
    "177 indoor passenger 240 4 1.6"
    "406 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 16 ]; then
  LOTS=(
    "136 indoor passenger 240 4 1.6"
    "137 indoor passenger 240 4 1.6"
    "242 outdoor passenger 240 4 1.6"
    "243 outdoor rideon 480 8 1"
    "319 indoor rideon 480 8 1"
    "168 indoor passenger 240 4 1.6"
    "401 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 15 ]; then
  LOTS=(
    "134 indoor passenger 240 4 1.6"
    "135 indoor passenger 240 4 1.6"
    "240 outdoor passenger 240 4 1.6"
    "241 outdoor rideon 480 8 1"
    "318 indoor rideon 480 8 1"
    "167 indoor passenger 240 4 1.6"
    "399 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 14 ]; then
  LOTS=(
    "132 indoor passenger 240 4 1.6"
    "133 indoor passenger 240 4 1.6"
    "238 outdoor passenger 240 4 1.6"
    "239 outdoor rideon 480 8 1"
    "317 indoor rideon 480 8 1"
    "166 indoor passenger 240 4 1.6"
    "394 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 13 ]; then
  LOTS=(
    "130 indoor passenger 240 4 1.6"
    "131 indoor passenger 240 4 1.6"
    "236 outdoor passenger 240 4 1.6"
    "237 outdoor rideon 480 8 1"
    "316 indoor rideon 480 8 1"
    "165 indoor passenger 240 4 1.6"
    "390 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 12 ]; then
  LOTS=(
    "128 indoor passenger 240 4 1.6"
    "129 indoor passenger 240 4 1.6"
    "234 outdoor passenger 240 4 1.6"
    "235 outdoor rideon 480 8 1"
    "315 indoor rideon 480 8 1"
    "164 indoor passenger 240 4 1.6"
    "383 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 11 ]; then
  LOTS=(
    "126 indoor passenger 240 4 1.6"
    "127 indoor passenger 240 4 1.6"
    "230 outdoor passenger 240 4 1.6"
    "218 outdoor rideon 480 8 1"
    "313 indoor rideon 480 8 1"
    "157 indoor passenger 240 4 1.6"
    "370 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 10 ]; then
  LOTS=(
    "124 indoor passenger 240 4 1.6"
    "125 indoor passenger 240 4 1.6"
    "229 outdoor passenger 240 4 1.6"
    "217 outdoor rideon 480 8 1"
    "310 indoor rideon 480 8 1"
    "151 indoor passenger 240 4 1.6"
    "363 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 9 ]; then
  LOTS=(
    "122 indoor passenger 240 4 1.6"
    "123 indoor passenger 240 4 1.6"
    "228 outdoor passenger 240 4 1.6"
    "216 outdoor rideon 480 8 1"
    "309 indoor rideon 480 8 1"
    "146 indoor passenger 240 4 1.6"
    "359 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 8 ]; then
  LOTS=(
    "119 indoor passenger 240 4 1.6"
    "120 indoor passenger 240 4 1.6"
    "227 outdoor passenger 240 4 1.6"
    "215 outdoor rideon 480 8 1"
    "308 indoor rideon 480 8 1"
    "144 indoor passenger 240 4 1.6"
    "357 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 7 ]; then
  LOTS=(
    "116 indoor passenger 240 4 1.6"
    "117 indoor passenger 240 4 1.6"
    "226 outdoor passenger 240 4 1.6"
    "214 outdoor rideon 480 8 1"
    "307 indoor rideon 480 8 1"
    "138 indoor passenger 240 4 1.6"
    "354 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 6 ]; then
  LOTS=(
    "113 indoor passenger 240 4 1.6"
    "114 indoor passenger 240 4 1.6"
    "225 outdoor passenger 240 4 1.6"
    "213 outdoor rideon 480 8 1"
    "306 indoor rideon 480 8 1"
    "121 indoor passenger 240 4 1.6"
    "347 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 5 ]; then
  LOTS=(
    "111 indoor passenger 240 4 1.6"
    "112 indoor passenger 240 4 1.6"
    "224 outdoor passenger 240 4 1.6"
    "212 outdoor rideon 480 8 1"
    "305 indoor rideon 480 8 1"
    "118 indoor passenger 240 4 1.6"
    "344 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 4 ]; then
  LOTS=(
    "107 indoor passenger 240 4 1.6"
    "109 indoor passenger 240 4 1.6"
    "223 outdoor passenger 240 4 1.6"
    "211 outdoor rideon 480 8 1"
    "304 indoor rideon 480 8 1"
    "115 indoor passenger 240 4 1.6"
    "337 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 3 ]; then
  LOTS=(
    "105 indoor passenger 240 4 1.6"
    "106 indoor passenger 240 4 1.6"
    "222 outdoor passenger 240 4 1.6"
    "210 outdoor rideon 480 8 1"
    "303 indoor rideon 480 8 1"
    "110 indoor passenger 240 4 1.6"
    "323 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 2 ]; then
  LOTS=(
    "103 indoor passenger 240 4 1.6"
    "104 indoor passenger 240 4 1.6"
    "221 outdoor passenger 240 4 1.6"
    "209 outdoor rideon 480 8 1"
    "302 indoor rideon 480 8 1"
    "108 indoor passenger 240 4 1.6"
    "314 indoor rideon 480 8 1"
  )
elif [ "${SET:-1}" = 1 ]; then
  LOTS=(
    "101 indoor passenger 240 4 1.6"
    "102 indoor passenger 240 4 1.6"
    "201 outdoor passenger 240 4 1.6"
    "205 outdoor rideon 480 8 1"
    "301 indoor rideon 480 8 1"
  )
else
  echo "eval_heldout.sh: SET=$SET: no such set (1 to 18)" >&2
  exit 2
fi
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
  "$VALET" --quiet detect slots --recording "$OUT/$name" --out "$OUT/$name-pred" --avm-scale "$scale" \
    ${TRACK:+--track}
  echo "== $name"
  "$VALET" eval slots --pred "$OUT/$name-pred" --gt "$OUT/$name" --scenario "$OUT/$name.yaml" \
    --json "$OUT/$name-eval.json"
done
[ "$MODE" = --render-only ] && exit 0
# Totals over the five lots.
python3 - "$OUT" <<'PY'
import json, sys, glob
r = lambda a, b: a / b if b else 1.0
keys = ("pt", "pp", "pg", "st", "sp", "sg")
t = dict.fromkeys(keys + ("ore", "ero", "n"), 0)
v = dict.fromkeys(keys, 0)
cause = dict(border=0, occluded=0, visible=0)
for f in sorted(glob.glob(sys.argv[1] + "/*-eval.json")):
    d = json.load(open(f))
    for p in d["per_image"]:
        t["n"] += 1
        for acc, pk, sk in ((t, "points", "slots"), (v, "visible_points", "visible_slots")):
            acc["pt"] += p[pk][0]; acc["pp"] += p[pk][1]; acc["pg"] += p[pk][2]
            acc["st"] += p[sk][0]; acc["sp"] += p[sk][1]; acc["sg"] += p[sk][2]
    t["ore"] += d["occupied_reported_empty"]; t["ero"] += d["empty_reported_occupied"]
    for k in cause: cause[k] += d["missed_by_cause"][k]
print(f"== all: {t['n']} AVM frames")
for title, a in (("all bays", t), ("visible bays", v)):
    print(f"{title}:")
    print(f"  marking points: precision {r(a['pt'], a['pp']):.4f} ({a['pt']}/{a['pp']})  recall {r(a['pt'], a['pg']):.4f} ({a['pt']}/{a['pg']})")
    print(f"  slots:          precision {r(a['st'], a['sp']):.4f} ({a['st']}/{a['sp']})  recall {r(a['st'], a['sg']):.4f} ({a['st']}/{a['sg']})")
print(f"occupied bays reported empty: {t['ore']}  empty bays reported occupied: {t['ero']}")
print(f"missed bays (all-bays count): {cause['border']} entrance at the border or under the own car, {cause['occluded']} hidden by a car or obstacle, {cause['visible']} visible")
PY
