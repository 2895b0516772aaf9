#!/usr/bin/env bash
# `make demo`: the most complete pipeline that exists today, on the built-in default (the
# simulated paper-scale outdoor lot with the ride-on rig). Every stage is a `valet` subcommand
# a user can run alone; this script only chains them and says what it wrote where.
set -euo pipefail
VALET=${VALET:-build/valet}
OUT=${1:-out/demo}
SCENARIO=${SCENARIO:-scenarios/rideon-outdoor.yaml}
FRAMES=${FRAMES:-240}

rm -rf "$OUT"
mkdir -p "$OUT"
step() { printf '\n== %s\n' "$*"; }

step "1/6 rig: check the ride-on rig"
$VALET rig check --step 8 --rig data/rigs/rideon.yaml | tee "$OUT/rig-check.txt"

step "2/6 simulator: map of the lot and a ${FRAMES}-frame drive along its route"
$VALET sim map --scenario "$SCENARIO" --out "$OUT/lot-map.png"
$VALET sim render --scenario "$SCENARIO" --out "$OUT/recording" --frames "$FRAMES"
$VALET sim sheet --recording "$OUT/recording" --out "$OUT/contact-sheet.png" --frames 4

step "3/6 surround view: bird's-eye AVM of every frame through the look-up table"
$VALET avm --recording "$OUT/recording" --out "$OUT/avm" --lut "$OUT/avm.lut"

step "4/6 perception: parking slots on the AVM frames"
$VALET detect slots --recording "$OUT/recording" --out "$OUT/slots" --draw-all --track
$VALET eval slots --pred "$OUT/slots" --gt "$OUT/recording" --json "$OUT/slots-eval.json"

step "5/6 SLAM: the front fisheye through the cubemap, scored against ground truth"
$VALET slam --recording "$OUT/recording" --out "$OUT/slam" --deterministic
$VALET eval traj --est "$OUT/slam/frames.tum" --gt "$OUT/slam/groundtruth_front.tum" --align sim3 \
  --json "$OUT/slam-eval.json"

step "6/6 parking: drive until the cameras find an empty bay, reverse into it (planner)"
$VALET sim park --scenario "$SCENARIO" --bay cameras --method planner --entry reverse \
  --draw "$OUT/park.png" --record "$OUT/park-recording" --json "$OUT/park.json"
cat "$OUT/park.json"

step "wrote"
cat <<EOT
  $OUT/rig-check.txt        the rig's cameras and turning radius
  $OUT/lot-map.png          the lot from above: bays, arrows, route
  $OUT/recording/           four-camera fisheye recording with ground truth (docs/recording-format.md)
  $OUT/contact-sheet.png    example frames of the four cameras
  $OUT/avm/                 bird's-eye AVM images, one per frame; table in $OUT/avm.lut
  $OUT/slots/               detected slots per frame (JSON and drawings); scores in $OUT/slots-eval.json
  $OUT/slam/                SLAM trajectories (TUM), keyframe graph, map points, top view; $OUT/slam-eval.json
  $OUT/park.json            the parking result: success, final errors, clearance, time
  $OUT/park.png             the parking drive over the lot's map
  $OUT/park-recording/      the parking run filmed by the four cameras (rendered in the background)
EOT
