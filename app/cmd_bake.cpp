// pleno bake SNAPSHOT --out SCENE.glb: the field baked into a textured mesh with view-dependent
// texture terms (core/export/bake.h), for real-time viewing (`pleno view SCENE.glb`) and any
// glTF viewer (the diffuse texture).
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>

#include "app/commands.h"
#include "app/progress.h"
#include "core/data/dataset_io.h"
#include "core/export/bake.h"
#include "core/nerf/snapshot.h"
#include "core/nerf/trainer.h"
#include "core/util/error.h"

namespace pleno::app {

namespace {

struct BakeArgs {
  std::string snapshot, out, data;
  int downscale = 0;  // 0: the snapshot's own (with its dataset), else 1
  BakeOptions o;
  bool json = false;
};

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

int run_bake(BakeArgs a) {
  const double t0 = now_seconds();
  Snapshot snap = load_snapshot(a.snapshot);
  std::unique_ptr<NerfModel> model = model_from_snapshot(snap);
  ModelBakeSource source(*model);
  // The training photographs: given, or the dataset the snapshot was trained on when it still
  // loads, with the options it was trained with (a bake without them is ~2 dB worse on
  // lego_half, bench/RESULTS.md); "none": without.
  std::string data_spec = a.data;
  const bool from_snapshot = data_spec.empty();
  DatasetOptions dopts;
  if (from_snapshot) {
    const RecordedDataset rec = recorded_dataset(snap.config, a.snapshot);
    data_spec = rec.spec;
    dopts = rec.options;
    if (data_spec.empty())
      std::fprintf(stderr, "bake: the snapshot does not name its dataset; baking from the field alone (--data DATASET: "
                           "fitted to its photographs)\n");
  }
  if (data_spec == "none") data_spec.clear();
  if (a.downscale > 0) dopts.downscale = a.downscale;
  dopts.skip_missing_images = true;
  if (!data_spec.empty()) {
    try {
      const Dataset data = load_dataset(data_spec, dopts);
      add_training_views(data, &a.o);
      if (a.o.cameras.empty()) throw Error(error_text(data_spec, "train", "the dataset has no training cameras"));
      if (from_snapshot && !a.o.refine_views.empty())
        std::fprintf(stderr, "bake: fitting to the snapshot's training photographs, %s (%zu views at downscale %d; --data "
                             "none: without)\n",
                     data_spec.c_str(), a.o.refine_views.size(), dopts.downscale);
      else if (from_snapshot)
        std::fprintf(stderr, "bake: view terms from the cameras of %s (%zu); no photograph refined against (%s)\n",
                     data_spec.c_str(), a.o.cameras.size(),
                     a.o.refine_iterations <= 0 ? "--refine 0" : "none is a pinhole view");
    } catch (const std::exception& e) {
      // A dataset named by the snapshot that does not load any more (moved, changed, too large)
      // is a note: the bake still has the field. One given with --data must load.
      if (!from_snapshot) throw;
      a.o.cameras.clear();
      a.o.refine_views.clear();
      std::fprintf(stderr, "bake: the snapshot's dataset does not load (%s); baking from the field alone\n", e.what());
    }
  }
  std::string last_stage;
  a.o.progress = [&](const std::string& stage, double f) {
    const double el = now_seconds() - t0;
    if (stage != last_stage || f >= 1.0) {
      std::fprintf(stderr, "bake: %-8s %3.0f%%  elapsed %s\n", stage.c_str(), 100 * f, format_duration(el).c_str());
      last_stage = stage;
    }
  };
  BakeStats st;
  BakedScene scene;
  try {
    scene = bake(source, a.o, &st);
  } catch (const BakeCancelled&) {
    throw;
  } catch (const Error& e) {
    throw Error(error_text(a.snapshot, "", e.what()));
  }
  const double t_write = now_seconds();
  write_baked_glb(a.out, scene);
  const double seconds = now_seconds() - t0;
  const auto bytes = std::filesystem::file_size(a.out);
  std::printf("baked %s: %lld triangles (%lld from marching cubes at resolution %d, density %.3g), %dx%d textures (%d texels per "
              "triangle cell), degree %d, fit RMSE %.4f\n",
              a.out.c_str(), (long long)st.triangles, (long long)st.triangles_marched, st.resolution, st.threshold,
              a.o.texture_size, a.o.texture_size, st.cell, a.o.degree, st.fit_rmse);
  std::printf("times: surface %.1f s, simplify %.1f s, texels %.1f s, write %.1f s, total %.1f s; file %.1f MB\n",
              st.seconds_surface, st.seconds_simplify, st.seconds_texels, now_seconds() - t_write, seconds,
              double(bytes) / 1e6);
  if (!a.o.refine_views.empty() && a.o.unseen_weight < 1)
    std::printf("visibility: %lld of the %lld marched triangles seen by no photograph (weight %g in simplification, "
                "%.1f s); %lld of the %lld baked triangles shown by none\n",
                (long long)st.triangles_unseen_marched, (long long)st.triangles_marched, a.o.unseen_weight,
                st.seconds_visibility, (long long)st.triangles_unseen, (long long)st.triangles);
  if (st.refine_pixels > 0)
    std::printf("refined against %zu photographs (%lld pixels) in %.1f s: RMSE %.4f -> %.4f\n", a.o.refine_views.size(),
                (long long)st.refine_pixels, st.seconds_refine, st.refine_rmse_before, st.refine_rmse_after);
  if (a.json) {
    nlohmann::json j = {{"triangles", st.triangles}, {"seconds", seconds},    {"bytes", bytes},
                        {"degree", a.o.degree},       {"texture_size", a.o.texture_size}, {"fit_rmse", st.fit_rmse},
                        {"cell", st.cell}, {"resolution", st.resolution}, {"refine_pixels", st.refine_pixels},
                        {"refine_rmse_before", st.refine_rmse_before}, {"refine_rmse_after", st.refine_rmse_after},
                        {"triangles_unseen", st.triangles_unseen}, {"triangles_unseen_marched", st.triangles_unseen_marched}};
    std::printf("%s\n", j.dump().c_str());
  }
  return 0;
}

}  // namespace

Action add_bake_command(CLI::App& root) {
  auto a = std::make_shared<BakeArgs>();
  CLI::App* sub = root.add_subcommand(
      "bake", "Bake a snapshot into a textured mesh (.glb) for real-time viewing: pleno view SCENE.glb");
  sub->add_option("SNAPSHOT", a->snapshot, "Snapshot file (.pleno)")->required();
  sub->add_option("--out", a->out, "Output glTF binary (.glb)")->required();
  sub->add_option("--triangles", a->o.triangles, "Triangle budget after simplification")
      ->capture_default_str()
      ->check(CLI::Range(int64_t(1), int64_t(20000000)));
  sub->add_option("--texture-size", a->o.texture_size, "Texture side in texels")
      ->capture_default_str()
      ->check(CLI::Range(16, 8192));
  sub->add_option("--degree", a->o.degree, "View-dependent term: 0 diffuse only, 1 linear, 2 quadratic")
      ->capture_default_str()
      ->check(CLI::Range(0, 2));
  sub->add_option("--resolution", a->o.resolution, "Marching-cubes samples along the box's longest side")
      ->capture_default_str()
      ->check(CLI::Range(8, 2048));
  sub->add_option("--directions", a->o.directions, "View directions evaluated per texel (0: 12, or 24 for degree 2)")
      ->capture_default_str()
      ->check(CLI::Range(0, 256));
  sub->add_option("--data", a->data,
                  "The training dataset: view terms fitted to the directions its cameras saw and textures refined "
                  "against its photographs (default: the dataset the snapshot names, when it loads; none: the field "
                  "alone, view terms over the whole visible hemisphere)");
  sub->add_option("--downscale", a->downscale,
                  "Load the dataset's photographs downscaled by this factor (default: as the snapshot was trained, "
                  "with its own dataset; else 1)")
      ->check(CLI::Range(1, 64));
  sub->add_option("--refine", a->o.refine_iterations,
                  "With photographs: conjugate-gradient iterations fitting the textures to the training photographs "
                  "as the mesh shows them (0: no refinement)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000));
  sub->add_option("--refine-prior", a->o.refine_prior,
                  "Refinement: weight of the field's own texel values against the photographs (per texel, in "
                  "pixels of full weight)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  sub->add_option("--refine-smooth", a->o.refine_smooth,
                  "Refinement: weight of the differences between neighbouring texels of a triangle (0: none)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--unseen-weight", a->o.unseen_weight,
                  "With photographs: weight in the simplification of the triangles no training photograph sees (1: "
                  "the same as the others; below 1 spends the triangle budget on what the photographs see)")
      ->capture_default_str()
      ->check(CLI::Range(1e-6, 1.0));
  sub->add_option("--composite", a->o.composite_samples,
                  "Texel colours composited along each view ray through the surface from N samples (0: the "
                  "field's radiance at the surface point)")
      ->capture_default_str()
      ->check(CLI::Range(0, 64));
  sub->add_option("--threshold", a->o.threshold, "Iso-density (0: the mesh export default)")->check(CLI::NonNegativeNumber);
  sub->add_flag("--json", a->json, "Last stdout line: {\"triangles\", \"seconds\", \"bytes\", ...}");
  return [a] { return run_bake(*a); };
}

}  // namespace pleno::app
