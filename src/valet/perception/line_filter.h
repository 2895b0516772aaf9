#pragma once
// The line filter: a 1-D box-difference filter run along rows (the horizontal filter, finding
// lines that cross rows) and along columns (the vertical filter). At pixel x of a row,
//
//   r(x) = mean(L[x .. x+w-1]) - mean(L[x-w .. x-1]),
//
// with w the painted line width in pixels. A painted line (brighter than the floor) gives a
// peak at its dark-to-bright edge and a valley at its bright-to-dark edge; r is antisymmetric
// about the centre of a symmetric line, so the midpoint of the two extrema's centroids is the
// line centre to sub-pixel accuracy whatever the true width. A peak-valley pair is a definite
// line point when both extrema clear an adaptive threshold (a multiple of the filter's robust
// noise level over the ROI, never below an absolute floor), are of similar magnitude (a shadow
// edge has only one) and lie at a plausible line width.
#include <opencv2/core.hpp>
#include <vector>

namespace valet::perception {

struct LineFilterOptions {
  int window = 8;              // w, px: about the painted line width
  double min_width = 2.5;      // px, accepted peak-to-valley distance
  double max_width = 24.0;     // px
  double min_contrast = 5.0;   // grey levels: the absolute floor of the threshold
  double noise_k = 1.5;        // threshold = max(min_contrast, noise_k * robust sigma of r)
  int step = 1;                // scan every step-th row (column): speed for dense images
  double max_asymmetry = 8.0;  // max(|peak|, |valley|) / min(...) above this: an edge, not a line
};

enum class ScanAxis { kRows = 0, kCols = 1 };

struct LinePoint {
  float x = 0, y = 0;  // line centre, px (sub-pixel along the scan axis)
  float width = 0;     // peak-to-valley distance along the scan axis, px
  float contrast = 0;  // min(|peak|, |valley|), grey levels
  ScanAxis axis = ScanAxis::kRows;
};

// One scan line: the filter response (r[x] for x in [0, n); 0 where the window leaves the
// signal or touches an invalid sample) and the definite line points found on it.
std::vector<float> line_filter_response(const float* signal, const unsigned char* valid, int n,
                                        int window);
// The line centres (sub-pixel positions along the signal) on one scan line, given a threshold.
struct ScanHit {
  float center, width, contrast;
};
std::vector<ScanHit> find_line_centers(const std::vector<float>& response, double threshold,
                                       const LineFilterOptions& opt);

struct LineFilterResult {
  std::vector<LinePoint> points;
  double threshold_rows = 0, threshold_cols = 0;  // the adaptive thresholds used
};

// Runs both filters over the grey image inside `roi_mask` (CV_8U, non-zero = use; empty = all).
LineFilterResult detect_line_points(const cv::Mat& gray, const cv::Mat& roi_mask,
                                    const LineFilterOptions& opt);

}  // namespace valet::perception
