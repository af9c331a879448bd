#include "app/commands.h"

namespace pleno::app {

Action add_study_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand("study", "The quadrature study (issue 4) [not built yet]");
  sub->allow_extras();
  return [] { return not_built_yet("study", "the quadrature study (issue 4)"); };
}

}  // namespace pleno::app
