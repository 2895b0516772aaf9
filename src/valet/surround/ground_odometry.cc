#include "valet/surround/ground_odometry.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "valet/common/error.h"
#include "valet/geometry/fit.h"

namespace valet::surround {

using geometry::SE2;

cv::Mat ground_coverage(const Lut& avm_lut, int margin_px) {
  std::vector<cv::Mat> white;
  for (const LutSource& s : avm_lut.header().sources) {
    white.emplace_back(s.height, s.width, CV_8UC1, cv::Scalar(255));
  }
  cv::Mat cover = avm_lut.apply(std::span<const cv::Mat>(white.data(), white.size()));
  // Full blend weight only: fades at coverage edges would read as moving brightness edges.
  cv::Mat mask = cover >= 250;
  if (margin_px > 0) {
    cv::erode(
        mask, mask,
        cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * margin_px + 1, 2 * margin_px + 1)));
  }
  return mask;
}

GroundOdometry::GroundOdometry(const AvmGeometry& geometry, cv::Mat coverage,
                               const GroundOdometryOptions& opt)
    : geometry_(geometry), coverage_(std::move(coverage)), opt_(opt), rng_(opt.seed) {
  if (coverage_.type() != CV_8UC1 || coverage_.cols != geometry_.width() ||
      coverage_.rows != geometry_.height()) {
    throw InputError("ground odometry: the coverage mask must be CV_8UC1 of the AVM size (" +
                     geometry_.describe() + ")");
  }
}

GroundMotion GroundOdometry::add(const cv::Mat& avm, const std::optional<SE2>& predicted) {
  if (avm.cols != geometry_.width() || avm.rows != geometry_.height()) {
    throw InputError("ground odometry: AVM image is " + std::to_string(avm.cols) + "x" +
                     std::to_string(avm.rows) + ", expected " + geometry_.describe());
  }
  cv::Mat grey;
  if (avm.channels() == 3) {
    cv::cvtColor(avm, grey, cv::COLOR_BGR2GRAY);
  } else {
    grey = avm.clone();
  }
  GroundMotion m;
  ++frames_;
  if (prev_.empty()) {
    prev_ = grey;
    return m;
  }
  const SE2 guess = predicted ? *predicted : last_motion_;
  std::vector<cv::Point2f> p0;
  cv::goodFeaturesToTrack(prev_, p0, opt_.max_corners, opt_.corner_quality, opt_.corner_spacing_px,
                          coverage_);
  // Where the prediction puts each previous corner in the current image.
  const SE2 cur_from_prev = guess.inverse();
  std::vector<cv::Point2f> p1(p0.size());
  for (std::size_t i = 0; i < p0.size(); ++i) {
    const Eigen::Vector2d g = geometry_.to_ground({p0[i].x, p0[i].y});
    const Eigen::Vector2d q = geometry_.to_pixel(cur_from_prev * g);
    p1[i] = cv::Point2f(float(q.x()), float(q.y()));
  }
  std::vector<Eigen::Vector2d> g_prev, g_cur;
  if (!p0.empty()) {
    const cv::Size win(opt_.flow_window_px, opt_.flow_window_px);
    const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01);
    std::vector<uchar> st1, st2;
    std::vector<float> err;
    cv::calcOpticalFlowPyrLK(prev_, grey, p0, p1, st1, err, win, opt_.flow_levels, term,
                             cv::OPTFLOW_USE_INITIAL_FLOW);
    std::vector<cv::Point2f> back = p0;
    cv::calcOpticalFlowPyrLK(grey, prev_, p1, back, st2, err, win, opt_.flow_levels, term,
                             cv::OPTFLOW_USE_INITIAL_FLOW);
    for (std::size_t i = 0; i < p0.size(); ++i) {
      if (!st1[i] || !st2[i]) continue;
      const int x = int(std::lround(p1[i].x)), y = int(std::lround(p1[i].y));
      if (x < 0 || y < 0 || x >= coverage_.cols || y >= coverage_.rows) continue;
      if (!coverage_.at<uchar>(y, x)) continue;
      const cv::Point2f d = back[i] - p0[i];
      if (d.x * d.x + d.y * d.y > opt_.max_fb_error_px * opt_.max_fb_error_px) continue;
      g_prev.push_back(geometry_.to_ground({p0[i].x, p0[i].y}));
      g_cur.push_back(geometry_.to_ground({p1[i].x, p1[i].y}));
    }
  }
  m.tracked = int(g_prev.size());
  prev_ = grey;
  if (m.tracked < std::max(2, opt_.min_inliers)) return m;

  // RANSAC over two-point rigid fits, then a least-squares refit on the inliers.
  const double thr2 = opt_.inlier_threshold_m * opt_.inlier_threshold_m;
  auto inliers_of = [&](const SE2& T, std::vector<int>* idx) {
    idx->clear();
    for (std::size_t i = 0; i < g_cur.size(); ++i) {
      if ((T * g_cur[i] - g_prev[i]).squaredNorm() < thr2) idx->push_back(int(i));
    }
  };
  std::mt19937 rng(rng_);
  std::uniform_int_distribution<int> pick(0, m.tracked - 1);
  std::vector<int> best, idx;
  for (int it = 0; it < opt_.ransac_iterations; ++it) {
    const int a = pick(rng), b = pick(rng);
    if ((g_cur[a] - g_cur[b]).squaredNorm() < 0.04) continue;  // under 0.2 m apart: ill-posed
    inliers_of(geometry::fit_rigid_2d({g_cur[a], g_cur[b]}, {g_prev[a], g_prev[b]}), &idx);
    if (idx.size() > best.size()) best.swap(idx);
  }
  rng_ = rng();
  if (int(best.size()) < opt_.min_inliers) return m;
  SE2 T;
  for (int round = 0; round < 2; ++round) {
    std::vector<Eigen::Vector2d> a, b;
    for (int i : best) {
      a.push_back(g_cur[i]);
      b.push_back(g_prev[i]);
    }
    T = geometry::fit_rigid_2d(a, b);
    inliers_of(T, &idx);
    if (int(idx.size()) < opt_.min_inliers) return m;
    best.swap(idx);
  }
  double sum2 = 0;
  for (int i : best) sum2 += (T * g_cur[i] - g_prev[i]).squaredNorm();
  m.inliers = int(best.size());
  m.rms_m = std::sqrt(sum2 / best.size());
  if ((T.translation() - guess.translation()).norm() > opt_.max_prediction_error_m) return m;
  m.ok = true;
  m.T_prev_cur = T;
  last_motion_ = T;
  pose_ = pose_ * T;
  return m;
}

AvmOdometry::AvmOdometry(const AvmGeometry& geometry, Lut avm_lut, const GroundOdometryOptions& opt)
    : lut_(std::move(avm_lut)), odometry_(geometry, ground_coverage(lut_), opt) {}

std::optional<SE2> AvmOdometry::add(const std::map<std::string, cv::Mat>& images, int frame_index) {
  std::vector<cv::Mat> src;
  for (const auto& s : lut_.header().sources) {
    auto it = images.find(s.name);
    if (it == images.end()) {
      throw InputError("ground odometry: frame " + std::to_string(frame_index) + " has no '" +
                       s.name + "' camera image");
    }
    cv::Mat grey = it->second;
    if (grey.channels() == 3) cv::cvtColor(it->second, grey, cv::COLOR_BGR2GRAY);
    src.push_back(grey);
  }
  last_ = odometry_.add(lut_.apply(src));
  if (!last_.ok && odometry_.frames() > 1) return std::nullopt;
  return odometry_.pose();
}

}  // namespace valet::surround
