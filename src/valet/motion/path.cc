#include "valet/motion/path.h"

#include <cmath>

namespace valet::motion {

SE2 arc_step(const SE2& pose, double ds, double kappa) {
  const double th = pose.theta();
  const double dth = ds * kappa;
  double dx, dy;
  if (std::abs(dth) < 1e-9) {
    // Second-order expansion avoids the 0/0 of the exact form for straight steps.
    dx = ds * (std::cos(th) - 0.5 * dth * std::sin(th));
    dy = ds * (std::sin(th) + 0.5 * dth * std::cos(th));
  } else {
    dx = (std::sin(th + dth) - std::sin(th)) / kappa;
    dy = (std::cos(th) - std::cos(th + dth)) / kappa;
  }
  return {pose.x() + dx, pose.y() + dy, th + dth};
}

double Path::length() const {
  double l = 0.0;
  for (const auto& s : segments) l += s.length();
  return l;
}

int Path::gear_changes() const {
  int n = 0;
  for (size_t i = 1; i < segments.size(); ++i) {
    if (segments[i].direction != segments[i - 1].direction) ++n;
  }
  return n;
}

Path normalize(const Path& path) {
  Path out;
  for (const auto& seg : path.segments) {
    if (seg.points.size() < 2 || seg.length() < 1e-9) continue;
    if (!out.segments.empty() && out.segments.back().direction == seg.direction) {
      auto& pts = out.segments.back().points;
      const double s0 = pts.back().s;
      for (size_t i = 1; i < seg.points.size(); ++i) {
        PathPoint p = seg.points[i];
        p.s += s0;
        pts.push_back(p);
      }
    } else {
      out.segments.push_back(seg);
    }
  }
  return out;
}

std::pair<Path, Path> split_last_segment(const Path& path, double tail_m) {
  Path head = path, tail;
  if (path.empty()) return {head, tail};
  const PathSegment& last = path.segments.back();
  const double cut = last.length() - tail_m;
  size_t k = 0;
  while (k < last.points.size() && (last.points[k].s <= cut || k < 2)) ++k;
  PathSegment& h = head.segments.back();
  h.points.assign(last.points.begin(), last.points.begin() + static_cast<std::ptrdiff_t>(k));
  PathSegment t;
  t.direction = last.direction;
  const double s0 = h.points.back().s;
  for (size_t i = k - 1; i < last.points.size(); ++i) {
    PathPoint q = last.points[i];
    q.s -= s0;
    t.points.push_back(q);
  }
  if (t.points.size() >= 2) tail.segments.push_back(t);
  return {head, tail};
}

}  // namespace valet::motion
