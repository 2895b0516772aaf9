# Paper-scale ride-on research vehicle, sized like the HENES T870 the paper used
# (about 1.2 m x 0.75 m), with four ~190 degree Kannala-Brandt fisheye cameras at 640x480.
# Format: docs/rig-format.md. Frames: docs/frames.md (vehicle ISO 8855, origin under the rear axle).
format: valet-rig
version: 1
name: rideon
description: paper-scale ride-on car (HENES T870 class), four 190 deg fisheyes at 640x480
vehicle:
  length: 1.20
  width: 0.75
  wheelbase: 0.80
  track: 0.62
  front_overhang: 0.22
  rear_overhang: 0.18
  max_steer_deg: 25
cameras:
  - name: front
    model: kannala_brandt
    width: 640
    height: 480
    max_fov_deg: 190
    intrinsics: {fx: 155.0, fy: 155.0, cx: 321.5, cy: 239.0, k1: -0.02, k2: 0.002, k3: 0.0, k4: 0.0}
    extrinsics:
      translation: [1.00, 0.00, 0.40]
      rotation_ypr_deg: [0, 25, 0]
  - name: rear
    model: kannala_brandt
    width: 640
    height: 480
    max_fov_deg: 190
    intrinsics: {fx: 154.0, fy: 154.5, cx: 318.0, cy: 241.5, k1: -0.021, k2: 0.0022, k3: 0.0, k4: 0.0}
    extrinsics:
      translation: [-0.17, 0.00, 0.45]
      rotation_ypr_deg: [180, 30, 0]
  - name: left
    model: kannala_brandt
    width: 640
    height: 480
    max_fov_deg: 190
    intrinsics: {fx: 155.5, fy: 155.0, cx: 320.5, cy: 238.0, k1: -0.019, k2: 0.0018, k3: 0.0, k4: 0.0}
    extrinsics:
      translation: [0.50, 0.37, 0.55]
      rotation_ypr_deg: [90, 40, 0]
  - name: right
    model: kannala_brandt
    width: 640
    height: 480
    max_fov_deg: 190
    intrinsics: {fx: 154.5, fy: 155.5, cx: 319.0, cy: 240.5, k1: -0.020, k2: 0.0021, k3: 0.0, k4: 0.0}
    extrinsics:
      translation: [0.50, -0.37, 0.55]
      rotation_ypr_deg: [-90, 40, 0]
