#include "valet/vehicle/command.h"

namespace valet::vehicle {

std::string gear_name(Gear g) {
  switch (g) {
    case Gear::kPark:
      return "park";
    case Gear::kReverse:
      return "reverse";
    case Gear::kNeutral:
      return "neutral";
    case Gear::kForward:
      return "forward";
  }
  return "park";
}

bool parse_gear(const std::string& name, Gear* gear) {
  for (Gear g : {Gear::kPark, Gear::kReverse, Gear::kNeutral, Gear::kForward}) {
    if (gear_name(g) == name) {
      *gear = g;
      return true;
    }
  }
  return false;
}

}  // namespace valet::vehicle
