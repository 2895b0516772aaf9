#pragma once
// Metric scale for a monocular map: (a) from a known distance between two frames (the paper's
// scale line: the frames where the line crosses two marked areas and the distance between
// them) and (b) automatically from the floor: map points on the ground plane seen below the
// camera, whose height above the floor is known from the rig, fix the scale without any line.
#include <cstdint>
#include <optional>

#include <Eigen/Core>

#include "valet/geometry/se3.h"
#include "valet/slam/map.h"

namespace valet::slam {

// Map units → metres from two camera poses (T_cw) that are `metres` apart.
std::optional<double> scale_from_distance(const geometry::SE3& T1_cw, const geometry::SE3& T2_cw,
                                          double metres);

struct FloorScaleOptions {
  double camera_height = 0.40;  // m, T_vehicle_camera z
  // The floor's upward normal in the camera frame (from the rig: R_camera_vehicle * z).
  Eigen::Vector3d up_in_camera = -Eigen::Vector3d::UnitY();
  double max_angle_from_down_deg = 80;  // candidates are seen this close to straight down
  double max_normal_deviation_deg = 10;  // the fitted plane's normal against the rig's
  double inlier_ratio = 0.03;            // RANSAC threshold as a fraction of the camera height
  int iterations = 200;                  // per keyframe
  int min_inliers = 12;                  // floor points a keyframe needs for its local plane
  uint32_t seed = 3;
};

// Each keyframe fits a local floor plane to the points it sees below itself; the scale is the
// rig's camera height over the median keyframe height above its plane.
struct FloorScale {
  double scale = 1.0;              // multiply map coordinates by this to get metres
  double height_map_units = 0.0;   // median keyframe height above its local floor, map units
  Eigen::Vector3d normal;          // mean floor normal (up) in the map frame
  double offset = 0.0;             // unused with local planes (0)
  int inliers = 0, candidates = 0;  // distinct floor points used / considered
  int keyframes = 0;               // keyframes with a local floor
};

std::optional<FloorScale> scale_from_floor(const Map& map, const FloorScaleOptions& opt);

}  // namespace valet::slam
