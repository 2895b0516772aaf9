// libFuzzer target for the scenario parser: anything may be rejected, nothing may crash.
#include <cstddef>
#include <cstdint>
#include <string>

#include "valet/common/error.h"
#include "valet/sim/scenario.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    valet::sim::parse_scenario(text, "fuzz");
  } catch (const valet::InputError&) {
  }
  return 0;
}
