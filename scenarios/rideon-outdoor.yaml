# paper-scale outdoor lot for the ride-on rig: asphalt in afternoon sun
# Format: docs/scenarios.md. World frame: x east, y north, z up, metres; angles in degrees.
name: rideon-outdoor
description: "paper-scale outdoor lot for the ride-on rig: asphalt in afternoon sun"
rig: ../data/rigs/rideon.yaml
seed: 5
frame_rate: 10
extent: [0, 0, 14.6, 14]
floor: {material: asphalt, texture: 1.0, stains: 0.4, patches: 0.4}
lighting: {kind: sun, sun_azimuth_deg: 215, sun_elevation_deg: 38, sun: 1.0, ambient: 0.45}
effects: {noise: 2.0, exposure_jitter: 0.08, white_balance_jitter: 0.04, vignetting: 0.35, motion_blur: 0}
paint: {width: 0.05, color: [235, 235, 228], wear: 0.15}
car_size: [1.25, 0.8, 0.75]
bay_rows:
  # South row along the wall: perpendicular bays with a base line, facing the aisle.
  - {type: perpendicular, origin: [2.8, 2.2], direction_deg: 0, side: right, count: 9, bay_width: 1, depth: 2, base_line: true, occupied: [1, 2, 5, 8]}
  # Island, south face: perpendicular bays without a base line (split lines only).
  - {type: perpendicular, origin: [2.8, 5], direction_deg: 0, side: left, count: 9, bay_width: 1, depth: 2, base_line: false, occupied: [0, 3, 4, 7], paint: {wear: 0.4}}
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
curbs:
  - {from: [0, 0], to: [14.6, 0], height: 0.12, width: 0.2}
  - {from: [14.6, 0], to: [14.6, 14], height: 0.12, width: 0.2}
  - {from: [14.6, 14], to: [0, 14], height: 0.12, width: 0.2}
  - {from: [0, 14], to: [0, 0], height: 0.12, width: 0.2}
walls:  # a building behind the north curb, and a low wall to the east
  - {from: [16.5, 16], to: [-2, 16], height: 6.0, thickness: 0.4, color: [196, 170, 140]}
  - {from: [16.1, -1], to: [16.1, 15], height: 1.2, thickness: 0.3, color: [150, 140, 130]}
pillars:  # lamp posts
  - {center: [6.8, 7], size: [0.15, 0.15], height: 4.0, color: [110, 112, 118]}
  - {center: [11.6, 11.6], size: [0.15, 0.15], height: 4.0, color: [110, 112, 118]}
  - {center: [3.2, 7], size: [0.15, 0.15], height: 4.0, color: [110, 112, 118]}
posters:
  - {on: wall, index: 0, at: 2, face: 0, z: 2.0, size: [1.6, 1.2], kind: poster, seed: 0}
  - {on: wall, index: 0, at: 5, face: 0, z: 2.0, size: [1.6, 1.2], kind: sign, seed: 1}
  - {on: wall, index: 0, at: 8, face: 0, z: 2.0, size: [1.6, 1.2], kind: poster, seed: 2}
  - {on: wall, index: 0, at: 11, face: 0, z: 2.0, size: [1.6, 1.2], kind: poster, seed: 3}
  - {on: wall, index: 0, at: 14, face: 0, z: 2.0, size: [1.6, 1.2], kind: sign, seed: 4}
  - {on: wall, index: 0, at: 17, face: 0, z: 2.0, size: [1.6, 1.2], kind: poster, seed: 5}
  - {on: wall, index: 1, at: 2, face: 0, z: 0.6, size: [0.8, 0.5], kind: sign, seed: 6}
  - {on: wall, index: 1, at: 6, face: 0, z: 0.6, size: [0.8, 0.5], kind: sign, seed: 7}
  - {on: wall, index: 1, at: 10, face: 0, z: 0.6, size: [0.8, 0.5], kind: sign, seed: 8}
  - {on: pillar, index: 0, face: 0, z: 2.2, size: [0.14, 0.5], kind: sign, seed: 9}
  - {on: pillar, index: 1, face: 0, z: 2.2, size: [0.14, 0.5], kind: sign, seed: 10}
  - {on: pillar, index: 2, face: 0, z: 2.2, size: [0.14, 0.5], kind: sign, seed: 11}
# The loop: counter-clockwise round the island; the notch in the north-east gives a right turn.
route:
  waypoints: [[1.4, 3.6], [13.2, 3.6], [13.2, 8.4], [9, 8.4], [9, 10.4], [1.4, 10.4]]
  speed: 0.5
start: [3, 3.6, 0]
dropoff: [2.4, 3.6, 0]
summon: [5, 10.4, 180]
