#pragma once
// Ground odometry from the AVM: the bird's-eye image is a metric picture of the ground plane in
// the vehicle frame, so the floor texture seen in two consecutive AVM images moves by the
// vehicle's planar motion, in metres, with no scale ambiguity. Corners of the previous image
// are followed into the current one by pyramidal Lucas-Kanade flow (checked forward and
// backward), and a rigid 2-D motion is fitted by RANSAC: things above the ground (parked cars,
// pillars, glare) smear in the AVM, do not move rigidly and fall out as outliers.
// docs/surround.md, "Ground odometry".
#include <cstdint>
#include <map>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "valet/geometry/se2.h"
#include "valet/surround/lut.h"
#include "valet/surround/views.h"

namespace valet::surround {

struct GroundOdometryOptions {
  int max_corners = 300;
  double corner_quality = 0.005;  // of the strongest corner (cv::goodFeaturesToTrack)
  double corner_spacing_px = 10;
  int flow_window_px = 11;
  int flow_levels = 3;
  double max_fb_error_px = 0.5;      // forward-backward flow disagreement
  double inlier_threshold_m = 0.01;  // RANSAC, on the ground
  int ransac_iterations = 200;
  int min_inliers = 20;
  // A fitted motion farther than this from the prediction is refused (a jump, not a motion).
  double max_prediction_error_m = 0.25;
  uint32_t seed = 1;
};

// The vehicle's motion between two AVM frames.
struct GroundMotion {
  bool ok = false;
  geometry::SE2 T_prev_cur;  // the current vehicle frame in the previous one
  int tracked = 0;           // corners followed both ways
  int inliers = 0;
  double rms_m = 0;  // inlier residual
};

// Pixels of an AVM table where the ground is fully imaged: a table applied to all-white
// sources, thresholded (blend fades, the vehicle mask and blind spots are left out) and eroded
// by `margin_px` so flow windows stay inside.
cv::Mat ground_coverage(const Lut& avm_lut, int margin_px = 6);

class GroundOdometry {
 public:
  // `coverage`: CV_8U of the AVM size, non-zero where corners may be taken (ground_coverage()).
  GroundOdometry(const AvmGeometry& geometry, cv::Mat coverage,
                 const GroundOdometryOptions& opt = {});

  // The next AVM image (CV_8UC1 or CV_8UC3). The first call only stores it. `predicted` (the
  // expected T_prev_cur, e.g. the last motion) seeds the flow; without it the last motion is
  // used. A failed frame leaves pose() unchanged and is reported with ok = false.
  GroundMotion add(const cv::Mat& avm, const std::optional<geometry::SE2>& predicted = {});
  // The vehicle's pose in the first frame's vehicle frame, chained over the successful motions.
  const geometry::SE2& pose() const { return pose_; }
  int frames() const { return frames_; }

 private:
  AvmGeometry geometry_;
  cv::Mat coverage_;
  GroundOdometryOptions opt_;
  cv::Mat prev_;
  geometry::SE2 pose_, last_motion_;
  int frames_ = 0;
  uint32_t rng_;
};

// The ground odometry over a rig's frames: each frame's camera images (by rig camera name,
// CV_8UC1 or CV_8UC3) through the AVM table, then GroundOdometry. What `valet slam`, `valet
// odometry` and the mission's SLAM feed from a frame set.
class AvmOdometry {
 public:
  AvmOdometry(const AvmGeometry& geometry, Lut avm_lut, const GroundOdometryOptions& opt = {});

  // The vehicle's pose in the first frame's vehicle frame after this frame, or nullopt when its
  // motion could not be measured (the first frame always has one: the origin). Throws
  // InputError naming the frame when one of the AVM's cameras is missing.
  std::optional<geometry::SE2> add(const std::map<std::string, cv::Mat>& images, int frame_index);
  const GroundMotion& last_motion() const { return last_; }
  const GroundOdometry& odometry() const { return odometry_; }
  const Lut& lut() const { return lut_; }

 private:
  Lut lut_;
  GroundOdometry odometry_;
  GroundMotion last_;
};

}  // namespace valet::surround
