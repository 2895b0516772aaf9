#pragma once
// Logging goes through spdlog to standard error; the CLI sets the level with --log-level.
#include <spdlog/spdlog.h>

#include <string>

namespace valet {

// Sets up the stderr logger. Returns false (and changes nothing) for an unknown level name.
bool init_logging(const std::string& level);

}  // namespace valet
