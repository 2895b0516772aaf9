#pragma once
// Trajectory evaluation (OpenVINS ov_eval style): association by timestamp, Umeyama alignment in
// SE(3) or Sim(3), absolute trajectory error (RMSE of position), relative pose error over a
// fixed distance, and the scale error of the estimate.
#include <string>
#include <vector>

#include "valet/geometry/se3.h"
#include "valet/geometry/sim3.h"

namespace valet::slam {

struct StampedPose {
  double t = 0;
  geometry::SE3 T_world_body;  // the pose of the body in the trajectory's frame
};

enum class Alignment { kSE3, kSim3, kNone };

struct TrajectoryErrors {
  int matched = 0;             // poses associated by timestamp
  double path_length = 0;      // of the ground truth over the matched poses, m
  double ate_rmse = 0;         // m, after alignment
  double ate_max = 0;
  double ate_percent = 0;      // ate_rmse / path_length * 100
  double rpe_trans_rmse = 0;   // m, over segments of rpe_delta metres
  double rpe_rot_rmse_deg = 0;
  double scale = 1;            // of the alignment (Sim3), est → gt
  double scale_error_percent = 0;  // |1 - scale| * 100 (meaningful for a metric estimate)
  geometry::Sim3 alignment;    // gt ≈ alignment * est
};

// Pairs est and gt poses whose timestamps differ by at most max_dt.
std::vector<std::pair<StampedPose, StampedPose>> associate(const std::vector<StampedPose>& est,
                                                           const std::vector<StampedPose>& gt,
                                                           double max_dt = 0.02);

// Throws InputError when fewer than 3 poses can be associated.
TrajectoryErrors evaluate_trajectory(const std::vector<StampedPose>& est,
                                     const std::vector<StampedPose>& gt, Alignment align,
                                     double rpe_delta = 1.0, double max_dt = 0.02);

// TUM format "t x y z qx qy qz qw"; '#' comments. Throws InputError naming file and line.
std::vector<StampedPose> read_tum(const std::string& path);
void write_tum(const std::vector<StampedPose>& poses, const std::string& path);

}  // namespace valet::slam
