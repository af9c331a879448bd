#include <cstdio>
#include <cstdlib>

#include "app/commands.h"

namespace pleno::app {

namespace {
bool have_display() {
  const char* x = std::getenv("DISPLAY");
  const char* w = std::getenv("WAYLAND_DISPLAY");
  return (x && *x) || (w && *w);
}
}  // namespace

int run_default_job() {
  std::fprintf(stderr, "pleno: %s; running the headless equivalent instead.\n",
               have_display() ? "the viewer is not built yet" : "no display (DISPLAY/WAYLAND_DISPLAY unset)");
  return not_built_yet("train", "training (issue 5)");
}

Action add_view_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand("view", "Open the viewer (trains the built-in scene by default)");
  sub->allow_extras();
  return [] { return run_default_job(); };
}

}  // namespace pleno::app
