#include "valet/slam/features.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

#include <opencv2/imgproc.hpp>

namespace valet::slam {

ScalePyramid::ScalePyramid(float factor, int levels) {
  scale.resize(levels);
  scale2.resize(levels);
  for (int i = 0; i < levels; ++i) {
    scale[i] = std::pow(double(factor), i);
    scale2[i] = scale[i] * scale[i];
  }
}

int hamming(const uint8_t* a, const uint8_t* b) {
  int d = 0;
  for (int i = 0; i < 32; i += 8) {
    uint64_t x, y;
    std::memcpy(&x, a + i, 8);
    std::memcpy(&y, b + i, 8);
    d += std::popcount(x ^ y);
  }
  return d;
}

void Features::build_grid(int cell) {
  cell_ = cell;
  grid_w_ = std::max(1, (width + cell - 1) / cell);
  grid_h_ = std::max(1, (height + cell - 1) / cell);
  grid_.assign(static_cast<std::size_t>(grid_w_) * grid_h_, {});
  for (std::size_t i = 0; i < keypoints.size(); ++i) {
    const int gx = std::clamp(int(keypoints[i].pt.x) / cell_, 0, grid_w_ - 1);
    const int gy = std::clamp(int(keypoints[i].pt.y) / cell_, 0, grid_h_ - 1);
    grid_[gy * grid_w_ + gx].push_back(static_cast<int>(i));
  }
}

std::vector<int> Features::in_radius(const Eigen::Vector2d& px, double radius, int min_level,
                                     int max_level) const {
  std::vector<int> out;
  if (grid_.empty()) return out;
  const int x0 = std::max(0, int(std::floor((px.x() - radius) / cell_)));
  const int x1 = std::min(grid_w_ - 1, int(std::floor((px.x() + radius) / cell_)));
  const int y0 = std::max(0, int(std::floor((px.y() - radius) / cell_)));
  const int y1 = std::min(grid_h_ - 1, int(std::floor((px.y() + radius) / cell_)));
  const double r2 = radius * radius;
  for (int gy = y0; gy <= y1; ++gy) {
    for (int gx = x0; gx <= x1; ++gx) {
      for (int i : grid_[gy * grid_w_ + gx]) {
        const cv::KeyPoint& k = keypoints[i];
        if (k.octave < min_level || (max_level >= 0 && k.octave > max_level)) continue;
        const double dx = k.pt.x - px.x(), dy = k.pt.y - px.y();
        if (dx * dx + dy * dy <= r2) out.push_back(i);
      }
    }
  }
  return out;
}

OrbExtractor::OrbExtractor(std::shared_ptr<const ImageGeometry> geometry,
                           const ExtractorOptions& opt)
    : geometry_(std::move(geometry)), opt_(opt), pyramid_(opt.scale_factor, opt.num_levels) {
  const int candidates = static_cast<int>(opt_.num_features * opt_.oversample);
  orb_ = cv::ORB::create(candidates, opt_.scale_factor, opt_.num_levels, 19, 0, 2,
                         cv::ORB::HARRIS_SCORE, 31, opt_.fast_threshold);
  // Erode so that neither FAST's circle nor the descriptor patch reaches the black fill.
  const cv::Mat kernel = cv::getStructuringElement(
      cv::MORPH_RECT, cv::Size(2 * opt_.edge_margin + 1, 2 * opt_.edge_margin + 1));
  cv::erode(geometry_->mask(), mask_, kernel, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT,
            cv::Scalar(0));
  double total = 0;
  std::vector<double> area;
  for (const cv::Rect& r : geometry_->regions()) {
    area.push_back(cv::countNonZero(mask_(r)));
    total += area.back();
  }
  for (double a : area) {
    budget_.push_back(total > 0 ? static_cast<int>(std::lround(opt_.num_features * a / total)) : 0);
  }
}

Features OrbExtractor::extract(const cv::Mat& image) const {
  std::vector<cv::KeyPoint> cand;
  cv::Mat desc;
  orb_->detectAndCompute(image, mask_, cand, desc);

  Features f;
  f.width = image.cols;
  f.height = image.rows;
  // Even spread: per region, a grid of cells; keep the strongest keypoint of every cell in
  // turn (round robin over cells, strongest first) until the region's budget is spent.
  const auto& regions = geometry_->regions();
  std::vector<int> keep;
  keep.reserve(opt_.num_features);
  for (std::size_t r = 0; r < regions.size(); ++r) {
    const cv::Rect& rect = regions[r];
    const int cw = std::max(1, (rect.width + opt_.cell_size - 1) / opt_.cell_size);
    const int ch = std::max(1, (rect.height + opt_.cell_size - 1) / opt_.cell_size);
    std::vector<std::vector<int>> cells(static_cast<std::size_t>(cw) * ch);
    for (std::size_t i = 0; i < cand.size(); ++i) {
      const cv::Point p(int(cand[i].pt.x), int(cand[i].pt.y));
      if (!rect.contains(p)) continue;
      const int gx = std::min(cw - 1, (p.x - rect.x) / opt_.cell_size);
      const int gy = std::min(ch - 1, (p.y - rect.y) / opt_.cell_size);
      cells[gy * cw + gx].push_back(static_cast<int>(i));
    }
    for (auto& c : cells) {
      std::sort(c.begin(), c.end(),
                [&](int a, int b) { return cand[a].response > cand[b].response; });
    }
    int left = budget_[r];
    for (std::size_t round = 0; left > 0; ++round) {
      bool any = false;
      for (auto& c : cells) {
        if (round < c.size() && left > 0) {
          keep.push_back(c[round]);
          --left;
          any = true;
        }
      }
      if (!any) break;
    }
  }
  std::sort(keep.begin(), keep.end());
  f.keypoints.reserve(keep.size());
  f.bearings.reserve(keep.size());
  f.descriptors.create(static_cast<int>(keep.size()), 32, CV_8U);
  int row = 0;
  for (int i : keep) {
    Eigen::Vector3d b;
    if (!geometry_->pixel_to_bearing({cand[i].pt.x, cand[i].pt.y}, &b)) continue;
    f.keypoints.push_back(cand[i]);
    f.bearings.push_back(b);
    desc.row(i).copyTo(f.descriptors.row(row++));
  }
  f.descriptors = f.descriptors.rowRange(0, row).clone();
  f.build_grid();
  return f;
}

}  // namespace valet::slam
