#include <gtest/gtest.h>

#include <fstream>
#include <random>
#include <sstream>

#include "valet/camera/factory.h"
#include "valet/camera/models.h"
#include "valet/camera/rig.h"
#include "valet/common/error.h"

namespace valet::camera {
namespace {

std::string read_file(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

const std::string kRideOn = std::string(VALET_SOURCE_DIR) + "/data/rigs/rideon.yaml";
const std::string kPassenger = std::string(VALET_SOURCE_DIR) + "/data/rigs/passenger.yaml";

// Expects parse_rig to fail with a message naming `field`.
void expect_rejected(const std::string& yaml, const std::string& field) {
  try {
    parse_rig(yaml, "bad.yaml");
    FAIL() << "accepted a rig that should name " << field;
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind("bad.yaml: ", 0), 0u) << msg;
    EXPECT_NE(msg.find(field), std::string::npos) << "message '" << msg << "' does not name " << field;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << "one line only: " << msg;
  }
}

std::string replace(std::string s, const std::string& from, const std::string& to) {
  const auto pos = s.find(from);
  EXPECT_NE(pos, std::string::npos) << from;
  if (pos != std::string::npos) s.replace(pos, from.size(), to);
  return s;
}

TEST(Rig, ShippedRigsLoad) {
  for (const auto& path : {kRideOn, kPassenger}) {
    const Rig rig = load_rig(path);
    ASSERT_EQ(rig.cameras.size(), 4u) << path;
    for (const auto& name : required_cameras()) {
      const RigCamera& c = rig.camera(name);
      EXPECT_GT(c.model->fov_deg(), 180.0) << name;
      // Every camera sits on the body, above the ground.
      EXPECT_GT(c.T_vehicle_camera.translation().z(), 0.2);
      EXPECT_LE(worst_round_trip_error(*c.model, 8), 1e-6) << name;
    }
  }
  const Rig ride = load_rig(kRideOn);
  EXPECT_NEAR(ride.vehicle.length, 1.2, 1e-12);
  EXPECT_NEAR(ride.vehicle.min_turning_radius(), 0.8 / std::tan(25.0 * M_PI / 180.0), 1e-12);
  EXPECT_GT(ride.vehicle.outer_turning_radius(), ride.vehicle.min_turning_radius());
}

TEST(Rig, YawPitchRollConvention) {
  const Rig rig = load_rig(kRideOn);
  // The front camera's optical axis points forward and 25 degrees down.
  const Eigen::Vector3d axis_front = rig.camera("front").T_vehicle_camera.rotation() * Eigen::Vector3d::UnitZ();
  EXPECT_NEAR(axis_front.x(), std::cos(25 * M_PI / 180), 1e-12);
  EXPECT_NEAR(axis_front.z(), -std::sin(25 * M_PI / 180), 1e-12);
  EXPECT_NEAR(axis_front.y(), 0.0, 1e-12);
  // Its image x axis (right) points to the vehicle's right (−y).
  const Eigen::Vector3d right = rig.camera("front").T_vehicle_camera.rotation() * Eigen::Vector3d::UnitX();
  EXPECT_NEAR(right.y(), -1.0, 1e-12);
  // The left camera looks to +y, the rear camera to −x.
  const Eigen::Vector3d axis_left = rig.camera("left").T_vehicle_camera.rotation() * Eigen::Vector3d::UnitZ();
  EXPECT_GT(axis_left.y(), 0.7);
  const Eigen::Vector3d axis_rear = rig.camera("rear").T_vehicle_camera.rotation() * Eigen::Vector3d::UnitZ();
  EXPECT_LT(axis_rear.x(), -0.8);
}

TEST(Rig, SaveLoadRoundTripIsExact) {
  const Rig a = load_rig(kPassenger);
  const Rig b = parse_rig(rig_to_yaml(a), "round-trip");
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (std::size_t i = 0; i < a.cameras.size(); ++i) {
    EXPECT_EQ(a.cameras[i].name, b.cameras[i].name);
    EXPECT_NEAR((a.cameras[i].T_vehicle_camera.matrix() - b.cameras[i].T_vehicle_camera.matrix()).norm(),
                0.0, 1e-12);
    const Eigen::Vector3d p(0.3, -0.2, 1.0);
    Eigen::Vector2d pa, pb;
    a.cameras[i].model->project(p, &pa);
    b.cameras[i].model->project(p, &pb);
    EXPECT_NEAR((pa - pb).norm(), 0.0, 1e-9);
  }
  EXPECT_DOUBLE_EQ(a.vehicle.max_steer, b.vehicle.max_steer);
}

TEST(Rig, OtherModelsRoundTripThroughTheFile) {
  Rig rig = load_rig(kRideOn);
  rig.cameras[1].model = std::make_shared<DoubleSphereCamera>(
      640, 480, DoubleSphereParams{160, 160, 320, 240, -0.2, 0.6}, 195);
  rig.cameras[2].model = std::make_shared<PinholeRadTanCamera>(
      640, 480, PinholeRadTanParams{300, 300, 320, 240, -0.1, 0.01, 0.001, -0.001, 0.0}, 100);
  const Rig back = parse_rig(rig_to_yaml(rig), "round-trip");
  EXPECT_EQ(back.cameras[1].model->model_name(), "double_sphere");
  EXPECT_EQ(back.cameras[2].model->model_name(), "pinhole_radtan");
  Eigen::Vector2d a, b;
  rig.cameras[1].model->project({0.5, 0.2, 0.3}, &a);
  back.cameras[1].model->project({0.5, 0.2, 0.3}, &b);
  EXPECT_NEAR((a - b).norm(), 0.0, 1e-9);
}

TEST(Rig, BadFilesNameTheField) {
  const std::string good = read_file(kRideOn);
  ASSERT_FALSE(good.empty());
  // Missing field.
  expect_rejected(replace(good, "  wheelbase: 0.80\n", ""), "vehicle.wheelbase");
  // Mistyped field.
  expect_rejected(replace(good, "track: 0.62", "track: wide"), "vehicle.track");
  // NaN.
  expect_rejected(replace(good, "fx: 155.0, fy: 155.0", "fx: .nan, fy: 155.0"), "cameras.front.intrinsics.fx");
  // Negative focal length.
  expect_rejected(replace(good, "fx: 154.0", "fx: -154.0"), "cameras.rear.intrinsics.fx");
  // Unknown model.
  expect_rejected(replace(good, "model: kannala_brandt", "model: fisheye9000"), "cameras.front.model");
  // Missing camera.
  const auto right = good.find("  - name: right");
  expect_rejected(good.substr(0, right), "cameras.right");
  // Truncated YAML (cut inside a flow mapping).
  const auto cut = good.find("k2: 0.002, k3");
  expect_rejected(good.substr(0, cut), "YAML");
  // Wrong list length, unknown parameter, duplicate camera, inconsistent length.
  expect_rejected(replace(good, "[1.00, 0.00, 0.40]", "[1.00, 0.00]"), "cameras.front.extrinsics.translation");
  expect_rejected(replace(good, "k4: 0.0}", "k4: 0.0, k5: 1.0}"), "cameras.front.intrinsics.k5");
  expect_rejected(replace(good, "name: rear", "name: front"), "cameras.front");
  expect_rejected(replace(good, "length: 1.20", "length: 3.20"), "vehicle.length");
  expect_rejected(replace(good, "version: 1", "version: 7"), "version");
  expect_rejected("", "empty file");
  expect_rejected("[1, 2, 3]", "top level");
}

TEST(Rig, MissingFileIsAnInputError) {
  EXPECT_THROW(load_rig("/nonexistent/rig.yaml"), InputError);
}

// Bounded mutation fuzzing of the parser: every mutated file either loads or is rejected with an
// InputError; nothing else escapes, nothing crashes or hangs. (libFuzzer target: fuzz/fuzz_rig.cc.)
TEST(RigFuzz, MutatedFilesNeverEscapeAsOtherErrors) {
  const std::string good = read_file(kRideOn);
  std::mt19937 rng(12345);
  const std::string alphabet = "0123456789.-+e:[]{},#\n -abcxyzn\"'&*!|>%@`";
  int accepted = 0, rejected = 0;
  for (int iter = 0; iter < 3000; ++iter) {
    std::string s = good;
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const std::size_t pos = rng() % s.size();
      switch (rng() % 4) {
        case 0: s[pos] = alphabet[rng() % alphabet.size()]; break;
        case 1: s.erase(pos, 1 + rng() % 8); break;
        case 2: s.insert(pos, 1, alphabet[rng() % alphabet.size()]); break;
        default: s.resize(pos); break;
      }
      if (s.empty()) s.push_back('x');
    }
    try {
      parse_rig(s, "fuzz");
      ++accepted;
    } catch (const InputError&) {
      ++rejected;
    } catch (const std::exception& e) {
      FAIL() << "mutation " << iter << " escaped as " << e.what();
    }
  }
  EXPECT_GT(rejected, 1000);
  EXPECT_GT(accepted, 10);  // comment-only or value-preserving edits still load
}

}  // namespace
}  // namespace valet::camera
