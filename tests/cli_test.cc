// Runs `valet` as a user would and checks exit codes and what it prints.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

namespace {

struct RunResult {
  int code;
  std::string out;  // stdout
  std::string err;  // stderr
};

RunResult run(const std::string& args) {
  const auto dir = std::filesystem::temp_directory_path();
  const std::string err_path = (dir / ("valet_cli_err_" + std::to_string(::getpid()))).string();
  const std::string cmd = std::string(VALET_BINARY) + " " + args + " 2>" + err_path;
  RunResult r{0, "", ""};
  FILE* p = ::popen(cmd.c_str(), "r");
  std::array<char, 4096> buf{};
  std::size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = ::pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream e(err_path);
  std::stringstream ss;
  ss << e.rdbuf();
  r.err = ss.str();
  std::filesystem::remove(err_path);
  return r;
}

std::string rig(const std::string& name) {
  return std::string(VALET_SOURCE_DIR) + "/data/rigs/" + name;
}

std::string write_temp(const std::string& name, const std::string& text) {
  const auto path = std::filesystem::temp_directory_path() / name;
  std::ofstream(path) << text;
  return path.string();
}

std::string slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

TEST(Cli, HelpListsSubcommands) {
  const RunResult r = run("--help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("rig"), std::string::npos);
  const RunResult sub = run("rig check --help");
  EXPECT_EQ(sub.code, 0);
  EXPECT_NE(sub.out.find("--rig"), std::string::npos);
  const RunResult v = run("--version");
  EXPECT_EQ(v.code, 0);
  EXPECT_EQ(v.out.rfind("valet ", 0), 0u) << v.out;
}

// The whole parking chain on camera input: render the four cameras, AVM, slot detection, then
// plan and drive into the bay the detector confirmed; judged on the lot's true bay.
TEST(Cli, ParksInABayTheCamerasFound) {
  const auto looks = std::filesystem::temp_directory_path() / "valet_cli_looks";
  std::filesystem::remove_all(looks);
  const RunResult r = run("--quiet sim park --scenario " + std::string(VALET_SOURCE_DIR) +
                          "/scenarios/rideon-indoor.yaml --bay cameras --entry reverse" +
                          " --draw-looks " + looks.string());
  ASSERT_EQ(r.code, 0) << r.err;
  // Every look kept, drawn and as seen.
  EXPECT_TRUE(std::filesystem::exists(looks / "look_00000.png"));
  EXPECT_TRUE(std::filesystem::exists(looks / "look_00000_avm.png"));
  std::filesystem::remove_all(looks);
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_TRUE(j.at("success").get<bool>()) << r.out;
  EXPECT_EQ(j.at("bay").at("source"), "cameras");
  EXPECT_GE(j.at("bay").at("id").get<int>(), 0);
  EXPECT_FALSE(j.at("bay").at("occupied").get<bool>());
  EXPECT_LT(j.at("bay").at("corner_error_m").get<double>(), 0.05);
  EXPECT_LT(std::abs(j.at("heading_error_deg").get<double>()), 1.5);
}

// The same for a passenger car: its lot's aisle, sized by the car's turning circle, puts the bays
// beyond PS2.0's 10 m AVM, so the bay search looks through a wider one (lot_avm_geometry).
TEST(Cli, ParksAPassengerCarInABayTheCamerasFound) {
  const RunResult r = run("--quiet sim park --scenario " + std::string(VALET_SOURCE_DIR) +
                          "/scenarios/passenger-lot.yaml --bay cameras --entry reverse");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_TRUE(j.at("success").get<bool>()) << r.out;
  EXPECT_EQ(j.at("bay").at("source"), "cameras");
  EXPECT_FALSE(j.at("bay").at("occupied").get<bool>());
  EXPECT_LT(j.at("bay").at("corner_error_m").get<double>(), 0.08);
  EXPECT_LT(std::abs(j.at("heading_error_deg").get<double>()), 1.5);
}

// The second look from inside the bay: on this generated lot the bays are 4.86 m deep, the
// aisle looks leave the nominal 5.0 m, and the car stood centred on that ends on the true bay's
// back line. From inside, the row's base line beside the car gives the depth.
TEST(Cli, SecondLookFromInsideTheBayReadsItsBack) {
  const std::string sc =
      (std::filesystem::temp_directory_path() / "valet_cli_second_look.yaml").string();
  ASSERT_EQ(run("--quiet sim generate --seed 202 --kind outdoor --rig " +
                std::string(VALET_SOURCE_DIR) + "/data/rigs/passenger.yaml --out " + sc)
                .code,
            0);
  const RunResult r =
      run("--quiet sim park --scenario " + sc + " --bay cameras --entry reverse --find-after 8");
  std::filesystem::remove(sc);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_TRUE(j.at("bay").at("second_look").get<bool>()) << r.out;
  EXPECT_LT(j.at("bay").at("corner_error_m").get<double>(), 0.05) << r.out;
  EXPECT_TRUE(j.at("success").get<bool>()) << r.out;
}

// The mission on camera input, its first half-minute: SLAM starts, the front camera's arrow
// detector confirms the first left arrow and the turn at it brings the car into the cross aisle
// (x = 13.2 m, heading north) without touching anything. The whole job is in mission_test.
TEST(Cli, MissionTurnsAtTheFirstArrow) {
  const std::string out =
      (std::filesystem::temp_directory_path() / "valet_cli_mission.json").string();
  const RunResult r = run("--quiet sim mission --scenario " + std::string(VALET_SOURCE_DIR) +
                          "/scenarios/rideon-indoor.yaml --time-limit 30 --json " + out);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(slurp(out));
  std::filesystem::remove(out);
  EXPECT_EQ(j.at("final_state"), "explore");
  EXPECT_NE(j.at("failure").get<std::string>().find("time limit"), std::string::npos);
  EXPECT_NEAR(j.at("camera_frames").get<int>(), 300, 1);  // 10 Hz for 30 s
  const auto& ex = j.at("stages").at("explore");
  EXPECT_EQ(ex.at("arrow_turns").get<int>(), 1);
  EXPECT_TRUE(j.at("collision").is_null()) << j.at("collision");
  EXPECT_NE(j.at("slam").get<std::string>().find("tracking"), std::string::npos) << j.at("slam");
  const auto& p = j.at("final_true_pose");
  EXPECT_NEAR(p.at("heading_deg").get<double>(), 90.0, 8.0);
  EXPECT_NEAR(p.at("x").get<double>(), 13.2, 0.4);
  EXPECT_GT(p.at("y").get<double>(), 4.5);
}

TEST(Cli, MissionExploreModeMustBeKnown) {
  const RunResult r = run("sim mission --scenario " + std::string(VALET_SOURCE_DIR) +
                          "/scenarios/rideon-indoor.yaml --explore wander");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--explore: expected arrows or driver, got 'wander'"), std::string::npos)
      << r.err;
}

TEST(Cli, ParkEntryMustBeKnown) {
  const RunResult r = run("sim park --scenario " + std::string(VALET_SOURCE_DIR) +
                          "/scenarios/rideon-indoor.yaml --entry sideways");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--entry: expected any, reverse or forward, got 'sideways'"),
            std::string::npos)
      << r.err;
}

TEST(Cli, ParkBayMustBeAnIdAutoOrCameras) {
  const RunResult r = run("sim park --scenario " + std::string(VALET_SOURCE_DIR) +
                          "/scenarios/rideon-indoor.yaml --bay left");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--bay: expected a bay id, auto or cameras, got 'left'"), std::string::npos)
      << r.err;
}

TEST(Cli, ParkDrawLooksNeedsTheCamerasAndAFolder) {
  const std::string sc = std::string(VALET_SOURCE_DIR) + "/scenarios/rideon-indoor.yaml";
  RunResult r = run("sim park --scenario " + sc + " --bay auto --draw-looks /tmp/valet_looks");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--draw-looks: only with --bay cameras"), std::string::npos) << r.err;
  r = run("sim park --scenario " + sc + " --bay cameras --draw-looks /proc/valet_looks");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("valet: error: /proc/valet_looks"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("internal"), std::string::npos) << r.err;
}

// A bird's-eye image of a full-size lot (PS2.0's) read for the ride-on car: its lot is scaled to
// it, so the full-size bays are out of its size range; for the passenger car they are found.
TEST(Cli, DetectSlotsOnAnImageSizedForARigsVehicle) {
  const std::filesystem::path ps2 = std::string(VALET_SHARED_DIR) + "/data/ps2-dev";
  if (!std::filesystem::exists(ps2)) GTEST_SKIP() << ps2 << " not present";
  const std::string img =
      std::string(VALET_SHARED_DIR) + "/data/ps2-dev/20160816-2-22.jpg --px-per-m 60";
  auto slots = [&](const std::string& rig_name) {
    const RunResult r = run("--quiet detect slots --image " + img + " --rig " + rig(rig_name));
    EXPECT_EQ(r.code, 0) << r.err;
    return r.code == 0 ? nlohmann::json::parse(r.out).at("slots").size() : size_t{99};
  };
  EXPECT_EQ(slots("passenger.yaml"), 1u);
  EXPECT_EQ(slots("rideon.yaml"), 0u);
  RunResult r = run("detect slots --image " + img + " --rig /nonexistent/rig.yaml");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("/nonexistent/rig.yaml"), std::string::npos) << r.err;
  r = run("detect slots --recording /tmp --out /tmp/valet_x --rig " + rig("rideon.yaml"));
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--rig: only with --image"), std::string::npos) << r.err;
}

TEST(Cli, RigCheckPassesOnShippedRigs) {
  for (const auto& name : {"rideon.yaml", "passenger.yaml", "surround-sample.yaml"}) {
    const RunResult r = run("rig check --step 8 --rig " + rig(name));
    EXPECT_EQ(r.code, 0) << r.err;
    EXPECT_NE(r.out.find("minimum turning radius"), std::string::npos);
    EXPECT_NE(r.out.find("camera front"), std::string::npos);
    EXPECT_NE(r.out.find("kannala_brandt"), std::string::npos);
  }
}

TEST(Cli, BadRigFilesGetOneLineAndExitTwo) {
  const std::string good = slurp(rig("rideon.yaml"));
  ASSERT_FALSE(good.empty());
  struct Case {
    std::string name, text, field;
  };
  auto edit = [&](const std::string& from, const std::string& to) {
    std::string s = good;
    s.replace(s.find(from), from.size(), to);
    return s;
  };
  const std::vector<Case> cases = {
      {"missing", edit("  wheelbase: 0.80\n", ""), "vehicle.wheelbase"},
      {"mistyped", edit("track: 0.62", "track: wide"), "vehicle.track"},
      {"nan", edit("fx: 155.0, fy: 155.0", "fx: .nan, fy: 155.0"), "intrinsics.fx"},
      {"negative_focal", edit("fx: 154.0", "fx: -154.0"), "cameras.rear.intrinsics.fx"},
      {"truncated", good.substr(0, good.find("k2: 0.002, k3")), "YAML"},
      {"unknown_model", edit("model: kannala_brandt", "model: fisheye9000"), "cameras.front.model"},
      {"missing_camera", good.substr(0, good.find("  - name: right")), "cameras.right"},
  };
  for (const auto& c : cases) {
    const std::string path = write_temp("valet_bad_" + c.name + ".yaml", c.text);
    const RunResult r = run("rig check --rig " + path);
    EXPECT_EQ(r.code, 2) << c.name << ": " << r.err;
    EXPECT_NE(r.err.find(path), std::string::npos) << c.name << ": " << r.err;
    EXPECT_NE(r.err.find(c.field), std::string::npos) << c.name << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << c.name << ": " << r.err;
    std::filesystem::remove(path);
  }
  const RunResult missing = run("rig check --rig /nonexistent.yaml");
  EXPECT_EQ(missing.code, 2);
  EXPECT_NE(missing.err.find("/nonexistent.yaml"), std::string::npos);
}

TEST(Cli, UnknownLogLevelAndUsageErrorsExitTwo) {
  EXPECT_EQ(run("--log-level loud rig check --rig " + rig("rideon.yaml")).code, 2);
  EXPECT_EQ(run("rig check").code, 2);  // --rig is required
  EXPECT_EQ(run("no-such-command").code, 2);
}

}  // namespace

// `eval traj --errors`: every associated pose after the alignment, so a user sees where the
// error grows. An estimate that is the truth scaled, rotated and moved aligns to zero error
// under Sim(3); one with a stalled stretch shows the error exactly there.
TEST(Cli, EvalTrajWritesPerPoseErrors) {
  std::ostringstream gt, est;
  for (int i = 0; i < 40; ++i) {
    const double t = 0.1 * i, x = 0.05 * i, y = 0.002 * i * i;
    gt << t << ' ' << x << ' ' << y << " 0.46 0 0 0 1\n";
    // Yaw 90 degrees, scale 0.5, offset; frames 35-39 stall at frame 34's position.
    const int k = std::min(i, 34);
    const double ex = 0.05 * k, ey = 0.002 * k * k;
    est << t << ' ' << 1.0 - 0.5 * ey << ' ' << 2.0 + 0.5 * ex << " 0.23 0 0 0.7071068 0.7071068\n";
  }
  const std::string g = write_temp("valet_cli_gt.tum", gt.str());
  const std::string e = write_temp("valet_cli_est.tum", est.str());
  const std::string csv = (std::filesystem::temp_directory_path() / "valet_cli_err.csv").string();
  const RunResult r = run("eval traj --est " + e + " --gt " + g + " --errors " + csv);
  ASSERT_EQ(r.code, 0) << r.err;
  std::istringstream lines(slurp(csv));
  std::string line;
  std::getline(lines, line);
  EXPECT_EQ(line.rfind("# timestamp,", 0), 0u) << line;
  int n = 0;
  double early = 0, late = 0;
  while (std::getline(lines, line)) {
    if (line.empty()) continue;
    const double err = std::stod(line.substr(line.rfind(',') + 1));
    (n < 20 ? early : late) = std::max(n < 20 ? early : late, err);
    ++n;
  }
  EXPECT_EQ(n, 40);
  EXPECT_GT(late, 0.2);           // the stall shows at the end
  EXPECT_LT(early, 0.25 * late);  // and pulls the alignment only a little elsewhere
}

// `valet odometry` on a short rendered recording: the vehicle's motion from the AVM alone
// follows the truth to within centimetres, and a bad option gets one line and exit 2.
TEST(Cli, OdometryFollowsARenderedDrive) {
  const auto dir = std::filesystem::temp_directory_path() / "valet_cli_odometry";
  std::filesystem::remove_all(dir);
  const std::string rec = (dir / "rec").string(), out = (dir / "out").string();
  const RunResult render = run("--quiet sim render --scenario " + std::string(VALET_SOURCE_DIR) +
                               "/scenarios/rideon-outdoor.yaml --out " + rec + " --frames 40");
  ASSERT_EQ(render.code, 0) << render.err;
  const RunResult r = run("--quiet odometry --recording " + rec + " --out " + out);
  ASSERT_EQ(r.code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(slurp(out + "/summary.json"));
  EXPECT_EQ(j.at("frames").get<int>(), 40);
  EXPECT_EQ(j.at("failed").get<int>(), 0);
  EXPECT_GT(j.at("eval_se3").at("path_length_m").get<double>(), 0.5);
  EXPECT_LT(j.at("eval_se3").at("ate_rmse").get<double>(), 0.02);
  EXPECT_LT(j.at("end_error_m").get<double>(), 0.03);
  const RunResult bad = run("odometry --recording " + rec + " --out " + out + " --avm-scale 9");
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("--avm-scale"), std::string::npos) << bad.err;
  std::filesystem::remove_all(dir);
}

// `eval slots-robustness` on two PS2.0 images: 19 versions, each image drawn in each, the
// perturbed totals the sum of the copies' rows; an image without labels is one error line
// naming the missing file, exit code 2.
TEST(Cli, EvalSlotsRobustnessOverPerturbedCopies) {
  const std::filesystem::path ps2 = std::string(VALET_SHARED_DIR) + "/data/ps2-dev";
  if (!std::filesystem::exists(ps2)) GTEST_SKIP() << ps2 << " not present";
  const auto tmp =
      std::filesystem::temp_directory_path() / ("valet_cli_rob_" + std::to_string(::getpid()));
  std::filesystem::remove_all(tmp);
  std::filesystem::create_directories(tmp / "in");
  for (const char* n : {"20160725-5-652", "20160816-2-22"}) {
    for (const char* ext : {".jpg", ".json"}) {
      std::filesystem::copy_file(ps2 / (std::string(n) + ext), tmp / "in" / (std::string(n) + ext));
    }
  }
  const std::string json = (tmp / "rob.json").string(), draw = (tmp / "draw").string();
  const RunResult r = run("--quiet eval slots-robustness --images " + (tmp / "in").string() +
                          " --json " + json + " --draw " + draw);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("perturbed copies, slots:"), std::string::npos) << r.out;
  const auto j = nlohmann::json::parse(slurp(json));
  ASSERT_EQ(j["versions"].size(), 19u);
  int tp = 0, pred = 0;
  for (size_t k = 1; k < j["versions"].size(); ++k) {
    tp += j["versions"][k]["slots"][0].get<int>();
    pred += j["versions"][k]["slots"][1].get<int>();
    EXPECT_EQ(j["versions"][k]["slots_found"].size(), 2u);
  }
  EXPECT_EQ(j["perturbed"]["slots"][0].get<int>(), tp);
  EXPECT_EQ(j["perturbed"]["slots"][1].get<int>(), pred);
  EXPECT_TRUE(
      std::filesystem::exists(std::filesystem::path(draw) / "rotate_+15" / "20160816-2-22.png"));
  std::filesystem::remove(tmp / "in" / "20160816-2-22.json");
  const RunResult bad = run("eval slots-robustness --images " + (tmp / "in").string());
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("20160816-2-22.json"), std::string::npos) << bad.err;
  EXPECT_EQ(std::count(bad.err.begin(), bad.err.end(), '\n'), 1) << bad.err;
  std::filesystem::remove_all(tmp);
}

// `eval slots --scenario`: on a short simulated recording the figures over visible bays come
// with the all-bays ones and the causes of misses; a scenario whose bays are not the
// recording's gets one error line naming it and exit code 2.
TEST(Cli, EvalSlotsVisibleBaysNeedTheRecordingsScenario) {
  const auto tmp =
      std::filesystem::temp_directory_path() / ("valet_cli_slots_" + std::to_string(::getpid()));
  std::filesystem::remove_all(tmp);
  const std::string rec = (tmp / "rec").string(), pred = (tmp / "pred").string();
  const std::string scen = std::string(VALET_SOURCE_DIR) + "/scenarios/rideon-outdoor.yaml";
  const std::string other = std::string(VALET_SOURCE_DIR) + "/scenarios/rideon-indoor.yaml";
  ASSERT_EQ(run("--quiet sim render --scenario " + scen + " --out " + rec + " --frames 2").code, 0);
  ASSERT_EQ(run("--quiet detect slots --recording " + rec + " --out " + pred).code, 0);
  {
    // Tracked: every frame says where the tracker has the vehicle; not for a single image.
    const std::string tracked = (tmp / "tracked").string();
    ASSERT_EQ(run("--quiet detect slots --track --recording " + rec + " --out " + tracked).code, 0);
    const auto f1 = nlohmann::json::parse(slurp(tracked + "/000001.json"));
    ASSERT_TRUE(f1.contains("tracker"));
    EXPECT_EQ(f1["tracker"]["pose"].size(), 3u);
    const RunResult one = run("detect slots --track --image " + rec + "/images/front/000000.png");
    EXPECT_EQ(one.code, 2);
    EXPECT_NE(one.err.find("--track"), std::string::npos) << one.err;
  }
  const std::string json = (tmp / "eval.json").string();
  const RunResult r =
      run("eval slots --pred " + pred + " --gt " + rec + " --scenario " + scen + " --json " + json);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("visible bays only"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("missed bays:"), std::string::npos) << r.out;
  const auto j = nlohmann::json::parse(slurp(json));
  ASSERT_TRUE(j.contains("visible"));
  // Visible bays are a subset of all bays.
  EXPECT_LE(j["visible"]["slots"][2].get<int>(), [&] {
    int n = 0;
    for (const auto& p : j["per_image"]) n += p["slots"][2].get<int>();
    return n;
  }());
  const RunResult bad = run("eval slots --pred " + pred + " --gt " + rec + " --scenario " + other);
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("rideon-indoor.yaml"), std::string::npos) << bad.err;
  EXPECT_EQ(std::count(bad.err.begin(), bad.err.end(), '\n'), 1) << bad.err;
  std::filesystem::remove_all(tmp);
}
