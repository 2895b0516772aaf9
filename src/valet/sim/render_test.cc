#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <opencv2/imgproc.hpp>

#include "valet/camera/rig.h"
#include "valet/io/recording.h"
#include "valet/sim/renderer.h"
#include "valet/sim/scenario.h"
#include "valet/sim/simulation.h"
#include "valet/sim/world.h"

namespace valet::sim {
namespace {

// A plain lot: one row of bays on a clean, evenly lit floor, so edges are easy to measure.
const char* kPlain = R"(
name: plain
extent: [0, 0, 12, 8]
floor: {material: concrete, texture: 0, stains: 0, patches: 0, tile: 100}
lighting: {kind: overcast, ambient: 1.0}
paint: {width: 0.05, wear: 0}
car_size: [1.25, 0.8, 0.75]
bay_rows:
  - {type: perpendicular, origin: [3, 3.2], side: left, count: 5, bay_width: 1.0, depth: 2.0}
  - {type: angled, origin: [3, 1.8], side: right, count: 4, bay_width: 1.0, depth: 1.6, angle_deg: 60}
route:
  waypoints: [[1, 2.5], [11, 2.5], [11, 6], [1, 6]]
start: [4.2, 2.5, 0]
)";

camera::Rig rideon() { return camera::load_rig(VALET_SOURCE_DIR "/data/rigs/rideon.yaml"); }

float bilinear(const cv::Mat& g, const Eigen::Vector2d& p) {
  const int x = static_cast<int>(std::floor(p.x())), y = static_cast<int>(std::floor(p.y()));
  const float ax = static_cast<float>(p.x() - x), ay = static_cast<float>(p.y() - y);
  auto at = [&](int yy, int xx) { return static_cast<float>(g.at<uchar>(yy, xx)); };
  return (1 - ay) * ((1 - ax) * at(y, x) + ax * at(y, x + 1)) +
         ay * ((1 - ax) * at(y + 1, x) + ax * at(y + 1, x + 1));
}

// Where the intensity along p(s), s in [a, b], crosses halfway between its ends.
double crossing(const std::function<float(double)>& f, double a, double b) {
  const float fa = f(a), fb = f(b), mid = 0.5f * (fa + fb);
  double lo = a, hi = b;
  for (int i = 0; i < 40; ++i) {
    const double m = 0.5 * (lo + hi);
    ((f(m) - mid) * (fa - mid) > 0 ? lo : hi) = m;
  }
  return 0.5 * (lo + hi);
}

TEST(Render, BayCornersLandOnPaintedCorners) {
  const Scenario s = parse_scenario(kPlain, "plain");
  const World world = build_world(s);
  const camera::Rig rig = rideon();
  RenderOptions opt;
  opt.sensor_effects = false;
  opt.own_body = false;
  Renderer renderer(world, rig, opt);
  const geometry::SE2 pose(s.start.x(), s.start.y(), 0.1);
  std::vector<cv::Mat> images;
  renderer.render(pose, 0, &images);
  const double w = s.default_paint.width;
  // Measures the painted corners through the rig model at an assumed vehicle yaw.
  auto measure = [&](double yaw, int* count, double* mean) {
    const geometry::SE3 T_wv(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())),
                             Eigen::Vector3d(pose.x(), pose.y(), 0));
    int measured = 0;
    double worst = 0, sum = 0;
    for (size_t c = 0; c < rig.cameras.size(); ++c) {
      const auto& cam = rig.cameras[c];
      const geometry::SE3 T_cw = (T_wv * cam.T_vehicle_camera).inverse();
      cv::Mat gray;
      cv::cvtColor(images[c], gray, cv::COLOR_BGR2GRAY);
      auto project = [&](const Eigen::Vector2d& p, Eigen::Vector2d* px) {
        const Eigen::Vector3d pc = T_cw * Eigen::Vector3d(p.x(), p.y(), 0);
        if (!cam.model->project(pc, px) || pc.norm() > 2.5) return false;
        if (camera::angle_from_axis(pc) > 1.2) return false;
        return px->x() > 8 && px->y() > 8 && px->x() < gray.cols - 9 && px->y() < gray.rows - 9;
      };
      for (const auto& bay : world.gt.bays) {
        // The entrance corners are the ends of split lines: measure the painted end of each.
        for (int k = 0; k < 2; ++k) {
          const Eigen::Vector2d e = bay.corners[k];
          const Eigen::Vector2d a = (bay.corners[3 - k] - e).normalized();  // into the bay
          const Eigen::Vector2d n(-a.y(), a.x());
          Eigen::Vector2d pe;
          bool ok = project(e, &pe);
          for (double t : {-3 * w, 3 * w}) {
            for (double q : {-2 * w, 2 * w}) {
              Eigen::Vector2d tmp;
              ok = ok && project(e + a * t + n * q, &tmp);
            }
          }
          if (!ok) continue;
          auto intensity = [&](const Eigen::Vector2d& p) {
            Eigen::Vector2d px;
            project(p, &px);
            return bilinear(gray, px);
          };
          const double along =
              crossing([&](double t) { return intensity(e + a * t); }, -3 * w, 3 * w);
          const Eigen::Vector2d m0 = e + a * (along + 2 * w);
          const double s1 = crossing([&](double q) { return intensity(m0 + n * q); }, -2 * w, 0);
          const double s2 = crossing([&](double q) { return intensity(m0 + n * q); }, 0, 2 * w);
          // The paint must stand out for the measurement to mean anything.
          EXPECT_GT(intensity(m0) - intensity(e - a * 3 * w), 40.0f);
          const Eigen::Vector2d painted = e + a * along + n * (0.5 * (s1 + s2));
          Eigen::Vector2d pp;
          project(painted, &pp);
          const double err = (pp - pe).norm();
          worst = std::max(worst, err);
          sum += err;
          ++measured;
        }
      }
    }
    *count = measured;
    *mean = sum / std::max(1, measured);
    return worst;
  };
  int measured = 0;
  double mean = 0;
  const double worst = measure(pose.theta(), &measured, &mean);
  // The measurement is sensitive: a 0.5 degree error in the assumed heading is seen.
  int n2 = 0;
  double mean2 = 0;
  measure(pose.theta() + 0.5 * M_PI / 180, &n2, &mean2);
  EXPECT_GT(mean2, 1.0);
  RecordProperty("corners", measured);
  RecordProperty("worst_px", std::to_string(worst));
  std::printf("corner projection: %d corners, mean %.3f px, worst %.3f px (0.5 deg off: %.2f px)\n",
              measured, mean, worst, mean2);
  EXPECT_GE(measured, 6);
  EXPECT_LT(worst, 1.0);
}

TEST(Render, SameSeedSameBytesOtherSeedOtherNoise) {
  const Scenario s = load_scenario(VALET_SOURCE_DIR "/scenarios/rideon-indoor.yaml");
  const World world = build_world(s);
  const camera::Rig rig = rideon();
  RenderOptions opt;
  opt.seed = 7;
  Renderer a(world, rig, opt), b(world, rig, opt);
  opt.seed = 8;
  Renderer c(world, rig, opt);
  const geometry::SE2 pose(s.start.x(), s.start.y(), s.start.z());
  std::vector<cv::Mat> ia, ib, ic, ia2;
  a.render(pose, 3, &ia);
  b.render(pose, 3, &ib);
  c.render(pose, 3, &ic);
  a.render(pose, 4, &ia2);
  ASSERT_EQ(ia.size(), 4u);
  for (size_t k = 0; k < ia.size(); ++k) {
    EXPECT_EQ(cv::norm(ia[k], ib[k], cv::NORM_INF), 0.0);
    EXPECT_GT(cv::norm(ia[k], ic[k], cv::NORM_L1), 0.0);
    EXPECT_GT(cv::norm(ia[k], ia2[k], cv::NORM_L1), 0.0);  // noise changes per frame
  }
}

TEST(Render, FisheyeImageCircleAndContent) {
  const Scenario s = load_scenario(VALET_SOURCE_DIR "/scenarios/rideon-outdoor.yaml");
  const World world = build_world(s);
  const camera::Rig rig = rideon();
  Renderer r(world, rig);
  std::vector<cv::Mat> im;
  r.render(geometry::SE2(s.start.x(), s.start.y(), s.start.z()), 0, &im);
  for (size_t k = 0; k < im.size(); ++k) {
    const cv::Mat& m = im[k];
    const cv::Mat mask = rig.cameras[k].model->valid_mask();
    // Outside the image circle: black. Inside: a real picture with contrast.
    cv::Scalar mean_out = cv::mean(m, ~mask), mean_in, std_in;
    cv::meanStdDev(m, mean_in, std_in, mask);
    EXPECT_LT(mean_out[1], 1.0);
    EXPECT_GT(mean_in[1], 30.0);
    EXPECT_GT(std_in[1], 15.0);
  }
}

TEST(Render, MotionBlurAveragesPoses) {
  const Scenario s = parse_scenario(kPlain, "plain");
  const World world = build_world(s);
  RenderOptions opt;
  opt.sensor_effects = false;
  Renderer r(world, rideon(), opt);
  const geometry::SE2 a(s.start.x(), s.start.y(), 0), b(s.start.x() + 0.2, s.start.y(), 0);
  const geometry::SE2 m(a.x() + 0.1, a.y(), 0);
  std::vector<cv::Mat> ia, im, ib, blurred;
  r.render(a, 0, &ia);
  r.render(m, 0, &im);
  r.render(b, 0, &ib);
  r.render(std::vector<geometry::SE2>{a, m, b}, 0, &blurred);
  // Averaged in linear light before the (monotonic) tone curve: every blurred pixel lies
  // between the darkest and the brightest of the three sharp renders, and somewhere differs.
  for (size_t k = 0; k < blurred.size(); ++k) {
    cv::Mat lo = cv::min(cv::min(ia[k], im[k]), ib[k]), hi = cv::max(cv::max(ia[k], im[k]), ib[k]);
    cv::Mat below, above;
    cv::subtract(lo, blurred[k], below);  // saturates at 0
    cv::subtract(blurred[k], hi, above);
    double b1, b2;
    cv::minMaxLoc(below.reshape(1), nullptr, &b1);
    cv::minMaxLoc(above.reshape(1), nullptr, &b2);
    EXPECT_LE(b1, 1.0);
    EXPECT_LE(b2, 1.0);
    EXPECT_GT(cv::norm(blurred[k], ia[k], cv::NORM_L1), 0.0);
  }
}

TEST(Simulation, RecordingHasFramesPosesAndWorld) {
  namespace fs = std::filesystem;
  const Scenario s = parse_scenario(kPlain, "plain");
  const World world = build_world(s);
  const camera::Rig rig = rideon();
  const fs::path dir = fs::temp_directory_path() / "valet_sim_test_recording";
  fs::remove_all(dir);
  DriveOptions opt;
  opt.frames = 4;
  const DriveResult res = render_recording(world, rig, dir, opt);
  EXPECT_EQ(res.frames, 4);
  EXPECT_FALSE(res.collided);
  const io::RecordingReader rec(dir);
  ASSERT_EQ(rec.frame_count(), 4);
  ASSERT_TRUE(rec.has_ground_truth());
  ASSERT_TRUE(rec.world().has_value());
  EXPECT_EQ(rec.world()->bays.size(), world.gt.bays.size());
  EXPECT_NEAR(rec.trajectory()[0].pose.translation().x(), s.start.x(), 1e-9);
  EXPECT_GT(rec.trajectory()[3].pose.translation().x(), s.start.x());  // it drove forward
  EXPECT_NEAR(rec.entry(1).timestamp - rec.entry(0).timestamp, 1.0 / s.frame_rate, 1e-9);
  const io::FrameSet f = rec.frame(3);
  EXPECT_EQ(f.images.at("front").cols, rig.camera("front").model->width());
  fs::remove_all(dir);
}

TEST(Simulation, DriveIsDrawnWhereTheMapPutsTheWorld) {
  const World world = build_world(parse_scenario(kPlain, "plain"));
  const MapFrame f = map_frame(world, 50);
  EXPECT_EQ(f.size, draw_map(world, 50).size());
  // Forward 2 m east from (3, 5), then reverse back 1 m.
  std::vector<DrivenPose> drive;
  for (int i = 0; i <= 20; ++i) drive.push_back({geometry::SE2(3 + 0.1 * i, 5, 0), 0.5});
  for (int i = 1; i <= 10; ++i) drive.push_back({geometry::SE2(5 - 0.1 * i, 5.4, 0), -0.5});
  cv::Mat img(f.size, CV_8UC3, cv::Scalar(0, 0, 0));
  draw_drive(f, rideon().vehicle, drive, &img);
  auto at = [&](double x, double y) {
    const cv::Point p = f.px({x, y});
    return img.at<cv::Vec3b>(p.y / 8, p.x / 8);
  };
  const cv::Vec3b fwd = at(3.5, 5), rev = at(4.2, 5.4), off = at(8, 1);
  EXPECT_GT(fwd[1], 150);  // green
  EXPECT_LT(fwd[2], 150);
  EXPECT_GT(rev[2], 150);  // red
  EXPECT_LT(rev[1], 150);
  EXPECT_EQ(off, cv::Vec3b(0, 0, 0));
}

}  // namespace
}  // namespace valet::sim
