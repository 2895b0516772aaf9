# paper-scale indoor lot for the ride-on rig: epoxy floor, ceiling lights with glare
# Format: docs/scenarios.md. World frame: x east, y north, z up, metres; angles in degrees.
name: rideon-indoor
description: "paper-scale indoor lot for the ride-on rig: epoxy floor, ceiling lights with glare"
rig: ../data/rigs/rideon.yaml
seed: 3
frame_rate: 10
extent: [0, 0, 14.6, 14]
floor: {material: epoxy, color: [150, 158, 150], texture: 1.0, stains: 0.35, patches: 0.05}
lighting: {kind: indoor, ambient: 0.35, ceiling_height: 3.0, light_spacing: [3.6, 3.5], light_size: [1.2, 0.3], light: 1.0, glare: 0.6, glare_width_deg: 4}
effects: {noise: 2.0, exposure_jitter: 0.08, white_balance_jitter: 0.04, vignetting: 0.35, motion_blur: 0}
paint: {width: 0.05, color: [235, 235, 228], wear: 0.1}
car_size: [1.25, 0.8, 0.75]
bay_rows:
  # South row along the wall: perpendicular bays with a base line, facing the aisle.
  - {type: perpendicular, origin: [2.8, 2.2], direction_deg: 0, side: right, count: 9, bay_width: 1, depth: 2, base_line: true, occupied: [1, 2, 5, 8]}
  # Island, south face: perpendicular bays without a base line (split lines only).
  - {type: perpendicular, origin: [2.8, 5], direction_deg: 0, side: left, count: 9, bay_width: 1, depth: 2, base_line: false, occupied: [0, 3, 4, 7], paint: {wear: 0.35}}
  # Island, north face of its west half: angled bays.
  - {type: angled, origin: [2.8, 9], direction_deg: 0, side: right, count: 3, bay_width: 1, depth: 2, angle_deg: 60, base_line: true, occupied: [1]}
  # North row: parallel bays along the wall.
  - {type: parallel, origin: [1.8, 11.8], direction_deg: 0, side: left, count: 3, bay_width: 2.2, depth: 1, base_line: true, occupied: [1]}
arrows:
  - {position: [10.9, 3.6], heading_deg: 0, direction: left, length: 0.9}
  - {position: [7.6, 3.6], heading_deg: 0, direction: straight, length: 0.9}
  - {position: [13.2, 5.9], heading_deg: 90, direction: left, length: 0.9}
  - {position: [11.3, 8.4], heading_deg: 180, direction: right, length: 0.9}
  - {position: [4, 10.4], heading_deg: 180, direction: left, length: 0.9}
  - {position: [1.4, 6.6], heading_deg: 270, direction: left, length: 0.9}
# The paper's scale line: across the aisle on the vehicle's left, just ahead of the start.
scale_line: {start: [4.6, 4.05], end: [4.6, 4.75], paint: {wear: 0}}
stop_lines:
  - {start: [0.15, 5.3], end: [2.65, 5.3], paint: {width: 0.12}}
walls:  # counter-clockwise, so face 0 of each is the inside
  - {from: [0, 0], to: [14.6, 0], height: 3, thickness: 0.25, color: [178, 172, 160]}
  - {from: [14.6, 0], to: [14.6, 14], height: 3, thickness: 0.25, color: [178, 172, 160]}
  - {from: [14.6, 14], to: [0, 14], height: 3, thickness: 0.25, color: [178, 172, 160]}
  - {from: [0, 14], to: [0, 0], height: 3, thickness: 0.25, color: [178, 172, 160]}
pillars:
  - {center: [6.8, 7], size: [0.4, 0.4], color: [190, 186, 176]}
  - {center: [11.6, 11.6], size: [0.4, 0.4], color: [190, 186, 176]}
  - {center: [3.2, 7], size: [0.4, 0.4], color: [190, 186, 176]}
posters:
  - {on: wall, index: 0, at: 1.5, face: 0, z: 1.5, size: [0.9, 1.1], kind: poster, seed: 0}
  - {on: wall, index: 0, at: 6, face: 0, z: 1.5, size: [0.9, 1.1], kind: poster, seed: 1}
  - {on: wall, index: 0, at: 10.5, face: 0, z: 1.5, size: [0.6, 0.6], kind: sign, seed: 2}
  - {on: wall, index: 1, at: 2.5, face: 0, z: 1.5, size: [0.9, 1.1], kind: poster, seed: 3}
  - {on: wall, index: 1, at: 6.5, face: 0, z: 1.5, size: [0.9, 1.1], kind: poster, seed: 4}
  - {on: wall, index: 1, at: 11, face: 0, z: 1.5, size: [0.6, 0.6], kind: sign, seed: 5}
  - {on: wall, index: 2, at: 2, face: 0, z: 1.5, size: [0.9, 1.1], kind: poster, seed: 6}
  - {on: wall, index: 2, at: 5.5, face: 0, z: 1.5, size: [0.9, 1.1], kind: poster, seed: 7}
  - {on: wall, index: 2, at: 9, face: 0, z: 1.5, size: [0.6, 0.6], kind: sign, seed: 8}
  - {on: wall, index: 2, at: 12.5, face: 0, z: 1.5, size: [0.9, 1.1], kind: poster, seed: 9}
  - {on: wall, index: 3, at: 2, face: 0, z: 1.5, size: [0.9, 1.1], kind: poster, seed: 10}
  - {on: wall, index: 3, at: 6, face: 0, z: 1.5, size: [0.6, 0.6], kind: sign, seed: 11}
  - {on: wall, index: 3, at: 10, face: 0, z: 1.5, size: [0.9, 1.1], kind: poster, seed: 12}
  - {on: pillar, index: 0, face: 0, z: 1.6, size: [0.36, 0.5], kind: poster, seed: 13}
  - {on: pillar, index: 0, face: 1, z: 1.6, size: [0.36, 0.5], kind: sign, seed: 14}
  - {on: pillar, index: 0, face: 2, z: 1.6, size: [0.36, 0.5], kind: poster, seed: 15}
  - {on: pillar, index: 0, face: 3, z: 1.6, size: [0.36, 0.5], kind: sign, seed: 16}
  - {on: pillar, index: 1, face: 0, z: 1.6, size: [0.36, 0.5], kind: poster, seed: 17}
  - {on: pillar, index: 1, face: 1, z: 1.6, size: [0.36, 0.5], kind: sign, seed: 18}
  - {on: pillar, index: 1, face: 2, z: 1.6, size: [0.36, 0.5], kind: poster, seed: 19}
  - {on: pillar, index: 1, face: 3, z: 1.6, size: [0.36, 0.5], kind: sign, seed: 20}
  - {on: pillar, index: 2, face: 0, z: 1.6, size: [0.36, 0.5], kind: poster, seed: 21}
  - {on: pillar, index: 2, face: 1, z: 1.6, size: [0.36, 0.5], kind: sign, seed: 22}
  - {on: pillar, index: 2, face: 2, z: 1.6, size: [0.36, 0.5], kind: poster, seed: 23}
  - {on: pillar, index: 2, face: 3, z: 1.6, size: [0.36, 0.5], kind: sign, seed: 24}
# The loop: counter-clockwise round the island; the notch in the north-east gives a right turn.
route:
  waypoints: [[1.4, 3.6], [13.2, 3.6], [13.2, 8.4], [9, 8.4], [9, 10.4], [1.4, 10.4]]
  speed: 0.5
start: [3, 3.6, 0]
dropoff: [2.4, 3.6, 0]
summon: [5, 10.4, 180]
