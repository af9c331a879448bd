#include "app/commands.h"

namespace pleno::app {

Action add_bench_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand("bench", "The training benchmark (issue 5) [not built yet]");
  sub->allow_extras();
  return [] { return not_built_yet("bench", "the training benchmark (issue 5)"); };
}

}  // namespace pleno::app
