#pragma once
// A scenario: the lot a simulation runs in, as written in a scenario YAML file
// (docs/scenarios.md). Plain structs with defaults; world.h compiles them into render primitives.
#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

namespace valet::sim {

using Color = Eigen::Vector3d;  // linear-ish RGB, 0..1 (files hold 0..255)

struct Paint {
  double width = 0.1;                     // m
  Color color = Color(0.92, 0.92, 0.88);  // white paint
  double wear = 0.0;                      // 0 fresh .. 1 almost gone
  double gap = 0.0;                       // broken segments: fraction of length missing
};

struct BayRow {
  std::string type = "perpendicular";                // perpendicular | parallel | angled
  Eigen::Vector2d origin = Eigen::Vector2d::Zero();  // entrance end of the first split line
  double direction = 0.0;                            // rad, along the row (the aisle direction)
  std::string side = "left";  // bays extend to this side of the row's direction
  int count = 1;
  double bay_width = 2.5;   // along the row for perpendicular/parallel, across the bay for angled
  double depth = 5.0;       // from entrance to back
  double angle = M_PI / 3;  // angled: angle between the split lines and the row, rad
  bool base_line = true;
  std::vector<int> occupied;  // indices into the row that hold a parked car
  Paint paint;
};

struct ArrowSpec {
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  double heading = 0.0;                // rad, the driving direction it is read in
  std::string direction = "straight";  // left | right | straight
  double length = 4.0;                 // m, tail to tip along the heading
  double width = 0.0;                  // shaft width, m (0: length / 12)
  Paint paint;
};

struct LineSpec {
  Eigen::Vector2d start = Eigen::Vector2d::Zero(), end = Eigen::Vector2d::Zero();
  Paint paint;
};

struct WallSpec {
  Eigen::Vector2d from = Eigen::Vector2d::Zero(), to = Eigen::Vector2d::Zero();
  double height = 3.0, thickness = 0.2;
  Color color = Color(0.62, 0.6, 0.57);
};

struct PillarSpec {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  Eigen::Vector2d size = Eigen::Vector2d(0.6, 0.6);
  double height = 3.0;
  Color color = Color(0.7, 0.69, 0.66);
};

struct CurbSpec {
  Eigen::Vector2d from = Eigen::Vector2d::Zero(), to = Eigen::Vector2d::Zero();
  double height = 0.15, width = 0.2;
  Color color = Color(0.66, 0.65, 0.62);
};

struct CarSpec {
  Eigen::Vector3d pose = Eigen::Vector3d::Zero();         // x, y of the body centre; heading rad
  Eigen::Vector3d size = Eigen::Vector3d(4.5, 1.8, 1.5);  // length, width, height
  Color color = Color(0.5, 0.5, 0.55);
};

struct PosterSpec {
  std::string on = "wall";  // wall | pillar
  int index = 0;            // which wall or pillar
  double at = 0.0;          // wall: distance from its `from` end to the poster centre, m
  int face = 0;             // pillar: 0 +x, 1 +y, 2 -x, 3 -y; wall: 0 left side, 1 right side
  double z = 1.5;           // centre height, m
  Eigen::Vector2d size = Eigen::Vector2d(0.8, 1.0);  // width, height
  std::string kind = "poster";                       // poster | sign
  int seed = 0;
};

struct FloorSpec {
  std::string material = "asphalt";  // asphalt | concrete | epoxy | pavers
  Color color = Color(-1, -1, -1);   // base colour; negative: the material's default
  double texture = 1.0;              // strength of grain and mottling, 0..2
  double stains = 0.3;               // 0..1, density of oil stains and tyre marks
  double patches = 0.2;              // 0..1, density of repair patches
  double tile = 0.0;                 // concrete joints / paver size, m (0: material default)
  double texel = 0.0;                // baked texture resolution, m (0: automatic)
};

struct LightingSpec {
  std::string kind = "sun";       // sun | overcast | indoor
  double sun_azimuth = M_PI / 4;  // rad from +x (east) counter-clockwise, towards the sun
  double sun_elevation = 0.7;     // rad
  double sun = 1.0;               // direct light strength
  double ambient = 0.45;          // sky/ambient light strength
  // Indoor: a ceiling at `ceiling_height` with a grid of lights.
  double ceiling_height = 3.0;
  Eigen::Vector2d light_spacing = Eigen::Vector2d(6.0, 6.0);
  Eigen::Vector2d light_size = Eigen::Vector2d(1.2, 0.3);
  double light = 1.0;         // strength of the pools of light under each lamp
  double glare = 0.8;         // strength of the specular glare spot on the floor
  double glare_width = 0.06;  // rad, angular spread of the glare (floor roughness)
};

struct EffectsSpec {
  double noise = 2.0;                  // sigma of the sensor noise, 8-bit levels
  double exposure_jitter = 0.08;       // per-camera exposure spread (relative sigma)
  double white_balance_jitter = 0.04;  // per-camera colour gain spread (relative sigma)
  double vignetting = 0.35;            // 0 off .. 1 strong falloff at the image circle's edge
  int motion_blur = 0;                 // sub-frames averaged (0 or 1: off)
  double exposure_time = 0.02;         // s, spans the motion-blur sub-frames
};

struct RouteSpec {
  std::vector<Eigen::Vector2d> waypoints;  // closed loop, driven in order
  double speed = 1.0;                      // m/s cruise
  double lookahead = 0.0;                  // pure-pursuit look-ahead, m (0: 1.5 wheelbases)
};

struct Scenario {
  std::string name;
  std::string description;
  std::string rig;  // suggested rig file, relative to the scenario file or the project
  int seed = 1;     // texture, wear and sensor noise seed
  Eigen::Vector4d extent = Eigen::Vector4d(0, 0, 20, 20);  // xmin, ymin, xmax, ymax
  FloorSpec floor;
  LightingSpec lighting;
  EffectsSpec effects;
  double frame_rate = 10.0;  // Hz of the cameras
  Paint default_paint;
  std::vector<BayRow> bay_rows;
  std::vector<ArrowSpec> arrows;
  bool has_scale_line = false;
  LineSpec scale_line;
  std::vector<LineSpec> stop_lines;
  std::vector<LineSpec> lines;
  std::vector<WallSpec> walls;
  std::vector<PillarSpec> pillars;
  std::vector<CurbSpec> curbs;
  std::vector<CarSpec> cars;  // extra parked cars; occupied bays get one automatically
  std::vector<PosterSpec> posters;
  Eigen::Vector3d car_size = Eigen::Vector3d(4.5, 1.8, 1.5);  // cars put into occupied bays
  RouteSpec route;
  Eigen::Vector3d start = Eigen::Vector3d::Zero();  // x, y, heading rad
  Eigen::Vector3d dropoff = Eigen::Vector3d::Zero();
  Eigen::Vector3d summon = Eigen::Vector3d::Zero();
};

// Throws valet::InputError("<file>: <field>: <problem>") on any bad input; unknown keys are
// errors too, so typos do not pass silently.
Scenario load_scenario(const std::filesystem::path& path);
Scenario parse_scenario(const std::string& yaml_text, const std::string& source);
std::string scenario_to_yaml(const Scenario& s);
void save_scenario(const Scenario& s, const std::filesystem::path& path);

}  // namespace valet::sim
