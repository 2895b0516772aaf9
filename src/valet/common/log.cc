#include "valet/common/log.h"

#include <spdlog/sinks/stdout_color_sinks.h>

namespace valet {

bool init_logging(const std::string& level) {
  const auto lvl = spdlog::level::from_str(level);
  // from_str maps unknown names to "off"; only accept "off" when asked for it.
  if (lvl == spdlog::level::off && level != "off") return false;
  auto logger = spdlog::get("valet");
  if (!logger) logger = spdlog::stderr_color_mt("valet");
  logger->set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
  spdlog::set_default_logger(logger);
  spdlog::set_level(lvl);
  return true;
}

}  // namespace valet
