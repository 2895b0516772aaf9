// The `valet` command: parses the command line and hands over to the subcommands.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <string>

#include "commands.h"
#include "valet/common/error.h"
#include "valet/common/log.h"
#include "valet/common/progress.h"

int main(int argc, char** argv) {
  CLI::App app{"Valet: camera-only autonomous valet parking with four fisheye cameras"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("valet ") + VALET_VERSION);
  std::string log_level = "info";
  bool quiet = false;
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error, critical or off")
      ->capture_default_str();
  app.add_flag("--quiet", quiet, "no progress output");
  app.parse_complete_callback([&]() {
    if (!valet::init_logging(log_level)) {
      throw CLI::ValidationError("--log-level", "unknown level '" + log_level + "'");
    }
    valet::Progress::set_enabled(!quiet);
  });

  valet::cli::register_rig(app);
  valet::cli::register_avm(app);
  valet::cli::register_sim(app);
  valet::cli::register_motion(app);   // after register_sim: adds `sim park` and `sim follow`
  valet::cli::register_mission(app);  // after register_sim: adds `sim mission`
  valet::cli::register_calibrate(app);
  valet::cli::register_detect(app);
  valet::cli::register_eval_slots(app);
  valet::cli::register_slam(app);
  valet::cli::register_odometry(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);  // prints help or the usage error
    return rc == 0 ? 0 : 2;
  } catch (const valet::InputError& e) {
    std::fprintf(stderr, "valet: error: %s\n", e.what());
    return 2;
  } catch (const std::filesystem::filesystem_error& e) {
    // An output folder that cannot be made (read-only, a file in the way): the user's input.
    std::fprintf(stderr, "valet: error: %s: %s\n", e.path1().string().c_str(),
                 e.code().message().c_str());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "valet: internal error: %s\n", e.what());
    return 3;
  }
  return 0;
}
