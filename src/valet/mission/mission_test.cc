// The state machine on a minimal kinematic car with stand-ins for SLAM and perception: a
// rectangular lot with a left arrow before each corner and a row of bays, one of them empty.
#include "valet/mission/mission.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <random>

#include "valet/motion/closed_loop.h"
#include "valet/motion/kinematic_vehicle.h"
#include "valet/perception/arrows.h"

namespace valet::mission {
namespace {

using motion::Bay;

camera::Rig rideon() {
  camera::Rig r;
  r.name = "test";
  auto& v = r.vehicle;
  v.length = 1.2;
  v.width = 0.75;
  v.wheelbase = 0.8;
  v.front_overhang = 0.22;
  v.rear_overhang = 0.18;
  v.max_steer = 25 * M_PI / 180;
  return r;
}

// The car as the mission sees it: no ground-truth pose.
class Blind final : public vehicle::VehicleInterface {
 public:
  explicit Blind(vehicle::VehicleInterface* v) : v_(v) {}
  void send(const vehicle::VehicleCommand& c) override { v_->send(c); }
  vehicle::VehicleState state() const override {
    auto s = v_->state();
    s.has_pose = false;
    s.pose = SE2(1e6, 1e6, 0);  // poison: anything steering by it drives off
    if (fault) {
      s.fault = true;
      s.fault_reason = "bumper switch";
    }
    return s;
  }
  bool fault = false;

 private:
  vehicle::VehicleInterface* v_;
};

// SLAM's stand-in: the true pose with a little seeded noise, relative to where the car stood when
// "initialization" happened (a few frames in); keyframes every 0.3 m; the loop closes when the car
// is back near the first keyframe after a lap.
class FakeLocalizer final : public Localizer {
 public:
  FakeLocalizer(const motion::KinematicVehicle* car, int init_frame, double noise,
                double loop_after = 20, Eigen::Vector2d first_lap_error = {0, 0})
      : car_(car),
        init_frame_(init_frame),
        noise_(noise),
        loop_after_(loop_after),
        first_lap_error_(first_lap_error) {}
  void process(const std::map<std::string, cv::Mat>&, double time, int index) override {
    ++frames_;
    have_ = false;
    if (frames_ < init_frame_) return;
    const SE2 truth = car_->pose();
    if (!origin_) {
      origin_ = truth;
      origin_time_ = time;
    }
    std::normal_distribution<double> n(0.0, noise_);
    const SE2 p = origin_->inverse() * truth * SE2(n(rng_), n(rng_), 0.1 * n(rng_));
    if (kfs_.empty() || (p.translation() - last_kf_).norm() > 0.3) {
      last_kf_ = p.translation();
      travelled_ += kfs_.empty() ? 0.0 : 0.3;
      // A badly mapped first lap (drift the late loop closure did not correct).
      const Eigen::Vector2d err = travelled_ < 40 ? first_lap_error_ : Eigen::Vector2d::Zero();
      kfs_.push_back(
          {static_cast<long>(kfs_.size()), time, SE2(p.x() + err.x(), p.y() + err.y(), p.theta())});
    }
    if (loop_frame_ < 0 && travelled_ > loop_after_ && p.translation().norm() < 1.0) {
      loop_frame_ = index;
    }
    pose_ = p;
    have_ = true;
  }
  std::optional<SE2> pose() const override {
    return have_ ? std::optional<SE2>(pose_) : std::nullopt;
  }
  std::optional<double> origin_time() const override { return origin_time_; }
  bool loop_closed() const override { return loop_frame_ >= 0; }
  int loop_frame() const override { return loop_frame_; }
  bool fix_scale(std::string*) override { return true; }
  bool metric() const override { return true; }
  double scale() const override { return 1.0; }
  std::vector<MapKeyframe> keyframes() const override { return kfs_; }
  std::string status() const override { return "fake"; }

 private:
  const motion::KinematicVehicle* car_;
  int init_frame_, frames_ = 0;
  double noise_;
  std::mt19937 rng_{7};
  std::optional<SE2> origin_;
  std::optional<double> origin_time_;
  std::vector<MapKeyframe> kfs_;
  double travelled_ = 0, loop_after_;
  Eigen::Vector2d first_lap_error_, last_kf_ = Eigen::Vector2d::Zero();
  int loop_frame_ = -1;
  SE2 pose_;
  bool have_ = false;
};

struct WorldArrow {
  Eigen::Vector2d position;
  perception::ArrowDirection direction;
};

// The arrow detector's stand-in: an arrow 0.5..3 m ahead in the lane is read, through the real
// 10-frame filter.
class FakeArrows final : public ArrowSource {
 public:
  FakeArrows(const motion::KinematicVehicle* car, std::vector<WorldArrow> arrows)
      : car_(car), arrows_(std::move(arrows)) {}
  std::optional<ArrowSighting> read(const cv::Mat&, bool turning) override {
    std::optional<perception::ArrowDirection> reading;
    Eigen::Vector2d at = Eigen::Vector2d::Zero();
    for (const auto& a : arrows_) {
      const Eigen::Vector2d rel = car_->pose().inverse() * a.position;
      if (rel.x() > 0.5 && rel.x() < 3.0 && std::abs(rel.y()) < 0.5) {
        reading = a.direction;
        at = rel;
      }
    }
    const auto cmd = filter_.update(turning ? std::nullopt : reading, turning);
    if (!cmd) return std::nullopt;
    ++confirmed;
    return ArrowSighting{*cmd == perception::ArrowDirection::kLeft    ? motion::ArrowCommand::kLeft
                         : *cmd == perception::ArrowDirection::kRight ? motion::ArrowCommand::kRight
                                                                      : motion::ArrowCommand::kNone,
                         at};
  }
  int confirmed = 0;

 private:
  const motion::KinematicVehicle* car_;
  std::vector<WorldArrow> arrows_;
  perception::ArrowCommandFilter filter_{10};
};

// The slot detector's stand-in: bays within 3 m, in the vehicle frame, occupancy as it is. With
// `aisle_depth`, the bays look that deep from the aisle (a nominal depth: their backs unseen),
// and a second look from inside one reads its true depth.
class FakeBays final : public BaySource {
 public:
  FakeBays(const motion::KinematicVehicle* car, std::vector<Bay> bays, double aisle_depth = 0)
      : car_(car), bays_(std::move(bays)), aisle_depth_(aisle_depth) {}
  std::vector<SlotSighting> look(const std::map<std::string, cv::Mat>&) override {
    std::vector<SlotSighting> out;
    ++looks;
    for (const auto& b : bays_) {
      if ((b.center() - car_->pose().translation()).norm() > 3.0) continue;
      Bay seen = aisle_depth_ > 0 ? motion::with_back_at(b, aisle_depth_) : b;
      if (aisle_turn != 0)
        seen = motion::with_axis(seen, Eigen::Rotation2Dd(aisle_turn) * b.axis());
      SlotSighting s;
      for (int i = 0; i < 4; ++i) s.corners[i] = car_->pose().inverse() * seen.corners[i];
      s.type = b.type;
      s.occupied = b.occupied;
      out.push_back(s);
    }
    return out;
  }
  InsideLook look_inside(const std::map<std::string, cv::Mat>& cameras,
                         const SlotSighting& bay) override {
    if (cameras.size() < 4) throw std::runtime_error("look_inside without every camera");
    ++inside_looks;
    const Eigen::Vector2d mid = car_->pose() * (0.5 * (bay.corners[0] + bay.corners[1]));
    for (const auto& b : bays_) {
      // The bay asked about, with the car (its rear axle) in it.
      if ((b.entrance_mid() - mid).norm() < 0.25 &&
          (b.center() - car_->pose().translation()).norm() < 1.0) {
        InsideLook in;
        if (aisle_depth_ > 0) in.depth = b.depth() + (inside_looks >= 2 ? goal_look_deeper : 0.0);
        if (aisle_turn != 0) in.axis = car_->pose().rotation().transpose() * b.axis();
        return in;
      }
    }
    return {};
  }
  int looks = 0, inside_looks = 0;
  double aisle_turn = 0;  // rad: the looks from the aisle see the bays' axes turned by this
  double goal_look_deeper = 0;  // m: the look at the goal reads the back this much too deep

 private:
  const motion::KinematicVehicle* car_;
  std::vector<Bay> bays_;
  double aisle_depth_ = 0;
};

// A 16 m x 9 m loop driven counter-clockwise from (2, 0) heading east; a left arrow 2.3 m before
// each corner; perpendicular bays 1 m x 2 m inside the first leg, 1.4 m from the lane, the
// third one empty.
struct Lot {
  SE2 start{2.0, 0.0, 0.0};
  std::vector<WorldArrow> arrows{{{13.7, 0.0}, perception::ArrowDirection::kLeft},
                                 {{16.0, 6.7}, perception::ArrowDirection::kLeft},
                                 {{2.3, 9.0}, perception::ArrowDirection::kLeft},
                                 {{0.0, 2.3}, perception::ArrowDirection::kLeft}};
  std::vector<Bay> bays;
  Lot() {
    for (int k = 0; k < 5; ++k) {
      Bay b;
      b.id = k;
      b.type = motion::BayType::kPerpendicular;
      const double x0 = 6.0 + k;
      b.corners = {Eigen::Vector2d(x0, 1.4), Eigen::Vector2d(x0 + 1, 1.4),
                   Eigen::Vector2d(x0 + 1, 3.4), Eigen::Vector2d(x0, 3.4)};
      b.occupied = k != 2;
      bays.push_back(b);
    }
  }
};

struct MissionRun {
  std::unique_ptr<motion::KinematicVehicle> car;
  std::unique_ptr<Blind> blind;
  std::unique_ptr<Mission> mission;
  FakeArrows* arrows = nullptr;
  FakeBays* bays = nullptr;
  double t = 0;
};

MissionRun make_run(const Lot& lot, MissionConfig cfg, bool with_arrows = true,
                    double loop_after = 20, Eigen::Vector2d first_lap_error = {0, 0},
                    double aisle_depth = 0) {
  MissionRun r;
  const camera::Rig rig = rideon();
  r.car = std::make_unique<motion::KinematicVehicle>(rig.vehicle, lot.start);
  r.blind = std::make_unique<Blind>(r.car.get());
  auto arrows = std::make_unique<FakeArrows>(r.car.get(),
                                             with_arrows ? lot.arrows : std::vector<WorldArrow>{});
  r.arrows = arrows.get();
  auto bays = std::make_unique<FakeBays>(r.car.get(), lot.bays, aisle_depth);
  r.bays = bays.get();
  // The full-lock turn starts one turning radius (plus half the steering ramp) before the cross
  // aisle, which lies 2.3 m past the arrows.
  const double R = rig.vehicle.wheelbase / std::tan(rig.vehicle.max_steer);
  cfg.turn_offset = 2.3 - R - 0.5 * 0.3 * rig.vehicle.max_steer / 1.0;
  r.mission = std::make_unique<Mission>(
      rig, r.blind.get(),
      std::make_unique<FakeLocalizer>(r.car.get(), 5, 0.005, loop_after, first_lap_error),
      std::move(arrows), std::move(bays), cfg);
  return r;
}

// Runs the mission at 50 Hz with 10 Hz cameras; `after_tick` (if set) sees every tick's state
// change before the car moves.
void drive(MissionRun& r, double limit,
           const std::function<void(State before)>& after_tick = nullptr) {
  const double dt = 0.02;
  int tick = 0, frame = 0;
  while (r.t < limit && !r.mission->finished()) {
    const State before = r.mission->state();
    if (tick % 5 == 0) {  // 10 Hz cameras
      std::map<std::string, cv::Mat> cams{{"front", cv::Mat()}};
      if (r.mission->wants_all_cameras()) {
        for (const char* n : {"rear", "left", "right"}) cams[n] = cv::Mat();
      }
      r.mission->tick(r.t, &cams, frame++);
    } else {
      r.mission->tick(r.t, nullptr, 0);
    }
    if (after_tick) after_tick(before);
    r.car->step(dt);
    r.t += dt;
    ++tick;
  }
}

TEST(Mission, RunsTheWholeJobAndReturnsToThePickUpPoint) {
  const Lot lot;
  MissionConfig cfg;
  MissionRun r = make_run(lot, cfg);
  std::optional<SE2> parked_truth;
  drive(r, 600, [&](State before) {
    if (r.mission->state() == State::kParked && before != State::kParked) {
      parked_truth = r.car->pose();
    }
  });
  ASSERT_EQ(r.mission->state(), State::kDone) << r.mission->failure();
  // The states in the paper's order, each entered once.
  std::vector<State> order;
  for (const auto& tr : r.mission->transitions()) {
    if (tr.from != tr.to) order.push_back(tr.to);
    EXPECT_FALSE(tr.reason.empty());
  }
  EXPECT_EQ(order, (std::vector<State>{State::kFollow, State::kPark, State::kParked, State::kSummon,
                                       State::kDone}));
  EXPECT_EQ(r.arrows->confirmed, 4);  // one per corner on the exploration lap
  // The bay it chose is the empty one, and it is in it by the paper's rule.
  ASSERT_EQ(r.mission->bays_tried().size(), 1u);
  Bay chosen = r.mission->bays_tried()[0].bay;
  for (auto& c : chosen.corners) c = lot.start * c;
  EXPECT_LT((chosen.center() - lot.bays[2].center()).norm(), 0.1);
  ASSERT_TRUE(parked_truth);
  const camera::Rig rig = rideon();
  EXPECT_GE(motion::bay_margin(rig.vehicle, *parked_truth, lot.bays[2]),
            motion::required_margin(rig.vehicle, lot.bays[2]));
  const SE2 fin = r.car->pose();
  // Back where it started: the keyframes, then docking on the (slightly noisy) pose.
  EXPECT_LT((fin.translation() - lot.start.translation()).norm(), 0.04);
  EXPECT_LT(std::abs(geometry::wrap_angle(fin.theta() - lot.start.theta())), 2 * M_PI / 180);
  ASSERT_TRUE(r.mission->keyframes_done_time());
}

// When SLAM closes the loop only on the second lap, the car follows that lap's keyframes, not
// the first lap's (mapped 0.6 m off here): it still parks and comes back.
TEST(Mission, FollowsTheMostRecentLapAfterALateLoop) {
  const Lot lot;
  MissionRun r = make_run(lot, MissionConfig{}, true, /*loop_after=*/60, {0.0, 0.6});
  drive(r, 900);
  ASSERT_EQ(r.mission->state(), State::kDone) << r.mission->failure();
  const auto& kfs = r.mission->route();
  ASSERT_GE(r.mission->lap_start(), 0);
  // The first lap is about 46 m of keyframes 0.3 m apart; the lap followed starts after it.
  EXPECT_GT(r.mission->lap_start(), 130);
  EXPECT_LT(r.mission->lap_start(), static_cast<int>(kfs.size()) - 100);
  EXPECT_GT(r.mission->explore_distance(), 60);
}

// Seen from the aisle the bays read 0.8 m too deep (a nominal depth); centred on that, the car
// would stand 0.4 m past the true back. From inside, the second look reads the true back, and the
// car is corrected into the bay.
TEST(Mission, SecondLookFromInsideTheBayMovesItsBack) {
  const Lot lot;
  MissionRun r = make_run(lot, MissionConfig{}, true, 20, {0, 0}, /*aisle_depth=*/2.8);
  std::optional<SE2> parked_truth;
  drive(r, 600, [&](State before) {
    if (r.mission->state() == State::kParked && before != State::kParked) {
      parked_truth = r.car->pose();
    }
  });
  ASSERT_EQ(r.mission->state(), State::kDone) << r.mission->failure();
  EXPECT_EQ(r.bays->inside_looks, 2);  // short of the goal, then at it
  ASSERT_EQ(r.mission->bays_tried().size(), 1u);
  const ChosenBay& c = r.mission->bays_tried()[0];
  EXPECT_TRUE(c.back_seen);
  EXPECT_NEAR(c.aisle_depth, 2.8, 0.05);
  EXPECT_NEAR(c.bay.depth(), 2.0, 0.05);
  ASSERT_TRUE(parked_truth);
  const camera::Rig rig = rideon();
  EXPECT_GE(motion::bay_margin(rig.vehicle, *parked_truth, lot.bays[2]),
            motion::required_margin(rig.vehicle, lot.bays[2]));

  // Looking at the goal only: one look.
  MissionConfig at_goal;
  at_goal.look_short = 0;
  MissionRun r1 = make_run(lot, at_goal, true, 20, {0, 0}, /*aisle_depth=*/2.8);
  drive(r1, 600);
  ASSERT_EQ(r1.mission->state(), State::kDone) << r1.mission->failure();
  EXPECT_EQ(r1.bays->inside_looks, 1);
  EXPECT_NEAR(r1.mission->bays_tried()[0].bay.depth(), 2.0, 0.05);

  // The look at the goal reads a back 0.4 m deeper than the look short of it did (a wall's face
  // or the facing row past the back, the true back under the car): the first back stands.
  MissionRun r2 = make_run(lot, MissionConfig{}, true, 20, {0, 0}, /*aisle_depth=*/2.8);
  r2.bays->goal_look_deeper = 0.4;
  drive(r2, 600);
  ASSERT_EQ(r2.mission->state(), State::kDone) << r2.mission->failure();
  EXPECT_EQ(r2.bays->inside_looks, 2);
  EXPECT_NEAR(r2.mission->bays_tried()[0].bay.depth(), 2.0, 0.05);
}

// The looks from the aisle see the bay's axis 3 degrees off; from inside, its lines give the
// true one, and the car parks square in the bay.
TEST(Mission, LookFromInsideTurnsTheBayToItsLines) {
  const Lot lot;
  const camera::Rig rig = rideon();
  auto parked_heading_error = [&](double turn_deg, motion::Bay* tried) {
    MissionRun r = make_run(lot, MissionConfig{}, true, 20, {0, 0});
    r.bays->aisle_turn = turn_deg * M_PI / 180.0;
    std::optional<SE2> parked;
    drive(r, 600, [&](State before) {
      if (r.mission->state() == State::kParked && before != State::kParked) parked = r.car->pose();
    });
    EXPECT_EQ(r.mission->state(), State::kDone) << r.mission->failure();
    if (!parked || r.mission->bays_tried().empty()) return 1e9;
    *tried = r.mission->bays_tried()[0].bay;
    const Eigen::Vector2d h(std::cos(parked->theta()), std::sin(parked->theta()));
    return std::acos(std::min(1.0, std::abs(h.dot(lot.bays[2].axis())))) * 180.0 / M_PI;
  };
  motion::Bay tried;
  EXPECT_LT(parked_heading_error(3.0, &tried), 0.75);
  // Turned on the mission's pose estimate (its noise a few hundredths of a degree).
  EXPECT_LT(std::acos(std::min(1.0, tried.axis().dot(lot.bays[2].axis()))), 0.2 * M_PI / 180.0);
  EXPECT_LT(parked_heading_error(0.0, &tried), 0.75);
}

TEST(Mission, FailsWithAReasonWhenTheLoopNeverCloses) {
  const Lot lot;
  MissionConfig cfg;
  cfg.max_explore_distance = 12;
  MissionRun r = make_run(lot, cfg, /*with_arrows=*/false);  // straight on for ever
  drive(r, 120);
  ASSERT_EQ(r.mission->state(), State::kFailed);
  EXPECT_NE(r.mission->failure().find("no loop closure after 12 m"), std::string::npos)
      << r.mission->failure();
  EXPECT_EQ(r.mission->transitions().back().to, State::kFailed);
  // And it stops the car.
  for (int i = 0; i < 200; ++i) {
    r.mission->tick(r.t, nullptr, 0);
    r.car->step(0.02);
    r.t += 0.02;
  }
  EXPECT_LT(std::abs(r.car->state().speed), 1e-3);
}

TEST(Mission, AVehicleFaultFailsFromAnyState) {
  const Lot lot;
  MissionRun r = make_run(lot, MissionConfig{});
  drive(r, 5);
  ASSERT_EQ(r.mission->state(), State::kExplore);
  r.blind->fault = true;
  drive(r, 6);
  ASSERT_EQ(r.mission->state(), State::kFailed);
  EXPECT_NE(r.mission->failure().find("bumper switch"), std::string::npos);
}

TEST(Mission, WithoutAnEmptyBayItFailsAfterTheLap) {
  Lot lot;
  for (auto& b : lot.bays) b.occupied = true;
  MissionRun r = make_run(lot, MissionConfig{});
  drive(r, 600);
  ASSERT_EQ(r.mission->state(), State::kFailed);
  EXPECT_NE(r.mission->failure().find("no empty bay"), std::string::npos) << r.mission->failure();
  EXPECT_TRUE(r.mission->bays_tried().empty());
}

}  // namespace
}  // namespace valet::mission
