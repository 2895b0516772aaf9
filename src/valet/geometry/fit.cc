#include "valet/geometry/fit.h"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <stdexcept>

namespace valet::geometry {

std::optional<Circle> circle_through(const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                                     const Eigen::Vector2d& c) {
  // Perpendicular bisectors meet at the centre: solve the 2x2 system.
  const double d = 2.0 * (a.x() * (b.y() - c.y()) + b.x() * (c.y() - a.y()) + c.x() * (a.y() - b.y()));
  const double scale = std::max({(b - a).squaredNorm(), (c - b).squaredNorm(), (a - c).squaredNorm()});
  if (std::abs(d) < 1e-12 * std::max(scale, 1e-300)) return std::nullopt;
  const double a2 = a.squaredNorm(), b2 = b.squaredNorm(), c2 = c.squaredNorm();
  const Eigen::Vector2d center((a2 * (b.y() - c.y()) + b2 * (c.y() - a.y()) + c2 * (a.y() - b.y())) / d,
                               (a2 * (c.x() - b.x()) + b2 * (a.x() - c.x()) + c2 * (b.x() - a.x())) / d);
  return Circle{center, (a - center).norm()};
}

double Line2::distance(const Eigen::Vector2d& p) const {
  const Eigen::Vector2d d = p - point;
  return std::abs(d.x() * direction.y() - d.y() * direction.x());
}

std::optional<Line2> fit_line(const std::vector<Eigen::Vector2d>& pts) {
  if (pts.size() < 2) return std::nullopt;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& p : pts) mean += p;
  mean /= static_cast<double>(pts.size());
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (const auto& p : pts) cov += (p - mean) * (p - mean).transpose();
  if (cov.trace() <= 0) return std::nullopt;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(cov);
  Line2 line{mean, es.eigenvectors().col(1).normalized(), 0.0};
  line.rms = std::sqrt(std::max(0.0, es.eigenvalues()(0)) / static_cast<double>(pts.size()));
  return line;
}

SE2 fit_rigid_2d(const std::vector<Eigen::Vector2d>& from, const std::vector<Eigen::Vector2d>& to) {
  if (from.size() != to.size() || from.size() < 2) {
    throw std::invalid_argument("fit_rigid_2d: needs two or more point pairs");
  }
  Eigen::Vector2d ca = Eigen::Vector2d::Zero(), cb = Eigen::Vector2d::Zero();
  for (std::size_t i = 0; i < from.size(); ++i) {
    ca += from[i];
    cb += to[i];
  }
  ca /= double(from.size());
  cb /= double(from.size());
  double sdot = 0, scross = 0;
  for (std::size_t i = 0; i < from.size(); ++i) {
    const Eigen::Vector2d a = from[i] - ca, b = to[i] - cb;
    sdot += a.dot(b);
    scross += a.x() * b.y() - a.y() * b.x();
  }
  const double theta = std::atan2(scross, sdot);
  const SE2 R(0, 0, theta);
  const Eigen::Vector2d t = cb - R.rotation() * ca;
  return {t.x(), t.y(), theta};
}

}  // namespace valet::geometry
