#pragma once
// Geometry on bearing vectors: triangulation, two-view relative pose (OpenGV's five-point
// RANSAC), absolute pose from bearings and points (OpenGV's P3P RANSAC) and Sim(3) between two
// point sets (RANSAC over Umeyama). Angles in radians, poses T_cw (map → camera).
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "valet/geometry/se3.h"
#include "valet/geometry/sim3.h"

namespace valet::slam {

using Bearings = std::vector<Eigen::Vector3d>;

// Angle between two directions.
double angle_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

// Linear triangulation of one point seen along bearings b1, b2 (camera frames) from T1, T2
// (map → camera). Returns nullopt when the point lies behind either camera or the rays are
// (nearly) parallel (cos parallax > max_cos_parallax).
std::optional<Eigen::Vector3d> triangulate(const geometry::SE3& T1_cw, const Eigen::Vector3d& b1,
                                           const geometry::SE3& T2_cw, const Eigen::Vector3d& b2,
                                           double max_cos_parallax = 0.99998);

struct TwoViewOptions {
  double max_angle_error = 0.004;  // RANSAC inlier threshold on the sphere, rad
  int ransac_iterations = 500;
  int min_inliers = 60;
  // At least min_triangulated points need this parallax (ORB-SLAM's rule: far points, which
  // dominate outdoors, may have none, but the near ones must).
  double min_parallax_deg = 1.0;
  int min_triangulated = 50;
  // Also min_triangulated inliers must be ones a pure rotation cannot explain within the
  // inlier threshold: otherwise the baseline is below the noise and the five-point solution's
  // "parallax" comes from a wrong rotation (the rotation-translation ambiguity of small
  // baselines).
  // When a pure rotation explains at least min_triangulated matches (far points), the
  // solution's own rotation must explain this fraction as many.
  double min_rotation_agreement = 0.8;
};

struct TwoViewResult {
  geometry::SE3 T_21;                   // camera 1 → camera 2, unit baseline
  std::vector<Eigen::Vector3d> points;  // in camera 1, per correspondence (valid where inlier)
  std::vector<bool> inlier;             // per correspondence: an inlier with a valid point
  int num_triangulated = 0;
  double median_parallax_deg = 0;
  int rotation_inliers = 0;  // matches a pure rotation explains within max_angle_error
  int parallax_inliers = 0;  // inliers it does not explain
};

// Best pure rotation b2 ≈ R b1 (RANSAC over two-point Kabsch, refined on its inliers); returns
// the inlier count within max_angle_error.
int rotation_only_inliers(const Bearings& b1, const Bearings& b2, double max_angle_error,
                          int iterations = 64, Eigen::Matrix3d* R = nullptr);

// Robust (Huber) two-view bundle adjustment of T_21 with unit baseline on correspondences idx.
void refine_two_view(const Bearings& b1, const Bearings& b2, const std::vector<int>& idx,
                     double sigma, geometry::SE3* T_21);

// Relative pose between two views from corresponding bearings b1[i] ↔ b2[i]. When refused,
// *why (if given) says which test failed.
std::optional<TwoViewResult> two_view(const Bearings& b1, const Bearings& b2,
                                      const TwoViewOptions& opt = {}, std::string* why = nullptr);

struct AbsolutePoseResult {
  geometry::SE3 T_cw;
  std::vector<bool> inlier;
  int num_inliers = 0;
};

// Camera pose from bearings[i] of map points points[i] (P3P + RANSAC on angular error).
std::optional<AbsolutePoseResult> absolute_pose(const Bearings& bearings,
                                                const std::vector<Eigen::Vector3d>& points,
                                                double max_angle_error = 0.006,
                                                int iterations = 300, int min_inliers = 15);

struct Sim3Result {
  geometry::Sim3 S_12;  // frame 2 → frame 1 (p1 = S p2)
  std::vector<bool> inlier;
  int num_inliers = 0;
};

// Similarity between two sets of corresponding 3-D points p1[i] ≈ S p2[i], each point given in
// its own camera's frame together with its bearing in that camera (b1, b2). Inliers reproject
// within max_angle_error into both cameras.
std::optional<Sim3Result> sim3_ransac(const std::vector<Eigen::Vector3d>& p1,
                                      const std::vector<Eigen::Vector3d>& p2, const Bearings& b1,
                                      const Bearings& b2, double max_angle_error, int iterations,
                                      int min_inliers, uint32_t seed, bool fix_scale = false);

}  // namespace valet::slam
