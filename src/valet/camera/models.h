#pragma once
// The concrete camera models.
#include <vector>

#include "valet/camera/camera_model.h"

namespace valet::camera {

// Kannala-Brandt, identical to OpenCV's fisheye model (cv::fisheye): with theta the angle from
// the axis, theta_d = theta (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸); u = fx θd x/r + cx, v likewise,
// with x/r, y/r the direction of (x, y) (so points with z <= 0 project as well, beyond 180°).
// max_angle() is max_fov_deg / 2 (default 180°), further bounded by where θd(θ) stops rising.
struct KannalaBrandtParams {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  double k1 = 0, k2 = 0, k3 = 0, k4 = 0;
};

class KannalaBrandtCamera final : public CameraModel {
 public:
  // max_fov_deg: the full field of view the lens covers (the polynomial is only trusted up to it).
  KannalaBrandtCamera(int width, int height, const KannalaBrandtParams& p, double max_fov_deg);
  std::string model_name() const override { return "kannala_brandt"; }
  std::unique_ptr<CameraModel> clone() const override;
  bool project(const Eigen::Vector3d& p, Eigen::Vector2d* pixel,
               Jacobian23* J = nullptr) const override;
  bool unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const override;
  std::vector<std::pair<std::string, double>> parameters() const override;
  const KannalaBrandtParams& params() const { return p_; }

 private:
  KannalaBrandtParams p_;
  double theta_d_max_ = 0;  // θd at max_angle(): unproject rejects beyond it
};

// Scaramuzza's OCamCalib model (the one CubemapSLAM uses). Image coordinates here are (u, v) =
// (column, row) like everywhere in Valet; OCamCalib itself works in (row, column).
//
// Sensor coordinates (x, y) are OCamCalib's: x along image rows (down), y along columns (right),
// related to the pixel by the affine matrix A = [[c, d], [e, 1]] applied to (x, y) in that
// (row, column) order:
//   v - cy = c x + d y,   u - cx = e x + y        (v = row, u = column)
// Back-projection (unproject, uses `poly`): ρ = |(x, y)|, OCamCalib's 3-D point is (x, y, f(ρ))
// with f(ρ) = poly[0] + poly[1] ρ + poly[2] ρ² + ..., where f < 0 for points in front of the lens
// (its z axis points away from the scene). In Valet's camera frame (x right, y down, z forward)
// the bearing is normalize(y, x, -f(ρ)).
// Projection (project, uses `inv_poly`, for speed): with θ the angle from the optical axis (+z,
// as everywhere in Valet, NOT OCamCalib's elevation angle atan(z/ρ) = θ - π/2), the sensor radius
// is ρ(θ) = inv_poly[0] + inv_poly[1] θ + inv_poly[2] θ² + ...; fit_ocam_inverse_poly() makes
// it from `poly` (inv_poly[0] = 0). An empty inv_poly is fitted by the constructor.
//
// Importing OCamCalib's calib_results.txt (each polynomial line starts with its length):
//   poly   = the "DIRECT mapping" (ss) coefficients after the length, as written (a0 < 0);
//   inv_poly: do NOT copy the file's invpol (its angle is OCamCalib's, and it is often fitted
//            loosely); call fit_ocam_inverse_poly() or leave it empty;
//   cx = yc (the file's second centre value, the COLUMN), cy = xc (the first, the ROW);
//   c, d, e = the file's affine values, unchanged (they apply to (row, column) as above);
//   width, height = the file's "height width" line swapped.
// Newer toolbox versions write the centre "starting from 0 (C convention)", which is Valet's too;
// older files without that note hold MATLAB's 1-based centre: subtract 1 from xc and yc.
// max_angle() is max_fov_deg / 2 (default 180°), further bounded by the range where the angle
// rises with ρ (ρ f'(ρ) - f(ρ) > 0) and by 1.5x the image's largest corner radius.
struct OCamParams {
  std::vector<double> poly;      // a0, a1, a2, ... (a0 < 0, a1 is normally 0)
  std::vector<double> inv_poly;  // ρ as a polynomial of θ (angle from the axis), lowest first
  double c = 1, d = 0, e = 0;    // affine matrix [[c, d], [e, 1]] on (row, column)
  double cx = 0, cy = 0;         // centre: cx column, cy row (OCamCalib's yc and xc)
};

// Fits inv_poly (θ → ρ, no constant term) to the inverse of p.poly by least squares over the
// model's valid range for an image of that size and field of view (as OCamCamera bounds it).
// degree 0 picks the smallest degree up to 20 whose worst error over the range is below 1e-4
// px (or the most accurate one if none is). Returns p with inv_poly replaced.
OCamParams fit_ocam_inverse_poly(const OCamParams& p, int width, int height, double max_fov_deg,
                                 int degree = 0);

class OCamCamera final : public CameraModel {
 public:
  OCamCamera(int width, int height, const OCamParams& p, double max_fov_deg);
  std::string model_name() const override { return "ocam"; }
  std::unique_ptr<CameraModel> clone() const override;
  bool project(const Eigen::Vector3d& p, Eigen::Vector2d* pixel,
               Jacobian23* J = nullptr) const override;
  bool unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const override;
  // Scalars only (cx, cy, c, d, e); the polynomials are in params().
  std::vector<std::pair<std::string, double>> parameters() const override;
  const OCamParams& params() const { return p_; }

 private:
  OCamParams p_;
  double rho_max_ = 0;  // sensor radius at max_angle(): unproject rejects beyond it
};

// Pinhole with radial-tangential (Brown-Conrady, OpenCV's k1 k2 p1 p2 k3) distortion, as
// cv::projectPoints. Only points with z > 0 are defined; max_angle() is max_fov_deg / 2 (default
// 120°, at most 89°), further bounded by where the radial distortion stops rising.
struct PinholeRadTanParams {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;
};

class PinholeRadTanCamera final : public CameraModel {
 public:
  PinholeRadTanCamera(int width, int height, const PinholeRadTanParams& p, double max_fov_deg);
  std::string model_name() const override { return "pinhole_radtan"; }
  std::unique_ptr<CameraModel> clone() const override;
  bool project(const Eigen::Vector3d& p, Eigen::Vector2d* pixel,
               Jacobian23* J = nullptr) const override;
  bool unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const override;
  std::vector<std::pair<std::string, double>> parameters() const override;
  const PinholeRadTanParams& params() const { return p_; }

 private:
  PinholeRadTanParams p_;
};

// Double sphere (Usenko et al. 2018): parameters xi, alpha; works beyond 180°. max_angle() is
// max_fov_deg / 2, bounded by (and by default equal to) what xi and alpha allow.
struct DoubleSphereParams {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  double xi = 0, alpha = 0.5;
};

class DoubleSphereCamera final : public CameraModel {
 public:
  DoubleSphereCamera(int width, int height, const DoubleSphereParams& p, double max_fov_deg);
  std::string model_name() const override { return "double_sphere"; }
  std::unique_ptr<CameraModel> clone() const override;
  bool project(const Eigen::Vector3d& p, Eigen::Vector2d* pixel,
               Jacobian23* J = nullptr) const override;
  bool unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const override;
  std::vector<std::pair<std::string, double>> parameters() const override;
  const DoubleSphereParams& params() const { return p_; }

 private:
  DoubleSphereParams p_;
};

}  // namespace valet::camera
