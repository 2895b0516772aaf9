#pragma once
// Each subcommand lives in its own cmd_<name>.cc and registers itself on the top-level app.
// A command's callback throws valet::InputError for bad input (main prints the one line and
// exits 2) and returns normally on success.
#include <CLI/CLI.hpp>

namespace valet::cli {

void register_rig(CLI::App& app);
void register_avm(CLI::App& app);  // cmd_avm.cc: `valet avm` (surround views by LUT)
void register_sim(CLI::App& app);  // cmd_sim.cc: `valet sim render|map|generate`
void register_rig_import(CLI::App& rig_subcommand);  // cmd_calib.cc: `valet rig import`
void register_calibrate(CLI::App& app);              // cmd_calib.cc: `valet calibrate ...`
void register_detect(CLI::App& app);      // cmd_detect.cc: `valet detect slots|arrows|...`
void register_eval_slots(CLI::App& app);  // cmd_detect.cc: `valet eval slots|arrows`

void register_motion(CLI::App& app);  // cmd_motion.cc: `valet motion eval`, `valet sim park|follow`
void register_slam(CLI::App& app);    // cmd_slam.cc: `valet slam`, `valet eval traj`
void register_mission(CLI::App& app);  // cmd_mission.cc: `valet sim mission`
void register_odometry(CLI::App& app);  // cmd_odometry.cc: `valet odometry`

}  // namespace valet::cli
