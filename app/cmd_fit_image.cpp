#include "app/commands.h"

namespace pleno::app {

Action add_fit_image_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand("fit-image", "The 2D image-fitting exercise (issue 3) [not built yet]");
  sub->allow_extras();
  return [] { return not_built_yet("fit-image", "the 2D image-fitting exercise (issue 3)"); };
}

}  // namespace pleno::app
