#pragma once
// Non-linear least squares on the unit sphere with Ceres. A residual is the observed bearing's
// tangent-plane coordinates of the predicted direction, divided by the keypoint's angular sigma
// (pixel angle times its pyramid scale), under a Huber loss: no pinhole anywhere, so it works for
// any field of view.
#include <cstdint>
#include <map>
#include <mutex>
#include <set>
#include <vector>

#include <Eigen/Core>

#include "valet/geometry/se3.h"
#include "valet/geometry/sim3.h"
#include "valet/slam/map.h"

namespace valet::slam {

// Chi-square at 95 % for two degrees of freedom: the outlier gate on squared whitened residuals.
inline constexpr double kChi2Two = 5.991;

struct PoseObservation {
  Eigen::Vector3d point;    // map frame
  Eigen::Vector3d bearing;  // camera frame, unit
  double sigma = 0.005;     // rad
};

// Squared whitened angular error of a point under T_cw (large when behind the bearing).
double whitened_error2(const geometry::SE3& T_cw, const Eigen::Vector3d& X,
                       const Eigen::Vector3d& bearing, double sigma);

// A measured pose (e.g. the last frame's pose moved by ground odometry): residual
// log(T_cw * T_prior^-1) as (translation, rotation), whitened by the two sigmas.
struct PosePrior {
  geometry::SE3 T_cw;
  double sigma_t = 0.01;    // map units
  double sigma_r = 0.0035;  // rad
};

// Pose-only optimization (points fixed): `rounds` Gauss-Newton passes (Huber-weighted, the last
// one plain) that re-classify outliers between passes, ORB-SLAM style. Returns the inlier count;
// `inlier` gets the per-observation verdict. With a prior, the pose is also held to it, which
// keeps it determined where the bearings are not (e.g. only far points: no translation).
int optimize_pose(const std::vector<PoseObservation>& obs, geometry::SE3* T_cw,
                  std::vector<bool>* inlier, int rounds = 4, int iterations = 10,
                  const PosePrior* prior = nullptr);

struct BaOptions {
  int iterations = 10;
  double sigma_pixel_angle = 0.004;      // angle of one level-0 pixel, rad
  std::vector<double> level_scale{1.0};  // pyramid scale per level
  int max_local_keyframes = 15;          // the strongest covisible keyframes move in local BA
  int max_fixed_keyframes = 10;
  // With the mapping thread: the map's mutex. The BA then takes it to read the problem and to
  // write the result back, and solves without it, so tracking goes on meanwhile. Keyframes or
  // points removed during the solve are skipped on write-back. The caller must not hold it.
  std::mutex* map_mutex = nullptr;
  // Floor prior (docs/slam.md): an observation seen within floor_cone_deg of straight down
  // whose point lies within floor_gate of floor_height below the camera adds a residual
  // (height - floor_height) / (floor_sigma * floor_height) on the camera's height above the
  // point, along the rig's up direction in the camera frame. It ties the scale to the camera
  // height (known from the rig) and so stops scale drift where few near points are seen.
  // floor_height <= 0: off.
  Eigen::Vector3d up_in_camera = -Eigen::Vector3d::UnitY();
  double floor_height = 0;  // map units
  double floor_cone_deg = 60;
  double floor_gate = 0.25;   // fraction of floor_height
  double floor_sigma = 0.05;  // fraction of floor_height
  // Odometry edges (docs/slam.md): consecutive keyframes (by id) that both carry an odometry
  // pose (KeyFrame::odometry, map units) are held to their measured relative pose with
  // sigma_t = max(odometry_sigma_min, odometry_sigma_frac * distance) and
  // sigma_r = odometry_sigma_r + odometry_sigma_r_per_unit * distance. Off when frac is 0.
  double odometry_sigma_frac = 0;
  double odometry_sigma_min = 0.01;
  double odometry_sigma_r = 0.01;           // rad
  double odometry_sigma_r_per_unit = 0.01;  // rad per map unit travelled
  double odometry_max_gap = 5.0;            // map units; longer segments are not linked
};

// Local bundle adjustment around keyframe `kf`: it and its covisible keyframes move, the other
// keyframes that see the same points stay fixed (as does the map's first keyframe). Outlier
// observations are removed. Returns the number of observations removed.
int local_bundle_adjustment(Map& map, int64_t kf, const BaOptions& opt);

// Every keyframe and point (the first keyframe fixed). Returns observations removed.
int global_bundle_adjustment(Map& map, const BaOptions& opt);

// Sum of squared whitened residuals of all observations of the map (to compare before/after).
double map_cost(const Map& map, const BaOptions& opt);

// Pose-graph (essential graph) optimization in Sim(3) after a loop: spanning tree, strong
// covisibility (≥ min_weight shared points) and loop edges, with relative measurements from the
// poses before correction except for the new loop connections, whose measurements come from
// `corrected` (Sim3 S_cw per keyframe). Keyframe `fixed_kf` stays put. Afterwards poses and
// points (through their reference keyframe) are updated.
struct LoopConnection {
  int64_t a, b;  // keyframe ids linked by the new loop
};
void optimize_essential_graph(Map& map, int64_t fixed_kf,
                              const std::map<int64_t, geometry::Sim3>& non_corrected,
                              const std::map<int64_t, geometry::Sim3>& corrected,
                              const std::vector<LoopConnection>& new_links, int min_weight = 100,
                              int iterations = 20);

}  // namespace valet::slam
