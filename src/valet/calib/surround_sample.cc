// Import of the surround-view-system-introduction sample (see calibration.md for the chain of
// frames and the assumptions). The homographies were fitted to four clicked points each, so they
// are only nearly rigid: we fit the rigid pose that best reproduces each homography's bird's-eye
// view over the cloth and keep the homography beside it.
#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <spdlog/spdlog.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <utility>

#include "valet/calib/import.h"
#include "valet/calib/internal.h"
#include "valet/common/error.h"

namespace valet::calib {
namespace {

struct SampleFile {
  std::string path;
  camera::KannalaBrandtParams kb;
  int width = 0, height = 0;
  Eigen::Matrix3d K_undist;  // K' of the undistorted view
  Eigen::Matrix3d H;         // undistorted pixel -> this camera's bird's-eye pixel
};

// Reads one matrix node, checking its shape and that every entry is finite.
Eigen::MatrixXd read_matrix(const cv::FileStorage& fs, const std::string& file,
                            const std::string& field, int rows, int cols) {
  const cv::FileNode node = fs[field];
  if (node.empty() || node.isNone()) throw InputError(file + ": " + field + ": missing");
  cv::Mat m;
  try {
    node >> m;
  } catch (const cv::Exception&) {
    throw InputError(file + ": " + field + ": not a valid matrix");
  }
  if (m.empty()) throw InputError(file + ": " + field + ": not a valid matrix");
  if (m.total() != static_cast<std::size_t>(rows * cols)) {
    throw InputError(file + ": " + field + ": expected " + std::to_string(rows) + "x" +
                     std::to_string(cols) + " values, got " + std::to_string(m.rows) + "x" +
                     std::to_string(m.cols));
  }
  m = m.reshape(1, rows);
  m.convertTo(m, CV_64F);
  Eigen::MatrixXd out(rows, cols);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      out(r, c) = m.at<double>(r, c);
      if (!std::isfinite(out(r, c))) throw InputError(file + ": " + field + ": not finite");
    }
  }
  return out;
}

SampleFile read_sample_file(const std::filesystem::path& path) {
  const std::string file = path.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw InputError(file + ": no such file");
  cv::FileStorage fs;
  try {
    if (!fs.open(file, cv::FileStorage::READ)) throw InputError(file + ": cannot be read");
  } catch (const cv::Exception&) {
    throw InputError(file + ": not a valid OpenCV FileStorage file");
  }
  SampleFile s;
  s.path = file;
  const Eigen::MatrixXd K = read_matrix(fs, file, "camera_matrix", 3, 3);
  const Eigen::MatrixXd D = read_matrix(fs, file, "dist_coeffs", 4, 1);
  const Eigen::MatrixXd res = read_matrix(fs, file, "resolution", 2, 1);
  const Eigen::MatrixXd P = read_matrix(fs, file, "project_matrix", 3, 3);
  const Eigen::MatrixXd scale = read_matrix(fs, file, "scale_xy", 2, 1);
  const Eigen::MatrixXd shift = read_matrix(fs, file, "shift_xy", 2, 1);
  if (!(K(0, 0) > 0) || !(K(1, 1) > 0)) {
    throw InputError(file + ": camera_matrix: focal lengths must be positive");
  }
  if (std::abs(K(0, 1)) > 1e-9 || std::abs(K(2, 2) - 1) > 1e-9) {
    throw InputError(file + ": camera_matrix: expected [fx 0 cx; 0 fy cy; 0 0 1]");
  }
  s.width = static_cast<int>(std::lround(res(0)));
  s.height = static_cast<int>(std::lround(res(1)));
  if (s.width <= 0 || s.height <= 0 || s.width > 16384 || s.height > 16384) {
    throw InputError(file + ": resolution: must be two positive sizes (width, height)");
  }
  if (!(scale(0) > 0) || !(scale(1) > 0)) {
    throw InputError(file + ": scale_xy: must be positive");
  }
  s.kb = {K(0, 0), K(1, 1), K(0, 2), K(1, 2), D(0), D(1), D(2), D(3)};
  s.K_undist << K(0, 0) * scale(0), 0, K(0, 2) + shift(0), 0, K(1, 1) * scale(1),
      K(1, 2) + shift(1), 0, 0, 1;
  s.H = P;
  if (std::abs(s.H.determinant()) < 1e-12) throw InputError(file + ": project_matrix: singular");
  return s;
}

// Reference bird's-eye pixel -> pixel of the camera's own bird's-eye image (undoing the placement
// the sample's project applies: back rotated 180°, left transposed + flipped vertically, right
// transposed + flipped horizontally). Pixel centres are integers, as in cv::warpPerspective.
Eigen::Matrix3d reference_to_camera_bev(const std::string& name, const SurroundSampleLayout& l) {
  Eigen::Matrix3d P;
  const double w = l.bev_width, h = l.bev_height;
  if (name == "front") {
    P.setIdentity();
  } else if (name == "rear") {  // 1200x550 rotated 180°, placed at rows 1050..1599
    P << -1, 0, w - 1, 0, -1, h - 1, 0, 0, 1;
  } else if (name == "left") {  // 1600x500: ref (U, V) = (row, 1599 - col)
    P << 0, -1, h - 1, 1, 0, 0, 0, 0, 1;
  } else {  // right, 1600x500: ref (U, V) = (1199 - row, col)
    P << 0, 1, 0, -1, 0, w - 1, 0, 0, 1;
  }
  return P;
}

// Ground points (reference pixels) of the cloth that this camera's part of the image covers.
std::vector<Eigen::Vector2d> cloth_points(const std::string& name, const SurroundSampleLayout& l,
                                          double step) {
  double u0 = l.cloth_left, u1 = l.cloth_right, v0 = l.cloth_top, v1 = l.cloth_bottom;
  if (name == "front") v1 = std::min(v1, l.car_top);
  if (name == "rear") v0 = std::max(v0, l.car_bottom);
  if (name == "left") u1 = std::min(u1, l.car_left);
  if (name == "right") u0 = std::max(u0, l.car_right);
  std::vector<Eigen::Vector2d> out;
  for (double v = v0; v <= v1 - 1; v += step) {
    for (double u = u0; u <= u1 - 1; u += step) {
      // The car's own footprint is not cloth (and the cameras cannot see under it).
      if (u > l.car_left - 10 && u < l.car_right + 10 && v > l.car_top - 10 &&
          v < l.car_bottom + 10) {
        continue;
      }
      out.emplace_back(u, v);
    }
  }
  return out;
}

// Displacement, in reference pixels, between where the rigid camera and the homography put the
// same image content: ground point g is seen by the rigid camera along R g + t; the homography
// maps that ray back to the ground at bev_from_camera (R g + t).
struct RigidVsHomography {
  RigidVsHomography(const Eigen::Vector2d& ground, const Eigen::Vector2d& bev,
                    const Eigen::Matrix3d& bev_from_camera)
      : g(ground), q(bev), A(bev_from_camera) {}
  template <typename T>
  bool operator()(const T* aa, const T* t, T* r) const {
    const T p[3] = {T(g.x()), T(g.y()), T(0)};
    T pc[3];
    ceres::AngleAxisRotatePoint(aa, p, pc);
    for (int i = 0; i < 3; ++i) pc[i] += t[i];
    T h[3];
    for (int i = 0; i < 3; ++i) h[i] = A(i, 0) * pc[0] + A(i, 1) * pc[1] + A(i, 2) * pc[2];
    r[0] = h[0] / h[2] - q.x();
    r[1] = h[1] / h[2] - q.y();
    return true;
  }
  Eigen::Vector2d g, q;
  Eigen::Matrix3d A;
};

}  // namespace

Eigen::Matrix3d SurroundSampleLayout::vehicle_to_bev() const {
  // x forward = up the image, y left = left in the image; the origin under the rear axle.
  const double u0 = 0.5 * (car_left + car_right);
  const double v0 = car_bottom - rear_overhang * px_per_m;
  Eigen::Matrix3d M;
  M << 0, -px_per_m, u0, -px_per_m, 0, v0, 0, 0, 1;
  return M;
}

camera::Rig import_surround_sample(const std::filesystem::path& dir, ImportReport* report,
                                   const SurroundSampleLayout& layout) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) {
    throw InputError(dir.string() + ": no such directory");
  }
  camera::Rig rig;
  rig.name = "surround-sample";
  rig.description =
      "Imported from the surround-view-system-introduction sample (4 x 960x640 fisheye). "
      "Vehicle geometry and the rear-axle origin are assumed: car rectangle 2 m x 5 m from the "
      "bird's-eye layout, rear axle 1.0 m ahead of its rear edge, wheelbase 2.9 m. Extrinsics are "
      "rigid poses fitted to the sample's bird's-eye homographies over the cloth; the original "
      "homographies are kept as ground_homography.";
  const double length = (layout.car_bottom - layout.car_top) / layout.px_per_m;
  rig.vehicle.length = length;
  rig.vehicle.width = (layout.car_right - layout.car_left) / layout.px_per_m;
  rig.vehicle.wheelbase = layout.wheelbase;
  rig.vehicle.rear_overhang = layout.rear_overhang;
  rig.vehicle.front_overhang = length - layout.wheelbase - layout.rear_overhang;
  rig.vehicle.track = layout.track;
  rig.vehicle.max_steer = layout.max_steer_deg * M_PI / 180.0;
  if (report) {
    report->notes.push_back(
        "vehicle frame assumed: origin 1.0 m ahead of the car rectangle's rear edge on its centre "
        "line; car 5.0 m x 2.0 m, wheelbase 2.9 m (not given by the sample)");
  }

  const Eigen::Matrix3d M = layout.vehicle_to_bev();
  const Eigen::Matrix3d M_inv = M.inverse();
  const std::pair<const char*, const char*> files[] = {{"front", "front.yaml"},
                                                       {"rear", "back.yaml"},
                                                       {"left", "left.yaml"},
                                                       {"right", "right.yaml"}};
  for (const auto& [name, file] : files) {
    const SampleFile s = read_sample_file(dir / file);
    const double max_fov = kb_max_fov_deg(s.kb, s.width, s.height);
    auto model = std::make_shared<camera::KannalaBrandtCamera>(s.width, s.height, s.kb, max_fov);

    // Ground (x, y, 1) in metres -> normalized undistorted camera coordinates, up to scale.
    const Eigen::Matrix3d P = reference_to_camera_bev(name, layout);
    Eigen::Matrix3d G = s.K_undist.inverse() * s.H.inverse() * P * M;

    const std::vector<Eigen::Vector2d> bev = cloth_points(name, layout, 5.0);
    std::vector<Eigen::Vector2d> ground;
    for (const auto& q : bev) ground.push_back((M_inv * q.homogeneous()).hnormalized());
    // Sign so that the cloth lies in front of the camera, scale so the columns are ~unit.
    Eigen::Vector2d mid = Eigen::Vector2d::Zero();
    for (const auto& g : ground) mid += g / static_cast<double>(ground.size());
    const double sign = (G * mid.homogeneous()).z() > 0 ? 1.0 : -1.0;
    G *= sign / std::sqrt(G.col(0).norm() * G.col(1).norm());

    // Initial pose from G ∝ [r1 r2 t], made a rotation by SVD.
    Eigen::Matrix3d R0;
    R0.col(0) = G.col(0);
    R0.col(1) = G.col(1);
    R0.col(2) = G.col(0).cross(G.col(1));
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(R0, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
    if (R.determinant() < 0) R = -R;
    Eigen::Vector3d t = G.col(2);

    // Refine: the rigid camera's bird's-eye view against the homography's, in reference pixels.
    const Eigen::Matrix3d bev_from_camera = M * G.inverse();
    double aa[3], tt[3] = {t.x(), t.y(), t.z()};
    ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(std::as_const(R).data()), aa);
    ceres::Problem problem;
    for (std::size_t i = 0; i < ground.size(); ++i) {
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<RigidVsHomography, 2, 3, 3>(
                                   new RigidVsHomography(ground[i], bev[i], bev_from_camera)),
                               nullptr, aa, tt);
    }
    ceres::Solver::Options opts;
    opts.linear_solver_type = ceres::DENSE_QR;
    opts.max_num_iterations = 200;
    opts.function_tolerance = 1e-12;
    opts.parameter_tolerance = 1e-12;
    ceres::Solver::Summary summary;
    ceres::Solve(opts, &problem, &summary);
    ceres::AngleAxisToRotationMatrix(aa, ceres::ColumnMajorAdapter3x3(R.data()));
    t = Eigen::Vector3d(tt[0], tt[1], tt[2]);

    std::vector<double> err;
    for (std::size_t i = 0; i < ground.size(); ++i) {
      double r[2];
      RigidVsHomography(ground[i], bev[i], bev_from_camera)(aa, tt, r);
      err.push_back(std::hypot(r[0], r[1]));
    }
    std::sort(err.begin(), err.end());

    // A homography no camera above the ground can explain must not become a silently wrong rig.
    const geometry::SE3 T_vehicle_camera = geometry::SE3(R, t).inverse();
    if (!(T_vehicle_camera.translation().z() > 0.05) || !(err[err.size() / 2] < 25.0)) {
      throw InputError(s.path +
                       ": project_matrix: not the bird's-eye homography of a camera above "
                       "the ground (rigid fit: height " +
                       format_px(T_vehicle_camera.translation().z()) + " m, median error " +
                       format_px(err[err.size() / 2]) + " px)");
    }

    camera::RigCamera cam;
    cam.name = name;
    cam.model = model;
    cam.T_vehicle_camera = T_vehicle_camera;
    // Store G scaled to best agree with the rigid [r1 r2 t], so it reads as metres.
    Eigen::Matrix3d A;
    A << R.col(0), R.col(1), t;
    cam.ground_homography = G * ((G.array() * A.array()).sum() / G.squaredNorm());
    cam.ground_homography_note =
        "vehicle ground (x, y, 1) in m -> camera-frame point (up to a positive scale) as the "
        "sample's bird's-eye homography sees it; project it with the camera model. Fitted by the "
        "sample to 4 clicked points; the rigid extrinsics reproduce it over the cloth to " +
        format_px(err[err.size() / 2]) + " px median, " + format_px(err.back()) +
        " px max (1 cm/px).";
    rig.cameras.push_back(std::move(cam));

    spdlog::debug(
        "surround-sample {}: {} cloth points, rigid vs homography median {:.2f} px, "
        "max {:.2f} px ({} iterations)",
        name, err.size(), err[err.size() / 2], err.back(), summary.iterations.size());
    if (report) {
      CameraImportReport r;
      r.name = name;
      r.source = s.path;
      r.ground_points = static_cast<int>(err.size());
      r.ground_median_px = err[err.size() / 2];
      r.ground_max_px = err.back();
      report->cameras.push_back(r);
    }
  }
  return rig;
}

}  // namespace valet::calib
