#pragma once
// Scripted ground-truth drives that write recordings, and the top-view map of a lot.
#include <cstdint>
#include <filesystem>
#include <vector>

#include <opencv2/core.hpp>

#include "valet/camera/rig.h"
#include "valet/geometry/se2.h"
#include "valet/sim/scenario.h"
#include "valet/sim/world.h"

namespace valet::sim {

struct DriveOptions {
  int frames = 0;     // stop after this many frames (0: when the laps are done)
  double laps = 1.0;  // loops of the route
  uint64_t seed = 1;  // sensor noise and per-camera gains
  bool sensor_effects = true;
  int stride = 1;  // record every stride-th camera frame (previews of long drives)
};

struct DriveResult {
  int frames = 0;
  double distance = 0;  // m driven
  bool collided = false;
  double render_seconds = 0;  // wall time spent rendering
};

// Drives the route with a pure-pursuit follower feeding the bicycle model through the
// vehicle-command interface, renders every frame and writes a recording to `out`
// (docs/recording-format.md). Progress goes through valet::Progress.
DriveResult render_recording(const World& world, const camera::Rig& rig,
                             const std::filesystem::path& out, const DriveOptions& options);

// A contact sheet: `per_recording` evenly spaced frame sets of each recording, one row each
// with its cameras side by side at `thumb_width` pixels, labelled.
cv::Mat contact_sheet(const std::vector<std::filesystem::path>& recordings, int per_recording,
                      int thumb_width = 320);

// Top view: floor, bays (occupied ones shaded), arrows, scale line, objects, route, start.
// (pixels_per_metre 0: about 1400 pixels across.)
cv::Mat draw_map(const World& world, double pixels_per_metre = 0);

// Where draw_map puts world points: pixel = ((x - x0), (y1 - y)) * ppm; px() is in the 1/8-pixel
// fixed point of OpenCV's drawing functions with shift 3.
struct MapFrame {
  double x0 = 0, y1 = 0, ppm = 1;
  cv::Size size;
  cv::Point px(const Eigen::Vector2d& world) const;
};
MapFrame map_frame(const World& world, double pixels_per_metre = 0);

// A drive drawn over draw_map's image: forward green, reverse red, footprints at gear changes and
// about every 1.5 vehicle lengths, the start (white) and the end (yellow).
struct DrivenPose {
  geometry::SE2 pose;
  double speed = 0;  // m/s, negative in reverse
};
void draw_drive(const MapFrame& frame, const camera::VehicleGeometry& vehicle,
                const std::vector<DrivenPose>& drive, cv::Mat* map);

}  // namespace valet::sim
