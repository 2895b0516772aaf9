#pragma once
// The world a scenario compiles into: painted pieces on the ground (convex shapes given as
// slabs, so a pixel's coverage can be filtered analytically), boxes for everything that stands
// up, ceiling lamps, and the ground truth written to world.json.
#include <Eigen/Core>
#include <array>
#include <vector>

#include <opencv2/core.hpp>

#include "valet/io/recording.h"
#include "valet/sim/scenario.h"

namespace valet::sim {

// lo <= n . p <= hi on the ground plane.
struct Slab {
  float nx = 1, ny = 0, lo = 0, hi = 0;
};

struct PaintPiece {
  std::array<Slab, 3> slabs;
  int slab_count = 0;
  Eigen::Vector3f color = Eigen::Vector3f::Zero();  // linear RGB
  float wear = 0;
  int marking = 0;       // index of the marking it belongs to (one bay line, one arrow, ...)
  Eigen::Vector4d bbox;  // xmin, ymin, xmax, ymax
  std::array<Eigen::Vector2d, 4> outline;  // corners (a triangle repeats its last)
};

enum class BoxKind { kWall, kPillar, kCurb, kCarBody, kCarGlass, kWheel, kPoster };

// An upright box: a rectangle on the ground rotated by `heading`, from z0 to z1.
struct Box {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  double heading = 0, c = 1, s = 0;  // cos and sin of heading
  Eigen::Vector2d half = Eigen::Vector2d::Zero();
  double z0 = 0, z1 = 1;
  Eigen::Vector3f color = Eigen::Vector3f::Zero();  // linear RGB
  BoxKind kind = BoxKind::kWall;
  int texture = -1;  // poster: index into World::textures, shown on its +x face
  int group = 0;     // boxes of one object share a group (culling)
};

struct BoxGroup {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  // bounding sphere
  double radius = 0;
  int first = 0, count = 0;  // range in World::boxes
};

struct Lamp {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Vector2d half = Eigen::Vector2d::Zero();  // of the lamp panel, axis aligned
};

struct World {
  Scenario scenario;
  std::vector<PaintPiece> pieces;
  int marking_count = 0;
  std::vector<Box> boxes;
  std::vector<BoxGroup> groups;
  std::vector<Lamp> lamps;
  std::vector<cv::Mat> textures;  // CV_32FC3 linear RGB posters and signs
  io::GtWorld gt;

  // Ground-plane outlines of the boxes that block the vehicle (every box touching the ground).
  std::vector<std::array<Eigen::Vector2d, 4>> obstacles() const;
};

// sRGB 0..1 to linear.
Eigen::Vector3f to_linear(const Color& srgb);

// Throws InputError when the scenario cannot be built (e.g. a poster on a missing wall).
World build_world(const Scenario& scenario);

}  // namespace valet::sim
