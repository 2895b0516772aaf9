#include <gtest/gtest.h>

#include <algorithm>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "valet/camera/rig.h"
#include "valet/common/error.h"
#include "valet/sim/generate.h"
#include "valet/sim/scenario.h"
#include "valet/sim/sim_vehicle.h"
#include "valet/sim/world.h"

namespace valet::sim {
namespace {

const std::string kMinimal = R"(
name: tiny
extent: [0, 0, 20, 12]
bay_rows:
  - {type: perpendicular, origin: [2, 6], side: left, count: 3, occupied: [1]}
arrows:
  - {position: [10, 3], heading_deg: 90, direction: left}
route:
  waypoints: [[2, 3], [18, 3], [18, 10], [2, 10]]
start: [3, 3, 0]
)";

std::string error_of(const std::string& text) {
  try {
    parse_scenario(text, "s.yaml");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

std::string replace(std::string s, const std::string& from, const std::string& to) {
  const size_t p = s.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  return p == std::string::npos ? s : s.replace(p, from.size(), to);
}

TEST(Scenario, ParsesMinimalWithDefaults) {
  const Scenario s = parse_scenario(kMinimal, "s.yaml");
  EXPECT_EQ(s.name, "tiny");
  ASSERT_EQ(s.bay_rows.size(), 1u);
  EXPECT_EQ(s.bay_rows[0].count, 3);
  EXPECT_DOUBLE_EQ(s.bay_rows[0].bay_width, 2.5);
  EXPECT_NEAR(s.arrows[0].heading, M_PI / 2, 1e-12);
  EXPECT_EQ(s.floor.material, "asphalt");
  EXPECT_EQ(s.route.waypoints.size(), 4u);
  EXPECT_DOUBLE_EQ(s.dropoff.x(), 3.0);  // defaults to the start
  const World w = build_world(s);
  ASSERT_EQ(w.gt.bays.size(), 3u);
  EXPECT_TRUE(w.gt.bays[1].occupied);
  EXPECT_FALSE(w.gt.bays[0].occupied);
  // Bay corners: entrance at y = 6, back at y = 11, 2.5 m apart.
  EXPECT_NEAR(w.gt.bays[0].corners[0].x(), 2.0, 1e-12);
  EXPECT_NEAR(w.gt.bays[0].corners[1].x(), 4.5, 1e-12);
  EXPECT_NEAR(w.gt.bays[0].corners[2].y(), 11.0, 1e-12);
  EXPECT_EQ(w.groups.size(), 1u);  // the parked car
}

TEST(Scenario, BadInputNamesFileFieldAndProblem) {
  EXPECT_EQ(error_of(replace(kMinimal, "name: tiny", "")), "s.yaml: name: missing");
  EXPECT_EQ(error_of(replace(kMinimal, "type: perpendicular", "type: diagonal")),
            "s.yaml: bay_rows[0].type: 'diagonal' is not one of perpendicular, parallel, angled");
  EXPECT_EQ(error_of(kMinimal + "floor: {materal: epoxy}\n"), "s.yaml: floor.materal: unknown key");
  EXPECT_EQ(error_of(replace(kMinimal, "[0, 0, 20, 12]", "[0, 0, 20]")),
            "s.yaml: extent: expected a list of 4 numbers");
  EXPECT_EQ(error_of(replace(kMinimal, "occupied: [1]", "occupied: [3]")),
            "s.yaml: bay_rows[0].occupied: bay index 3 not in 0..2");
  EXPECT_EQ(error_of(replace(kMinimal, "count: 3", "count: -1")),
            "s.yaml: bay_rows[0].count: value -1 outside [1, 1000]");
  EXPECT_EQ(error_of(replace(kMinimal, "[[2, 3], [18, 3], [18, 10], [2, 10]]", "[[2, 3]]")),
            "s.yaml: route.waypoints: expected a loop of >= 3 points");
  EXPECT_EQ(error_of(replace(kMinimal, "start: [3, 3, 0]", "")), "s.yaml: start: missing");
  EXPECT_EQ(error_of(kMinimal + "posters: [{on: pillar, index: 0}]\n"),
            "s.yaml: posters[0].index: no pillar 0 (there are 0)");
  EXPECT_EQ(error_of(replace(kMinimal, "direction: left", "direction: up")),
            "s.yaml: arrows[0].direction: 'up' is not one of left, right, straight");
  EXPECT_EQ(error_of(replace(kMinimal, "heading_deg: 90", "heading_deg: north")),
            "s.yaml: arrows[0].heading_deg: expected a number");
  const std::string syntax = error_of("name: x\nextent: [0, 0\n");
  EXPECT_EQ(syntax.rfind("s.yaml: line ", 0), 0u) << syntax;
  EXPECT_EQ(error_of("- a\n- b\n"), "s.yaml: expected a YAML map at the top");
  EXPECT_EQ(error_of(kMinimal + "floor: {[a, b]: 1}\n"), "s.yaml: floor: keys must be plain names");
  EXPECT_THROW(load_scenario("/nonexistent/lot.yaml"), InputError);
}

TEST(Scenario, YamlRoundTrip) {
  const Scenario a = load_scenario(VALET_SOURCE_DIR "/scenarios/rideon-indoor.yaml");
  const Scenario b = parse_scenario(scenario_to_yaml(a), "round-trip");
  EXPECT_EQ(b.name, a.name);
  ASSERT_EQ(b.bay_rows.size(), a.bay_rows.size());
  for (size_t i = 0; i < a.bay_rows.size(); ++i) {
    EXPECT_EQ(b.bay_rows[i].type, a.bay_rows[i].type);
    EXPECT_EQ(b.bay_rows[i].occupied, a.bay_rows[i].occupied);
    EXPECT_NEAR(b.bay_rows[i].angle, a.bay_rows[i].angle, 1e-9);
    EXPECT_NEAR(b.bay_rows[i].paint.wear, a.bay_rows[i].paint.wear, 1e-9);
  }
  EXPECT_EQ(b.arrows.size(), a.arrows.size());
  EXPECT_EQ(b.posters.size(), a.posters.size());
  EXPECT_NEAR(b.lighting.glare_width, a.lighting.glare_width, 1e-9);
  EXPECT_NEAR(b.start.z(), a.start.z(), 1e-9);
  const World wa = build_world(a), wb = build_world(b);
  ASSERT_EQ(wa.gt.bays.size(), wb.gt.bays.size());
  for (size_t i = 0; i < wa.gt.bays.size(); ++i) {
    for (int k = 0; k < 4; ++k) {
      EXPECT_NEAR((wa.gt.bays[i].corners[k] - wb.gt.bays[i].corners[k]).norm(), 0, 1e-6);
    }
  }
}

TEST(Scenario, ShippedScenariosAreComplete) {
  for (const char* name : {"rideon-indoor", "rideon-outdoor", "passenger-lot"}) {
    SCOPED_TRACE(name);
    const Scenario s = load_scenario(std::string(VALET_SOURCE_DIR "/scenarios/") + name + ".yaml");
    const World w = build_world(s);
    std::set<std::string> dirs;
    for (const auto& a : w.gt.arrows) dirs.insert(a.direction);
    EXPECT_TRUE(dirs.count("left") && dirs.count("right"));
    int occupied = 0;
    for (const auto& b : w.gt.bays) occupied += b.occupied;
    EXPECT_GT(occupied, 0);
    EXPECT_LT(occupied, static_cast<int>(w.gt.bays.size()));
    EXPECT_TRUE(w.gt.scale_line.has_value());
    const camera::Rig rig = camera::load_rig(std::string(VALET_SOURCE_DIR "/scenarios/") + s.rig);
    SimVehicle car(rig.vehicle, limits_for(rig.vehicle),
                   geometry::SE2(s.start.x(), s.start.y(), s.start.z()), w.obstacles());
    EXPECT_FALSE(car.collides(car.pose()));
  }
}

// The scripted drive of `valet sim render`: one lap of the route without touching anything.
void drive_lap(const Scenario& s, const camera::Rig& rig) {
  const World w = build_world(s);
  SimVehicle car(rig.vehicle, limits_for(rig.vehicle),
                 geometry::SE2(s.start.x(), s.start.y(), s.start.z()), w.obstacles());
  const double wb = rig.vehicle.wheelbase;
  RouteFollower f(s.route.waypoints,
                  s.route.lookahead > 0 ? s.route.lookahead : 1.5 * wb + 0.5 * s.car_size.y(),
                  s.route.speed);
  for (int i = 0; i < 20000 && f.progress() < f.loop_length(); ++i) {
    car.send(f.command(car.pose(), wb, car.limits().max_steer, car.time()));
    car.step(0.1);
    ASSERT_FALSE(car.state().fault) << s.name << " at " << car.pose().x() << ", " << car.pose().y();
  }
  EXPECT_GE(f.progress(), f.loop_length()) << s.name;
}

TEST(Scenario, ShippedRoutesDriveWithoutCollision) {
  for (const char* name : {"rideon-indoor", "rideon-outdoor", "passenger-lot"}) {
    const Scenario s = load_scenario(std::string(VALET_SOURCE_DIR "/scenarios/") + name + ".yaml");
    drive_lap(s, camera::load_rig(std::string(VALET_SOURCE_DIR "/scenarios/") + s.rig));
  }
}

// The edge rows' bays end at the wall's or the curb's inner face, their base lines painted whole
// before it, not under it (the cameras read a bay's back where its paint ends; a bay under the
// wall cannot be parked in to its end).
TEST(Generate, BaysEndAtTheWallsAndCurbsFaces) {
  for (const char* rig_name : {"rideon", "passenger"}) {
    const camera::Rig rig =
        camera::load_rig(std::string(VALET_SOURCE_DIR "/data/rigs/") + rig_name + ".yaml");
    for (uint64_t seed = 201; seed <= 204; ++seed) {
      for (const char* kind : {"indoor", "outdoor"}) {
        const Scenario s = generate_scenario(seed, kind, rig);
        const World w = build_world(s);
        std::vector<std::tuple<Eigen::Vector2d, Eigen::Vector2d, double>> edges;
        for (const auto& wl : s.walls) edges.emplace_back(wl.from, wl.to, 0.5 * wl.thickness);
        for (const auto& c : s.curbs) edges.emplace_back(c.from, c.to, 0.5 * c.width);
        double closest = 1e9;
        for (const auto& b : w.gt.bays) {
          for (const Eigen::Vector2d& p : b.corners) {
            for (const auto& [a, e, half] : edges) {
              const Eigen::Vector2d d = e - a;
              const double u = std::clamp((p - a).dot(d) / d.squaredNorm(), 0.0, 1.0);
              closest = std::min(closest, (p - (a + u * d)).norm() - half);
            }
          }
        }
        // Corners lie on the lines' centres: the base line's half width on the floor before the
        // face, and no more (the edge rows reach the edge).
        const double hw = 0.5 * s.default_paint.width;
        EXPECT_GE(closest, hw - 1e-9) << rig_name << " " << kind << " " << seed;
        EXPECT_LT(closest, hw + 0.01) << rig_name << " " << kind << " " << seed;
      }
    }
  }
}

TEST(Generate, CoversKindsBayTypesAndOccupancy) {
  const camera::Rig rig = camera::load_rig(VALET_SOURCE_DIR "/data/rigs/rideon.yaml");
  std::set<std::string> types, materials, lights;
  int occupied = 0, empty = 0;
  for (uint64_t seed = 1; seed <= 12; ++seed) {
    for (const char* kind : {"indoor", "outdoor"}) {
      const Scenario s = generate_scenario(seed, kind, rig);
      const Scenario back = parse_scenario(scenario_to_yaml(s), "generated");
      const World w = build_world(back);
      for (const auto& b : w.gt.bays) {
        types.insert(b.type);
        (b.occupied ? occupied : empty)++;
      }
      materials.insert(s.floor.material);
      lights.insert(s.lighting.kind);
      SimVehicle car(rig.vehicle, limits_for(rig.vehicle),
                     geometry::SE2(s.start.x(), s.start.y(), s.start.z()), w.obstacles());
      EXPECT_FALSE(car.collides(car.pose())) << kind << " " << seed;
      drive_lap(back, rig);
    }
  }
  EXPECT_EQ(types.size(), 3u);
  EXPECT_GT(occupied, 0);
  EXPECT_GT(empty, 0);
  EXPECT_EQ(lights.size(), 3u);
  EXPECT_GE(materials.size(), 3u);
  EXPECT_THROW(generate_scenario(1, "underwater", rig), InputError);
  // Same seed, same scenario.
  EXPECT_EQ(scenario_to_yaml(generate_scenario(5, "indoor", rig)),
            scenario_to_yaml(generate_scenario(5, "indoor", rig)));
}

}  // namespace
}  // namespace valet::sim
