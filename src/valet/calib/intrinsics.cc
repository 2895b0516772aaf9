// Checkerboard intrinsic calibration. Pipeline: (1) Scaramuzza's linear initialisation, which
// needs no lens model beyond radial symmetry about the image centre: the radial constraint gives
// each board's rotation and in-plane translation, then a joint linear solve gives a radial
// polynomial and the depths; (2) a Ceres bundle adjustment of the chosen model's intrinsics and
// all board poses, minimising the pixel reprojection error.
#include "valet/calib/intrinsics.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <fmt/core.h>
#include <spdlog/spdlog.h>
#include <yaml-cpp/yaml.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "valet/calib/internal.h"
#include "valet/camera/factory.h"
#include "valet/camera/models.h"
#include "valet/common/error.h"
#include "valet/common/progress.h"

namespace valet::calib {
namespace {

// The value part of a double or a ceres::Jet.
inline double value(double x) { return x; }
template <typename T>
double value(const T& x) {
  return x.a;
}

// Board -> camera as one Ceres parameter block: angle-axis, then translation.
struct Pose {
  double v[6] = {0, 0, 0, 0, 0, 0};
  geometry::SE3 se3() const {
    Eigen::Matrix3d R;
    ceres::AngleAxisToRotationMatrix(v, ceres::ColumnMajorAdapter3x3(R.data()));
    return geometry::SE3(R, Eigen::Vector3d(v[3], v[4], v[5]));
  }
  static Pose of(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
    Pose p;
    ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(R.data()), p.v);
    for (int i = 0; i < 3; ++i) p.v[3 + i] = t(i);
    return p;
  }
};

template <typename T>
void board_to_camera(const T* pose, const Eigen::Vector3d& X, T* p) {
  const T x[3] = {T(X.x()), T(X.y()), T(X.z())};
  ceres::AngleAxisRotatePoint(pose, x, p);
  for (int i = 0; i < 3; ++i) p[i] += pose[3 + i];
}

// ---- linear initialisation --------------------------------------------------------------

struct LinearInit {
  std::vector<Pose> poses;
  std::vector<double> w;  // radial polynomial w(ρ) = w0 + w2 ρ² + w3 ρ³ + w4 ρ⁴ (index = power)
  double cx = 0, cy = 0;
};

struct RadialPart {  // one view's rotation columns and in-plane translation, scale unknown
  Eigen::Vector3d r1, r2;
  double t1 = 0, t2 = 0;
};

// The four sign choices left by the radial constraint for one view.
std::vector<RadialPart> radial_candidates(const std::vector<Eigen::Vector3d>& X,
                                          const std::vector<Eigen::Vector2d>& uv) {
  const int n = static_cast<int>(X.size());
  Eigen::MatrixXd M(n, 6);
  for (int i = 0; i < n; ++i) {
    const double u = uv[i].x(), v = uv[i].y(), x = X[i].x(), y = X[i].y();
    // u' (r21 X + r22 Y + t2) - v' (r11 X + r12 Y + t1) = 0
    M.row(i) << -v * x, -v * y, u * x, u * y, -v, u;
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(M, Eigen::ComputeFullV);
  const Eigen::VectorXd h = svd.matrixV().col(5);
  const double r11 = h(0), r12 = h(1), r21 = h(2), r22 = h(3);
  // |r1| = |r2| and r1 . r2 = 0 fix r31, r32 (up to sign) and the scale.
  const double a = r11 * r11 + r21 * r21, b = r12 * r12 + r22 * r22, c = r11 * r12 + r21 * r22;
  const double s = 0.5 * ((b - a) + std::sqrt((b - a) * (b - a) + 4 * c * c));
  double r31 = std::sqrt(std::max(s, 0.0)), r32;
  if (r31 > 1e-9 * std::sqrt(a + b)) {
    r32 = -c / r31;
  } else {
    r31 = 0;
    r32 = std::sqrt(std::max(a - b, 0.0));
  }
  const double lambda = 1.0 / std::sqrt(a + r31 * r31);
  std::vector<RadialPart> out;
  for (double s1 : {1.0, -1.0}) {
    for (double s2 : {1.0, -1.0}) {
      RadialPart p;
      p.r1 = s1 * lambda * Eigen::Vector3d(r11, r21, s2 * r31);
      p.r2 = s1 * lambda * Eigen::Vector3d(r12, r22, s2 * r32);
      p.t1 = s1 * lambda * h(4);
      p.t2 = s1 * lambda * h(5);
      out.push_back(p);
    }
  }
  return out;
}

// Rows of the second linear step for one view: unknowns β0, β2, β3, β4 (w in powers of ρ/ρs)
// then that view's t3 at column `t3_col`.
void depth_rows(const std::vector<Eigen::Vector3d>& X, const std::vector<Eigen::Vector2d>& uv,
                const RadialPart& p, double rho_scale, int t3_col,
                std::vector<Eigen::VectorXd>* rows, std::vector<double>* rhs, int ncols) {
  for (std::size_t i = 0; i < X.size(); ++i) {
    const double u = uv[i].x(), v = uv[i].y();
    const double rn = uv[i].norm() / rho_scale;
    const double pw[4] = {1, rn * rn, rn * rn * rn, rn * rn * rn * rn};
    const double Px = p.r1.x() * X[i].x() + p.r2.x() * X[i].y() + p.t1;
    const double Py = p.r1.y() * X[i].x() + p.r2.y() * X[i].y() + p.t2;
    const double Pz0 = p.r1.z() * X[i].x() + p.r2.z() * X[i].y();
    // P x (u', v', w) = 0:  Py w - v' (Pz0 + t3) = 0  and  Px w - u' (Pz0 + t3) = 0
    Eigen::VectorXd r1 = Eigen::VectorXd::Zero(ncols), r2 = Eigen::VectorXd::Zero(ncols);
    for (int k = 0; k < 4; ++k) {
      r1(k) = Py * pw[k];
      r2(k) = Px * pw[k];
    }
    r1(t3_col) = -v;
    r2(t3_col) = -u;
    rows->push_back(r1);
    rhs->push_back(v * Pz0);
    rows->push_back(r2);
    rhs->push_back(u * Pz0);
  }
}

Eigen::VectorXd solve_rows(const std::vector<Eigen::VectorXd>& rows, const std::vector<double>& rhs,
                           double* rms) {
  Eigen::MatrixXd A(rows.size(), rows[0].size());
  Eigen::VectorXd b(rows.size());
  for (std::size_t i = 0; i < rows.size(); ++i) {
    A.row(i) = rows[i].transpose();
    b(i) = rhs[i];
  }
  const Eigen::VectorXd x = A.colPivHouseholderQr().solve(b);
  if (rms) *rms = std::sqrt((A * x - b).squaredNorm() / b.size());
  return x;
}

LinearInit linear_init(const std::vector<BoardView>& views, const std::vector<Eigen::Vector3d>& X,
                       int width, int height) {
  LinearInit init;
  init.cx = 0.5 * (width - 1);
  init.cy = 0.5 * (height - 1);
  const double rho_scale = 0.5 * std::hypot(width, height);
  std::vector<std::vector<Eigen::Vector2d>> centred(views.size());
  std::vector<RadialPart> chosen;
  for (std::size_t j = 0; j < views.size(); ++j) {
    for (const auto& c : views[j].corners)
      centred[j].push_back(c - Eigen::Vector2d(init.cx, init.cy));
    // Pick the sign choice whose own polynomial puts the board in front and fits best.
    double best = std::numeric_limits<double>::infinity();
    RadialPart pick;
    for (const RadialPart& cand : radial_candidates(X, centred[j])) {
      std::vector<Eigen::VectorXd> rows;
      std::vector<double> rhs;
      depth_rows(X, centred[j], cand, rho_scale, 4, &rows, &rhs, 5);
      double rms = 0;
      const Eigen::VectorXd x = solve_rows(rows, rhs, &rms);
      if (!(x(0) > 0 && x(4) > 0)) continue;
      if (rms < best) {
        best = rms;
        pick = cand;
      }
    }
    if (!std::isfinite(best)) {
      throw InputError(views[j].source + ": board pose could not be initialised (degenerate view)");
    }
    chosen.push_back(pick);
  }
  // Joint solve: one polynomial for all views, one depth per view.
  const int ncols = 4 + static_cast<int>(views.size());
  std::vector<Eigen::VectorXd> rows;
  std::vector<double> rhs;
  for (std::size_t j = 0; j < views.size(); ++j) {
    depth_rows(X, centred[j], chosen[j], rho_scale, 4 + static_cast<int>(j), &rows, &rhs, ncols);
  }
  const Eigen::VectorXd x = solve_rows(rows, rhs, nullptr);
  init.w = {x(0), 0.0, x(1) / std::pow(rho_scale, 2), x(2) / std::pow(rho_scale, 3),
            x(3) / std::pow(rho_scale, 4)};
  for (std::size_t j = 0; j < views.size(); ++j) {
    Eigen::Matrix3d R0;
    R0 << chosen[j].r1, chosen[j].r2, chosen[j].r1.cross(chosen[j].r2);
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(R0, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
    if (R.determinant() < 0) R = -R;
    double t3 = x(4 + j);
    if (!(t3 > 0))
      throw InputError(views[j].source + ": board behind the camera after initialisation");
    init.poses.push_back(Pose::of(R, Eigen::Vector3d(chosen[j].t1, chosen[j].t2, t3)));
  }
  return init;
}

// ---- Kannala-Brandt -----------------------------------------------------------------------

template <typename T>
void kb_project(const T* k, const T* p, T* uv) {
  // k: fx fy cx cy k1 k2 k3 k4
  const T r2 = p[0] * p[0] + p[1] * p[1];
  if (value(r2) < 1e-18) {  // on the axis: the pinhole limit
    uv[0] = k[0] * p[0] / p[2] + k[2];
    uv[1] = k[1] * p[1] / p[2] + k[3];
    return;
  }
  const T r = ceres::sqrt(r2);
  const T th = ceres::atan2(r, p[2]);
  const T th2 = th * th;
  const T thd = th * (T(1) + th2 * (k[4] + th2 * (k[5] + th2 * (k[6] + th2 * k[7]))));
  const T s = thd / r;
  uv[0] = k[0] * s * p[0] + k[2];
  uv[1] = k[1] * s * p[1] + k[3];
}

struct KbResidual {
  KbResidual(const Eigen::Vector3d& X, const Eigen::Vector2d& obs) : X_(X), obs_(obs) {}
  template <typename T>
  bool operator()(const T* k, const T* pose, T* r) const {
    T p[3], uv[2];
    board_to_camera(pose, X_, p);
    kb_project(k, p, uv);
    r[0] = uv[0] - obs_.x();
    r[1] = uv[1] - obs_.y();
    return true;
  }
  Eigen::Vector3d X_;
  Eigen::Vector2d obs_;
};

// ---- OCam ---------------------------------------------------------------------------------
// Parameters: β0, β2, β3, β4 of w(ρ) = -f(ρ) in powers of ρ/ρs, then cx, cy, c, s. Bearing in
// Valet's frame ∝ (xs, ys, w(ρ)) with (xs, ys) = OCamCalib's sensor (y, x), so that
// u - cx = xs + e ys,  v - cy = d xs + c ys   (models.h's A applied in (row, column) order).
// To first order, d - e only rotates the sensor about the optical axis, which the board poses
// absorb: it is not observable, so we fix that gauge with a symmetric shear d = e = s.

constexpr int kOcamParams = 8;

template <typename T>
T ocam_w(const T* q, const T& rho, double rho_scale) {
  const T rn = rho / rho_scale;
  return q[0] + rn * rn * (q[1] + rn * (q[2] + rn * q[3]));
}

// Smallest ρ > 0 where the ray of slope z / n meets the lens: n w(ρ) = z ρ.
bool ocam_solve_rho(const double* q, double n, double z, double rho_scale, double* rho) {
  auto F = [&](double r) { return n * ocam_w(q, r, rho_scale) - z * r; };
  const double step = rho_scale / 200.0;
  double lo = 0, flo = F(0);
  if (!(flo > 0)) return false;
  for (double hi = step; hi < 4 * rho_scale; hi += step) {
    const double fhi = F(hi);
    if (fhi <= 0) {
      for (int i = 0; i < 60; ++i) {
        const double m = 0.5 * (lo + hi);
        (F(m) > 0 ? lo : hi) = m;
      }
      *rho = 0.5 * (lo + hi);
      return true;
    }
    lo = hi;
  }
  return false;
}

template <typename T>
bool ocam_project(const T* q, const T* p, double rho_scale, T* uv) {
  const T n2 = p[0] * p[0] + p[1] * p[1];
  if (value(n2) < 1e-18) {
    uv[0] = q[4];
    uv[1] = q[5];
    return true;
  }
  const T n = ceres::sqrt(n2);
  double qv[4];
  for (int i = 0; i < 4; ++i) qv[i] = value(q[i]);
  double rho0;
  if (!ocam_solve_rho(qv, value(n), value(p[2]), rho_scale, &rho0)) return false;
  // One Newton step from the converged root carries the implicit derivatives into the Jet.
  const T r0(rho0);
  const T F = n * ocam_w(q, r0, rho_scale) - p[2] * r0;
  const T rn = r0 / rho_scale;
  const T dw = rn * (T(2) * q[1] + rn * (T(3) * q[2] + rn * T(4) * q[3])) / rho_scale;
  const T dF = n * dw - p[2];
  const T rho = r0 - F / dF;
  const T xs = rho * p[0] / n, ys = rho * p[1] / n;
  uv[0] = q[4] + xs + q[7] * ys;
  uv[1] = q[5] + q[7] * xs + q[6] * ys;
  return true;
}

struct OcamResidual {
  OcamResidual(const Eigen::Vector3d& X, const Eigen::Vector2d& obs, double rho_scale)
      : X_(X), obs_(obs), rho_scale_(rho_scale) {}
  template <typename T>
  bool operator()(const T* q, const T* pose, T* r) const {
    T p[3], uv[2];
    board_to_camera(pose, X_, p);
    if (!ocam_project(q, p, rho_scale_, uv)) return false;
    r[0] = uv[0] - obs_.x();
    r[1] = uv[1] - obs_.y();
    return true;
  }
  Eigen::Vector3d X_;
  Eigen::Vector2d obs_;
  double rho_scale_;
};

void solve(ceres::Problem* problem, const char* what) {
  ceres::Solver::Options opts;
  opts.linear_solver_type = ceres::SPARSE_SCHUR;
  opts.max_num_iterations = 200;
  opts.function_tolerance = 1e-12;
  opts.gradient_tolerance = 1e-12;
  opts.parameter_tolerance = 1e-12;
  opts.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(opts, problem, &summary);
  spdlog::debug("{}: {} iterations, cost {:.4g} -> {:.4g} ({})", what, summary.iterations.size(),
                summary.initial_cost, summary.final_cost,
                ceres::TerminationTypeToString(summary.termination_type));
  if (summary.termination_type == ceres::FAILURE) {
    throw InputError(std::string(what) + ": bundle adjustment failed: " + summary.message);
  }
}

}  // namespace

// ---- board ----------------------------------------------------------------------------------

std::vector<Eigen::Vector3d> Board::points() const {
  std::vector<Eigen::Vector3d> out;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) out.emplace_back(c * square, r * square, 0.0);
  }
  return out;
}

Board parse_board(const std::string& spec, double square) {
  Board b;
  char x = 0;
  std::istringstream in(spec);
  std::string rest;
  if (!(in >> b.cols >> x >> b.rows) || (x != 'x' && x != 'X') || (in >> rest)) {
    throw InputError("--board: expected COLSxROWS inner corners, e.g. 9x6, got '" + spec + "'");
  }
  if (b.cols < 3 || b.rows < 3 || b.cols > 100 || b.rows > 100) {
    throw InputError("--board: needs 3..100 inner corners each way, got '" + spec + "'");
  }
  if (b.cols == b.rows) {
    throw InputError("--board: a square pattern is ambiguous; use a board with COLS != ROWS");
  }
  if (!(square > 0) || !std::isfinite(square)) throw InputError("--square: must be positive (m)");
  b.square = square;
  return b;
}

std::optional<std::vector<Eigen::Vector2d>> detect_board(const cv::Mat& image, const Board& board) {
  cv::Mat gray;
  if (image.channels() == 3) {
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  } else {
    gray = image;
  }
  if (gray.depth() != CV_8U) gray.convertTo(gray, CV_8U);
  std::vector<cv::Point2f> corners;
  // The exhaustive search is several times slower: only when the quick one fails.
  const int flags = cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_ACCURACY;
  bool found = cv::findChessboardCornersSB(gray, cv::Size(board.cols, board.rows), corners, flags);
  if (!found) {
    found = cv::findChessboardCornersSB(gray, cv::Size(board.cols, board.rows), corners,
                                        flags | cv::CALIB_CB_EXHAUSTIVE);
  }
  if (!found || corners.size() != static_cast<std::size_t>(board.cols * board.rows)) {
    return std::nullopt;
  }
  // The SB refinement is pulled towards the centre where fisheye distortion curves the squares
  // (~0.1 px at the periphery, which biases the principal point); a gradient refinement in a
  // window well inside the smallest square removes most of it.
  double spacing = std::numeric_limits<double>::infinity();
  for (int r = 0; r < board.rows; ++r) {
    for (int c = 0; c < board.cols; ++c) {
      const cv::Point2f& p = corners[r * board.cols + c];
      if (c + 1 < board.cols)
        spacing = std::min(spacing, cv::norm(p - corners[r * board.cols + c + 1]));
      if (r + 1 < board.rows)
        spacing = std::min(spacing, cv::norm(p - corners[(r + 1) * board.cols + c]));
    }
  }
  const int half = std::clamp(static_cast<int>(0.35 * spacing), 2, 10);
  cv::cornerSubPix(gray, corners, cv::Size(half, half), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-4));
  std::vector<Eigen::Vector2d> out;
  for (const auto& c : corners) out.emplace_back(c.x, c.y);
  return out;
}

IntrinsicModel parse_intrinsic_model(const std::string& name) {
  if (name == "kb" || name == "kannala_brandt") return IntrinsicModel::kKannalaBrandt;
  if (name == "ocam") return IntrinsicModel::kOCam;
  throw InputError("--model: expected kb or ocam, got '" + name + "'");
}

// ---- calibration ----------------------------------------------------------------------------

namespace {

CalibrationResult calibrate_once(const std::vector<BoardView>& views, const Board& board, int width,
                                 int height, IntrinsicModel model, double max_fov_deg) {
  if (views.size() < 3) {
    throw InputError("need at least 3 views with the whole board, got " +
                     std::to_string(views.size()));
  }
  const std::vector<Eigen::Vector3d> X = board.points();
  for (const auto& v : views) {
    if (v.corners.size() != X.size()) throw InputError(v.source + ": wrong number of corners");
  }
  LinearInit init = linear_init(views, X, width, height);
  std::vector<Pose> poses = init.poses;
  const double rho_scale = 0.5 * std::hypot(width, height);
  CalibrationResult result;

  if (model == IntrinsicModel::kKannalaBrandt) {
    // Initial KB from the initial poses: ρ(θ) over all corners.
    std::vector<double> theta, rho;
    for (std::size_t j = 0; j < views.size(); ++j) {
      const geometry::SE3 T = poses[j].se3();
      for (std::size_t i = 0; i < X.size(); ++i) {
        const Eigen::Vector3d p = T * X[i];
        theta.push_back(std::atan2(p.head<2>().norm(), p.z()));
        rho.push_back((views[j].corners[i] - Eigen::Vector2d(init.cx, init.cy)).norm());
      }
    }
    const std::vector<double> fit = fit_kb_radial(theta, rho);
    double k[8] = {fit[0], fit[0], init.cx, init.cy, fit[1], fit[2], fit[3], fit[4]};
    ceres::Problem problem;
    for (std::size_t j = 0; j < views.size(); ++j) {
      for (std::size_t i = 0; i < X.size(); ++i) {
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<KbResidual, 2, 8, 6>(
                                     new KbResidual(X[i], views[j].corners[i])),
                                 nullptr, k, poses[j].v);
      }
    }
    solve(&problem, "kannala-brandt calibration");
    camera::KannalaBrandtParams p{k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7]};
    const double fov = max_fov_deg > 0 ? max_fov_deg : kb_max_fov_deg(p, width, height);
    result.camera = std::make_shared<camera::KannalaBrandtCamera>(width, height, p, fov);
  } else {
    double q[kOcamParams] = {init.w[0],
                             init.w[2] * std::pow(rho_scale, 2),
                             init.w[3] * std::pow(rho_scale, 3),
                             init.w[4] * std::pow(rho_scale, 4),
                             init.cx,
                             init.cy,
                             1.0,
                             0.0};
    ceres::Problem problem;
    for (std::size_t j = 0; j < views.size(); ++j) {
      for (std::size_t i = 0; i < X.size(); ++i) {
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<OcamResidual, 2, kOcamParams, 6>(
                                     new OcamResidual(X[i], views[j].corners[i], rho_scale)),
                                 nullptr, q, poses[j].v);
      }
    }
    solve(&problem, "ocam calibration");
    camera::OCamParams p;
    p.poly = {-q[0], 0.0, -q[1] / std::pow(rho_scale, 2), -q[2] / std::pow(rho_scale, 3),
              -q[3] / std::pow(rho_scale, 4)};
    p.cx = q[4];
    p.cy = q[5];
    p.c = q[6];
    p.d = q[7];
    p.e = q[7];
    if (!(p.poly[0] < 0) || std::abs(p.c - p.d * p.e) < 1e-6) {
      throw InputError("ocam calibration: degenerate result (check the views)");
    }
    p = camera::fit_ocam_inverse_poly(p, width, height, max_fov_deg);
    result.camera = std::make_shared<camera::OCamCamera>(width, height, p, max_fov_deg);
  }

  // Figures from the final camera model itself (for OCam: its fitted inverse polynomial).
  double sum2 = 0;
  std::size_t count = 0;
  for (std::size_t j = 0; j < views.size(); ++j) {
    const geometry::SE3 T = poses[j].se3();
    result.T_camera_board.push_back(T);
    double view2 = 0;
    for (std::size_t i = 0; i < X.size(); ++i) {
      const Eigen::Vector3d p = T * X[i];
      result.max_observed_angle_deg =
          std::max(result.max_observed_angle_deg, camera::angle_from_axis(p) * 180.0 / M_PI);
      Eigen::Vector2d px;
      result.camera->project(p, &px);
      const double e2 = (px - views[j].corners[i]).squaredNorm();
      view2 += e2;
      sum2 += e2;
      ++count;
    }
    result.view_rms_px.push_back(std::sqrt(view2 / X.size()));
    result.view_sources.push_back(views[j].source);
  }
  result.rms_px = std::sqrt(sum2 / count);
  return result;
}

}  // namespace

CalibrationResult calibrate_intrinsics(const std::vector<BoardView>& views, const Board& board,
                                       int width, int height, IntrinsicModel model,
                                       double max_fov_deg) {
  CalibrationResult first = calibrate_once(views, board, width, height, model, max_fov_deg);
  std::vector<double> sorted = first.view_rms_px;
  std::sort(sorted.begin(), sorted.end());
  const double limit = std::max(1.0, 5.0 * sorted[sorted.size() / 2]);
  std::vector<BoardView> kept;
  std::vector<std::string> rejected;
  for (std::size_t j = 0; j < views.size(); ++j) {
    if (first.view_rms_px[j] > limit) {
      rejected.push_back(views[j].source);
      spdlog::warn("{}: reprojection RMS {:.2f} px (limit {:.2f}): dropped as a misdetection",
                   views[j].source, first.view_rms_px[j], limit);
    } else {
      kept.push_back(views[j]);
    }
  }
  if (rejected.empty()) return first;
  if (kept.size() < 3 || 3 * kept.size() < 2 * views.size()) {
    spdlog::warn("too many views ({} of {}) look like outliers: keeping all", rejected.size(),
                 views.size());
    return first;
  }
  CalibrationResult again = calibrate_once(kept, board, width, height, model, max_fov_deg);
  again.rejected = std::move(rejected);
  return again;
}

ImageCalibration calibrate_images(const std::filesystem::path& dir, const Board& board,
                                  IntrinsicModel model, double max_fov_deg) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec))
    throw InputError(dir.string() + ": no such directory");
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return std::tolower(c); });
    if (e.is_regular_file() && (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp" ||
                                ext == ".tif" || ext == ".tiff")) {
      files.push_back(e.path());
    }
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) throw InputError(dir.string() + ": no images (png, jpg, bmp, tif)");

  ImageCalibration out;
  std::vector<BoardView> views;
  cv::Size size;
  {
    Progress progress("detecting corners", files.size());
    for (const auto& f : files) {
      const cv::Mat img = cv::imread(f.string(), cv::IMREAD_GRAYSCALE);
      if (img.empty()) throw InputError(f.string() + ": not a readable image");
      if (size.area() == 0) size = img.size();
      if (img.size() != size) {
        throw InputError(f.string() + ": image size " + std::to_string(img.cols) + "x" +
                         std::to_string(img.rows) + " differs from the first image's " +
                         std::to_string(size.width) + "x" + std::to_string(size.height));
      }
      auto corners = detect_board(img, board);
      if (corners) {
        views.push_back({f.string(), std::move(*corners)});
        out.used.push_back(f.string());
      } else {
        spdlog::warn("{}: board {}x{} not found, skipped", f.string(), board.cols, board.rows);
        out.skipped.push_back(f.string());
      }
      progress.tick();
    }
  }
  out.result = calibrate_intrinsics(views, board, size.width, size.height, model, max_fov_deg);
  return out;
}

// ---- camera file ----------------------------------------------------------------------------

std::string camera_to_yaml(const camera::CameraModel& cam, const CameraFileInfo& info) {
  const camera::ModelSpec s = camera::spec_of(cam);
  YAML::Emitter out;
  out.SetDoublePrecision(17);
  out << YAML::BeginMap;
  out << YAML::Key << "format" << YAML::Value << "valet-camera";
  out << YAML::Key << "version" << YAML::Value << 1;
  out << YAML::Key << "model" << YAML::Value << s.model;
  out << YAML::Key << "width" << YAML::Value << s.width;
  out << YAML::Key << "height" << YAML::Value << s.height;
  out << YAML::Key << "max_fov_deg" << YAML::Value << s.max_fov_deg;
  out << YAML::Key << "intrinsics" << YAML::Value << YAML::BeginMap;
  for (const auto& [k, v] : cam.parameters()) out << YAML::Key << k << YAML::Value << v;
  for (const auto& [k, arr] : s.arrays) {
    out << YAML::Key << k << YAML::Value << YAML::Flow << YAML::BeginSeq;
    for (double a : arr) out << a;
    out << YAML::EndSeq;
  }
  out << YAML::EndMap;
  if (info.rms_px >= 0) {
    out << YAML::Key << "calibration" << YAML::Value << YAML::BeginMap;
    out << YAML::Key << "rms_px" << YAML::Value << info.rms_px;
    out << YAML::Key << "views" << YAML::Value << info.views;
    if (!info.board.empty()) out << YAML::Key << "board" << YAML::Value << info.board;
    out << YAML::EndMap;
  }
  out << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

void save_camera(const camera::CameraModel& cam, const std::filesystem::path& path,
                 const CameraFileInfo& info) {
  std::ofstream f(path);
  if (!f) throw InputError(path.string() + ": cannot be written");
  f << camera_to_yaml(cam, info);
  if (!f) throw InputError(path.string() + ": write failed");
}

std::unique_ptr<camera::CameraModel> load_camera(const std::filesystem::path& path) {
  const std::string file = path.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw InputError(file + ": no such file");
  try {
    const YAML::Node root = YAML::LoadFile(file);
    if (!root.IsMap()) throw InputError("expected a YAML mapping at the top level");
    if (!root["format"] || root["format"].as<std::string>() != "valet-camera") {
      throw InputError("format: expected 'valet-camera'");
    }
    camera::ModelSpec spec;
    const auto need = [&](const char* key) {
      if (!root[key]) throw InputError(std::string(key) + ": missing");
      return root[key];
    };
    spec.model = need("model").as<std::string>();
    spec.width = need("width").as<int>();
    spec.height = need("height").as<int>();
    if (root["max_fov_deg"]) spec.max_fov_deg = root["max_fov_deg"].as<double>();
    const YAML::Node in = need("intrinsics");
    if (!in.IsMap()) throw InputError("intrinsics: expected a mapping");
    for (const auto& kv : in) {
      const std::string key = kv.first.as<std::string>();
      try {
        if (kv.second.IsSequence()) {
          spec.arrays[key] = kv.second.as<std::vector<double>>();
        } else {
          spec.scalars[key] = kv.second.as<double>();
        }
      } catch (const YAML::Exception&) {
        throw InputError("intrinsics." + key + ": expected a number or a list of numbers");
      }
    }
    return camera::make_camera(spec);
  } catch (const InputError& e) {
    throw InputError(file + ": " + e.what());
  } catch (const YAML::Exception& e) {
    throw InputError(file + ": not valid YAML or a field of the wrong type (line " +
                     std::to_string(e.mark.line + 1) + ": " + e.msg + ")");
  }
}

}  // namespace valet::calib
