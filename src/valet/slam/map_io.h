#pragma once
// Map files: a versioned little-endian binary file, so a lot mapped once is reused on the next
// visit. Layout (docs/slam.md):
//   magic "VALETMAP" | u32 version | u32 reserved | u64 payload size | payload | u64 FNV-1a
// The payload holds the metadata, the keyframes (pose, keypoints, bearings, descriptors, point
// per keypoint, spanning-tree parent, loop edges) and the map points; observations and the
// covisibility graph are rebuilt on load.
#include <cstdint>
#include <filesystem>
#include <string>

#include "valet/slam/map.h"

namespace valet::slam {

struct MapMetadata {
  std::string geometry;   // the image geometry the map was built with, e.g. "cubemap 256"
  std::string source;     // free text: rig, camera, recording
  bool metric = false;    // a metric scale has been applied
  double scale = 1.0;     // the factor applied to reach metres (1 when not metric)
};

inline constexpr uint32_t kMapFileVersion = 1;

void save_map(const Map& map, const MapMetadata& meta, const std::filesystem::path& path);
// Throws InputError("<file>: <problem>") for missing, foreign, newer or corrupted files.
Map load_map(const std::filesystem::path& path, MapMetadata* meta = nullptr);

}  // namespace valet::slam
