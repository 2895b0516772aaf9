// Map files round-trip and refuse foreign or damaged input; metric scale from a known distance
// and from the floor.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "valet/common/error.h"
#include "valet/slam/map_io.h"
#include "valet/slam/scale.h"
#include "valet/slam/synthetic.h"

namespace valet::slam {
namespace {

using geometry::SE3;

std::filesystem::path temp_file(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / "valet_slam_test";
  std::filesystem::create_directories(dir);
  return dir / name;
}

// Keyframes looking at a synthetic lot from a path along the ring, with every visible point.
Map make_map(const SyntheticWorld& world, double map_scale, int n_kf) {
  const CubemapGeometry geom(128);
  std::mt19937 rng(1);
  ObserveOptions oo;
  oo.pixel_noise = 0.0;
  oo.bit_flip = 0.0;
  oo.clutter = 0.0;
  oo.max_range = 6.0;
  Map map;
  std::map<int, int64_t> point_of_world;
  for (int k = 0; k < n_kf; ++k) {
    const SE3 T_wc = ring_camera_pose(10.0, 0.4, 25.0 * M_PI / 180.0, 0.5 * k);
    std::vector<int> ids;
    auto kf = std::make_unique<KeyFrame>();
    kf->features = observe_world(world, T_wc, geom, oo, rng, &ids);
    // The map frame is the world scaled by map_scale (monocular scale ambiguity).
    const SE3 T_cw = T_wc.inverse();
    kf->T_cw = SE3(T_cw.quaternion(), T_cw.translation() * map_scale);
    kf->frame_index = 10 * k;
    kf->timestamp = k;
    kf->fixed = k == 0;
    KeyFrame* raw = map.add_keyframe(std::move(kf));
    for (std::size_t i = 0; i < ids.size(); ++i) {
      if (ids[i] < 0) continue;
      auto it = point_of_world.find(ids[i]);
      if (it == point_of_world.end()) {
        MapPoint* p = map.add_point(world.points[ids[i]] * map_scale,
                                    raw->features.descriptors.row(static_cast<int>(i)), raw->id);
        it = point_of_world.emplace(ids[i], p->id).first;
      }
      map.add_observation(raw->id, static_cast<int>(i), it->second);
    }
  }
  for (const auto& [id, kf] : map.keyframes()) map.update_connections(id);
  return map;
}

TEST(MapIo, RoundTripKeepsEverything) {
  const SyntheticWorld world = make_ring_world(7.0, 13.0, 1500, 1000, 3);
  Map map = make_map(world, 1.0, 6);
  map.keyframe(5)->loop_edges.insert(0);
  map.keyframe(0)->loop_edges.insert(5);
  MapMetadata meta{"cubemap 128", "test", true, 2.5};
  const auto path = temp_file("roundtrip.vmap");
  save_map(map, meta, path);
  MapMetadata meta2;
  const Map back = load_map(path, &meta2);
  EXPECT_EQ(meta2.geometry, "cubemap 128");
  EXPECT_TRUE(meta2.metric);
  EXPECT_DOUBLE_EQ(meta2.scale, 2.5);
  ASSERT_EQ(back.num_keyframes(), map.num_keyframes());
  ASSERT_EQ(back.num_points(), map.num_points());
  EXPECT_EQ(back.next_keyframe_id(), map.next_keyframe_id());
  for (const auto& [id, kf] : map.keyframes()) {
    const KeyFrame* b = back.keyframe(id);
    ASSERT_NE(b, nullptr);
    EXPECT_EQ(b->frame_index, kf->frame_index);
    EXPECT_EQ(b->points, kf->points);
    EXPECT_EQ(b->parent, kf->parent);
    EXPECT_EQ(b->loop_edges, kf->loop_edges);
    EXPECT_EQ(b->covisibility, kf->covisibility);
    EXPECT_NEAR((b->T_cw.matrix() - kf->T_cw.matrix()).norm(), 0.0, 1e-15);
    EXPECT_EQ(cv::norm(b->features.descriptors, kf->features.descriptors, cv::NORM_HAMMING), 0);
  }
  for (const auto& [id, p] : map.points()) {
    const MapPoint* q = back.point(id);
    ASSERT_NE(q, nullptr);
    EXPECT_EQ(q->observations, p->observations);
    EXPECT_EQ(q->position, p->position);
  }
  // Saving what was loaded gives the same bytes.
  const auto path2 = temp_file("roundtrip2.vmap");
  save_map(back, meta2, path2);
  std::ifstream a(path, std::ios::binary), b(path2, std::ios::binary);
  const std::string sa((std::istreambuf_iterator<char>(a)), std::istreambuf_iterator<char>());
  const std::string sb((std::istreambuf_iterator<char>(b)), std::istreambuf_iterator<char>());
  EXPECT_EQ(sa, sb);
}

std::string load_error(const std::filesystem::path& p) {
  try {
    load_map(p);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(MapIo, RefusesCorruptedForeignAndNewerFiles) {
  const SyntheticWorld world = make_ring_world(7.0, 13.0, 500, 300, 4);
  const Map map = make_map(world, 1.0, 3);
  const auto path = temp_file("good.vmap");
  save_map(map, {}, path);
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  }
  auto write = [&](const std::string& name, const std::string& content) {
    const auto p = temp_file(name);
    std::ofstream(p, std::ios::binary) << content;
    return p;
  };
  std::string flipped = bytes;
  flipped[bytes.size() / 2] ^= 0x10;
  EXPECT_NE(load_error(write("flipped.vmap", flipped)).find("checksum mismatch"), std::string::npos);
  EXPECT_NE(load_error(write("short.vmap", bytes.substr(0, bytes.size() - 100))).find("corrupted"),
            std::string::npos);
  EXPECT_NE(load_error(write("foreign.vmap", "PK\x03\x04 this is a zip file, not a map......"))
                .find("not a Valet map file"),
            std::string::npos);
  std::string newer = bytes;
  newer[8] = 9;
  EXPECT_NE(load_error(write("newer.vmap", newer)).find("version 9"), std::string::npos);
  EXPECT_NE(load_error(temp_file("missing.vmap")).find("cannot open"), std::string::npos);
  // One line each, naming the file.
  const std::string e = load_error(write("flipped2.vmap", flipped));
  EXPECT_EQ(e.find('\n'), std::string::npos);
  EXPECT_NE(e.find("flipped2.vmap"), std::string::npos);
}

TEST(Scale, FromAKnownDistance) {
  const SE3 a, b(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.3, 0.0, 0.4));
  EXPECT_NEAR(*scale_from_distance(a, b, 2.0), 4.0, 1e-12);
  EXPECT_FALSE(scale_from_distance(a, a, 2.0).has_value());
}

TEST(Scale, FromTheFloorWithinOnePercent) {
  // The world's floor and walls seen by a front camera 0.40 m up, pitched 25° down, in a map
  // whose unit is 1/3.7 m; the floor points carry 1 cm of noise, plus wall points and outliers.
  SyntheticWorld world = make_ring_world(7.0, 13.0, 3000, 3000, 5);
  std::mt19937 rng(2);
  std::normal_distribution<double> n(0.0, 0.01);
  for (auto& p : world.points) {
    if (p.z() == 0.0) p.z() += n(rng);
  }
  const double map_scale = 1.0 / 3.7;
  const Map map = make_map(world, map_scale, 20);
  FloorScaleOptions opt;
  opt.camera_height = 0.40;
  const double pitch = 25.0 * M_PI / 180.0;
  // Up in the camera frame (y down, z forward, pitched down): up and behind.
  opt.up_in_camera = Eigen::Vector3d(0.0, -std::cos(pitch), -std::sin(pitch));
  const auto fs = scale_from_floor(map, opt);
  ASSERT_TRUE(fs.has_value());
  EXPECT_NEAR(fs->scale / 3.7, 1.0, 0.01);
  EXPECT_GT(fs->inliers, 100);
  // Without floor points there is no scale.
  SyntheticWorld walls = make_ring_world(7.0, 13.0, 3000, 0, 6);
  for (auto& p : walls.points) p.z() = std::max(p.z(), 1.0);
  EXPECT_FALSE(scale_from_floor(make_map(walls, map_scale, 5), opt).has_value());
}

}  // namespace
}  // namespace valet::slam
