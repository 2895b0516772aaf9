#include "valet/perception/scale_line.h"

#include <algorithm>

#include <opencv2/imgproc.hpp>

namespace valet::perception {

ScaleLineMonitor::ScaleLineMonitor(cv::Rect region0, cv::Rect region1, LineFilterOptions filter)
    : regions_{region0, region1}, filter_(filter) {}

std::optional<double> ScaleLineMonitor::line_row(const cv::Mat& gray, int region) const {
  const cv::Rect r = regions_[region] & cv::Rect(0, 0, gray.cols, gray.rows);
  if (r.area() == 0) return std::nullopt;
  const LineFilterResult lf = detect_line_points(gray(r).clone(), cv::Mat(), filter_);
  // Points of a line across the region: the column scans (horizontal lines), most columns.
  std::vector<double> rows;
  std::vector<int> cols;
  for (const auto& p : lf.points) {
    if (p.axis != ScanAxis::kCols) continue;
    rows.push_back(p.y);
  }
  if (rows.size() < static_cast<size_t>(std::max(3, r.width / 3))) return std::nullopt;
  std::nth_element(rows.begin(), rows.begin() + rows.size() / 2, rows.end());
  const double med = rows[rows.size() / 2];
  // Columns agreeing with the median row: a straight line, not scattered texture.
  int agree = 0;
  for (double y : rows) agree += std::abs(y - med) < 4.0 ? 1 : 0;
  if (agree < r.width / 3) return std::nullopt;
  return r.y + med;
}

std::vector<ScaleLineCrossing> ScaleLineMonitor::update(const cv::Mat& avm, int frame,
                                                        double timestamp) {
  cv::Mat gray;
  if (avm.channels() == 3) {
    cv::cvtColor(avm, gray, cv::COLOR_BGR2GRAY);
  } else {
    gray = avm;
  }
  std::vector<ScaleLineCrossing> out;
  for (int i = 0; i < 2; ++i) {
    if (done_[i]) continue;
    const auto row = line_row(gray, i);
    const double centre = regions_[i].y + (regions_[i].height - 1) / 2.0;
    if (!row) {
      last_[i].seen = false;
      continue;
    }
    // Driving forward moves the line down the image: crossing when the row passes the centre.
    if (last_[i].seen && last_[i].row < centre && *row >= centre) {
      const double f = (centre - last_[i].row) / std::max(1e-9, *row - last_[i].row);
      ScaleLineCrossing c{i, frame, last_[i].time + f * (timestamp - last_[i].time), *row};
      out.push_back(c);
      crossings_.push_back(c);
      done_[i] = true;
    }
    last_[i] = {true, *row, timestamp};
  }
  return out;
}

}  // namespace valet::perception
