# Full-size passenger car (about 4.7 m x 1.85 m) with four ~190 degree Kannala-Brandt fisheye
# cameras at 1280x960: grille, tailgate and both mirrors.
# Format: docs/rig-format.md. Frames: docs/frames.md (vehicle ISO 8855, origin under the rear axle).
format: valet-rig
version: 1
name: passenger
description: full-size passenger car, four 190 deg fisheyes at 1280x960 (grille, tailgate, mirrors)
vehicle:
  length: 4.70
  width: 1.85
  wheelbase: 2.80
  track: 1.60
  front_overhang: 0.95
  rear_overhang: 0.95
  max_steer_deg: 35
cameras:
  - name: front
    model: kannala_brandt
    width: 1280
    height: 960
    max_fov_deg: 190
    intrinsics: {fx: 310.0, fy: 310.0, cx: 642.0, cy: 478.0, k1: -0.02, k2: 0.002, k3: 0.0, k4: 0.0}
    extrinsics:
      translation: [3.70, 0.00, 0.60]
      rotation_ypr_deg: [0, 20, 0]
  - name: rear
    model: kannala_brandt
    width: 1280
    height: 960
    max_fov_deg: 190
    intrinsics: {fx: 309.0, fy: 309.5, cx: 637.0, cy: 483.0, k1: -0.021, k2: 0.0022, k3: 0.0, k4: 0.0}
    extrinsics:
      translation: [-0.90, 0.00, 0.90]
      rotation_ypr_deg: [180, 30, 0]
  - name: left
    model: kannala_brandt
    width: 1280
    height: 960
    max_fov_deg: 190
    intrinsics: {fx: 311.0, fy: 310.0, cx: 641.0, cy: 476.0, k1: -0.019, k2: 0.0018, k3: 0.0, k4: 0.0}
    extrinsics:
      translation: [1.95, 1.00, 1.00]
      rotation_ypr_deg: [90, 50, 0]
  - name: right
    model: kannala_brandt
    width: 1280
    height: 960
    max_fov_deg: 190
    intrinsics: {fx: 309.0, fy: 311.0, cx: 638.0, cy: 481.0, k1: -0.020, k2: 0.0021, k3: 0.0, k4: 0.0}
    extrinsics:
      translation: [1.95, -1.00, 1.00]
      rotation_ypr_deg: [-90, 50, 0]
