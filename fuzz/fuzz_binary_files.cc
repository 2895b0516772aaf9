// libFuzzer target for the binary files: look-up tables and SLAM maps. Foreign, truncated and
// lying headers (sizes far beyond the file) must be refused, never crash or exhaust memory.
#include <cstddef>
#include <cstdint>

#include "fuzz_file.h"
#include "valet/common/error.h"
#include "valet/slam/map_io.h"
#include "valet/surround/lut.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto path = valet::fuzz::scratch_file(data, size, ".bin");
  try {
    valet::surround::Lut::load(path);
  } catch (const valet::InputError&) {
  }
  try {
    valet::slam::load_map(path);
  } catch (const valet::InputError&) {
  }
  return 0;
}
