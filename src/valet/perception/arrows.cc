#include "valet/perception/arrows.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

namespace valet::perception {

const char* arrow_direction_name(ArrowDirection d) {
  switch (d) {
    case ArrowDirection::kLeft:
      return "left";
    case ArrowDirection::kRight:
      return "right";
    case ArrowDirection::kStraight:
      return "straight";
  }
  return "straight";
}

std::optional<ArrowDirection> arrow_direction_from_name(const std::string& s) {
  if (s == "left") return ArrowDirection::kLeft;
  if (s == "right") return ArrowDirection::kRight;
  if (s == "straight") return ArrowDirection::kStraight;
  return std::nullopt;
}

std::vector<Arrow> ArrowDetector::detect(const cv::Mat& image, const cv::Mat& roi) const {
  cv::Mat gray;
  if (image.channels() == 3) {
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  } else {
    gray = image;
  }
  // Paint is brighter than the floor around it; glare is brighter too but broad, so it lifts
  // the local level with it.
  int win = std::max(15, static_cast<int>(opt_.local_window_frac * gray.cols)) | 1;
  cv::Mat local;
  cv::blur(gray, local, cv::Size(win, win), cv::Point(-1, -1), cv::BORDER_REPLICATE);
  cv::Mat diff;
  cv::subtract(gray, local, diff, cv::noArray(), CV_16S);
  cv::Mat mask = diff > opt_.min_contrast;
  if (!roi.empty()) mask &= roi;
  cv::morphologyEx(mask, mask, cv::MORPH_OPEN,
                   cv::getStructuringElement(cv::MORPH_ELLIPSE, {3, 3}));
  cv::morphologyEx(mask, mask, cv::MORPH_CLOSE,
                   cv::getStructuringElement(cv::MORPH_ELLIPSE, {5, 5}));
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
  const double img_area = static_cast<double>(gray.rows) * gray.cols;
  std::vector<Arrow> out;
  for (const auto& c : contours) {
    const double area = cv::contourArea(c);
    if (area < opt_.min_area_frac * img_area || area > opt_.max_area_frac * img_area) continue;
    std::vector<cv::Point> hull;
    cv::convexHull(c, hull);
    const double solidity = area / std::max(1.0, cv::contourArea(hull));
    if (solidity < opt_.min_solidity || solidity > opt_.max_solidity) continue;
    // The head's tip: on the simplified outline, the convex corner whose two edges (the head's
    // two edges) are both long and of similar length, farthest from the blob's centre. This
    // holds for straight and for bent (turn) arrows alike.
    const double perim = cv::arcLength(c, true);
    std::vector<cv::Point> poly;
    cv::approxPolyDP(c, poly, 0.02 * perim, true);
    const int n = static_cast<int>(poly.size());
    if (n < 5 || n > 14) continue;
    const cv::Moments m = cv::moments(c);
    if (m.m00 <= 0) continue;
    const Eigen::Vector2d ctr(m.m10 / m.m00, m.m01 / m.m00);
    const double orient = cv::contourArea(poly, true) > 0 ? 1.0 : -1.0;
    const cv::RotatedRect rr = cv::minAreaRect(c);
    const double extent = std::max(rr.size.width, rr.size.height);
    if (extent / std::max(1.0f, std::min(rr.size.width, rr.size.height)) < opt_.min_elongation &&
        n < 8) {
      continue;  // a compact blob with a simple outline: not an arrow
    }
    int tip = -1;
    double best = -1;
    auto P = [&](int i) {
      const cv::Point& q = poly[((i % n) + n) % n];
      return Eigen::Vector2d(q.x, q.y);
    };
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector2d v = P(i), e1 = P(i - 1) - v, e2 = P(i + 1) - v;
      const double l1 = e1.norm(), l2 = e2.norm();
      if (l1 < 0.15 * extent || l2 < 0.15 * extent) continue;
      if (std::min(l1, l2) / std::max(l1, l2) < 0.55) continue;
      // Convex corner (same turning sense as the outline) with an acute-ish angle.
      const double cr = (P(i) - P(i - 1)).x() * (P(i + 1) - P(i)).y() -
                        (P(i) - P(i - 1)).y() * (P(i + 1) - P(i)).x();
      if (cr * orient <= 0) continue;
      const double ang = std::acos(std::clamp(e1.dot(e2) / (l1 * l2), -1.0, 1.0)) * 180 / M_PI;
      if (ang < 25 || ang > 110) continue;
      const double d = (v - ctr).norm();
      if (d > best) {
        best = d;
        tip = i;
      }
    }
    if (tip < 0) continue;
    const Eigen::Vector2d t = P(tip), b1 = P(tip - 1), b2 = P(tip + 1);
    const Eigen::Vector2d dir = (t - 0.5 * (b1 + b2)).normalized();
    // The head must stick out of the blob: the tip is farther from the centre than its base.
    if ((t - ctr).norm() < (0.5 * (b1 + b2) - ctr).norm()) continue;

    Arrow a;
    a.center = ctr;
    a.pointing = dir;
    a.length = extent;
    a.contour = c;
    // The paper's rule on the head's two edges (gradient with y up: -dy/dx in the image).
    auto grad = [](const Eigen::Vector2d& p, const Eigen::Vector2d& q) {
      const double dx = q.x() - p.x();
      return std::abs(dx) < 1e-9 ? 1e9 : -(q.y() - p.y()) / dx;
    };
    const double g1 = grad(t, b1), g2 = grad(t, b2);
    const Eigen::Vector2d c1 = 0.5 * (t + b1), c2 = 0.5 * (t + b2);
    a.pos_edge_y = g1 > g2 ? c1.y() : c2.y();
    a.neg_edge_y = g1 > g2 ? c2.y() : c1.y();
    const double up_angle = std::acos(std::clamp(-dir.y(), -1.0, 1.0)) * 180.0 / M_PI;
    if (up_angle < opt_.straight_half_angle_deg) {
      a.direction = ArrowDirection::kStraight;
    } else if (up_angle < 180.0 - opt_.straight_half_angle_deg) {
      const bool edge_left = a.pos_edge_y < a.neg_edge_y;  // image y down: smaller is above
      const bool axis_left = dir.x() < 0;
      if (edge_left != axis_left) continue;  // the two cues disagree: no reading
      a.direction = edge_left ? ArrowDirection::kLeft : ArrowDirection::kRight;
    } else {
      continue;  // pointing back at the vehicle: not for this lane
    }
    a.score = std::clamp(1.0 - solidity, 0.0, 1.0);
    out.push_back(a);
  }
  std::sort(out.begin(), out.end(), [](const Arrow& x, const Arrow& y) {
    return x.length * (0.5 + x.score) > y.length * (0.5 + y.score);
  });
  return out;
}

std::optional<ArrowDirection> ArrowCommandFilter::update(std::optional<ArrowDirection> reading,
                                                         bool turning) {
  if (turning || !reading) {
    reset();
    return std::nullopt;
  }
  if (last_ && *last_ == *reading) {
    ++count_;
  } else {
    last_ = reading;
    count_ = 1;
    issued_ = false;
  }
  if (count_ >= need_ && !issued_) {
    issued_ = true;
    return reading;
  }
  return std::nullopt;
}

}  // namespace valet::perception
