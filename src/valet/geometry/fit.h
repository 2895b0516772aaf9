#pragma once
// Small fits used across modules: the circle through three points (the paper's reachability
// test), a total-least-squares 2-D line and the rigid 2-D motion between two point sets.
#include <Eigen/Core>
#include <optional>
#include <vector>

#include "valet/geometry/se2.h"

namespace valet::geometry {

struct Circle {
  Eigen::Vector2d center;
  double radius;
};

// The circle through three points; nullopt when they are (nearly) collinear.
std::optional<Circle> circle_through(const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                                     const Eigen::Vector2d& c);

struct Line2 {
  Eigen::Vector2d point;      // a point on the line (the centroid of the fit)
  Eigen::Vector2d direction;  // unit direction
  double rms = 0.0;           // RMS orthogonal residual of the fit
  double distance(const Eigen::Vector2d& p) const;
};

// Orthogonal (total least squares) line fit; nullopt for fewer than two distinct points.
std::optional<Line2> fit_line(const std::vector<Eigen::Vector2d>& pts);

// The rigid 2-D motion (rotation, then translation) taking `from` onto `to` in the least-squares
// sense (both at least two points); the Kabsch solution in the plane. Throws
// std::invalid_argument for fewer than two pairs or sizes that differ.
SE2 fit_rigid_2d(const std::vector<Eigen::Vector2d>& from, const std::vector<Eigen::Vector2d>& to);

}  // namespace valet::geometry
