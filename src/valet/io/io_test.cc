#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>

#include "valet/camera/rig.h"
#include "valet/common/error.h"
#include "valet/io/recording.h"

namespace valet::io {
namespace {

namespace fs = std::filesystem;

fs::path temp_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() /
                     ("valet_io_test_" + name + "_" +
                      std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
  fs::remove_all(p);
  return p;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

GtWorld sample_world() {
  GtWorld w;
  w.scenario = "unit";
  GtBay b;
  b.id = 0;
  b.type = "angled";
  b.occupied = true;
  b.corners = {Eigen::Vector2d(0, 0), Eigen::Vector2d(1, 0), Eigen::Vector2d(1.5, 2),
               Eigen::Vector2d(0.5, 2)};
  w.bays.push_back(b);
  w.arrows.push_back({Eigen::Vector2d(3, 4), 1.5, "left", 0.9});
  w.scale_line = GtLine{Eigen::Vector2d(1, 1), Eigen::Vector2d(1, 2), 0.05};
  w.route = {Eigen::Vector2d(0, 0), Eigen::Vector2d(5, 0), Eigen::Vector2d(5, 5)};
  w.start = Eigen::Vector3d(1, 0, 0.25);
  return w;
}

TEST(Recording, WritesAndReadsBack) {
  const camera::Rig rig = camera::load_rig(VALET_SOURCE_DIR "/data/rigs/rideon.yaml");
  const fs::path dir = temp_dir("rw");
  {
    RecordingWriter w(dir, rig);
    for (int f = 0; f < 3; ++f) {
      std::vector<cv::Mat> imgs;
      for (size_t c = 0; c < rig.cameras.size(); ++c) {
        imgs.emplace_back(48, 64, CV_8UC3, cv::Scalar(10 * f, 20 * static_cast<int>(c), 7));
      }
      const geometry::SE3 T(
          Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * f, Eigen::Vector3d::UnitZ())),
          Eigen::Vector3d(f, 2.0 * f, 0));
      w.add_frame(0.1 * f, imgs, T);
    }
    w.set_world(sample_world());
  }
  RecordingReader r(dir);
  EXPECT_EQ(r.frame_count(), 3);
  EXPECT_EQ(r.camera_names(), (std::vector<std::string>{"front", "rear", "left", "right"}));
  const FrameSet fs2 = r.frame(2);
  EXPECT_NEAR(fs2.timestamp, 0.2, 1e-9);
  EXPECT_EQ(fs2.images.at("left").at<cv::Vec3b>(5, 5), cv::Vec3b(20, 40, 7));
  ASSERT_TRUE(r.has_ground_truth());
  EXPECT_NEAR(r.trajectory()[2].pose.translation().y(), 4.0, 1e-6);
  const auto poses = r.camera_poses(1);
  const geometry::SE3 expect = r.trajectory()[1].pose * rig.camera("front").T_vehicle_camera;
  EXPECT_NEAR((poses.at("front").translation() - expect.translation()).norm(), 0, 1e-9);
  ASSERT_TRUE(r.world().has_value());
  const GtWorld& w = *r.world();
  ASSERT_EQ(w.bays.size(), 1u);
  EXPECT_EQ(w.bays[0].type, "angled");
  EXPECT_TRUE(w.bays[0].occupied);
  EXPECT_NEAR(w.bays[0].corners[2].x(), 1.5, 1e-12);
  EXPECT_EQ(w.arrows[0].direction, "left");
  EXPECT_NEAR(w.scale_line->end.y(), 2.0, 1e-12);
  EXPECT_NEAR(w.start->z(), 0.25, 1e-12);
  EXPECT_FALSE(w.dropoff.has_value());
  EXPECT_TRUE(fs::exists(dir / "groundtruth" / "camera_poses.csv"));
  // A writer refuses to overwrite a recording.
  EXPECT_THROW(RecordingWriter(dir, rig), InputError);
  fs::remove_all(dir);
}

TEST(Recording, BadFoldersGiveOneClearLine) {
  const camera::Rig rig = camera::load_rig(VALET_SOURCE_DIR "/data/rigs/rideon.yaml");
  const fs::path dir = temp_dir("bad");
  EXPECT_EQ(error_of([&] { RecordingReader r(dir); }), dir.string() + ": not a recording folder");
  {
    RecordingWriter w(dir, rig);
    std::vector<cv::Mat> imgs(4, cv::Mat(8, 8, CV_8UC3, cv::Scalar::all(1)));
    w.add_frame(0.0, imgs);
    EXPECT_THROW(w.add_frame(0.1, std::vector<cv::Mat>(3, imgs[0])), InputError);
  }
  {
    std::ofstream csv(dir / "frames.csv", std::ios::app);
    csv << "1,0.1,a.png\n";
  }
  EXPECT_EQ(error_of([&] { RecordingReader r(dir); }),
            (dir / "frames.csv").string() + ": line 3: 3 fields, expected 6");
  {
    std::ofstream csv(dir / "frames.csv");
    csv << "frame,timestamp,front,rear,left,right\n0,0,x.png,x.png,x.png,x.png\n";
  }
  RecordingReader r(dir);
  EXPECT_EQ(error_of([&] { r.frame(0); }),
            (dir / "x.png").string() + ": missing or unreadable image");
  EXPECT_THROW(r.frame(5), InputError);
  // Each bad line is named with what is wrong in it.
  const std::string head = "frame,timestamp,front,rear,left,right\n0,0,a,b,c,d\n";
  const std::string csv_name = (dir / "frames.csv").string();
  const std::pair<std::string, std::string> cases[] = {
      {"1x,0.1,a,b,c,d", "line 3: bad frame index '1x'"},
      {"-1,0.1,a,b,c,d", "line 3: bad frame index '-1'"},
      {"1,nan,a,b,c,d", "line 3: bad timestamp 'nan'"},
      {"1,0.1s,a,b,c,d", "line 3: bad timestamp '0.1s'"},
      {"1,-0.5,a,b,c,d", "line 3: timestamp -0.5 goes back in time (previous 0)"},
      {"1,0.1,a,../b,c,d", "line 3: image path '../b' must be relative to the folder"},
      {"1,0.1,a,/etc/b,c,d", "line 3: image path '/etc/b' must be relative to the folder"},
  };
  for (const auto& [line, why] : cases) {
    std::ofstream(dir / "frames.csv") << head << line << "\n";
    EXPECT_EQ(error_of([&] { RecordingReader bad(dir); }), csv_name + ": " + why) << line;
  }
  fs::remove_all(dir);
}

TEST(Tum, RejectsBadLines) {
  const fs::path p = fs::temp_directory_path() / "valet_io_test_bad.tum";
  {
    std::ofstream o(p);
    o << "# comment\n0 1 2 3 0 0 0 1\n1 2 3\n";
  }
  EXPECT_EQ(error_of([&] { load_tum(p); }), p.string() + ": line 3: expected t x y z qx qy qz qw");
  fs::remove(p);
}

TEST(World, JsonErrors) {
  EXPECT_EQ(error_of([] { world_from_json("{", "w.json"); }).rfind("w.json: not valid JSON", 0),
            0u);
  EXPECT_EQ(error_of([] { world_from_json("{\"format\": \"x\"}", "w.json"); }),
            "w.json: format: expected \"valet-world\"");
  EXPECT_EQ(error_of([] {
              world_from_json(R"({"format": "valet-world", "bays": [{"corners": [[0, 0]]}]})",
                              "w.json");
            }),
            "w.json: bays[0].corners: expected 4 points");
  const GtWorld w = world_from_json(world_to_json(sample_world()), "round");
  EXPECT_EQ(w.route.size(), 3u);
}

}  // namespace
}  // namespace valet::io
