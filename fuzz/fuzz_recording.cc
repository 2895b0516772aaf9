// libFuzzer target for a recording folder's frames.csv (with a valid rig.yaml beside it).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "valet/common/error.h"
#include "valet/io/recording.h"

namespace fs = std::filesystem;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() / ("valet-fuzz-rec-" + std::to_string(::getpid()));
    fs::create_directories(d);
    fs::copy_file(VALET_SOURCE_DIR "/data/rigs/rideon.yaml", d / "rig.yaml",
                  fs::copy_options::overwrite_existing);
    return d;
  }();
  std::ofstream(dir / "frames.csv", std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  try {
    const valet::io::RecordingReader r(dir);
    if (r.frame_count() > 0) r.frame(0);
  } catch (const valet::InputError&) {
  }
  return 0;
}
