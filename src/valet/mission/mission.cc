#include "valet/mission/mission.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <tuple>

#include "valet/motion/closed_loop.h"
#include "valet/motion/kinematic_vehicle.h"
#include "valet/motion/planner.h"
#include "valet/motion/route_follower.h"
#include "valet/motion/tracker.h"

namespace valet::mission {

const char* state_name(State s) {
  switch (s) {
    case State::kExplore:
      return "explore";
    case State::kFollow:
      return "follow";
    case State::kPark:
      return "park";
    case State::kParked:
      return "parked";
    case State::kSummon:
      return "summon";
    case State::kDone:
      return "done";
    case State::kFailed:
      return "failed";
  }
  return "?";
}

namespace {

double deg(double r) { return r * 180.0 / M_PI; }

// A bay seen at one place in several looks (mission frame): a running mean of its corners.
struct BayCandidate {
  motion::Bay bay;
  int empty_looks = 0, occupied_looks = 0;
  bool rejected = false;
  Eigen::Vector2d last_look = Eigen::Vector2d::Constant(1e9);  // car position then
};

bool same_bay(const motion::Bay& a, const motion::Bay& b) {
  const double d = (a.entrance_mid() - b.entrance_mid()).norm();
  return d < 0.3 * b.entrance_width() && a.axis().dot(b.axis()) > std::cos(0.3);
}

// A bay's polygon shrunk towards its centre: an occupied bay is an obstacle for the planner.
motion::Polygon shrunk(const motion::Bay& b, double by) {
  motion::Polygon p;
  const Eigen::Vector2d c = b.center();
  for (const auto& q : b.corners) {
    const Eigen::Vector2d d = q - c;
    p.push_back(c + d * std::max(0.0, 1.0 - by / std::max(1e-6, d.norm())));
  }
  return p;
}

}  // namespace

struct Mission::Impl {
  // Odometry in the mission frame from the vehicle's measured speed and steering (dead
  // reckoning between camera frames and before SLAM starts).
  SE2 odo;
  std::deque<std::pair<double, SE2>> odo_history;
  double last_t = -1;
  double odometer = 0;
  // The mission frame in the localizer's ground frame.
  std::optional<SE2> T_M_G;
  // The last localized pose (mission frame) and the odometry then.
  std::optional<SE2> anchor, anchor_odo;
  double last_fix_time = 0;

  // Explore.
  std::unique_ptr<motion::ArrowDriver> driver;
  std::optional<std::pair<motion::ArrowCommand, double>> pending_turn;  // command, at odometer
  double explore_start_odometer = 0;

  // Follow / Summon.
  std::vector<Eigen::Vector2d> lap;  // keyframe positions of the lap, mission frame
  std::unique_ptr<motion::RouteFollower> follower;
  int follower_offset = 0;  // lap index of the follower's first point
  int lap_start = 0;        // lap index where the lap after the loop begins
  int bay_lap_index = 0;    // the follower's target when the bay was confirmed
  int frames_in_follow = 0;
  std::vector<BayCandidate> candidates;

  // Park.
  enum class ParkPhase { kStop, kPlan, kTrack, kSettle } park_phase = ParkPhase::kStop;
  std::unique_ptr<motion::PathTracker> tracker;
  motion::PlanResult plan;
  int replans = 0, attempts = 0;
  bool looked_inside = false;  // the second look from inside this attempt's bay was made
  bool look_at_goal = false;   // ... made short of the goal: one more at the goal
  bool stopped_short = false;  // the first path in ended short of the goal for that look
  motion::Path rest_of_plan;   // ... and what it left: driven if no plan from there is found
  // Whether the look from inside is due at this settle.
  bool look_due() const { return !looked_inside || (look_at_goal && replans > 0); }
  double phase_since = 0;

  // Summon.
  enum class SummonPhase { kExit, kRoute, kDock, kSettle } summon_phase = SummonPhase::kExit;
  int exit_index = 0;
  bool gave_up_route = false;

  // What the planner must avoid: the bays the AVM saw occupied, and the painted sides and back
  // of the bay it parks in or leaves (`own`), so paths enter and leave through its entrance.
  motion::Obstacles obstacles(const motion::Bay* own = nullptr) const {
    motion::Obstacles o;
    if (own) {
      const auto& c = own->corners;
      o.segments.push_back({c[1], c[2]});
      o.segments.push_back({c[2], c[3]});
      o.segments.push_back({c[3], c[0]});
    }
    for (const auto& c : candidates) {
      if (c.occupied_looks >= 2 && c.occupied_looks > c.empty_looks) {
        o.polygons.push_back(shrunk(c.bay, 0.05 * c.bay.entrance_width()));
      }
    }
    return o;
  }

  SE2 odo_at(double t) const {
    if (odo_history.empty()) return odo;
    auto it = std::lower_bound(odo_history.begin(), odo_history.end(), t,
                               [](const auto& a, double v) { return a.first < v; });
    if (it == odo_history.end()) return odo_history.back().second;
    return it->second;
  }
};

Mission::Mission(const camera::Rig& rig, vehicle::VehicleInterface* vehicle,
                 std::unique_ptr<Localizer> localizer, std::unique_ptr<ArrowSource> arrows,
                 std::unique_ptr<BaySource> bays, MissionConfig config)
    : g_(rig.vehicle),
      vehicle_(vehicle),
      loc_(std::move(localizer)),
      arrows_(std::move(arrows)),
      bay_source_(std::move(bays)),
      cfg_(config),
      impl_(std::make_unique<Impl>()) {
  if (cfg_.max_explore_distance <= 0) cfg_.max_explore_distance = 3 * 40 * g_.length;
  if (cfg_.max_bay_distance <= 0) cfg_.max_bay_distance = 3.5 * g_.length;
  motion::ArrowDriverConfig ac;
  ac.speed = cfg_.explore_speed;
  impl_->driver = std::make_unique<motion::ArrowDriver>(g_, ac);
  log_.push_back({0.0, State::kExplore, State::kExplore,
                  cfg_.explore_by_driver ? "mission started: the driver drives the mapping lap"
                                         : "mission started: exploring the lot by its arrows"});
  spdlog::info("mission: t = 0.0 s: explore (mission started)");
}

Mission::~Mission() = default;

int Mission::arrow_turns() const { return impl_->driver->turns(); }

std::optional<SE2> Mission::ground_from_mission() const {
  if (!impl_->T_M_G) return std::nullopt;
  return impl_->T_M_G->inverse();
}

bool Mission::wants_all_cameras() const {
  if (state_ == State::kPark) {
    // The looks from inside the bay: in the first settle, and at the goal after stopping short.
    return impl_->park_phase == Impl::ParkPhase::kSettle && impl_->look_due() &&
           bay_source_ != nullptr;
  }
  return state_ == State::kFollow && impl_->frames_in_follow % std::max(1, cfg_.look_every) == 0;
}

void Mission::transition(State to, const std::string& reason) {
  if (finished()) return;
  spdlog::info("mission: t = {:.1f} s: {} -> {} ({})", t_, state_name(state_), state_name(to),
               reason);
  log_.push_back({t_, state_, to, reason});
  if (to == State::kFailed) failure_ = reason;
  state_ = to;
  state_since_ = t_;
}

void Mission::send(const motion::DriveCommand& c) {
  vehicle_->send(motion::to_vehicle_command(c, t_));
}

void Mission::tick(double t, const std::map<std::string, cv::Mat>* cameras, int frame_index) {
  Impl& m = *impl_;
  const vehicle::VehicleState vs = vehicle_->state();
  const double dt = m.last_t < 0 ? 0.0 : std::max(0.0, t - m.last_t);
  m.last_t = t;
  t_ = t;
  if (finished()) {
    motion::DriveCommand stop;
    stop.brake = 1.0;
    stop.speed = 0;
    send(stop);
    return;
  }
  if (vs.fault) {
    fail("vehicle fault: " + vs.fault_reason);
    return;
  }

  // Odometry: the bicycle model over the measured speed and steering.
  if (dt > 0) {
    const double ds = vs.speed * dt;
    m.odo = m.odo * motion::arc_step(SE2(), ds, std::tan(vs.steering) / g_.wheelbase);
    m.odometer += std::abs(ds);
  }
  m.odo_history.emplace_back(t, m.odo);
  while (m.odo_history.size() > 20000) m.odo_history.pop_front();

  // Localization on a camera frame.
  std::optional<SE2> frame_pose;
  if (cameras) {
    auto it = cameras->find(cfg_.front_camera);
    if (it == cameras->end()) {
      fail("camera frame " + std::to_string(frame_index) + " without the '" + cfg_.front_camera +
           "' camera");
      return;
    }
    loc_->process(*cameras, t, frame_index);
    if (!m.T_M_G) {
      if (auto t0 = loc_->origin_time()) m.T_M_G = m.odo_at(*t0);
    }
    if (m.T_M_G) {
      if (auto p = loc_->pose()) {
        frame_pose = *m.T_M_G * *p;
        m.anchor = frame_pose;
        m.anchor_odo = m.odo;
        m.last_fix_time = t;
      }
    }
  }
  pose_ = m.anchor ? *m.anchor * (m.anchor_odo->inverse() * m.odo) : m.odo;
  const bool lost_long = state_ != State::kExplore && t - m.last_fix_time > 8.0;
  if (lost_long) {
    fail(fmt::format("SLAM lost for {:.1f} s ({})", t - m.last_fix_time, loc_->status()));
    return;
  }

  motion::DriveCommand cmd;
  auto brake = [&]() {
    cmd = motion::DriveCommand{};
    cmd.brake = 1.0;
    cmd.steering = vs.steering;
  };
  auto standing = [&]() { return std::abs(vs.speed) < cfg_.stop_speed; };

  // Follows the lap from the keyframe nearest ahead of the car among lap indices [first, limit)
  // to the lap's end.
  auto start_follower = [&](int first, int limit, double speed) {
    int best = -1;
    double best_d = std::numeric_limits<double>::infinity();
    limit = std::min(limit, static_cast<int>(m.lap.size()));
    for (int i = std::max(0, first); i < limit; ++i) {
      const Eigen::Vector2d rel = pose_.inverse() * m.lap[i];
      const double d = rel.norm();
      if (rel.x() > 0.2 * g_.wheelbase && d < best_d) {
        best_d = d;
        best = i;
      }
      if (best >= 0 && d > best_d + 4 * g_.length) break;  // past the nearest stretch
    }
    if (best < 0 || static_cast<int>(m.lap.size()) - best < 4) return false;
    motion::RouteFollowerConfig rc;
    rc.speed = speed;
    rc.stop_at_end = true;
    m.follower = std::make_unique<motion::RouteFollower>(
        std::vector<Eigen::Vector2d>(m.lap.begin() + best, m.lap.end()), g_, rc);
    m.follower_offset = best;
    return true;
  };
  auto follow_cmd = [&]() {
    const motion::FollowCommand fc = m.follower->update(pose_);
    cmd.steering = fc.steering;
    cmd.speed = fc.speed;
    cmd.direction = fc.direction;
    cmd.brake = fc.mode == motion::FollowCommand::Mode::kFinished ? 1.0 : 0.0;
  };

  switch (state_) {
    case State::kExplore: {
      if (cameras && arrows_ && !cfg_.explore_by_driver) {
        const bool turning =
            m.driver->state() != motion::ArrowDriver::State::kStraight || m.pending_turn;
        const auto s = arrows_->read(cameras->at(cfg_.front_camera), turning);
        if (s && s->command != motion::ArrowCommand::kNone && !m.pending_turn) {
          m.pending_turn = {s->command, m.odometer + s->position.x() + cfg_.turn_offset};
          spdlog::info("mission: t = {:.1f} s: {} arrow confirmed {:.2f} m ahead", t,
                       s->command == motion::ArrowCommand::kLeft ? "left" : "right",
                       s->position.x());
        }
      }
      motion::ArrowCommand arrow = motion::ArrowCommand::kNone;
      if (m.pending_turn && m.odometer >= m.pending_turn->second) {
        arrow = m.pending_turn->first;
        m.pending_turn.reset();
      }
      const auto out = m.driver->update(pose_.theta(), arrow);
      cmd.steering = out.steering;
      cmd.speed = out.speed;
      explore_distance_ = m.odometer - m.explore_start_odometer;
      // The loop is used from the next localized frame on (the frame of the correction itself
      // has no pose).
      if (loc_->loop_closed() && frame_pose) {
        std::string why;
        if (!loc_->fix_scale(&why)) {
          fail("loop closed but no metric scale: " + why);
          break;
        }
        // Re-anchor on the corrected, now metric map.
        if (auto p = loc_->pose()) {
          m.anchor = *m.T_M_G * *p;
          m.anchor_odo = m.odo;
          pose_ = *m.anchor;
        }
        route_kfs_.clear();
        m.lap.clear();
        for (const auto& k : loc_->keyframes()) {
          route_kfs_.push_back({k.id, k.time, *m.T_M_G * k.pose});
          m.lap.push_back(route_kfs_.back().pose.translation());
        }
        // Join the most recent lap where it passed here before: walking back from the newest
        // keyframe, beyond the stretch just driven, the first keyframe near and ahead of the car.
        // An older lap (e.g. one mapped before SLAM lost track and the loop closed late) may be
        // worse. Then drive to the last keyframe: one whole lap.
        int join = -1;
        {
          double back = 0;
          for (int i = static_cast<int>(m.lap.size()) - 2; i >= 0; --i) {
            back += (m.lap[i + 1] - m.lap[i]).norm();
            if (back < 8 * g_.length) continue;
            const Eigen::Vector2d rel = pose_.inverse() * m.lap[i];
            if (rel.x() > 0.2 * g_.wheelbase && rel.norm() < 2 * g_.length) {
              // The pass's keyframe nearest the car.
              join = i;
              while (join > 0 && (pose_.inverse() * m.lap[join - 1]).x() > 0.2 * g_.wheelbase &&
                     (m.lap[join - 1] - pose_.translation()).norm() <
                         (m.lap[join] - pose_.translation()).norm()) {
                --join;
              }
              break;
            }
          }
        }
        const bool joined =
            join >= 0 ? start_follower(join, join + 1, cfg_.follow_speed)
                      : start_follower(0, static_cast<int>(m.lap.size()) / 2, cfg_.follow_speed);
        if (!joined) {
          fail(fmt::format("loop closed but the car is not on the mapped lap ({} keyframes)",
                           m.lap.size()));
          break;
        }
        m.lap_start = m.follower_offset;
        lap_start_ = m.lap_start;
        transition(
            State::kFollow,
            fmt::format("loop closed at frame {} after {:.1f} m; {} keyframes, scale {:.4f} "
                        "m per map unit",
                        loc_->loop_frame(), explore_distance_, route_kfs_.size(), loc_->scale()));
        m.frames_in_follow = 0;
        follow_cmd();
      } else if (explore_distance_ > cfg_.max_explore_distance) {
        fail(fmt::format("no loop closure after {:.0f} m ({})", explore_distance_, loc_->status()));
      }
      break;
    }

    case State::kFollow: {
      follow_cmd();
      // A lap should take its length at the follow speed; three times that means stuck.
      double lap_length = 0;
      for (size_t i = m.lap_start + 1; i < m.lap.size(); ++i) {
        lap_length += (m.lap[i] - m.lap[i - 1]).norm();
      }
      if (cameras && frame_index % 200 == 0) {
        spdlog::info(
            "mission: t = {:.1f} s: following keyframe {} of {} at ({:.2f}, {:.2f}), "
            "{} bays seen",
            t, m.follower_offset + m.follower->target(), m.lap.size(), pose_.x(), pose_.y(),
            m.candidates.size());
      }
      if (t - state_since_ > 30.0 + 3.0 * lap_length / std::max(0.05, cfg_.follow_speed)) {
        fail(fmt::format("following the keyframes took longer than {:.0f} s ({})", t - state_since_,
                         loc_->status()));
        break;
      }
      if (cameras) {
        const bool look = cameras->size() > 1;
        ++m.frames_in_follow;
        if (look && bay_source_ && frame_pose) {
          const SE2 at = *frame_pose;
          for (const SlotSighting& s : bay_source_->look(*cameras)) {
            motion::Bay b;
            b.type = s.type;
            for (int i = 0; i < 4; ++i) b.corners[i] = at * s.corners[i];
            BayCandidate* match = nullptr;
            for (auto& c : m.candidates) {
              if (same_bay(c.bay, b)) match = &c;
            }
            if (!match) {
              m.candidates.push_back({b, 0, 0, false});
              match = &m.candidates.back();
            }
            // Looks count from places apart: several views, not one view several times.
            if ((at.translation() - match->last_look).norm() < cfg_.look_spacing) continue;
            match->last_look = at.translation();
            const int n = match->empty_looks + match->occupied_looks + 1;
            for (int i = 0; i < 4; ++i) {
              match->bay.corners[i] += (b.corners[i] - match->bay.corners[i]) / n;
            }
            (s.occupied ? match->occupied_looks : match->empty_looks)++;
          }
          for (auto& c : m.candidates) {
            if (c.rejected || c.empty_looks < cfg_.confirm_looks ||
                c.occupied_looks * 2 >= c.empty_looks) {
              continue;
            }
            if ((c.bay.center() - pose_.translation()).norm() > cfg_.max_bay_distance) continue;
            c.rejected = true;  // tried once at most
            m.bay_lap_index = m.follower_offset + m.follower->target();
            ChosenBay chosen{c.bay, c.empty_looks, t};
            chosen.bay.id = static_cast<int>(tried_.size());
            tried_.push_back(chosen);
            m.park_phase = Impl::ParkPhase::kStop;
            m.phase_since = t;
            m.replans = 0;
            m.looked_inside = m.look_at_goal = m.stopped_short = false;
            m.rest_of_plan = {};
            ++m.attempts;
            transition(State::kPark,
                       fmt::format("empty {} bay confirmed after {} looks, centre ({:.2f}, {:.2f})",
                                   motion::bay_type_name(c.bay.type), c.empty_looks,
                                   c.bay.center().x(), c.bay.center().y()));
            brake();
            break;
          }
        }
      }
      if (state_ == State::kFollow && m.follower->finished()) {
        fail(fmt::format("no empty bay confirmed on the lap after the loop ({} bays seen)",
                         m.candidates.size()));
      }
      break;
    }

    case State::kPark: {
      const motion::Bay& bay = tried_.back().bay;
      if (t - state_since_ > cfg_.park_time_limit) {
        fail(fmt::format("parking took longer than {:.0f} s", cfg_.park_time_limit));
        break;
      }
      switch (m.park_phase) {
        case Impl::ParkPhase::kStop:
          brake();
          // Stand a moment so the pose is a camera fix, not dead reckoning.
          if (standing() && t - m.phase_since > 0.5 && frame_pose)
            m.park_phase = Impl::ParkPhase::kPlan;
          break;
        case Impl::ParkPhase::kPlan: {
          brake();
          motion::PlannerConfig pc;
          if (m.replans == 0) {
            pc.allow_forward_in = !cfg_.reverse_in;
          } else {
            // A correction from inside the bay: the same way in, no growth of the footprint.
            pc.allow_forward_in = !m.plan.reversed_in;
            pc.allow_reverse_in = m.plan.reversed_in;
            pc.safety_margin = -1.0;
          }
          const motion::PlanResult plan =
              motion::plan_parking(g_, pose_, bay, m.obstacles(&bay), pc);
          if (!plan.ok) {
            if (m.replans == 1 && m.stopped_short && !m.rest_of_plan.empty()) {
              // Short of the goal for the first look and no plan from there: the rest of the
              // first path (onto the goal planned from the aisle).
              m.tracker = std::make_unique<motion::PathTracker>(g_, m.rest_of_plan);
              m.rest_of_plan = {};
              m.park_phase = Impl::ParkPhase::kTrack;
              break;
            }
            if (m.replans > 0) {
              parked_pose_ = pose_;
              transition(State::kParked, "in the bay (no correction possible)");
              break;
            }
            const std::string why = "planning into the bay failed: " + plan.failure;
            if (m.attempts >= cfg_.max_park_attempts) {
              fail(why);
            } else if (start_follower(m.follower_offset, static_cast<int>(m.lap.size()),
                                      cfg_.follow_speed)) {
              transition(State::kFollow, why + "; looking further");
            } else {
              fail(why + "; no lap left");
            }
            break;
          }
          m.plan = plan;
          motion::Path path = plan.path;
          if (m.replans == 0 && bay_source_ && cfg_.look_short > 0 &&
              path.segments.back().length() > 2.0 * cfg_.look_short * g_.length) {
            // Stop short for the first look; the correction from there drives the rest.
            std::tie(path, m.rest_of_plan) =
                motion::split_last_segment(plan.path, cfg_.look_short * g_.length);
            m.look_at_goal = m.stopped_short = true;
          }
          m.tracker = std::make_unique<motion::PathTracker>(g_, path);
          m.park_phase = Impl::ParkPhase::kTrack;
          spdlog::info("mission: parking path {:.2f} m ({}, {} gear changes)", plan.path.length(),
                       plan.method, plan.path.gear_changes());
          break;
        }
        case Impl::ParkPhase::kTrack:
          cmd = m.tracker->update(pose_, vs.speed, vs.steering, dt > 0 ? dt : 0.02);
          if (m.tracker->done()) {
            m.park_phase = Impl::ParkPhase::kSettle;
            m.phase_since = t;
            brake();
          }
          break;
        case Impl::ParkPhase::kSettle: {
          brake();
          if (!standing() || t - m.phase_since < 0.5 || !frame_pose) break;
          if (m.look_due() && bay_source_) {
            // From inside, the cameras may see the back the aisle view did not reach (the car
            // hides the bay's own entrance line, not its back): the goal moves with it.
            const bool all = cameras && cameras->size() >= 2;
            // Wait a little for a frame with every camera; a camera link that sends the front
            // one alone gets no second look.
            if (!all && t - m.phase_since < 2.0) break;
            if (m.looked_inside) m.look_at_goal = false;  // this is the look at the goal
            m.looked_inside = true;
            SlotSighting in_car;
            in_car.type = bay.type;
            const SE2 inv = pose_.inverse();
            for (int i = 0; i < 4; ++i) in_car.corners[i] = inv * bay.corners[i];
            const BaySource::InsideLook seen =
                all ? bay_source_->look_inside(*cameras, in_car) : BaySource::InsideLook{};
            ChosenBay& c = tried_.back();
            if (seen.axis) {
              const Eigen::Vector2d ax = pose_.rotation() * *seen.axis;
              const double turn = std::acos(std::clamp(ax.dot(bay.axis()), -1.0, 1.0));
              c.bay = motion::with_axis_seen(bay, ax);
              spdlog::info("mission: from inside, the bay's axis turned {:.2f} deg",
                           turn * 180.0 / M_PI);
            }
            if (seen.depth) {
              // The back is the first line in from the entrance, over the looks too: deeper
              // in, the car hides what an earlier look saw, and what lies past the back may
              // read as one.
              const double depth =
                  c.back_seen ? std::min(*seen.depth, bay.depth_across()) : *seen.depth;
              if (!c.back_seen) c.aisle_depth = bay.depth();
              c.back_seen = true;
              c.bay = motion::with_back_at(bay, depth);
              spdlog::info("mission: from inside, the bay's back at {:.2f} m (was {:.2f} m)",
                           bay.depth(), c.aisle_depth);
            }
            if (seen.axis || seen.depth) {
              m.plan.goal = motion::bay_goal(g_, bay, m.plan.reversed_in);
            }
          }
          // Up to two corrections from inside the bay while the estimate is off by more than a
          // quarter of the bay's slack (as motion::park does).
          const double off = (pose_.translation() - m.plan.goal.translation()).norm();
          const double dth = std::abs(geometry::wrap_angle(pose_.theta() - m.plan.goal.theta()));
          const double tol = motion::correction_tolerance(g_, m.plan.goal, bay);
          if (m.replans < (m.stopped_short ? 3 : 2) && (off > tol || dth > 0.75 * M_PI / 180)) {
            ++m.replans;
            m.park_phase = Impl::ParkPhase::kPlan;
            break;
          }
          parked_pose_ = pose_;
          const double margin = motion::bay_margin(g_, pose_, bay);
          transition(State::kParked,
                     fmt::format("in the bay: estimated border distance {:.3f} m (need {:.3f})",
                                 margin, motion::required_margin(g_, bay)));
          break;
        }
      }
      break;
    }

    case State::kParked: {
      brake();
      cmd.direction = motion::Direction::kForward;
      if (t - state_since_ >= cfg_.parked_wait) {
        m.summon_phase = Impl::SummonPhase::kExit;
        m.tracker.reset();
        transition(State::kSummon, "the driver called the car to the pick-up point");
      }
      break;
    }

    case State::kSummon: {
      if (t - state_since_ > cfg_.summon_time_limit) {
        fail(fmt::format("summon took longer than {:.0f} s", cfg_.summon_time_limit));
        break;
      }
      if (m.summon_phase == Impl::SummonPhase::kExit && !m.tracker) {
        brake();
        // Out of the bay onto the lap some way past it, then along the keyframes. The lap after
        // the loop, [lap_start, end), is a loop itself: indices wrap.
        const int n = static_cast<int>(m.lap.size()) - m.lap_start;
        if (n < 4) {
          fail("too few keyframes on the lap to leave the bay along");
          break;
        }
        auto wrap = [&](int i) { return m.lap_start + ((i - m.lap_start) % n + n) % n; };
        const double R = g_.wheelbase / std::tan(g_.max_steer);
        double along = 0;
        int e = wrap(m.bay_lap_index);
        for (int steps = 0; steps < n && along < 2.5 * R + g_.length; ++steps) {
          along += (m.lap[wrap(e + 1)] - m.lap[e]).norm();
          e = wrap(e + 1);
        }
        m.exit_index = e;
        const Eigen::Vector2d dir = m.lap[wrap(e + 1)] - m.lap[e];
        const SE2 target(m.lap[e].x(), m.lap[e].y(), std::atan2(dir.y(), dir.x()));
        const motion::CollisionChecker checker(g_, m.obstacles(&tried_.back().bay),
                                               0.02 * g_.length);
        motion::PlannerConfig pc;
        motion::PlanResult plan = motion::plan_to_pose(
            g_, pose_, target, checker, pc, 0.5 * g_.length, motion::Direction::kForward);
        if (!plan.ok) {
          plan = motion::plan_to_pose(g_, pose_, target, checker, pc, 0.0,
                                      motion::Direction::kForward);
        }
        if (!plan.ok) {
          fail("no way out of the bay onto the lap: " + plan.failure);
          break;
        }
        m.tracker = std::make_unique<motion::PathTracker>(g_, plan.path);
      }
      if (m.summon_phase == Impl::SummonPhase::kExit) {
        cmd = m.tracker->update(pose_, vs.speed, vs.steering, dt > 0 ? dt : 0.02);
        if (m.tracker->done()) {
          // The keyframes from the exit to the pick-up point, then a few past it so the car
          // arrives heading as it left (RouteFollowerConfig::stop_index).
          const SE2 pickup;  // the mission frame's origin
          std::vector<Eigen::Vector2d> route;
          const int n = static_cast<int>(m.lap.size()) - m.lap_start;
          bool behind = false;
          for (int k = 1; k <= n; ++k) {
            const int i = m.lap_start + ((m.exit_index - m.lap_start + k) % n);
            const Eigen::Vector2d rel = pickup.inverse() * m.lap[i];
            // Lap keyframes just past the pick-up point (reached from behind it) belong after it.
            const bool near = rel.norm() < 3 * g_.length;
            if (near && rel.x() < -0.3 * g_.wheelbase) behind = true;
            if (near && behind && rel.x() >= -0.3 * g_.wheelbase) break;
            route.push_back(m.lap[i]);
          }
          route.push_back(pickup.translation());
          motion::RouteFollowerConfig rc;
          rc.speed = cfg_.follow_speed;
          rc.stop_index = static_cast<int>(route.size()) - 1;
          int guides = 0;
          for (const auto& p : m.lap) {
            const Eigen::Vector2d rel = pickup.inverse() * p;
            if (rel.x() > 0.3 * g_.wheelbase && rel.norm() < 3 * g_.length && guides < 5) {
              route.push_back(p);
              ++guides;
            }
          }
          if (rc.stop_index < 2) {
            fail("no keyframes between the bay and the pick-up point");
            break;
          }
          m.follower = std::make_unique<motion::RouteFollower>(route, g_, rc);
          m.summon_phase = Impl::SummonPhase::kRoute;
        }
      } else if (m.summon_phase == Impl::SummonPhase::kRoute) {
        follow_cmd();
        // A pick-up point just past a corner can lie inside the unreachable circles: rather than
        // reverse and retry there, stop and dock with a planned path.
        const bool stuck_near = cmd.direction == motion::Direction::kReverse &&
                                pose_.translation().norm() < 2 * g_.length;
        if (stuck_near && !m.follower->finished()) {
          if (!m.gave_up_route) {
            spdlog::info(
                "mission: t = {:.1f} s: the pick-up point is not reachable along the "
                "keyframes from here; docking",
                t);
          }
          m.gave_up_route = true;
          brake();
          if (!standing()) break;
        }
        if ((m.follower->finished() || stuck_near) && standing()) {
          keyframes_done_ = t;
          m.summon_phase = Impl::SummonPhase::kSettle;
          m.phase_since = t;
          // Beyond the paper: dock onto the pick-up pose with a planned path when the keyframes
          // alone left the car off by more than the tolerances (as motion::follow_and_return).
          const SE2 pickup;
          const double off = pose_.translation().norm();
          const double dth = std::abs(pose_.theta());
          if (cfg_.dock && (off > cfg_.dock_distance || dth > cfg_.dock_heading)) {
            const motion::CollisionChecker checker(g_, m.obstacles(), 0.02 * g_.length);
            motion::PlannerConfig pc;
            motion::PlanResult plan = motion::plan_to_pose(
                g_, pose_, pickup, checker, pc, 0.5 * g_.length, motion::Direction::kForward);
            if (!plan.ok) {
              plan = motion::plan_to_pose(g_, pose_, pickup, checker, pc, 0.0,
                                          motion::Direction::kForward);
            }
            if (plan.ok) {
              m.tracker = std::make_unique<motion::PathTracker>(g_, plan.path);
              m.summon_phase = Impl::SummonPhase::kDock;
              spdlog::info("mission: docking at the pick-up point from {:.1f} cm, {:.1f} deg off",
                           100 * off, deg(pose_.theta()));
            }
          }
        }
      } else if (m.summon_phase == Impl::SummonPhase::kDock) {
        cmd = m.tracker->update(pose_, vs.speed, vs.steering, dt > 0 ? dt : 0.02);
        if (m.tracker->done()) {
          m.summon_phase = Impl::SummonPhase::kSettle;
          m.phase_since = t;
        }
      } else {
        brake();
        if (standing() && t - m.phase_since > 0.3) {
          transition(State::kDone,
                     fmt::format("at the pick-up point: estimated {:.1f} cm, {:.1f} deg off",
                                 100 * pose_.translation().norm(), deg(pose_.theta())));
        }
      }
      break;
    }

    case State::kDone:
    case State::kFailed:
      brake();
      break;
  }
  if (finished()) brake();
  if (state_ == State::kExplore && cfg_.explore_by_driver) {
    vehicle::VehicleCommand c;
    c.brake = 1.0;
    if (driver_cmd_) c = *driver_cmd_;
    c.timestamp = t;
    vehicle_->send(c);
    return;
  }
  send(cmd);
}

}  // namespace valet::mission
