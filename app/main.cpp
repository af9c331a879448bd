// pleno <command> [options]: the command-line entry point. Wires the commands in app/cmd_*.cpp;
// maps errors to exit codes (0 ok, 1 runtime error with a one-line message, 2 usage error).
#include <malloc.h>

#include <cstdio>
#include <exception>
#include <string>
#include <utility>
#include <vector>

#include "app/commands.h"
#include "core/util/error.h"

int main(int argc, char** argv) {
  using namespace pleno::app;
  // Training allocates and frees buffers of tens of MB every step. glibc would serve each from a
  // fresh mmap (its dynamic threshold stops at 32 MB) and the kernel would zero-fill every page
  // again: keep such blocks in the heap instead (measured: page faults were ~20% of a step).
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  CLI::App root{"Pleno: a desktop NeRF studio for the CPU. Run without a command to open the viewer on the built-in scene."};
  root.name("pleno");
  root.require_subcommand(0, 1);
  root.set_version_flag("--version", "pleno 0.1.0");

  std::vector<std::pair<CLI::App*, Action>> commands;
  auto add = [&](Action (*adder)(CLI::App&)) {
    Action a = adder(root);
    commands.emplace_back(root.get_subcommands({}).back(), std::move(a));
  };
  add(add_view_command);
  add(add_train_command);
  add(add_eval_command);
  add(add_bench_command);
  add(add_render_command);
  add(add_export_mesh_command);
  add(add_fit_image_command);
  add(add_study_command);
  add(add_make_scene_command);
  add(add_bake_command);
  add(add_import_command);

  try {
    root.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help / --version exit 0 and print to stdout; real usage errors exit 2 on stderr.
    if (e.get_exit_code() == 0) return root.exit(e);
    std::fprintf(stderr, "pleno: %s\n", e.what());
    std::fprintf(stderr, "Run 'pleno --help' or 'pleno <command> --help' for usage.\n");
    return 2;
  }

  try {
    for (auto& [sub, action] : commands)
      if (sub->parsed()) return action();
    return run_default_job();
  } catch (const UsageError& e) {
    std::fprintf(stderr, "pleno: %s\n", e.what());
    return 2;
  } catch (const pleno::Error& e) {
    std::fprintf(stderr, "pleno: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pleno: error: %s\n", e.what());
    return 1;
  }
}
