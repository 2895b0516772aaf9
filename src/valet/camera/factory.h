#pragma once
// Building camera models from named parameters (the rig file's intrinsics block).
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "valet/camera/camera_model.h"

namespace valet::camera {

struct ModelSpec {
  std::string model;  // kannala_brandt | ocam | pinhole_radtan | double_sphere
  int width = 0, height = 0;
  double max_fov_deg = 0;  // 0: the model's default
  std::map<std::string, double> scalars;               // fx, fy, cx, cy, k1 ... as named
  std::map<std::string, std::vector<double>> arrays;  // ocam: poly, inv_poly
};

// Throws InputError("<field>: <problem>") for unknown models, missing or invalid parameters.
std::unique_ptr<CameraModel> make_camera(const ModelSpec& spec);
ModelSpec spec_of(const CameraModel& cam);

}  // namespace valet::camera
