// The SLAM's cubemap geometry must agree with the surround module's cubemap, whose LUT renders
// the images SLAM tracks on.
#include <gtest/gtest.h>

#include "valet/camera/rig.h"
#include "valet/slam/image_geometry.h"
#include "valet/surround/views.h"

namespace valet::slam {
namespace {

TEST(CubemapConsistency, BearingsMatchSurroundCubemap) {
  const surround::Cubemap ref(96);
  const CubemapGeometry mine(96);
  int n = 0;
  for (int y = 0; y < mine.height(); y += 5) {
    for (int x = 0; x < mine.width(); x += 5) {
      Eigen::Vector3d a, b;
      const bool ok_a = ref.pixel_to_bearing({double(x), double(y)}, &a);
      const bool ok_b = mine.pixel_to_bearing({double(x), double(y)}, &b);
      ASSERT_EQ(ok_a, ok_b) << x << "," << y;
      if (!ok_a) continue;
      EXPECT_NEAR((a - b).norm(), 0.0, 1e-9) << x << "," << y;
      ++n;
    }
  }
  EXPECT_GT(n, 1000);
}

TEST(CubemapConsistency, MaskFollowsTheFisheyeFieldOfView) {
  const camera::Rig rig =
      camera::load_rig(std::string(VALET_SOURCE_DIR) + "/data/rigs/rideon.yaml");
  const auto& cam = *rig.camera("front").model;
  const CubemapGeometry g(128, &cam);
  // The front face is fully inside a 190° lens; the side faces only up to ~95° from the axis.
  EXPECT_EQ(cv::countNonZero(g.mask()(g.regions()[CubemapGeometry::kFront])), 128 * 128);
  const int side = cv::countNonZero(g.mask()(g.regions()[CubemapGeometry::kLeft]));
  EXPECT_GT(side, 128 * 128 / 2);
  EXPECT_LT(side, 128 * 128 * 3 / 4);
}

// The car's own body seen by the front camera (the bumper and bonnet below and behind it) is
// masked out; the world ahead and the floor in front of the bumper are not.
TEST(CubemapConsistency, OwnBodyIsMaskedOut) {
  const camera::Rig rig =
      camera::load_rig(std::string(VALET_SOURCE_DIR) + "/data/rigs/rideon.yaml");
  const camera::RigCamera& cam = rig.camera("front");
  const Eigen::Matrix3d R_cv = cam.T_vehicle_camera.rotation().transpose();  // vehicle → camera
  auto body = [&](const Eigen::Vector3d& dir_vehicle) {
    return sees_own_body(cam, rig.vehicle, R_cv * dir_vehicle.normalized());
  };
  EXPECT_FALSE(body({1, 0, 0}));   // ahead
  EXPECT_FALSE(body({1, 0, -1}));  // the floor ahead
  EXPECT_FALSE(body({0, 0, -1}));  // straight down, in front of the bumper
  EXPECT_TRUE(body({-1, 0, -1}));  // back and down: the bonnet
  EXPECT_TRUE(body({-1, 0.3, -0.5}));
  EXPECT_FALSE(body({-1, 0, 0.2}));  // back and up: over the car
  CubemapGeometry g(128, cam.model.get());
  const cv::Mat before = g.mask().clone();
  g.mask_out([&](const Eigen::Vector3d& b) { return sees_own_body(cam, rig.vehicle, b); });
  const cv::Rect front = g.regions()[CubemapGeometry::kFront];
  const cv::Rect down = g.regions()[CubemapGeometry::kDown];
  EXPECT_EQ(cv::countNonZero(g.mask()(front)), cv::countNonZero(before(front)));
  const int down_before = cv::countNonZero(before(down)),
            down_after = cv::countNonZero(g.mask()(down));
  EXPECT_LT(down_after, down_before);
  EXPECT_GT(down_after, down_before / 3);
}

}  // namespace
}  // namespace valet::slam
