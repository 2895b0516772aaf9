#pragma once
// The `valet eval` subcommand is shared by several tools (slots, arrows, trajectories): each
// attaches its own sub-subcommand to the one `eval` returned here.
#include <CLI/CLI.hpp>

namespace valet::cli {

// app's "eval" subcommand, created (requiring one sub-subcommand) on first use.
CLI::App* ensure_eval(CLI::App& app);

}  // namespace valet::cli
