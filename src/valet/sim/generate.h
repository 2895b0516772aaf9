#pragma once
// Randomized scenarios for benchmark sets nobody tuned for: layout, bay types, occupancy, wear,
// materials and lighting all drawn from one seed, scaled to the rig's vehicle.
#include <cstdint>
#include <string>

#include "valet/camera/rig.h"
#include "valet/sim/scenario.h"

namespace valet::sim {

// kind: "indoor" or "outdoor" (InputError otherwise). `rig_path` is recorded in the scenario.
Scenario generate_scenario(uint64_t seed, const std::string& kind, const camera::Rig& rig,
                           const std::string& rig_path = "");

}  // namespace valet::sim
