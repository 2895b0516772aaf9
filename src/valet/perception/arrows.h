#pragma once
// Floor arrows (the paper's "Autonomous Driving before Loop Closing"): bright painted blobs are
// segmented against the local floor level (so broad glare does not count), arrow-shaped ones
// kept, and the direction read as the paper does from the arrow head's two edges: fit a line to
// each, and the left arrow is the one whose positive-gradient edge (y up) has its centre above
// the negative-gradient edge's centre; the right arrow the reverse. The head end is found from
// the width profile along the blob's main axis, which also yields "straight" arrows (pointing
// up the image) and cross-checks the edge rule. A small filter turns per-frame directions into
// turn commands: 10 consecutive agreeing frames, nothing while the vehicle is turning.
#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace valet::perception {

enum class ArrowDirection { kLeft, kRight, kStraight };
const char* arrow_direction_name(ArrowDirection d);
std::optional<ArrowDirection> arrow_direction_from_name(const std::string& s);

struct Arrow {
  ArrowDirection direction = ArrowDirection::kStraight;
  Eigen::Vector2d center = Eigen::Vector2d::Zero();    // px
  Eigen::Vector2d pointing = Eigen::Vector2d::Zero();  // unit, towards the tip, image frame
  double length = 0;                                   // px
  double score = 0;                                    // [0, 1]
  std::vector<cv::Point> contour;
  // The paper's evidence: centres (image y) of the head's positive- and negative-gradient edges.
  double pos_edge_y = 0, neg_edge_y = 0;
};

struct ArrowDetectorOptions {
  double min_area_frac = 0.0015;  // of the image area
  double max_area_frac = 0.25;
  double local_window_frac = 0.12;  // window of the local floor level, of the image width
  double min_contrast = 18;         // grey levels above the local floor level
  double min_elongation = 1.6;      // main-axis length over width
  double min_solidity = 0.40, max_solidity = 0.88;
  double min_head_ratio = 1.35;  // head width over shaft width
  // Arrows pointing within this angle of image-up are "straight", else left or right.
  double straight_half_angle_deg = 35;
};

class ArrowDetector {
 public:
  explicit ArrowDetector(ArrowDetectorOptions opt = {}) : opt_(opt) {}
  // BGR or grey image (a front view or a top view); arrows best first. `roi` optional (CV_8U).
  std::vector<Arrow> detect(const cv::Mat& image, const cv::Mat& roi = cv::Mat()) const;

 private:
  ArrowDetectorOptions opt_;
};

// The temporal rule: a command is issued once `frames_required` consecutive frames agree, and
// arrow reading is suspended while the vehicle turns (a new streak starts after the turn).
class ArrowCommandFilter {
 public:
  explicit ArrowCommandFilter(int frames_required = 10) : need_(frames_required) {}
  // Feed one frame's reading (nullopt: no arrow). Returns the command issued at this frame.
  std::optional<ArrowDirection> update(std::optional<ArrowDirection> reading, bool turning);
  int streak() const { return count_; }
  void reset() {
    count_ = 0;
    last_.reset();
    issued_ = false;
  }

 private:
  int need_;
  int count_ = 0;
  std::optional<ArrowDirection> last_;
  bool issued_ = false;
};

}  // namespace valet::perception
