#include "app/commands.h"

namespace pleno::app {

Action add_render_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand("render", "Rendering frames and videos (issue 7) [not built yet]");
  sub->allow_extras();
  return [] { return not_built_yet("render", "rendering frames and videos (issue 7)"); };
}

}  // namespace pleno::app
