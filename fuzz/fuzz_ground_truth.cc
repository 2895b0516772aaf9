// libFuzzer target for the recording's ground truth: world.json and TUM trajectories.
#include <cstddef>
#include <cstdint>
#include <string>

#include "fuzz_file.h"
#include "valet/common/error.h"
#include "valet/io/recording.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    valet::io::world_from_json(text, "fuzz");
  } catch (const valet::InputError&) {
  }
  try {
    valet::io::load_tum(valet::fuzz::scratch_file(data, size, ".tum"));
  } catch (const valet::InputError&) {
  }
  return 0;
}
