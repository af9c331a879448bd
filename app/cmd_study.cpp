// pleno study quadrature: rendering error against cost on analytic fields (core/study/quadrature_study.h).
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "app/commands.h"
#include "core/util/file_util.h"
#include "core/study/quadrature_study.h"

namespace pleno::app {

namespace {

struct StudyArgs {
  std::string out = "study-quadrature";
  int64_t rays = 4096;
  uint64_t seed = 1;
  bool json = false;
  float t_stop = kDefaultTransmittanceStop;
  std::vector<std::string> fields;
  int grid = 64;
};

int run_quadrature(const StudyArgs& a) {
  if (a.rays < 1) throw UsageError("study quadrature: --rays must be >= 1");
  QuadratureStudyOptions opt;
  opt.n_rays = a.rays;
  opt.seed = a.seed;
  opt.t_stop = a.t_stop;
  opt.fields = a.fields;
  opt.grid_resolution = a.grid;
  const std::vector<QuadratureRow> rows = run_quadrature_study(opt);
  const std::string md = quadrature_markdown(rows);
  std::filesystem::create_directories(a.out);
  const std::string dir = a.out + "/";
  const std::string header =
      "# Quadrature study: error against cost\n\n"
      "Command: pleno study quadrature --rays " +
      std::to_string(a.rays) + "\n\nRays: " + std::to_string(a.rays) +
      " per field; background (0.2, 0.3, 0.4); early termination at T < " + std::to_string(a.t_stop) +
      ".\n"
      "N: uniform = samples/ray; hierarchical = coarse samples (+2N fine); march_* = steps per box diagonal.\n"
      "march_* use the trainer's marcher (OccupancyGrid::march): march_exact through a 256^3 grid marked from the "
      "field's exact analytic support (an oracle grid), march_grid through a grid sampled from the density (" +
      std::to_string(a.grid) +
      "^3, dilated by one cell).\n"
      "Times are wall clock on this machine, including sampling, field evaluation and compositing.\n\n";
  write_file_atomic(dir + "quadrature.md", header + md);
  write_file_atomic(dir + "quadrature.csv", quadrature_csv(rows));
  write_quadrature_plot(dir + "quadrature.png", rows);
  std::fputs(md.c_str(), stdout);
  std::printf("\nwrote %squadrature.md, %squadrature.csv, %squadrature.png\n", dir.c_str(), dir.c_str(), dir.c_str());
  if (a.json) std::printf("%s\n", quadrature_json(rows).dump().c_str());
  return 0;
}

}  // namespace

Action add_study_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand("study", "Numerical studies of the renderer");
  sub->require_subcommand(1);
  auto args = std::make_shared<StudyArgs>();
  CLI::App* quad = sub->add_subcommand(
      "quadrature",
      "Error of colour/opacity against seconds per million rays for uniform, hierarchical and occupancy-guided "
      "sampling "
      "on analytic fields with closed-form integrals (slab, Gaussian blob, stiff shell, small object)");
  quad->add_option("--out", args->out, "Output directory (quadrature.md, .csv, .png)")->capture_default_str();
  quad->add_option("--rays", args->rays, "Rays per field")->capture_default_str()->check(CLI::PositiveNumber);
  quad->add_option("--seed", args->seed, "Seed of the ray set")->capture_default_str();
  quad->add_option("--t-stop", args->t_stop, "Early-termination transmittance")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  quad->add_option("--field", args->fields, "Only these fields")
      ->check(CLI::IsMember({"slab", "gaussian", "shell", "small_object"}));
  quad->add_option("--grid", args->grid, "Voxel occupancy grid resolution of march_grid")
      ->capture_default_str()
      ->check(CLI::Range(2, 512));
  quad->add_flag("--json", args->json, "Print the rows as one JSON object on the last line");
  return [args, quad] {
    if (quad->parsed()) return run_quadrature(*args);
    throw UsageError("study: choose a study: quadrature");
  };
}

}  // namespace pleno::app
