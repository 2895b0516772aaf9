#include "valet/perception/arrows.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "valet/geometry/fit.h"

namespace valet::perception {

const char* arrow_direction_name(ArrowDirection d) {
  switch (d) {
    case ArrowDirection::kLeft: return "left";
    case ArrowDirection::kRight: return "right";
    case ArrowDirection::kStraight: return "straight";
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
    // Main axis from the region's second moments.
    const cv::Moments m = cv::moments(c);
    if (m.m00 <= 0) continue;
    const Eigen::Vector2d ctr(m.m10 / m.m00, m.m01 / m.m00);
    const double th = 0.5 * std::atan2(2 * m.mu11, m.mu20 - m.mu02);
    Eigen::Vector2d ax(std::cos(th), std::sin(th));
    Eigen::Vector2d nx(-ax.y(), ax.x());
    // Width profile along the axis from the filled region.
    cv::Mat blob(gray.size(), CV_8U, cv::Scalar(0));
    cv::drawContours(blob, std::vector<std::vector<cv::Point>>{c}, 0, cv::Scalar(255), cv::FILLED);
    const cv::Rect box = cv::boundingRect(c);
    double tmin = 1e9, tmax = -1e9;
    std::vector<Eigen::Vector2d> pix;
    for (int y = box.y; y < box.y + box.height; ++y) {
      const unsigned char* row = blob.ptr<unsigned char>(y);
      for (int x = box.x; x < box.x + box.width; ++x) {
        if (!row[x]) continue;
        const Eigen::Vector2d p(x - ctr.x(), y - ctr.y());
        pix.emplace_back(ax.dot(p), nx.dot(p));
        tmin = std::min(tmin, pix.back().x());
        tmax = std::max(tmax, pix.back().x());
      }
    }
    const double len = tmax - tmin;
    if (len < 8) continue;
    const int nb = 20;
    std::vector<double> lo(nb, 1e9), hi(nb, -1e9);
    for (const auto& p : pix) {
      const int b = std::clamp(static_cast<int>((p.x() - tmin) / len * nb), 0, nb - 1);
      lo[b] = std::min(lo[b], p.y());
      hi[b] = std::max(hi[b], p.y());
    }
    std::vector<double> w(nb, 0);
    for (int b = 0; b < nb; ++b) w[b] = hi[b] >= lo[b] ? hi[b] - lo[b] + 1 : 0;
    std::vector<double> sorted_w = w;
    std::sort(sorted_w.begin(), sorted_w.end());
    const double shaft = std::max(1.0, sorted_w[nb / 3]);  // typical (narrow) width
    const double wmax = sorted_w.back();
    if (len / std::max(1.0, wmax) < opt_.min_elongation * 0.5) continue;
    if (wmax / shaft < opt_.min_head_ratio) continue;
    const int arg = static_cast<int>(std::max_element(w.begin(), w.end()) - w.begin());
    // The head is the end on the side of the widest part; the tip lies beyond it.
    const bool head_positive = arg >= nb / 2;
    if (!head_positive) {
      ax = -ax;
      nx = -nx;
    }
    if (len / shaft < opt_.min_elongation) continue;

    Arrow a;
    a.center = ctr;
    a.pointing = ax;
    a.length = len;
    a.contour = c;
    // The paper's rule on the head's two edges: contour points of the head part (beyond the
    // widest section), away from the shaft, split by the side of the axis they are on.
    std::vector<Eigen::Vector2d> e1, e2;
    const double t_head = head_positive ? tmin + (arg + 0.5) * len / nb
                                        : -(tmin + (arg + 0.5) * len / nb);
    for (const auto& q : c) {
      const Eigen::Vector2d p(q.x - ctr.x(), q.y - ctr.y());
      const double t = ax.dot(p), s = nx.dot(p);
      if (t < t_head || std::abs(s) < 0.6 * shaft) continue;
      // Leave out the tip itself and the base corners (ambiguous sides).
      if (t > t_head + 0.9 * (std::abs(head_positive ? tmax : tmin) - t_head)) continue;
      (s > 0 ? e1 : e2).emplace_back(q.x, q.y);
    }
    const auto f1 = geometry::fit_line(e1), f2 = geometry::fit_line(e2);
    if (e1.size() < 4 || e2.size() < 4 || !f1 || !f2) continue;
    // Gradient with y up: -dy/dx in image coordinates.
    auto grad = [](const geometry::Line2& l) {
      return std::abs(l.direction.x()) < 1e-9 ? 1e9 : -l.direction.y() / l.direction.x();
    };
    const double g1 = grad(*f1), g2 = grad(*f2);
    const geometry::Line2& pos = g1 > g2 ? *f1 : *f2;
    const geometry::Line2& neg = g1 > g2 ? *f2 : *f1;
    a.pos_edge_y = pos.point.y();
    a.neg_edge_y = neg.point.y();
    const double up_angle = std::acos(std::clamp(-ax.y(), -1.0, 1.0)) * 180.0 / M_PI;
    if (up_angle < opt_.straight_half_angle_deg) {
      a.direction = ArrowDirection::kStraight;
    } else {
      if (std::abs(ax.x()) < std::sin(opt_.straight_half_angle_deg * M_PI / 180.0)) continue;
      const bool edge_left = a.pos_edge_y < a.neg_edge_y;  // image y down: smaller is above
      const bool axis_left = ax.x() < 0;
      if (edge_left != axis_left) continue;  // the two cues disagree: no reading
      a.direction = edge_left ? ArrowDirection::kLeft : ArrowDirection::kRight;
    }
    a.score = std::clamp(0.5 * (wmax / shaft - 1.0) + 0.5 * (1.0 - solidity), 0.0, 1.0);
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
