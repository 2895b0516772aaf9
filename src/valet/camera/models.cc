#include "valet/camera/models.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

namespace valet::camera {
namespace {

// project() accepts this much beyond max_angle() so that a bearing unprojected from the rim of
// the field of view projects again despite rounding.
constexpr double kAngleSlack = 1e-9;

double deg_to_rad(double deg) { return deg * M_PI / 180.0; }

// Half the field of view from a constructor argument: 0 means the model's default.
double half_fov(double max_fov_deg, double default_deg) {
  const double deg = max_fov_deg > 0 ? max_fov_deg : default_deg;
  return std::min(deg_to_rad(deg) / 2.0, M_PI);
}

// Σ c[i] x^i and its derivative.
double poly_eval(const std::vector<double>& c, double x, double* deriv = nullptr) {
  double v = 0, dv = 0;
  for (auto it = c.rbegin(); it != c.rend(); ++it) {
    dv = dv * x + v;
    v = v * x + *it;
  }
  if (deriv) *deriv = dv;
  return v;
}

// Radial part shared by the Kannala-Brandt and OCam projections: with r = |(X, Y)| and α the
// angle from the axis, m = D(α) (X, Y) / r where D(α) = d0 + α g(α). g_fn(α, &g, &g') supplies
// g. dm, when given, receives dm/dp. Returns false where m is undefined (origin, -z axis).
template <class GFn>
bool radial_project(const Eigen::Vector3d& p, double d0, const GFn& g_fn, Eigen::Vector2d* m,
                    Jacobian23* dm) {
  const double X = p.x(), Y = p.y(), Z = p.z();
  const double r2 = X * X + Y * Y;
  const double r = std::sqrt(r2);
  const double n2 = r2 + Z * Z;
  if (n2 == 0) return false;
  // So close to the axis that the direction of (X, Y) no longer matters at double precision.
  const bool on_axis = r <= 1e-12 * std::sqrt(n2);
  if (on_axis && Z <= 0) return false;
  const double alpha = std::atan2(r, Z);
  const double h = r > 0 ? alpha / r : 1.0 / Z;  // α / r, finite on the axis
  double g = 0, gp = 0;
  g_fn(alpha, &g, &gp);
  const double s = g * h + (on_axis ? 0.0 : d0 / r);
  *m = Eigen::Vector2d(s * X, s * Y);
  if (!dm) return true;
  // ds/dX = X a, ds/dY = Y a, ds/dZ = sz. Near the axis the difference in `a` cancels, but a
  // only enters multiplied by X², XY or Y², which scales that error back below rounding.
  double a = 0;
  if (!on_axis) a = (gp * h * Z / (r * n2) + g * (Z / n2 - h) / r2 - d0 / (r2 * r));
  const double sz = -(gp * h * r + g) / n2;
  *dm << s + X * X * a, X * Y * a, X * sz,  //
      X * Y * a, s + Y * Y * a, Y * sz;
  return true;
}

// Largest x in (lo, hi] with pred true, given pred(lo) true and pred(hi) false (bisection).
template <class Pred>
double bisect_last_true(double lo, double hi, const Pred& pred) {
  for (int i = 0; i < 200 && hi - lo > 1e-15 * std::max(1.0, std::abs(hi)); ++i) {
    const double mid = 0.5 * (lo + hi);
    (pred(mid) ? lo : hi) = mid;
  }
  return lo;
}

// Solves f(x) = target on [lo, hi] for an increasing f: Newton steps, falling back to bisection
// when a step leaves the bracket. f_fn(x, &df) returns f(x).
template <class Fn>
double solve_increasing(double target, double lo, double hi, double x, const Fn& f_fn) {
  x = std::clamp(x, lo, hi);
  for (int i = 0; i < 100; ++i) {
    double df = 0;
    const double err = f_fn(x, &df) - target;
    if (err == 0) break;
    (err > 0 ? hi : lo) = x;
    double next = df > 0 ? x - err / df : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    const double step = std::abs(next - x);
    x = next;
    if (step <= 1e-15 * std::max(1.0, std::abs(x)) || hi - lo <= 1e-15 * std::max(1.0, hi)) break;
  }
  return x;
}

// ---------------------------------------------------------------------------------------------
// Kannala-Brandt helpers.

double kb_theta_d(const KannalaBrandtParams& p, double th, double* deriv) {
  const double t2 = th * th;
  const double g = 1 + t2 * (p.k1 + t2 * (p.k2 + t2 * (p.k3 + t2 * p.k4)));
  if (deriv) *deriv = 1 + t2 * (3 * p.k1 + t2 * (5 * p.k2 + t2 * (7 * p.k3 + t2 * 9 * p.k4)));
  return th * g;
}

// ---------------------------------------------------------------------------------------------
// OCam helpers. Sensor (x, y) = (row, column) offsets through A⁻¹, A = [[c, d], [e, 1]].

Eigen::Vector2d ocam_sensor(const OCamParams& p, const Eigen::Vector2d& px) {
  const double dr = px.y() - p.cy, dc = px.x() - p.cx;
  const double det = p.c - p.d * p.e;
  return Eigen::Vector2d((dr - p.d * dc) / det, (-p.e * dr + p.c * dc) / det);
}

// Angle from the axis of the bearing at sensor radius rho: atan2(ρ, -f(ρ)), and its derivative.
double ocam_angle(const OCamParams& p, double rho, double* deriv = nullptr) {
  double fp = 0;
  const double f = poly_eval(p.poly, rho, &fp);
  if (deriv) *deriv = (rho * fp - f) / (rho * rho + f * f);
  return std::atan2(rho, -f);
}

struct OCamRange {
  double rho_max = 0;
  double angle_max = 0;
};

// Where the forward polynomial is usable: the angle rises with ρ, stays within the field of view
// and ρ stays within 1.5x the image's corner radius.
OCamRange ocam_range(const OCamParams& p, int width, int height, double max_fov_deg) {
  OCamRange out;
  if (p.poly.empty() || !(p.poly[0] < 0) || p.c - p.d * p.e == 0) return out;
  const double half = half_fov(max_fov_deg, 180.0);
  double corner = 0;
  for (double u : {-0.5, width - 0.5}) {
    for (double v : {-0.5, height - 0.5}) {
      corner = std::max(corner, ocam_sensor(p, Eigen::Vector2d(u, v)).norm());
    }
  }
  const double rho_limit = 1.5 * corner;
  auto rising = [&](double rho) {
    double d = 0;
    ocam_angle(p, rho, &d);
    return d > 0;
  };
  auto inside = [&](double rho) { return ocam_angle(p, rho) <= half; };
  constexpr int kSteps = 20000;
  double prev = 0;
  for (int i = 1; i <= kSteps; ++i) {
    const double rho = rho_limit * i / kSteps;
    if (!rising(rho)) {
      // Back off a little from the fold, where the inverse's slope is infinite.
      out.rho_max = bisect_last_true(prev, rho, rising) * (1 - 1e-6);
      out.angle_max = ocam_angle(p, out.rho_max);
      return out;
    }
    if (!inside(rho)) {
      out.rho_max = bisect_last_true(prev, rho, inside);
      out.angle_max = ocam_angle(p, out.rho_max);
      return out;
    }
    prev = rho;
  }
  out.rho_max = rho_limit;
  out.angle_max = ocam_angle(p, rho_limit);
  return out;
}

double ocam_rho_of_angle(const OCamParams& p, const OCamRange& range, double angle) {
  auto f = [&](double rho, double* d) { return ocam_angle(p, rho, d); };
  return solve_increasing(angle, 0, range.rho_max, angle * -p.poly[0], f);
}

// ---------------------------------------------------------------------------------------------
// Radial-tangential helpers on normalised coordinates.

Eigen::Vector2d radtan_distort(const PinholeRadTanParams& p, const Eigen::Vector2d& q,
                               Eigen::Matrix2d* J) {
  const double x = q.x(), y = q.y();
  const double r2 = x * x + y * y;
  const double radial = 1 + r2 * (p.k1 + r2 * (p.k2 + r2 * p.k3));
  const Eigen::Vector2d d(x * radial + 2 * p.p1 * x * y + p.p2 * (r2 + 2 * x * x),
                          y * radial + p.p1 * (r2 + 2 * y * y) + 2 * p.p2 * x * y);
  if (J) {
    const double dradial = 2 * (p.k1 + r2 * (2 * p.k2 + r2 * 3 * p.k3));  // d(radial)/dx / x
    *J << radial + x * x * dradial + 2 * p.p1 * y + 6 * p.p2 * x,
        x * y * dradial + 2 * p.p1 * x + 2 * p.p2 * y,  //
        x * y * dradial + 2 * p.p1 * x + 2 * p.p2 * y,
        radial + y * y * dradial + 6 * p.p1 * y + 2 * p.p2 * x;
  }
  return d;
}

// ---------------------------------------------------------------------------------------------
// Double sphere helpers.

double ds_angle_limit(const DoubleSphereParams& p) {
  const double w1 = p.alpha <= 0.5 ? p.alpha / (1 - p.alpha) : (1 - p.alpha) / p.alpha;
  const double w2 = (w1 + p.xi) / std::sqrt(2 * w1 * p.xi + p.xi * p.xi + 1);
  return std::acos(std::clamp(-w2, -1.0, 1.0));
}

}  // namespace

// =============================================================================================
// Kannala-Brandt

KannalaBrandtCamera::KannalaBrandtCamera(int width, int height, const KannalaBrandtParams& p,
                                         double max_fov_deg)
    : CameraModel(width, height), p_(p) {
  double limit = half_fov(max_fov_deg, 180.0);
  auto rising = [&](double th) {
    double d = 0;
    kb_theta_d(p_, th, &d);
    return d > 0;
  };
  constexpr int kSteps = 10000;
  for (int i = 1; i <= kSteps; ++i) {
    const double th = limit * i / kSteps;
    if (!rising(th)) {
      limit = bisect_last_true(limit * (i - 1) / kSteps, th, rising) * (1 - 1e-6);
      break;
    }
  }
  max_angle_ = limit;
  theta_d_max_ = kb_theta_d(p_, limit, nullptr);
}

std::unique_ptr<CameraModel> KannalaBrandtCamera::clone() const {
  return std::make_unique<KannalaBrandtCamera>(*this);
}

bool KannalaBrandtCamera::project(const Eigen::Vector3d& p, Eigen::Vector2d* pixel,
                                  Jacobian23* J) const {
  auto g_fn = [this](double th, double* g, double* gp) {
    const double t2 = th * th;
    *g = 1 + t2 * (p_.k1 + t2 * (p_.k2 + t2 * (p_.k3 + t2 * p_.k4)));
    *gp = th * (2 * p_.k1 + t2 * (4 * p_.k2 + t2 * (6 * p_.k3 + t2 * 8 * p_.k4)));
  };
  Eigen::Vector2d m;
  Jacobian23 dm;
  if (!radial_project(p, 0.0, g_fn, &m, J ? &dm : nullptr)) return false;
  *pixel = Eigen::Vector2d(p_.fx * m.x() + p_.cx, p_.fy * m.y() + p_.cy);
  if (J) {
    J->row(0) = p_.fx * dm.row(0);
    J->row(1) = p_.fy * dm.row(1);
  }
  return angle_from_axis(p) <= max_angle_ + kAngleSlack && in_image(*pixel);
}

bool KannalaBrandtCamera::unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const {
  const Eigen::Vector2d m((pixel.x() - p_.cx) / p_.fx, (pixel.y() - p_.cy) / p_.fy);
  const double theta_d = m.norm();
  if (!std::isfinite(theta_d) || theta_d > theta_d_max_) return false;
  if (theta_d == 0) {
    *bearing = Eigen::Vector3d::UnitZ();
    return true;
  }
  auto f = [this](double th, double* d) { return kb_theta_d(p_, th, d); };
  const double th = solve_increasing(theta_d, 0, max_angle_, theta_d, f);
  const double s = std::sin(th) / theta_d;
  *bearing = Eigen::Vector3d(s * m.x(), s * m.y(), std::cos(th));
  return true;
}

std::vector<std::pair<std::string, double>> KannalaBrandtCamera::parameters() const {
  return {{"fx", p_.fx}, {"fy", p_.fy}, {"cx", p_.cx}, {"cy", p_.cy},
          {"k1", p_.k1}, {"k2", p_.k2}, {"k3", p_.k3}, {"k4", p_.k4}};
}

// =============================================================================================
// OCam

OCamParams fit_ocam_inverse_poly(const OCamParams& p, int width, int height, double max_fov_deg,
                                 int degree) {
  OCamParams out = p;
  const OCamRange range = ocam_range(p, width, height, max_fov_deg);
  if (range.rho_max <= 0 || range.angle_max <= 0) {
    out.inv_poly = {0.0};
    return out;
  }
  // Fit on Chebyshev-Lobatto angles (least squares then comes close to minimax), check on a
  // denser uniform grid.
  constexpr int kFit = 400, kCheck = 3000;
  const double amax = range.angle_max;
  Eigen::VectorXd fit_t(kFit), fit_rho(kFit);
  for (int i = 0; i < kFit; ++i) {
    fit_t(i) = 0.5 * (1 - std::cos(M_PI * i / (kFit - 1)));
    fit_rho(i) = ocam_rho_of_angle(p, range, fit_t(i) * amax);
  }
  std::vector<double> check_angle(kCheck), check_rho(kCheck);
  for (int i = 0; i < kCheck; ++i) {
    check_angle[i] = amax * (i + 0.5) / kCheck;
    check_rho[i] = ocam_rho_of_angle(p, range, check_angle[i]);
  }
  // A ρ error moves the pixel by at most the affine matrix's largest singular value times it.
  Eigen::Matrix2d A;
  A << p.c, p.d, p.e, 1;
  const double gain = Eigen::JacobiSVD<Eigen::Matrix2d>(A).singularValues()(0);

  constexpr int kMaxDegree = 20;
  constexpr double kTargetPx = 1e-4;
  const int lo = degree > 0 ? degree : 1, hi = degree > 0 ? degree : kMaxDegree;
  double best_err = std::numeric_limits<double>::infinity();
  for (int deg = lo; deg <= hi; ++deg) {
    // Powers of the angle scaled to [0, 1] keep the least-squares problem well conditioned.
    Eigen::MatrixXd V(kFit, deg);
    for (int i = 0; i < kFit; ++i) {
      double tp = 1;
      for (int j = 0; j < deg; ++j) V(i, j) = (tp *= fit_t(i));
    }
    const Eigen::VectorXd beta = V.colPivHouseholderQr().solve(fit_rho);
    std::vector<double> coeffs(deg + 1, 0.0);
    double scale = 1;
    for (int j = 0; j < deg; ++j) coeffs[j + 1] = beta(j) / (scale *= amax);
    double err = 0;
    for (int i = 0; i < kCheck; ++i) {
      err = std::max(err, std::abs(poly_eval(coeffs, check_angle[i]) - check_rho[i]) * gain);
    }
    if (!(err < best_err)) continue;
    best_err = err;
    out.inv_poly = coeffs;
    if (degree == 0 && err < kTargetPx) break;
  }
  return out;
}

OCamCamera::OCamCamera(int width, int height, const OCamParams& p, double max_fov_deg)
    : CameraModel(width, height), p_(p) {
  const OCamRange range = ocam_range(p_, width, height, max_fov_deg);
  rho_max_ = range.rho_max;
  max_angle_ = range.angle_max;
  if (p_.inv_poly.empty()) p_ = fit_ocam_inverse_poly(p_, width, height, max_fov_deg);
}

std::unique_ptr<CameraModel> OCamCamera::clone() const {
  return std::make_unique<OCamCamera>(*this);
}

bool OCamCamera::project(const Eigen::Vector3d& p, Eigen::Vector2d* pixel, Jacobian23* J) const {
  const std::vector<double>& c = p_.inv_poly;
  if (c.empty()) return false;
  // ρ(θ) = c0 + θ g(θ).
  auto g_fn = [&c](double th, double* g, double* gp) {
    double v = 0, dv = 0;
    for (size_t i = c.size() - 1; i >= 1; --i) {
      dv = dv * th + v;
      v = v * th + c[i];
    }
    *g = v;
    *gp = dv;
  };
  Eigen::Vector2d m;  // ρ (X, Y) / r = OCamCalib's sensor (y, x)
  Jacobian23 dm;
  if (!radial_project(p, c[0], g_fn, &m, J ? &dm : nullptr)) return false;
  *pixel = Eigen::Vector2d(p_.e * m.y() + m.x() + p_.cx, p_.c * m.y() + p_.d * m.x() + p_.cy);
  if (J) {
    J->row(0) = p_.e * dm.row(1) + dm.row(0);
    J->row(1) = p_.c * dm.row(1) + p_.d * dm.row(0);
  }
  return angle_from_axis(p) <= max_angle_ + kAngleSlack && in_image(*pixel);
}

bool OCamCamera::unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const {
  const Eigen::Vector2d s = ocam_sensor(p_, pixel);
  const double rho = s.norm();
  if (!std::isfinite(rho) || rho > rho_max_) return false;
  // OCamCalib's (x, y, f(ρ)) with x along rows: Valet's camera frame is (y, x, -f).
  *bearing = Eigen::Vector3d(s.y(), s.x(), -poly_eval(p_.poly, rho)).normalized();
  return true;
}

std::vector<std::pair<std::string, double>> OCamCamera::parameters() const {
  return {{"cx", p_.cx}, {"cy", p_.cy}, {"c", p_.c}, {"d", p_.d}, {"e", p_.e}};
}

// =============================================================================================
// Pinhole radial-tangential

PinholeRadTanCamera::PinholeRadTanCamera(int width, int height, const PinholeRadTanParams& p,
                                         double max_fov_deg)
    : CameraModel(width, height), p_(p) {
  double limit = std::min(half_fov(max_fov_deg, 120.0), deg_to_rad(89.0));
  // Beyond the radius where r (1 + k1 r² + k2 r⁴ + k3 r⁶) stops rising the image folds over.
  auto rising = [&](double r) {
    const double r2 = r * r;
    return 1 + r2 * (3 * p_.k1 + r2 * (5 * p_.k2 + r2 * 7 * p_.k3)) > 0;
  };
  const double r_max = std::tan(limit);
  constexpr int kSteps = 10000;
  for (int i = 1; i <= kSteps; ++i) {
    const double r = r_max * i / kSteps;
    if (!rising(r)) {
      limit = std::atan(bisect_last_true(r_max * (i - 1) / kSteps, r, rising) * (1 - 1e-6));
      break;
    }
  }
  max_angle_ = limit;
}

std::unique_ptr<CameraModel> PinholeRadTanCamera::clone() const {
  return std::make_unique<PinholeRadTanCamera>(*this);
}

bool PinholeRadTanCamera::project(const Eigen::Vector3d& p, Eigen::Vector2d* pixel,
                                  Jacobian23* J) const {
  if (!(p.z() > 0)) return false;
  const double iz = 1.0 / p.z();
  const Eigen::Vector2d q(p.x() * iz, p.y() * iz);
  Eigen::Matrix2d Jd;
  const Eigen::Vector2d d = radtan_distort(p_, q, J ? &Jd : nullptr);
  *pixel = Eigen::Vector2d(p_.fx * d.x() + p_.cx, p_.fy * d.y() + p_.cy);
  if (J) {
    Jacobian23 dq;
    dq << iz, 0, -q.x() * iz, 0, iz, -q.y() * iz;
    *J = Eigen::Vector2d(p_.fx, p_.fy).asDiagonal() * Jd * dq;
  }
  return angle_from_axis(p) <= max_angle_ + kAngleSlack && in_image(*pixel);
}

bool PinholeRadTanCamera::unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const {
  const Eigen::Vector2d target((pixel.x() - p_.cx) / p_.fx, (pixel.y() - p_.cy) / p_.fy);
  if (!target.allFinite()) return false;
  // Damped Newton on distort(q) = target, from the distorted point itself.
  Eigen::Vector2d q = target;
  Eigen::Matrix2d J;
  Eigen::Vector2d res = radtan_distort(p_, q, &J) - target;
  const double tol = 1e-15 * (1 + target.norm());
  for (int it = 0; it < 50 && res.norm() > tol; ++it) {
    const Eigen::Vector2d step = J.partialPivLu().solve(res);
    if (!step.allFinite()) return false;
    double lambda = 1;
    Eigen::Vector2d q_next, res_next;
    Eigen::Matrix2d J_next;
    for (int k = 0; k < 30; ++k, lambda *= 0.5) {
      q_next = q - lambda * step;
      res_next = radtan_distort(p_, q_next, &J_next) - target;
      if (res_next.norm() < res.norm()) break;
    }
    if (!(res_next.norm() < res.norm())) break;
    q = q_next;
    res = res_next;
    J = J_next;
  }
  if (!(res.norm() <= 1e-12 * (1 + target.norm()))) return false;
  if (std::atan(q.norm()) > max_angle_) return false;
  *bearing = Eigen::Vector3d(q.x(), q.y(), 1.0).normalized();
  return true;
}

std::vector<std::pair<std::string, double>> PinholeRadTanCamera::parameters() const {
  return {{"fx", p_.fx}, {"fy", p_.fy}, {"cx", p_.cx}, {"cy", p_.cy}, {"k1", p_.k1},
          {"k2", p_.k2}, {"p1", p_.p1}, {"p2", p_.p2}, {"k3", p_.k3}};
}

// =============================================================================================
// Double sphere

DoubleSphereCamera::DoubleSphereCamera(int width, int height, const DoubleSphereParams& p,
                                       double max_fov_deg)
    : CameraModel(width, height), p_(p) {
  // At the model's own limit the projection's Jacobian is singular: stay a hair inside.
  const double model_limit = ds_angle_limit(p_) - 1e-6;
  max_angle_ = max_fov_deg > 0 ? std::min(half_fov(max_fov_deg, 0), model_limit) : model_limit;
  max_angle_ = std::clamp(max_angle_, 0.0, M_PI);
}

std::unique_ptr<CameraModel> DoubleSphereCamera::clone() const {
  return std::make_unique<DoubleSphereCamera>(*this);
}

bool DoubleSphereCamera::project(const Eigen::Vector3d& p, Eigen::Vector2d* pixel,
                                 Jacobian23* J) const {
  const double xi = p_.xi, al = p_.alpha;
  const double d1 = p.norm();
  if (d1 == 0) return false;
  const double k = xi * d1 + p.z();
  const double d2 = std::sqrt(p.x() * p.x() + p.y() * p.y() + k * k);
  const double den = al * d2 + (1 - al) * k;
  if (!(den > 0)) return false;
  *pixel = Eigen::Vector2d(p_.fx * p.x() / den + p_.cx, p_.fy * p.y() / den + p_.cy);
  if (J) {
    const Eigen::Vector3d dk = xi * p / d1 + Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d dd2 = (Eigen::Vector3d(p.x(), p.y(), 0) + k * dk) / d2;
    const Eigen::Vector3d dden = al * dd2 + (1 - al) * dk;
    const double iden = 1.0 / den;
    J->row(0) = -p_.fx * p.x() * iden * iden * dden.transpose();
    J->row(1) = -p_.fy * p.y() * iden * iden * dden.transpose();
    (*J)(0, 0) += p_.fx * iden;
    (*J)(1, 1) += p_.fy * iden;
  }
  return angle_from_axis(p) <= max_angle_ + kAngleSlack && in_image(*pixel);
}

bool DoubleSphereCamera::unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const {
  const double xi = p_.xi, al = p_.alpha;
  const double mx = (pixel.x() - p_.cx) / p_.fx, my = (pixel.y() - p_.cy) / p_.fy;
  const double r2 = mx * mx + my * my;
  if (!std::isfinite(r2)) return false;
  const double inner = 1 - (2 * al - 1) * r2;
  if (inner < 0) return false;
  const double mz = (1 - al * al * r2) / (al * std::sqrt(inner) + 1 - al);
  const double disc = mz * mz + (1 - xi * xi) * r2;
  if (disc < 0) return false;
  const double f = (mz * xi + std::sqrt(disc)) / (mz * mz + r2);
  const Eigen::Vector3d b = Eigen::Vector3d(f * mx, f * my, f * mz - xi).normalized();
  if (angle_from_axis(b) > max_angle_) return false;
  *bearing = b;
  return true;
}

std::vector<std::pair<std::string, double>> DoubleSphereCamera::parameters() const {
  return {{"fx", p_.fx}, {"fy", p_.fy}, {"cx", p_.cx},
          {"cy", p_.cy}, {"xi", p_.xi}, {"alpha", p_.alpha}};
}

}  // namespace valet::camera
