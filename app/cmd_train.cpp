#include "app/commands.h"

namespace pleno::app {

Action add_train_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand("train", "Training real scenes (issue 5) [not built yet]");
  sub->allow_extras();
  return [] { return not_built_yet("train", "training real scenes (issue 5)"); };
}

}  // namespace pleno::app
