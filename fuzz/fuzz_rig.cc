// libFuzzer target for the rig parser: anything may be rejected, nothing may crash.
#include <cstddef>
#include <cstdint>
#include <string>

#include "valet/camera/rig.h"
#include "valet/common/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    valet::camera::parse_rig(text, "fuzz");
  } catch (const valet::InputError&) {
  }
  return 0;
}
