#pragma once
// A rig: the vehicle's geometry and its named cameras with camera→vehicle poses.
// Vehicle frame ISO 8855: x forward, y left, z up, origin on the ground under the rear axle.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "valet/camera/camera_model.h"
#include "valet/geometry/se3.h"

namespace valet::camera {

struct VehicleGeometry {
  double length = 0;          // bumper to bumper, m
  double width = 0;           // body width without mirrors, m
  double wheelbase = 0;       // front to rear axle, m
  double track = 0;           // distance between the wheel centres of one axle, m
  double front_overhang = 0;  // front axle to front bumper, m
  double rear_overhang = 0;   // rear axle to rear bumper, m
  double max_steer = 0;       // maximum road-wheel angle of the virtual centre (bicycle) wheel, rad

  // Radius of the rear-axle centre's circle at full lock: wheelbase / tan(max_steer).
  double min_turning_radius() const;
  // Radius swept by the outer front corner at full lock (what must clear walls).
  double outer_turning_radius() const;
  // Footprint corners in the vehicle frame, counter-clockwise from front-left.
  std::vector<Eigen::Vector2d> footprint() const;
  // How far the footprint's centre sits ahead of the rear axle, m.
  double footprint_center_x() const;
};

struct RigCamera {
  std::string name;                // front, rear, left, right (others allowed)
  CameraPtr model;                 // intrinsics
  geometry::SE3 T_vehicle_camera;  // camera → vehicle
  // Optional ground homography kept from an import (3x3, row-major), see docs/rig-format.md.
  std::optional<Eigen::Matrix3d> ground_homography;
  std::string ground_homography_note;
};

struct Rig {
  std::string name;
  std::string description;
  VehicleGeometry vehicle;
  std::vector<RigCamera> cameras;

  // nullptr when absent.
  const RigCamera* find(const std::string& name) const;
  // Throws InputError when absent.
  const RigCamera& camera(const std::string& name) const;
};

// The four cameras every rig must have.
inline const std::vector<std::string>& required_cameras() {
  static const std::vector<std::string> names{"front", "rear", "left", "right"};
  return names;
}

// Loads a rig YAML file. Throws InputError("<file>: <field>: <problem>") on any bad input.
Rig load_rig(const std::filesystem::path& path);
// Same, from text; `source` names it in error messages.
Rig parse_rig(const std::string& yaml_text, const std::string& source);
// Writes a rig in the format load_rig reads.
void save_rig(const Rig& rig, const std::filesystem::path& path);
std::string rig_to_yaml(const Rig& rig);

// Worst pixel→bearing→pixel error over a grid of valid pixels (step in pixels).
double worst_round_trip_error(const CameraModel& cam, int step = 4);

}  // namespace valet::camera
