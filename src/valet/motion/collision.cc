#include "valet/motion/collision.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace valet::motion {
namespace {

double cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

// Separating-axis test over the edge normals of both convex polygons.
bool separated_on_edges(const Polygon& a, const Polygon& b) {
  const size_t n = a.size();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d e = a[(i + 1) % n] - a[i];
    const Eigen::Vector2d nrm(-e.y(), e.x());
    double amin = std::numeric_limits<double>::infinity(), amax = -amin;
    for (const auto& p : a) {
      const double d = nrm.dot(p);
      amin = std::min(amin, d);
      amax = std::max(amax, d);
    }
    double bmin = std::numeric_limits<double>::infinity(), bmax = -bmin;
    for (const auto& p : b) {
      const double d = nrm.dot(p);
      bmin = std::min(bmin, d);
      bmax = std::max(bmax, d);
    }
    if (bmax < amin || bmin > amax) return true;
  }
  return false;
}

double point_segment_distance(const Eigen::Vector2d& p, const Eigen::Vector2d& a,
                              const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double l2 = ab.squaredNorm();
  const double t = l2 > 0 ? std::clamp((p - a).dot(ab) / l2, 0.0, 1.0) : 0.0;
  return (a + t * ab - p).norm();
}

bool segments_cross(const Eigen::Vector2d& p, const Eigen::Vector2d& q, const Eigen::Vector2d& a,
                    const Eigen::Vector2d& b) {
  const double d1 = cross(q - p, a - p), d2 = cross(q - p, b - p);
  const double d3 = cross(b - a, p - a), d4 = cross(b - a, q - a);
  return ((d1 > 0) != (d2 > 0)) && ((d3 > 0) != (d4 > 0));
}

bool point_in_convex(const Eigen::Vector2d& p, const Polygon& poly) {
  int sign = 0;
  for (size_t i = 0; i < poly.size(); ++i) {
    const double c = cross(poly[(i + 1) % poly.size()] - poly[i], p - poly[i]);
    const int s = c > 0 ? 1 : (c < 0 ? -1 : 0);
    if (s == 0) continue;
    if (sign == 0) sign = s;
    if (s != sign) return false;
  }
  return true;
}

Eigen::Vector3d bounding_circle(const Polygon& p) {
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  for (const auto& v : p) c += v;
  c /= static_cast<double>(p.size());
  double r = 0;
  for (const auto& v : p) r = std::max(r, (v - c).norm());
  return {c.x(), c.y(), r};
}

}  // namespace

void Obstacles::add_box(const Eigen::Vector2d& center, double heading, double length,
                        double width) {
  const Eigen::Vector2d u(std::cos(heading), std::sin(heading)), n(-u.y(), u.x());
  const double hl = 0.5 * length, hw = 0.5 * width;
  polygons.push_back({center + hl * u + hw * n, center - hl * u + hw * n, center - hl * u - hw * n,
                      center + hl * u - hw * n});
}

Polygon footprint_at(const camera::VehicleGeometry& g, const SE2& pose, double margin) {
  const double front = g.wheelbase + g.front_overhang + margin, rear = -g.rear_overhang - margin;
  const double half = 0.5 * g.width + margin;
  return {pose * Eigen::Vector2d(front, half), pose * Eigen::Vector2d(rear, half),
          pose * Eigen::Vector2d(rear, -half), pose * Eigen::Vector2d(front, -half)};
}

bool polygons_intersect(const Polygon& a, const Polygon& b) {
  return !separated_on_edges(a, b) && !separated_on_edges(b, a);
}

bool segment_intersects_polygon(const Eigen::Vector2d& p, const Eigen::Vector2d& q,
                                const Polygon& poly) {
  if (point_in_convex(p, poly) || point_in_convex(q, poly)) return true;
  for (size_t i = 0; i < poly.size(); ++i) {
    if (segments_cross(p, q, poly[i], poly[(i + 1) % poly.size()])) return true;
  }
  return false;
}

double polygon_distance(const Polygon& a, const Polygon& b) {
  if (polygons_intersect(a, b)) return 0.0;
  double d = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < a.size(); ++i) {
    for (const auto& p : b) d = std::min(d, point_segment_distance(p, a[i], a[(i + 1) % a.size()]));
  }
  for (size_t i = 0; i < b.size(); ++i) {
    for (const auto& p : a) d = std::min(d, point_segment_distance(p, b[i], b[(i + 1) % b.size()]));
  }
  return d;
}

CollisionChecker::CollisionChecker(const camera::VehicleGeometry& g, Obstacles obstacles,
                                   double margin)
    : g_(g), obs_(std::move(obstacles)), margin_(margin) {
  const double front = g.wheelbase + g.front_overhang, rear = -g.rear_overhang;
  center_x_ = 0.5 * (front + rear);
  radius_ = std::hypot(0.5 * (front - rear) + margin, 0.5 * g.width + margin);
  for (const auto& p : obs_.polygons) poly_circles_.push_back(bounding_circle(p));
}

bool CollisionChecker::collides(const SE2& pose) const {
  const Eigen::Vector2d c = pose * Eigen::Vector2d(center_x_, 0.0);
  Polygon fp;  // built lazily: most obstacles are far away
  for (size_t i = 0; i < obs_.polygons.size(); ++i) {
    const auto& pc = poly_circles_[i];
    if ((c - pc.head<2>()).norm() > radius_ + pc.z()) continue;
    if (fp.empty()) fp = footprint_at(g_, pose, margin_);
    if (polygons_intersect(fp, obs_.polygons[i])) return true;
  }
  for (const auto& s : obs_.segments) {
    if (point_segment_distance(c, s[0], s[1]) > radius_) continue;
    if (fp.empty()) fp = footprint_at(g_, pose, margin_);
    if (segment_intersects_polygon(s[0], s[1], fp)) return true;
  }
  return false;
}

bool CollisionChecker::collides(const Path& path, double step) const {
  for (const auto& seg : path.segments) {
    for (size_t i = 0; i < seg.points.size(); ++i) {
      if (collides(seg.points[i].pose)) return true;
      if (i + 1 < seg.points.size()) {
        const double gap = seg.points[i + 1].s - seg.points[i].s;
        const int n = static_cast<int>(std::ceil(gap / step));
        for (int j = 1; j < n; ++j) {
          const double ds = gap * j / n * sign(seg.direction);
          if (collides(arc_step(seg.points[i].pose, ds, seg.points[i + 1].kappa))) return true;
        }
      }
    }
  }
  return false;
}

double CollisionChecker::clearance(const SE2& pose) const {
  const Polygon fp = footprint_at(g_, pose, 0.0);
  double d = std::numeric_limits<double>::infinity();
  for (const auto& p : obs_.polygons) d = std::min(d, polygon_distance(fp, p));
  for (const auto& s : obs_.segments) {
    if (segment_intersects_polygon(s[0], s[1], fp)) return 0.0;
    for (size_t i = 0; i < fp.size(); ++i) {
      const auto& a = fp[i];
      const auto& b = fp[(i + 1) % fp.size()];
      d = std::min({d, point_segment_distance(s[0], a, b), point_segment_distance(s[1], a, b),
                    point_segment_distance(a, s[0], s[1])});
    }
  }
  return d;
}

double free_margin(const camera::VehicleGeometry& g, const Obstacles& obstacles, const SE2& pose,
                   double max_margin) {
  auto free_at = [&](double m) { return !CollisionChecker(g, obstacles, m).collides(pose); };
  if (!free_at(0.0)) return 0.0;
  if (free_at(max_margin)) return max_margin;
  double lo = 0.0, hi = max_margin;
  while (hi - lo > 1e-3) {
    const double mid = 0.5 * (lo + hi);
    (free_at(mid) ? lo : hi) = mid;
  }
  return lo;
}

std::string bay_type_name(BayType t) {
  switch (t) {
    case BayType::kPerpendicular:
      return "perpendicular";
    case BayType::kParallel:
      return "parallel";
    case BayType::kAngled:
      return "angled";
  }
  return "perpendicular";
}

bool parse_bay_type(const std::string& s, BayType* t) {
  for (BayType b : {BayType::kPerpendicular, BayType::kParallel, BayType::kAngled}) {
    if (bay_type_name(b) == s) {
      *t = b;
      return true;
    }
  }
  return false;
}

Eigen::Vector2d Bay::center() const {
  return 0.25 * (corners[0] + corners[1] + corners[2] + corners[3]);
}

Eigen::Vector2d Bay::axis() const { return (back_mid() - entrance_mid()).normalized(); }

double Bay::depth() const { return (back_mid() - entrance_mid()).dot(axis()); }

double Bay::depth_across() const {
  const Eigen::Vector2d eu = (corners[1] - corners[0]).normalized();
  const Eigen::Vector2d v = back_mid() - entrance_mid();
  return std::abs(eu.x() * v.y() - eu.y() * v.x());
}

Bay with_back_at(const Bay& bay, double depth) {
  const Eigen::Vector2d ax = bay.axis();
  const Eigen::Vector2d eu = (bay.corners[1] - bay.corners[0]).normalized();
  // Along the axis, the back lies depth / sin(axis, entrance) from the entrance corners.
  const double across = std::max(0.1, std::abs(eu.x() * ax.y() - eu.y() * ax.x()));
  Bay out = bay;
  out.corners[2] = bay.corners[1] + ax * (depth / across);
  out.corners[3] = bay.corners[0] + ax * (depth / across);
  return out;
}

Bay with_axis(const Bay& bay, const Eigen::Vector2d& axis) {
  const Eigen::Vector2d from = bay.axis(), to = axis.normalized();
  const double turn = std::atan2(from.x() * to.y() - from.y() * to.x(), from.dot(to));
  const Eigen::Rotation2Dd r(turn);
  const Eigen::Vector2d m = bay.entrance_mid();
  Bay out = bay;
  for (auto& c : out.corners) c = m + r * (c - m);
  return out;
}

Bay with_axis_swung(const Bay& bay, const Eigen::Vector2d& axis) {
  Bay out = bay;
  const Eigen::Vector2d to = axis.normalized();
  out.corners[2] = bay.corners[1] + to;
  out.corners[3] = bay.corners[0] + to;
  return with_back_at(out, bay.depth_across());
}

Bay with_axis_seen(const Bay& bay, const Eigen::Vector2d& axis) {
  return bay.type == BayType::kAngled ? with_axis_swung(bay, axis) : with_axis(bay, axis);
}

SE2 bay_goal(const camera::VehicleGeometry& g, const Bay& bay, bool reversed_in) {
  Eigen::Vector2d dir;
  if (bay.type == BayType::kParallel) {
    dir = (bay.corners[1] - bay.corners[0]).normalized();
    if (reversed_in) dir = -dir;
  } else {
    dir = reversed_in ? -bay.axis() : bay.axis();
  }
  const Eigen::Vector2d rear_axle = bay.center() - g.footprint_center_x() * dir;
  return {rear_axle.x(), rear_axle.y(), std::atan2(dir.y(), dir.x())};
}

double bay_margin(const camera::VehicleGeometry& g, const SE2& pose, const Bay& bay) {
  const Polygon fp = footprint_at(g, pose, 0.0);
  // Signed distances to each border line, positive on the bay's side.
  const Eigen::Vector2d c = bay.center();
  double m = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector2d a = bay.corners[i], b = bay.corners[(i + 1) % 4];
    Eigen::Vector2d n(-(b - a).y(), (b - a).x());
    n.normalize();
    if (n.dot(c - a) < 0) n = -n;
    for (const auto& p : fp) m = std::min(m, n.dot(p - a));
  }
  return m;
}

BayError bay_error(const camera::VehicleGeometry& g, const SE2& pose, const Bay& bay) {
  Eigen::Vector2d dir = bay.type == BayType::kParallel
                            ? Eigen::Vector2d((bay.corners[1] - bay.corners[0]).normalized())
                            : bay.axis();
  const Eigen::Vector2d h(std::cos(pose.theta()), std::sin(pose.theta()));
  if (h.dot(dir) < 0) dir = -dir;
  const Eigen::Vector2d centre = pose * Eigen::Vector2d(g.footprint_center_x(), 0.0);
  const Eigen::Vector2d d = centre - bay.center();
  BayError e;
  e.longitudinal = d.dot(dir);
  e.lateral = cross(dir, d);
  e.heading = geometry::wrap_angle(pose.theta() - std::atan2(dir.y(), dir.x()));
  return e;
}

}  // namespace valet::motion
