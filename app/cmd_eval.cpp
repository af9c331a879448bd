#include "app/commands.h"

namespace pleno::app {

Action add_eval_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand("eval", "Evaluation (issue 5) [not built yet]");
  sub->allow_extras();
  return [] { return not_built_yet("eval", "evaluation (issue 5)"); };
}

}  // namespace pleno::app
