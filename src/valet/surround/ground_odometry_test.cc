// Ground odometry on synthetic AVM frames: crops of a textured floor seen from known vehicle
// poses, with and without things that do not move with the ground.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <opencv2/imgproc.hpp>

#include "valet/camera/rig.h"
#include "valet/common/error.h"
#include "valet/surround/ground_odometry.h"

namespace valet::surround {
namespace {

using geometry::SE2;

// A floor texture: blurred noise at two scales, like worn asphalt, `ppm` pixels per metre,
// covering [0, size_m]^2 in world metres.
struct Floor {
  cv::Mat image;
  double ppm;
};

Floor make_floor(double size_m, double ppm, uint32_t seed) {
  const int n = int(size_m * ppm);
  cv::Mat fine(n, n, CV_32F), coarse(n / 8, n / 8, CV_32F);
  cv::RNG rng(seed);
  rng.fill(fine, cv::RNG::NORMAL, 0, 1);
  rng.fill(coarse, cv::RNG::NORMAL, 0, 1);
  cv::GaussianBlur(fine, fine, cv::Size(0, 0), 1.5);
  cv::resize(coarse, coarse, fine.size(), 0, 0, cv::INTER_CUBIC);
  cv::Mat f = 128 + 40 * fine + 25 * coarse;
  Floor floor;
  f.convertTo(floor.image, CV_8U);
  floor.ppm = ppm;
  return floor;
}

// The AVM of the floor with the vehicle at `pose` (world): AVM pixel → vehicle ground point →
// world point → floor pixel (world x right, world y down the floor image's rows).
cv::Mat render_avm(const Floor& floor, const AvmGeometry& g, const SE2& pose) {
  cv::Mat mapx(g.height(), g.width(), CV_32F), mapy(g.height(), g.width(), CV_32F);
  for (int y = 0; y < g.height(); ++y) {
    for (int x = 0; x < g.width(); ++x) {
      const Eigen::Vector2d w = pose * g.to_ground({double(x), double(y)});
      mapx.at<float>(y, x) = float(w.x() * floor.ppm);
      mapy.at<float>(y, x) = float(w.y() * floor.ppm);
    }
  }
  cv::Mat out;
  cv::remap(floor.image, out, mapx, mapy, cv::INTER_LINEAR, cv::BORDER_REFLECT);
  return out;
}

AvmGeometry small_avm() {
  AvmGeometry g;
  g.extent_width = g.extent_height = 4.0;
  g.ppm = 60;
  return g;
}

cv::Mat full_coverage(const AvmGeometry& g) {
  cv::Mat m(g.height(), g.width(), CV_8UC1, cv::Scalar(255));
  // The vehicle's own footprint is never ground.
  cv::rectangle(m, cv::Rect(g.width() / 2 - 30, g.height() / 2 - 60, 60, 120), cv::Scalar(0),
                cv::FILLED);
  return m;
}

TEST(GroundOdometry, FollowsAPathOverTexturedFloor) {
  const Floor floor = make_floor(20, 60, 7);
  const AvmGeometry g = small_avm();
  GroundOdometry odo(g, full_coverage(g));
  // An arc: 6 cm forward and 1.2° left per frame, 40 frames.
  SE2 pose(8, 8, 0.3);
  const SE2 step(0.06, 0.0, 0.021);
  const SE2 start = pose;
  EXPECT_FALSE(odo.add(render_avm(floor, g, pose)).ok);  // the first frame only stores
  int ok = 0;
  for (int i = 0; i < 40; ++i) {
    pose = pose * step;
    const GroundMotion m = odo.add(render_avm(floor, g, pose));
    if (!m.ok) continue;
    ++ok;
    EXPECT_NEAR(m.T_prev_cur.x(), step.x(), 2e-3) << i;
    EXPECT_NEAR(m.T_prev_cur.y(), step.y(), 2e-3) << i;
    EXPECT_NEAR(m.T_prev_cur.theta(), step.theta(), 1e-3) << i;
    EXPECT_GT(m.inliers, 50);
  }
  EXPECT_EQ(ok, 40);
  const SE2 truth = start.inverse() * pose;
  EXPECT_NEAR(odo.pose().x(), truth.x(), 0.02);
  EXPECT_NEAR(odo.pose().y(), truth.y(), 0.02);
  EXPECT_NEAR(odo.pose().theta(), truth.theta(), 0.01);
}

TEST(GroundOdometry, IgnoresThingsThatDoNotMoveWithTheGround) {
  const Floor floor = make_floor(20, 60, 11);
  const AvmGeometry g = small_avm();
  GroundOdometry odo(g, full_coverage(g));
  SE2 pose(6, 9, -0.5);
  const SE2 step(0.08, 0.0, 0.0);
  // A textured blob fixed in the image (like a smeared object, or glare that moves with the
  // car) over a third of the frame.
  cv::Mat blob(g.height(), g.width() / 3, CV_8U);
  cv::RNG(3).fill(blob, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(blob, blob, cv::Size(0, 0), 1.5);
  auto frame = [&] {
    cv::Mat a = render_avm(floor, g, pose);
    blob.copyTo(a(cv::Rect(0, 0, blob.cols, blob.rows)));
    return a;
  };
  odo.add(frame());
  for (int i = 0; i < 10; ++i) {
    pose = pose * step;
    const GroundMotion m = odo.add(frame());
    ASSERT_TRUE(m.ok) << i;
    EXPECT_NEAR(m.T_prev_cur.x(), 0.08, 2e-3) << i;
    EXPECT_NEAR(m.T_prev_cur.y(), 0.0, 2e-3) << i;
    EXPECT_LT(m.inliers, m.tracked);  // the blob's corners were tracked, and refused
  }
}

TEST(GroundOdometry, BlankFloorIsNoMotionAndBadSizesAreRefused) {
  const AvmGeometry g = small_avm();
  GroundOdometry odo(g, full_coverage(g));
  const cv::Mat blank(g.height(), g.width(), CV_8UC1, cv::Scalar(100));
  odo.add(blank);
  const GroundMotion m = odo.add(blank);
  EXPECT_FALSE(m.ok);
  EXPECT_EQ(odo.pose().translation().norm(), 0.0);
  EXPECT_THROW(odo.add(cv::Mat(10, 10, CV_8UC1)), InputError);
  EXPECT_THROW(GroundOdometry(g, cv::Mat(5, 5, CV_8UC1)), InputError);
}

}  // namespace
}  // namespace valet::surround

namespace valet::surround {
namespace {

// A frame set without one of the AVM's cameras is refused with the frame and camera named,
// not rendered with a hole.
TEST(AvmOdometry, RefusesAFrameWithoutAnAvmCamera) {
  const camera::Rig rig =
      camera::load_rig(std::string(VALET_SOURCE_DIR) + "/data/rigs/rideon.yaml");
  AvmOptions o;
  o.geometry = default_avm_geometry(rig);
  AvmOdometry odo(o.geometry, build_avm_lut(rig, o));
  std::map<std::string, cv::Mat> images;
  for (const auto& c : rig.cameras)
    images[c.name] = cv::Mat(c.model->height(), c.model->width(), CV_8UC3, cv::Scalar::all(90));
  ASSERT_TRUE(odo.add(images, 0).has_value());  // the first frame is the origin
  images.erase(rig.cameras.back().name);
  try {
    odo.add(images, 7);
    FAIL() << "no error";
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("frame 7"), std::string::npos) << what;
    EXPECT_NE(what.find("'" + rig.cameras.back().name + "'"), std::string::npos) << what;
  }
}

}  // namespace
}  // namespace valet::surround
