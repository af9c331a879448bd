#include "app/commands.h"

namespace pleno::app {

Action add_export_mesh_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand("export-mesh", "Mesh export (issue 7) [not built yet]");
  sub->allow_extras();
  return [] { return not_built_yet("export-mesh", "mesh export (issue 7)"); };
}

}  // namespace pleno::app
