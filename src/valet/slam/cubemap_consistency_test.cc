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
  const camera::Rig rig = camera::load_rig(std::string(VALET_SOURCE_DIR) + "/data/rigs/rideon.yaml");
  const auto& cam = *rig.camera("front").model;
  const CubemapGeometry g(128, &cam);
  // The front face is fully inside a 190° lens; the side faces only up to ~95° from the axis.
  EXPECT_EQ(cv::countNonZero(g.mask()(g.regions()[CubemapGeometry::kFront])), 128 * 128);
  const int side = cv::countNonZero(g.mask()(g.regions()[CubemapGeometry::kLeft]));
  EXPECT_GT(side, 128 * 128 / 2);
  EXPECT_LT(side, 128 * 128 * 3 / 4);
}

}  // namespace
}  // namespace valet::slam
