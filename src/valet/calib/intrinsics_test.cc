// Calibration against synthetic truth: checkerboards rendered through a known fisheye model
// (supersampled, with a little noise, fixed seed), detected, calibrated, compared.
#include "valet/calib/intrinsics.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "valet/camera/models.h"
#include "valet/common/error.h"

namespace fs = std::filesystem;
using namespace valet;

namespace {

constexpr int kWidth = 640, kHeight = 480, kSuper = 3, kViews = 18;
const calib::Board kBoard{9, 6, 0.03};

// Bearings of every sub-pixel sample, computed once per camera (unproject is the slow part).
struct SampleRays {
  std::vector<Eigen::Vector3f> dir;
  std::vector<char> valid;
};

SampleRays sample_rays(const camera::CameraModel& cam) {
  SampleRays s;
  s.dir.resize(static_cast<std::size_t>(kWidth) * kHeight * kSuper * kSuper);
  s.valid.resize(s.dir.size());
  std::size_t k = 0;
  for (int v = 0; v < kHeight; ++v) {
    for (int u = 0; u < kWidth; ++u) {
      for (int j = 0; j < kSuper; ++j) {
        for (int i = 0; i < kSuper; ++i, ++k) {
          const Eigen::Vector2d px(u - 0.5 + (i + 0.5) / kSuper, v - 0.5 + (j + 0.5) / kSuper);
          Eigen::Vector3d b;
          s.valid[k] = cam.unproject(px, &b);
          s.dir[k] = b.cast<float>();
        }
      }
    }
  }
  return s;
}

// Grey level of board-plane point (x, y): squares from -1 to cols (rows) squares around the
// inner-corner grid, a one-square white margin, mid-grey beyond.
double board_shade(double x, double y) {
  const double q = kBoard.square;
  const int i = static_cast<int>(std::floor(x / q)) + 1,
            j = static_cast<int>(std::floor(y / q)) + 1;
  if (i >= 0 && i <= kBoard.cols && j >= 0 && j <= kBoard.rows) return (i + j) % 2 ? 230 : 25;
  if (i >= -1 && i <= kBoard.cols + 1 && j >= -1 && j <= kBoard.rows + 1) return 230;
  return 110;
}

cv::Mat render(const SampleRays& rays, const geometry::SE3& T_cb, std::mt19937& rng) {
  const geometry::SE3 T_bc = T_cb.inverse();
  const Eigen::Vector3d o = T_bc.translation();
  const Eigen::Matrix3d R = T_bc.rotation();
  std::normal_distribution<double> noise(0.0, 1.5);
  cv::Mat img(kHeight, kWidth, CV_8U);
  std::size_t k = 0;
  for (int v = 0; v < kHeight; ++v) {
    for (int u = 0; u < kWidth; ++u) {
      double sum = 0;
      for (int s = 0; s < kSuper * kSuper; ++s, ++k) {
        double shade = 60;  // outside the lens
        if (rays.valid[k]) {
          const Eigen::Vector3d d = R * rays.dir[k].cast<double>();
          const double lambda = -o.z() / d.z();
          shade = 110;
          if (lambda > 0) {
            const Eigen::Vector3d p = o + lambda * d;
            shade = board_shade(p.x(), p.y());
          }
        }
        sum += shade;
      }
      img.at<uint8_t>(v, u) = cv::saturate_cast<uint8_t>(sum / (kSuper * kSuper) + noise(rng));
    }
  }
  return img;
}

// Random board poses whose board (with its margin) lies inside the image and faces the camera.
std::vector<geometry::SE3> random_poses(const camera::CameraModel& cam, std::mt19937& rng) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double q = kBoard.square;
  const Eigen::Vector3d centre(0.5 * (kBoard.cols - 1) * q, 0.5 * (kBoard.rows - 1) * q, 0);
  std::vector<Eigen::Vector3d> outline;
  for (double x : {-2 * q, (kBoard.cols + 1) * q}) {
    for (double y : {-2 * q, (kBoard.rows + 1) * q}) outline.emplace_back(x, y, 0);
  }
  for (double x = -2 * q; x <= (kBoard.cols + 1) * q; x += q) {
    outline.emplace_back(x, -2 * q, 0);
    outline.emplace_back(x, (kBoard.rows + 1) * q, 0);
  }
  std::vector<geometry::SE3> poses;
  while (poses.size() < static_cast<std::size_t>(kViews)) {
    // Spread the views over the field: the first few near the centre, then out to ~75°.
    const double alpha = (poses.size() < 3 ? 0.25 : 1.3) * unit(rng);
    const double az = 2 * M_PI * unit(rng);
    const Eigen::Vector3d dir(std::sin(alpha) * std::cos(az), std::sin(alpha) * std::sin(az),
                              std::cos(alpha));
    const double dist = 0.2 + 0.15 * unit(rng);
    // Board normal: towards the camera, tilted by up to ~45°, spun randomly in its plane.
    const Eigen::Vector3d tilt_axis = dir.unitOrthogonal();
    const Eigen::Matrix3d tilt =
        Eigen::AngleAxisd(0.8 * (unit(rng) - 0.5) * 2, tilt_axis).toRotationMatrix() *
        Eigen::AngleAxisd(2 * M_PI * unit(rng), dir).toRotationMatrix();
    const Eigen::Vector3d z = tilt * dir;
    const Eigen::Vector3d x = z.unitOrthogonal();
    Eigen::Matrix3d R;
    R << x, z.cross(x), z;
    const Eigen::Vector3d t = dist * dir - R * centre;
    const geometry::SE3 T(R, t);
    bool ok = true;
    for (const auto& p : outline) {
      Eigen::Vector2d px;
      if (!cam.project(T * p, &px) || px.x() < 4 || px.y() < 4 || px.x() > kWidth - 5 ||
          px.y() > kHeight - 5) {
        ok = false;
        break;
      }
    }
    if (ok) poses.push_back(T);
  }
  return poses;
}

struct Rendered {
  std::vector<cv::Mat> images;
  std::vector<geometry::SE3> poses;
};

Rendered render_views(const camera::CameraModel& cam, unsigned seed) {
  std::mt19937 rng(seed);
  const SampleRays rays = sample_rays(cam);
  Rendered r;
  r.poses = random_poses(cam, rng);
  for (const auto& T : r.poses) r.images.push_back(render(rays, T, rng));
  return r;
}

// Worst pixel disagreement between two models over bearings up to max_deg from the axis; b's
// bearings rotated by roll about the optical axis first.
double worst_bearing_error(const camera::CameraModel& a, const camera::CameraModel& b,
                           double max_deg, double roll = 0) {
  const Eigen::Matrix3d Rz = Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  double worst = 0;
  for (double deg = 0; deg <= max_deg + 1e-9; deg += max_deg / 6) {
    for (double az = 0; az < 2 * M_PI; az += M_PI / 6) {
      const double th = deg * M_PI / 180;
      const Eigen::Vector3d p(std::sin(th) * std::cos(az), std::sin(th) * std::sin(az),
                              std::cos(th));
      Eigen::Vector2d pa, pb;
      a.project(p, &pa);
      b.project(Rz * p, &pb);
      worst = std::max(worst, (pa - pb).norm());
    }
  }
  return worst;
}

std::vector<calib::BoardView> detect_all(const Rendered& r) {
  std::vector<calib::BoardView> views;
  for (std::size_t i = 0; i < r.images.size(); ++i) {
    auto corners = calib::detect_board(r.images[i], kBoard);
    if (corners) views.push_back({"view" + std::to_string(i), *corners});
  }
  return views;
}

}  // namespace

TEST(Intrinsics, KannalaBrandtFromRenderedImages) {
  const auto t0 = std::chrono::steady_clock::now();
  const camera::KannalaBrandtParams truth_p{190.0, 188.5, 323.4, 236.8,
                                            0.03,  -0.01, 0.002, -0.0003};
  const camera::KannalaBrandtCamera truth(kWidth, kHeight, truth_p, 200);
  const Rendered r = render_views(truth, 7);
  // Through the files, as the command does.
  const fs::path dir = fs::temp_directory_path() / ("valet_calib_kb_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  for (std::size_t i = 0; i < r.images.size(); ++i) {
    cv::imwrite((dir / ("board" + std::to_string(100 + i) + ".png")).string(), r.images[i]);
  }
  const calib::ImageCalibration cal =
      calib::calibrate_images(dir, kBoard, calib::IntrinsicModel::kKannalaBrandt);
  EXPECT_GE(cal.used.size(), 15u);
  const auto& res = cal.result;
  const auto* kb = dynamic_cast<const camera::KannalaBrandtCamera*>(res.camera.get());
  ASSERT_NE(kb, nullptr);
  const auto& p = kb->params();
  const double bearing_err =
      worst_bearing_error(truth, *kb, std::min(75.0, res.max_observed_angle_deg));
  std::printf(
      "kb: rms %.3f px over %zu views; fx %.3f (%.3f) fy %.3f (%.3f) cx %.3f (%.3f) "
      "cy %.3f (%.3f); seen to %.1f deg; worst bearing error %.3f px; %.1f s\n",
      res.rms_px, cal.used.size(), p.fx, truth_p.fx, p.fy, truth_p.fy, p.cx, truth_p.cx, p.cy,
      truth_p.cy, res.max_observed_angle_deg, bearing_err,
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  std::printf("kb: k1 %.5f (%.5f) k2 %.5f (%.5f) k3 %.5f (%.5f) k4 %.5f (%.5f), max_fov %.1f deg\n",
              p.k1, truth_p.k1, p.k2, truth_p.k2, p.k3, truth_p.k3, p.k4, truth_p.k4,
              kb->fov_deg());
  EXPECT_LT(res.rms_px, 0.2);
  EXPECT_NEAR(p.fx, truth_p.fx, 0.005 * truth_p.fx);
  EXPECT_NEAR(p.fy, truth_p.fy, 0.005 * truth_p.fy);
  EXPECT_NEAR(p.cx, truth_p.cx, 1.0);
  EXPECT_NEAR(p.cy, truth_p.cy, 1.0);
  EXPECT_GT(res.max_observed_angle_deg, 60);
  EXPECT_LT(bearing_err, 0.5);

  // The camera file round trip.
  calib::save_camera(*kb, dir / "camera.yaml", {res.rms_px, 18, "9x6"});
  const auto back = calib::load_camera(dir / "camera.yaml");
  EXPECT_EQ(back->model_name(), "kannala_brandt");
  EXPECT_LT(worst_bearing_error(*back, *kb, 80), 1e-9);
  fs::remove_all(dir);
}

TEST(Intrinsics, OCamFromRenderedImages) {
  const auto t0 = std::chrono::steady_clock::now();
  camera::OCamParams tp;
  tp.poly = {-1.85e2, 0.0, 1.9e-3, -2.4e-6, 1.1e-8};
  tp.cx = 322.7;
  tp.cy = 241.3;
  tp.c = 1.0004;
  tp.d = 0.0012;
  tp.e = -0.0009;
  const camera::OCamCamera truth(kWidth, kHeight, tp, 0);
  const Rendered r = render_views(truth, 11);
  std::vector<calib::BoardView> views = detect_all(r);
  EXPECT_GE(views.size(), 15u);
  // A misdetected board (corners off by a few pixels) must be dropped, not bend the model.
  calib::BoardView bad = views[3];
  bad.source = "misdetected";
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> jitter(-4.0, 4.0);
  for (auto& c : bad.corners) c += Eigen::Vector2d(jitter(rng), jitter(rng));
  views.push_back(bad);
  const calib::CalibrationResult res =
      calib::calibrate_intrinsics(views, kBoard, kWidth, kHeight, calib::IntrinsicModel::kOCam);
  const auto* oc = dynamic_cast<const camera::OCamCamera*>(res.camera.get());
  ASSERT_NE(oc, nullptr);
  const auto& p = oc->params();
  // OCam's frame is defined only up to a tiny roll about the axis (see intrinsics.cc): compare
  // after the best roll.
  const double max_deg = std::min(75.0, res.max_observed_angle_deg);
  double bearing_err = 1e9, best_roll = 0;
  for (double roll = -0.01; roll <= 0.01; roll += 1e-4) {
    const double e = worst_bearing_error(truth, *oc, max_deg, roll);
    if (e < bearing_err) {
      bearing_err = e;
      best_roll = roll;
    }
  }
  EXPECT_LT(std::abs(best_roll), 0.005);
  const fs::path file = fs::temp_directory_path() / ("valet_ocam_" + std::to_string(::getpid()));
  calib::save_camera(*oc, file);
  const auto back = calib::load_camera(file);
  EXPECT_EQ(back->model_name(), "ocam");
  EXPECT_LT(worst_bearing_error(*back, *oc, 80), 1e-9);
  fs::remove(file);
  std::printf(
      "ocam: rms %.3f px over %zu views; a0 %.3f (%.3f) cx %.3f (%.3f) cy %.3f (%.3f) "
      "c %.5f d %.5f e %.5f; seen to %.1f deg; worst bearing error %.3f px; %.1f s\n",
      res.rms_px, views.size(), p.poly[0], tp.poly[0], p.cx, tp.cx, p.cy, tp.cy, p.c, p.d, p.e,
      res.max_observed_angle_deg, bearing_err,
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  ASSERT_EQ(res.rejected.size(), 1u);
  EXPECT_EQ(res.rejected[0], "misdetected");
  EXPECT_EQ(res.view_sources.size(), views.size() - 1);
  EXPECT_LT(res.rms_px, 0.2);
  EXPECT_NEAR(p.poly[0], tp.poly[0], 0.01 * std::abs(tp.poly[0]));
  EXPECT_NEAR(p.cx, tp.cx, 1.0);
  EXPECT_NEAR(p.cy, tp.cy, 1.0);
  EXPECT_LT(bearing_err, 0.5);
}

TEST(Intrinsics, BadArguments) {
  EXPECT_THROW(calib::parse_board("9-6", 0.03), InputError);
  EXPECT_THROW(calib::parse_board("9x6x", 0.03), InputError);
  EXPECT_THROW(calib::parse_board("7x7", 0.03), InputError);
  EXPECT_THROW(calib::parse_board("9x6", -1), InputError);
  EXPECT_EQ(calib::parse_board("9x6", 0.03).points().size(), 54u);
  EXPECT_THROW(calib::parse_intrinsic_model("mei"), InputError);
  EXPECT_THROW(
      calib::calibrate_images("/nonexistent/valet/images", kBoard, calib::IntrinsicModel::kOCam),
      InputError);
  EXPECT_THROW(calib::calibrate_intrinsics({}, kBoard, kWidth, kHeight,
                                           calib::IntrinsicModel::kKannalaBrandt),
               InputError);
  try {
    calib::load_camera("/nonexistent/camera.yaml");
    ADD_FAILURE();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/camera.yaml"), std::string::npos);
  }
}
