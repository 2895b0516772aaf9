#pragma once
// Synthetic scenes for tests and benchmarks: 3-D points with ORB-like descriptors seen by a
// moving camera through an ImageGeometry, producing Features without rendering images.
#include <cstdint>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "valet/geometry/se3.h"
#include "valet/slam/features.h"
#include "valet/slam/image_geometry.h"

namespace valet::slam {

struct SyntheticWorld {
  std::vector<Eigen::Vector3d> points;  // world frame: x, y on the ground, z up, metres
  cv::Mat descriptors;                  // N x 32
};

// Points on the inner and outer walls of a ring-shaped corridor around the origin and on its
// floor (z = 0), e.g. a lot driven around in circles.
SyntheticWorld make_ring_world(double inner_radius, double outer_radius, int wall_points,
                               int floor_points, uint32_t seed);

// A camera on a circle of radius `radius` at height `height`, looking along the direction of
// travel (counter-clockwise) and pitched down by `pitch` rad; s is the arc length. Returns
// T_world_camera (camera: OpenCV axes).
geometry::SE3 ring_camera_pose(double radius, double height, double pitch, double s);

struct ObserveOptions {
  double pixel_noise = 0.5;     // keypoint position noise, pixels (level 0)
  double bit_flip = 0.04;       // descriptor bits flipped per observation
  double max_range = 15.0;      // m
  double clutter = 0.1;         // extra random keypoints, as a fraction of the visible points
  int max_level = 2;            // keypoint octaves drawn uniformly in [0, max_level]
  int max_features = 1200;      // a random subset of the visible points beyond this many
};

// What the camera at T_world_camera sees: keypoints, bearings (from the noisy pixels) and
// descriptors; `point_ids` (optional) receives the world point per keypoint (-1 for clutter).
Features observe_world(const SyntheticWorld& world, const geometry::SE3& T_world_camera,
                       const ImageGeometry& geom, const ObserveOptions& opt, std::mt19937& rng,
                       std::vector<int>* point_ids = nullptr);

}  // namespace valet::slam
