#pragma once
// Each `pleno` subcommand lives in its own app/cmd_*.cpp: it declares its options on a CLI11
// subcommand and returns the action to run when that subcommand is chosen. Actions return the
// process exit code (0 ok, 1 runtime error); usage errors (2) are CLI11's and main's business.
#include <CLI/CLI.hpp>
#include <functional>
#include <string>

namespace pleno::app {

using Action = std::function<int()>;

Action add_view_command(CLI::App& root);
Action add_train_command(CLI::App& root);
Action add_eval_command(CLI::App& root);
Action add_bench_command(CLI::App& root);
Action add_render_command(CLI::App& root);
Action add_export_mesh_command(CLI::App& root);
Action add_fit_image_command(CLI::App& root);
Action add_study_command(CLI::App& root);
Action add_make_scene_command(CLI::App& root);
Action add_bake_command(CLI::App& root);
Action add_import_command(CLI::App& root);

// The job a bare `pleno` runs: the viewer training the built-in scene, or its headless
// equivalent when there is no display or no viewer.
int run_default_job();

// Thrown by actions for a usage problem CLI11 cannot see (e.g. an invalid option combination);
// main prints it with the command's usage hint and exits 2.
struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace pleno::app
