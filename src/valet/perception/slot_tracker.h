#pragma once
// Parking slots followed over the frames of a recording. A bay stays where it is on the ground
// while the vehicle moves, so once the detector has found it in a few frames it can be carried
// into the next frames that miss it (a worn line read in one frame but not the next, a point
// lost in glare): the vehicle's motion since the last frame is measured from the bays found in
// both (their entrance points, fitted as one rigid 2-D motion), or else taken from odometry
// (the AVM's ground odometry), and the tracked bays are put back into the frame.
// docs/perception.md, "Tracking slots over a recording".
#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "valet/geometry/se2.h"
#include "valet/perception/avm_frame.h"
#include "valet/perception/slots.h"

namespace valet::perception {

struct SlotTrackerOptions {
  double lot_scale = 1.0;  // the lot's size against a full-size one (SlotDetectorOptions)
  // Full-size-lot metres (times lot_scale on the ground):
  double match_m = 0.25;    // both entrance points this close: the same bay
  double search_m = 1.0;    // how far from where the last motion puts it a bay is looked for
  double max_rms_m = 0.12;  // entrance points off the fitted motion (rms): not a motion
  double margin_m = 0.15;   // a carried bay's entrance lies this far inside the image
  double max_jump_m = 0.3;  // odometry this far from the last motion is not used
  // A motion fitted to the bays turning this much more or less than both the last motion and
  // the odometry is not used (0: no check).
  double max_turn_deg = 2.0;
  // A motion fitted to a single bay this far (full-size-lot metres) from the odometry, where the
  // odometry agrees with the last motion, gives way to the odometry (0: no check).
  double max_single_gap_m = 0.05;
  int min_hits = 2;    // detections before a bay is carried into frames that miss it
  int max_missed = 8;  // consecutive frames a bay is carried without being detected
  // A bay detected in fewer than this share of the frames since it was first detected (a
  // flicker: floor texture read as a bay now and then) is not carried (0: off).
  double min_hit_share = 0.5;
  // A detection covering more than this share of a bay (of the smaller) found more often,
  // which the frame misses, is dropped for it (0: off).
  double max_overlap = 0.3;
  // A bay's first reading is reported only if it matched its template at least this well and
  // not only as stub marks; else it waits for a second reading (floor texture read as a bay
  // once; 0: every first reading is reported).
  double birth_score = 0.6;
};

struct SlotTrack {
  int id = 0;
  // Where the bay is: the mean of its detections (from three on, their geometric median), in
  // the first frame's vehicle frame (metres).
  std::array<Eigen::Vector2d, 4> corners;
  std::array<Eigen::Vector2d, 4> sum{};  // of the detections' corners
  int count = 0;                         // detections in `sum`
  std::vector<std::array<Eigen::Vector2d, 4>> readings;  // the detections' corners
  // The depths (m, across the entrance line) of the detections that saw the back
  // (Slot::depth_measured), the latest 64; when there are any, the back lies at their median,
  // whatever the nominal depth of the others.
  std::vector<double> depths;
  Slot last;                             // the latest detection (type, score, occupancy, ...)
  int hits = 0;
  int last_seen = 0;  // frame count when last detected
  int first_seen = 0;  // frame count when first detected
};

class SlotTracker {
 public:
  explicit SlotTracker(SlotTrackerOptions opt = {}) : opt_(opt) {}

  // One frame's detections on the AVM `frame` (`image`: that AVM, to tell seen pixels from the
  // black of the vehicle and the blind spots; may be empty). The vehicle's motion since the
  // previous frame is measured from the bays found again (unless it turns far from both the
  // last motion and the odometry); where they cannot give it, `odometry` (the current vehicle
  // frame in the previous one, e.g. ground odometry) is used unless it jumps from the last
  // motion. Unmeasured, the odometry still moves the pose the next search starts from. Returns
  // the detections plus the tracked bays this frame missed (Slot::tracked), with their marking
  // points.
  SlotDetection update(const SlotDetection& det, const AvmFrame& frame, const cv::Mat& image,
                       const std::optional<geometry::SE2>& odometry = std::nullopt);

  // The vehicle's pose in the first frame's vehicle frame.
  const geometry::SE2& pose() const { return pose_; }
  // Whether the last update's motion was measured (or given) rather than extrapolated; bays are
  // carried only then.
  bool motion_known() const { return known_; }
  const std::vector<SlotTrack>& tracks() const { return tracks_; }

 private:
  SlotTrackerOptions opt_;
  std::vector<SlotTrack> tracks_;
  geometry::SE2 pose_, last_motion_;
  bool known_ = false;
  int frames_ = 0, next_id_ = 0;
};

}  // namespace valet::perception
