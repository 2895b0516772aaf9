#pragma once
// The scale line (the paper's "Parking", step 2): a painted line beside the start position,
// across the direction of travel. As the vehicle drives forward it moves down the AVM image and
// crosses two pre-specified AVM regions in turn; the frames (and sub-frame times) at which it
// crosses each region's centre give the SLAM positions whose distance, compared with the known
// distance between the regions, fixes the map scale.
#include <optional>
#include <vector>

#include <opencv2/core.hpp>

#include "valet/perception/line_filter.h"

namespace valet::perception {

struct ScaleLineCrossing {
  int region = 0;     // 0 or 1
  int frame = 0;      // the first frame at or past the region's centre
  double time = 0;    // interpolated crossing time (same units as the timestamps)
  double line_y = 0;  // the line's image row in that frame, px
};

class ScaleLineMonitor {
 public:
  // Two AVM rectangles (pixels); the line crosses a region when its row passes the centre row.
  ScaleLineMonitor(cv::Rect region0, cv::Rect region1, LineFilterOptions filter = {});
  // Feeds one AVM frame; returns the crossings completed at this frame.
  std::vector<ScaleLineCrossing> update(const cv::Mat& avm, int frame, double timestamp);
  // The line's row inside a region (median of its horizontal-line points), if seen.
  std::optional<double> line_row(const cv::Mat& gray, int region) const;
  const std::vector<ScaleLineCrossing>& crossings() const { return crossings_; }
  const cv::Rect& region(int i) const { return regions_[i]; }

 private:
  cv::Rect regions_[2];
  LineFilterOptions filter_;
  struct Last {
    bool seen = false;
    double row = 0, time = 0;
  } last_[2];
  bool done_[2] = {false, false};
  std::vector<ScaleLineCrossing> crossings_;
};

}  // namespace valet::perception
