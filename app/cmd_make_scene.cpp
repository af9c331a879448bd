#include "app/commands.h"

namespace pleno::app {

Action add_make_scene_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand("make-scene", "Write the built-in scene to disk (issue 2) [not built yet]");
  sub->allow_extras();
  return [] { return not_built_yet("make-scene", "write the built-in scene to disk (issue 2)"); };
}

}  // namespace pleno::app
