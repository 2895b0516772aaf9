// The AVM on the real surround-view sample (../shared/data/surround-view-sample) against the
// reference pipeline its README describes: cv::fisheye undistortion to K', the per-camera
// project_matrix homography into a 1200 x 1600 bird's-eye view at 1 cm/px, and the flips that
// place each camera. The test rebuilds that pipeline point by point, builds a rig from the same
// files (rigid poses fitted to the homographies, and the homographies kept), and measures where
// our AVM table puts the cloth compared with where the reference puts it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "valet/camera/models.h"
#include "valet/camera/rig.h"
#include "valet/surround/lut.h"
#include "valet/surround/views.h"

namespace valet::surround {
namespace {

namespace fs = std::filesystem;

const fs::path kSample = fs::path(VALET_SHARED_DIR) / "data" / "surround-view-sample";
constexpr double kPpm = 100.0;
// Our vehicle frame for the sample: the car rectangle (x 500..700, y 550..1050 px of the
// reference) is a 5 m x 2 m car whose rear axle is 1.1 m ahead of its rear edge, so the
// rectangle's centre (reference pixel (600, 800)) is at x = 1.4 m.
constexpr double kCentreX = 1.4;

struct SampleCamera {
  std::string name, file;
  cv::Matx33d K, Knew, P;
  cv::Vec4d D;
  int width = 0, height = 0;
  Eigen::Matrix3d F;  // full bird's-eye pixel → this camera's warp-image pixel
  cv::Rect region;    // where this camera lands in the full bird's-eye view
};

std::vector<SampleCamera> load_sample() {
  struct Def {
    const char* name;
    const char* file;
    Eigen::Matrix3d F;
    cv::Rect region;
  };
  Eigen::Matrix3d I = Eigen::Matrix3d::Identity(), back, left, right;
  back << -1, 0, 1199, 0, -1, 1599, 0, 0, 1;  // rotated 180°, placed at the bottom
  left << 0, -1, 1599, 1, 0, 0, 0, 0, 1;      // transposed, flipped vertically
  right << 0, 1, 0, -1, 0, 1199, 0, 0, 1;     // transposed, flipped horizontally
  const Def defs[] = {{"front", "front.yaml", I, {0, 0, 1200, 550}},
                      {"rear", "back.yaml", back, {0, 1050, 1200, 550}},
                      {"left", "left.yaml", left, {0, 0, 500, 1600}},
                      {"right", "right.yaml", right, {700, 0, 500, 1600}}};
  std::vector<SampleCamera> out;
  for (const Def& d : defs) {
    cv::FileStorage fsr((kSample / d.file).string(), cv::FileStorage::READ);
    if (!fsr.isOpened()) return {};
    SampleCamera c;
    c.name = d.name;
    c.file = d.file;
    cv::Mat K, D, P, res, scale, shift;
    fsr["camera_matrix"] >> K;
    fsr["dist_coeffs"] >> D;
    fsr["project_matrix"] >> P;
    fsr["resolution"] >> res;
    fsr["scale_xy"] >> scale;
    fsr["shift_xy"] >> shift;
    c.K = cv::Matx33d(K);
    c.P = cv::Matx33d(P);
    for (int i = 0; i < 4; ++i) c.D[i] = D.at<double>(i);
    c.width = res.at<int>(0);
    c.height = res.at<int>(1);
    c.Knew = c.K;
    c.Knew(0, 0) *= scale.at<float>(0);
    c.Knew(1, 1) *= scale.at<float>(1);
    c.Knew(0, 2) += shift.at<float>(0);
    c.Knew(1, 2) += shift.at<float>(1);
    c.F = d.F;
    c.region = d.region;
    out.push_back(c);
  }
  return out;
}

Eigen::Matrix3d to_eigen(const cv::Matx33d& m) {
  Eigen::Matrix3d e;
  for (int i = 0; i < 9; ++i) e(i / 3, i % 3) = m(i / 3, i % 3);
  return e;
}

// Vehicle ground (x, y, 1) → full bird's-eye pixel (u, v, 1); identical to AvmGeometry::to_pixel
// for the 12 m x 16 m, 100 px/m geometry centred on (kCentreX, 0).
Eigen::Matrix3d ground_to_birdview() {
  Eigen::Matrix3d B;
  B << 0, -kPpm, 600, -kPpm, 0, 800 + kPpm * kCentreX, 0, 0, 1;
  return B;
}

// The reference pipeline, pixel by pixel: full bird's-eye pixel → fisheye pixel.
Eigen::Vector2d reference_fisheye(const SampleCamera& c, const Eigen::Vector2d& b) {
  const Eigen::Vector3d w = c.F * Eigen::Vector3d(b.x(), b.y(), 1.0);
  const Eigen::Vector3d u = to_eigen(c.P).inverse() * w;
  const Eigen::Vector3d n = to_eigen(c.Knew).inverse() * (u / u.z());
  std::vector<cv::Point2d> in{{n.x() / n.z(), n.y() / n.z()}}, out;
  cv::fisheye::distortPoints(in, out, c.K, c.D);
  return {out[0].x, out[0].y};
}

// The homography in the rig's convention: vehicle ground (x, y, 1) → normalized image coords.
Eigen::Matrix3d ground_homography(const SampleCamera& c) {
  return to_eigen(c.Knew).inverse() * to_eigen(c.P).inverse() * c.F * ground_to_birdview();
}

std::vector<Eigen::Vector2d> cloth_points(const SampleCamera& c, int step) {
  // The 6 m x 10 m cloth, without the car rectangle, within this camera's part of the view.
  std::vector<Eigen::Vector2d> pts;
  for (int v = 300; v <= 1300; v += step) {
    for (int u = 300; u <= 900; u += step) {
      if (u >= 500 && u < 700 && v >= 550 && v < 1050) continue;
      if (!c.region.contains(cv::Point(u, v))) continue;
      pts.push_back({double(u), double(v)});
    }
  }
  return pts;
}

// d(fisheye pixel) / d(bird's-eye pixel) of the reference, for turning fisheye offsets into
// bird's-eye pixel offsets.
Eigen::Matrix2d reference_jacobian(const SampleCamera& c, const Eigen::Vector2d& b) {
  Eigen::Matrix2d J;
  const double h = 0.5;
  for (int k = 0; k < 2; ++k) {
    Eigen::Vector2d d = Eigen::Vector2d::Zero();
    d[k] = h;
    J.col(k) = (reference_fisheye(c, b + d) - reference_fisheye(c, b - d)) / (2 * h);
  }
  return J;
}

struct Residuals {
  std::vector<Eigen::Vector2d> b;   // bird's-eye pixels
  std::vector<Eigen::Vector3d> g;   // their ground points (vehicle frame)
  std::vector<Eigen::Vector2d> f;   // reference fisheye pixels
  std::vector<Eigen::Matrix2d> Jinv;
};

Residuals residual_points(const SampleCamera& c, int step) {
  Residuals r;
  const Eigen::Matrix3d Binv = ground_to_birdview().inverse();
  for (const auto& b : cloth_points(c, step)) {
    const Eigen::Vector3d g = Binv * Eigen::Vector3d(b.x(), b.y(), 1.0);
    r.b.push_back(b);
    r.g.push_back({g.x() / g.z(), g.y() / g.z(), 0.0});
    r.f.push_back(reference_fisheye(c, b));
    r.Jinv.push_back(reference_jacobian(c, b).inverse());
  }
  return r;
}

// Bird's-eye pixel offsets between the reference and a camera pose, one per point.
std::vector<Eigen::Vector2d> pose_errors(const camera::CameraModel& m, const geometry::SE3& T_vc,
                                         const Residuals& r) {
  const geometry::SE3 T_cv = T_vc.inverse();
  std::vector<Eigen::Vector2d> e(r.g.size());
  for (std::size_t i = 0; i < r.g.size(); ++i) {
    Eigen::Vector2d px;
    m.project(T_cv * r.g[i], &px);
    e[i] = r.Jinv[i] * (px - r.f[i]);
  }
  return e;
}

// The rigid pose closest to the homography: decomposition, then Levenberg-Marquardt on the
// bird's-eye pixel error over the cloth.
geometry::SE3 fit_pose(const camera::CameraModel& m, const Eigen::Matrix3d& H, const Residuals& r) {
  // H ∝ [r1 r2 t] of T_camera_vehicle; the sign puts the cloth in front of the camera.
  Eigen::Matrix3d G = H / (0.5 * (H.col(0).norm() + H.col(1).norm()));
  const Eigen::Vector3d probe = G * Eigen::Vector3d(r.g[r.g.size() / 2].x(), r.g[r.g.size() / 2].y(), 1);
  if (probe.z() < 0) G = -G;
  Eigen::Matrix3d R0;
  R0 << G.col(0), G.col(1), G.col(0).cross(G.col(1));
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(R0, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
  if (R.determinant() < 0) R = -R;
  geometry::SE3 T_vc = geometry::SE3(R, G.col(2)).inverse();

  auto cost = [&](const geometry::SE3& T) {
    double s = 0;
    for (const auto& e : pose_errors(m, T, r)) s += e.squaredNorm();
    return s;
  };
  double lambda = 1e-3, c0 = cost(T_vc);
  for (int it = 0; it < 60; ++it) {
    const auto e0 = pose_errors(m, T_vc, r);
    Eigen::MatrixXd J(2 * e0.size(), 6);
    Eigen::VectorXd res(2 * e0.size());
    for (std::size_t i = 0; i < e0.size(); ++i) res.segment<2>(Eigen::Index(2 * i)) = e0[i];
    for (int k = 0; k < 6; ++k) {
      Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
      d[k] = 1e-6;
      const auto e1 = pose_errors(m, geometry::SE3::exp(d) * T_vc, r);
      for (std::size_t i = 0; i < e0.size(); ++i) {
        J.block<2, 1>(Eigen::Index(2 * i), k) = (e1[i] - e0[i]) / 1e-6;
      }
    }
    const Eigen::MatrixXd A = J.transpose() * J;
    const Eigen::VectorXd g = J.transpose() * res;
    bool improved = false;
    for (int tries = 0; tries < 10 && !improved; ++tries) {
      Eigen::MatrixXd Al = A;
      Al.diagonal() *= 1.0 + lambda;
      const Eigen::Matrix<double, 6, 1> step = Al.ldlt().solve(-g);
      const geometry::SE3 T1 = geometry::SE3::exp(step) * T_vc;
      const double c1 = cost(T1);
      if (c1 < c0) {
        improved = true;
        T_vc = T1;
        lambda = std::max(lambda * 0.3, 1e-9);
        if (c0 - c1 < 1e-10 * c0) it = 1000;
        c0 = c1;
      } else {
        lambda *= 10;
      }
    }
    if (!improved) break;
  }
  return T_vc;
}

struct Stats {
  double median = 0, max = 0;
  std::size_t n = 0;
};

Stats stats(std::vector<double> v) {
  Stats s;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  s.n = v.size();
  s.median = v[v.size() / 2];
  s.max = v.back();
  return s;
}

class SurroundSample : public ::testing::Test {
 protected:
  void SetUp() override {
    cams_ = load_sample();
    if (cams_.size() != 4) GTEST_SKIP() << "surround-view sample not found at " << kSample;
    rig_.name = "surround-sample-test";
    rig_.vehicle.length = 5.0;
    rig_.vehicle.width = 2.0;
    rig_.vehicle.wheelbase = 2.8;
    rig_.vehicle.front_overhang = 1.1;
    rig_.vehicle.rear_overhang = 1.1;
    rig_.vehicle.track = 1.7;
    rig_.vehicle.max_steer = 0.6;
    for (const SampleCamera& c : cams_) {
      camera::KannalaBrandtParams p;
      p.fx = c.K(0, 0);
      p.fy = c.K(1, 1);
      p.cx = c.K(0, 2);
      p.cy = c.K(1, 2);
      p.k1 = c.D[0];
      p.k2 = c.D[1];
      p.k3 = c.D[2];
      p.k4 = c.D[3];
      camera::RigCamera rc;
      rc.name = c.name;
      rc.model = std::make_shared<camera::KannalaBrandtCamera>(c.width, c.height, p, 190.0);
      rc.ground_homography = ground_homography(c);
      residuals_.push_back(residual_points(c, 10));
      rc.T_vehicle_camera = fit_pose(*rc.model, *rc.ground_homography, residuals_.back());
      rig_.cameras.push_back(rc);
    }
    geometry_.extent_width = 12.0;
    geometry_.extent_height = 16.0;
    geometry_.ppm = kPpm;
    geometry_.center = {kCentreX, 0.0};
  }

  // Bird's-eye pixel error of the table against the reference, over the cloth, all cameras:
  // for each cloth pixel, the table's source position for the camera the reference uses there,
  // turned into bird's-eye pixels through the reference's local Jacobian.
  Stats table_error(const Lut& lut) const {
    std::vector<double> errs;
    for (std::size_t k = 0; k < cams_.size(); ++k) {
      int src = -1;
      for (std::size_t s = 0; s < lut.header().sources.size(); ++s) {
        if (lut.header().sources[s].name == cams_[k].name) src = int(s);
      }
      const Residuals& r = residuals_[k];
      for (std::size_t i = 0; i < r.b.size(); ++i) {
        const std::uint32_t t = std::uint32_t(r.b[i].y()) * std::uint32_t(lut.width()) +
                                std::uint32_t(r.b[i].x());
        // Entries are sorted by target: binary search for this pixel and camera.
        std::size_t lo = 0, hi = lut.size();
        while (lo < hi) {
          const std::size_t mid = (lo + hi) / 2;
          if (lut.target(mid) < t) {
            lo = mid + 1;
          } else {
            hi = mid;
          }
        }
        for (std::size_t e = lo; e < lut.size() && lut.target(e) == t; ++e) {
          if (lut.camera(e) != src) continue;
          const Eigen::Vector2d s(lut.source_x(e), lut.source_y(e));
          errs.push_back((r.Jinv[i] * (s - r.f[i])).norm());
        }
      }
    }
    return stats(errs);
  }

  std::vector<SampleCamera> cams_;
  std::vector<Residuals> residuals_;
  camera::Rig rig_;
  AvmGeometry geometry_;
};

TEST_F(SurroundSample, RigidPoseAndHomographyAgainstReference) {
  // Rigid pose: the fitted poses alone, per camera and overall.
  std::vector<double> all;
  for (std::size_t k = 0; k < cams_.size(); ++k) {
    std::vector<double> e;
    for (const auto& v : pose_errors(*rig_.cameras[k].model, rig_.cameras[k].T_vehicle_camera,
                                     residuals_[k])) {
      e.push_back(v.norm());
    }
    const Stats s = stats(e);
    std::printf("rigid pose %-5s: median %.2f px, max %.2f px over %zu cloth points\n",
                cams_[k].name.c_str(), s.median, s.max, s.n);
    all.insert(all.end(), e.begin(), e.end());
  }
  const Stats pose = stats(all);

  AvmOptions opt;
  opt.geometry = geometry_;
  opt.mask_margin = 0.0;
  opt.mapping = GroundMapping::kRigidPose;
  const Lut rigid = build_avm_lut(rig_, opt);
  opt.mapping = GroundMapping::kHomography;
  const Lut homog = build_avm_lut(rig_, opt);
  EXPECT_EQ(rigid.width(), 1200);
  EXPECT_EQ(rigid.height(), 1600);
  const Stats sr = table_error(rigid), sh = table_error(homog);
  std::printf("AVM table, rigid pose : median %.3f px, max %.3f px (%zu cloth samples)\n",
              sr.median, sr.max, sr.n);
  std::printf("AVM table, homography : median %.3f px, max %.3f px (%zu cloth samples)\n",
              sh.median, sh.max, sh.n);
  EXPECT_GT(sh.n, 5000u);
  // The homography mode is the reference up to fixed-point rounding; the rigid mode is what the
  // README predicts for the best rigid pose (~1 px median, 2–4 px worst).
  EXPECT_LT(sh.max, 0.05);
  EXPECT_LT(sr.median, 1.5);
  EXPECT_LT(sr.max, 6.0);
  EXPECT_NEAR(sr.median, pose.median, 0.05);

  // The produced images, for docs/images (see docs/surround.md).
  std::vector<cv::Mat> imgs;
  for (const LutSource& s : homog.header().sources) {
    for (const SampleCamera& c : cams_) {
      if (c.name != s.name) continue;
      const std::string png = c.file.substr(0, c.file.size() - 5) + ".png";
      imgs.push_back(cv::imread((kSample / png).string()));
    }
  }
  ASSERT_EQ(imgs.size(), 4u);
  ApplyOptions ao;
  const std::vector<double> gains = estimate_gains(homog, imgs);
  std::printf("gains:");
  for (std::size_t i = 0; i < gains.size(); ++i) {
    std::printf(" %s %.3f", homog.header().sources[i].name.c_str(), gains[i]);
  }
  std::printf("\n");
  ao.gains = gains;
  cv::imwrite("avm-surround-sample.png", homog.apply(imgs, ao));
  cv::imwrite("avm-surround-sample-rigid.png", rigid.apply(imgs, ao));
}

// The rig shipped in data/rigs (imported by `valet rig import`, docs/calibration.md): its default
// AVM centre is the car rectangle's centre, so a 12 m x 16 m view at 100 px/m lies on the
// reference's pixel grid.
TEST_F(SurroundSample, ShippedRigReproducesReference) {
  const fs::path file = fs::path(VALET_SOURCE_DIR) / "data" / "rigs" / "surround-sample.yaml";
  if (!fs::exists(file)) GTEST_SKIP() << file << " not there yet";
  const camera::Rig rig = camera::load_rig(file);
  AvmOptions opt;
  opt.geometry = geometry_;
  opt.geometry.center = default_avm_geometry(rig).center;
  opt.mask_margin = 0.0;
  opt.mapping = GroundMapping::kRigidPose;
  const Stats sr = table_error(build_avm_lut(rig, opt));
  opt.mapping = GroundMapping::kHomography;
  const Stats sh = table_error(build_avm_lut(rig, opt));
  std::printf("shipped rig, rigid pose : median %.3f px, max %.3f px (%zu cloth samples)\n",
              sr.median, sr.max, sr.n);
  std::printf("shipped rig, homography : median %.3f px, max %.3f px (%zu cloth samples)\n",
              sh.median, sh.max, sh.n);
  EXPECT_GT(sh.n, 5000u);
  EXPECT_LT(sh.max, 0.05);
  EXPECT_LT(sr.median, 1.5);
  EXPECT_LT(sr.max, 6.0);
}

}  // namespace
}  // namespace valet::surround
