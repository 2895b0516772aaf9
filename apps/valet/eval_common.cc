#include "eval_common.h"

namespace valet::cli {

CLI::App* ensure_eval(CLI::App& app) {
  const auto found =
      app.get_subcommands([](CLI::App* sub) { return sub->get_name() == "eval"; });
  if (!found.empty()) return found.front();
  CLI::App* eval = app.add_subcommand("eval", "evaluate outputs against ground truth");
  eval->require_subcommand(1);
  return eval;
}

}  // namespace valet::cli
