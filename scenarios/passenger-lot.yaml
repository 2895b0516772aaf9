# full-size outdoor lot for the passenger rig: concrete, overcast
# Format: docs/scenarios.md. World frame: x east, y north, z up, metres; angles in degrees.
name: passenger-lot
description: "full-size outdoor lot for the passenger rig: concrete, overcast"
rig: ../data/rigs/passenger.yaml
seed: 8
frame_rate: 10
extent: [0, 0, 36.5, 35]
floor: {material: concrete, texture: 1.0, stains: 0.5, patches: 0.3}
lighting: {kind: overcast, ambient: 0.95}
effects: {noise: 2.0, exposure_jitter: 0.08, white_balance_jitter: 0.04, vignetting: 0.35, motion_blur: 0}
paint: {width: 0.12, color: [235, 235, 228], wear: 0.15}
car_size: [4.5, 1.8, 1.5]
bay_rows:
  # South row along the wall: perpendicular bays with a base line, facing the aisle.
  - {type: perpendicular, origin: [7, 5.5], direction_deg: 0, side: right, count: 9, bay_width: 2.5, depth: 5, base_line: true, occupied: [1, 2, 5, 8]}
  # Island, south face: perpendicular bays without a base line (split lines only).
  - {type: perpendicular, origin: [7, 12.5], direction_deg: 0, side: left, count: 9, bay_width: 2.5, depth: 5, base_line: false, occupied: [0, 3, 4, 7], paint: {wear: 0.4}}
  # Island, north face of its west half: angled bays.
  - {type: angled, origin: [7, 22.5], direction_deg: 0, side: right, count: 3, bay_width: 2.5, depth: 5, angle_deg: 60, base_line: true, occupied: [1]}
  # North row: parallel bays along the wall.
  - {type: parallel, origin: [4.5, 29.5], direction_deg: 0, side: left, count: 3, bay_width: 5.5, depth: 2.5, base_line: true, occupied: [1]}
arrows:
  - {position: [27.25, 9], heading_deg: 0, direction: left, length: 2.25}
  - {position: [19, 9], heading_deg: 0, direction: straight, length: 2.25}
  - {position: [33, 14.75], heading_deg: 90, direction: left, length: 2.25}
  - {position: [28.25, 21], heading_deg: 180, direction: right, length: 2.25}
  - {position: [10, 26], heading_deg: 180, direction: left, length: 2.25}
  - {position: [3.5, 16.5], heading_deg: 270, direction: left, length: 2.25}
# The paper's scale line: across the aisle on the vehicle's left, just ahead of the start.
scale_line: {start: [11.5, 10.125], end: [11.5, 11.875], paint: {wear: 0}}
stop_lines:
  - {start: [0.375, 13.25], end: [6.625, 13.25], paint: {width: 0.3}}
curbs:
  - {from: [0, 0], to: [36.5, 0], height: 0.3, width: 0.5}
  - {from: [36.5, 0], to: [36.5, 35], height: 0.3, width: 0.5}
  - {from: [36.5, 35], to: [0, 35], height: 0.3, width: 0.5}
  - {from: [0, 35], to: [0, 0], height: 0.3, width: 0.5}
walls:  # a building behind the north curb, and a low wall to the east
  - {from: [41.25, 37], to: [-5, 37], height: 6.0, thickness: 0.4, color: [196, 170, 140]}
  - {from: [38, -1], to: [38, 36], height: 1.2, thickness: 0.3, color: [150, 140, 130]}
pillars:  # lamp posts
  - {center: [17, 17.5], size: [0.15, 0.15], height: 4.0, color: [110, 112, 118]}
  - {center: [29, 29], size: [0.15, 0.15], height: 4.0, color: [110, 112, 118]}
  - {center: [8, 17.5], size: [0.15, 0.15], height: 4.0, color: [110, 112, 118]}
posters:
  - {on: wall, index: 0, at: 5, face: 0, z: 2.0, size: [1.6, 1.2], kind: poster, seed: 0}
  - {on: wall, index: 0, at: 12.5, face: 0, z: 2.0, size: [1.6, 1.2], kind: sign, seed: 1}
  - {on: wall, index: 0, at: 20, face: 0, z: 2.0, size: [1.6, 1.2], kind: poster, seed: 2}
  - {on: wall, index: 0, at: 27.5, face: 0, z: 2.0, size: [1.6, 1.2], kind: poster, seed: 3}
  - {on: wall, index: 0, at: 35, face: 0, z: 2.0, size: [1.6, 1.2], kind: sign, seed: 4}
  - {on: wall, index: 0, at: 42.5, face: 0, z: 2.0, size: [1.6, 1.2], kind: poster, seed: 5}
  - {on: wall, index: 1, at: 5, face: 0, z: 0.6, size: [0.8, 0.5], kind: sign, seed: 6}
  - {on: wall, index: 1, at: 15, face: 0, z: 0.6, size: [0.8, 0.5], kind: sign, seed: 7}
  - {on: wall, index: 1, at: 25, face: 0, z: 0.6, size: [0.8, 0.5], kind: sign, seed: 8}
  - {on: pillar, index: 0, face: 0, z: 2.2, size: [0.14, 0.5], kind: sign, seed: 9}
  - {on: pillar, index: 1, face: 0, z: 2.2, size: [0.14, 0.5], kind: sign, seed: 10}
  - {on: pillar, index: 2, face: 0, z: 2.2, size: [0.14, 0.5], kind: sign, seed: 11}
# The loop: counter-clockwise round the island; the notch in the north-east gives a right turn.
route:
  waypoints: [[3.5, 9], [33, 9], [33, 21], [22.5, 21], [22.5, 26], [3.5, 26]]
  speed: 1.25
start: [7.5, 9, 0]
dropoff: [6, 9, 0]
summon: [12.5, 26, 180]
