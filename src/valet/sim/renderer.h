#pragma once
// Renders what each camera of a rig sees in a world: every pixel's bearing comes from the rig's
// own camera model (tabulated once in the vehicle frame), is moved by the vehicle pose and
// intersected with the ground, the boxes and (indoors) the ceiling.
#include <cstdint>
#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "valet/camera/rig.h"
#include "valet/geometry/se2.h"
#include "valet/sim/world.h"

namespace valet::sim {

struct RenderOptions {
  uint64_t seed = 1;           // sensor noise and per-camera exposure / white balance
  bool sensor_effects = true;  // false: no noise, vignetting or per-camera gains (clean images)
  bool own_body = true;        // draw the vehicle's own body where the cameras see it
  bool markings = true;        // false: floor without paint (for tests)
};

class Renderer {
 public:
  Renderer(const World& world, const camera::Rig& rig, const RenderOptions& options = {});
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // One BGR8 image per rig camera (rig order) at the vehicle pose T_world_vehicle on the ground.
  // `frame` seeds the sensor noise, so the same frame renders to the same bytes.
  void render(const geometry::SE2& pose, int frame, std::vector<cv::Mat>* images);
  // Motion blur: the average over poses spread across the exposure.
  void render(const std::vector<geometry::SE2>& poses, int frame, std::vector<cv::Mat>* images);

  const camera::Rig& rig() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace valet::sim
