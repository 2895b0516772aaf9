#pragma once
// For parsers that read files: the input is written to a per-process scratch file first.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

namespace valet::fuzz {

inline std::filesystem::path scratch_file(const std::uint8_t* data, std::size_t size,
                                          const char* ext) {
  const std::filesystem::path p = std::filesystem::temp_directory_path() /
                                  ("valet-fuzz-" + std::to_string(::getpid()) + ext);
  std::ofstream(p, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return p;
}

}  // namespace valet::fuzz
