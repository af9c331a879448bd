// pleno export-mesh: a marching-cubes mesh of a snapshot's density (glb/ply), optionally with the
// dataset's cameras, or a point cloud from the depth of rendered training views.
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>

#include "app/commands.h"
#include "core/camera/camera_path_io.h"
#include "core/data/dataset_io.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/log.h"
#include "core/mesh/mesh.h"
#include "core/export/mesh_export.h"
#include "core/nerf/evaluate.h"
#include "core/nerf/snapshot.h"
#include "core/util/thread_pool.h"
#include "core/nerf/trainer.h"

namespace pleno::app {

namespace {

struct ExportMeshArgs {
  std::string snapshot, out, crop, cameras, path;
  int resolution = 256;
  int refine_steps = MeshExportOptions{}.refine_steps;
  float threshold = 0;
  bool points = false;
  int max_points = 1000000;
  int max_views = 25;
  int downscale = 1;
  bool no_skip_empty = false;
  bool y_up = false;
  int threads = 0;
  int colour_samples = 4;
  int64_t min_component = 0;
};

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

std::string extension_of(const std::string& path) {
  std::string e = std::filesystem::path(path).extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return e;
}

Eigen::AlignedBox3d parse_crop(const std::string& text) {
  std::vector<double> v;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    char* end = nullptr;
    const double x = std::strtod(item.c_str(), &end);
    if (item.empty() || end == item.c_str() || *end != '\0' || !std::isfinite(x))
      throw Error(error_text("", "--crop", "'" + item + "' is not a number; expected xmin,ymin,zmin,xmax,ymax,zmax"));
    v.push_back(x);
  }
  if (v.size() != 6)
    throw Error(error_text("", "--crop",
                           "got " + std::to_string(v.size()) + " numbers; expected 6: xmin,ymin,zmin,xmax,ymax,zmax"));
  const Eigen::Vector3d lo(v[0], v[1], v[2]), hi(v[3], v[4], v[5]);
  if (!(lo.array() < hi.array()).all()) throw Error(error_text("", "--crop", "expected min < max on every axis"));
  return Eigen::AlignedBox3d(lo, hi);
}

std::string box_text(const Eigen::AlignedBox3d& b) {
  return strprintf("[%.3g, %.3g] x [%.3g, %.3g] x [%.3g, %.3g]", b.min().x(), b.max().x(), b.min().y(), b.max().y(),
                   b.min().z(), b.max().z());
}

// Fails before any expensive work when the output cannot be written.
void check_writable(const std::string& out) {
  namespace fs = std::filesystem;
  if (fs::is_directory(out)) throw Error(error_text(out, "--out", "is a directory; expected a .glb or .ply file name"));
  ensure_parent_dir(out);
  const fs::path parent = fs::path(out).parent_path();
  const std::string dir = parent.empty() ? "." : parent.string();
  if (::access(dir.c_str(), W_OK) != 0) throw Error(error_text(out, "--out", "the folder " + dir + " is not writable"));
}

double peak_rss_mb() {
  struct rusage ru {};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1024.0;  // kilobytes on Linux
}

std::vector<GltfCamera> dataset_cameras(const Dataset& data) {
  std::vector<GltfCamera> cams;
  for (const std::vector<View>* split : {&data.train, &data.val, &data.test})
    for (const View& v : *split) {
      GltfCamera c;
      c.name = v.name;
      c.c2w = v.c2w;
      c.yfov = 2.0 * std::atan(0.5 * v.height() / v.intrinsics.fy);
      c.aspect = double(v.width()) / v.height();
      c.znear = 0.01 * data.aabb.sizes().maxCoeff();
      c.zfar = 100 * data.aabb.sizes().maxCoeff();
      cams.push_back(c);
    }
  return cams;
}

// One camera node per key of a camera path. Aspect: the path's render size, else the dataset's
// first view, else square.
std::vector<GltfCamera> path_cameras(const CameraPath& path, const Dataset* data, double scene_size) {
  double aspect = 1.0;
  if (path.width > 0 && path.height > 0)
    aspect = double(path.width) / path.height;
  else if (data && !data->train.empty())
    aspect = double(data->train[0].width()) / data->train[0].height();
  std::vector<GltfCamera> cams;
  for (size_t i = 0; i < path.keys.size(); ++i) {
    GltfCamera c;
    c.name = strprintf("path_key_%03zu", i);
    c.c2w = path.keys[i].pose();
    c.yfov = path.keys[i].fov_y;
    c.aspect = aspect;
    c.znear = 0.01 * scene_size;
    c.zfar = 100 * scene_size;
    cams.push_back(c);
  }
  return cams;
}

// Evenly spaced subset of at most max_views views (0: all).
std::vector<View> pick_views(const std::vector<View>& views, int max_views) {
  std::vector<View> out;
  for (size_t i : spread_selection(views.size(), size_t(std::max(0, max_views)))) out.push_back(views[i]);
  return out;
}

void write_output(const std::string& out, const Mesh& mesh, const std::vector<GltfCamera>& cams, bool y_up) {
  if (extension_of(out) == ".ply") {
    write_ply(out, mesh);
  } else {
    GlbOptions go;
    go.cameras = cams;
    go.z_up = !y_up;
    write_glb(out, mesh, go);
  }
}

int run_export_mesh(const ExportMeshArgs& a) {
  if (a.points && a.cameras.empty())
    throw UsageError(
        "export-mesh: --points renders the dataset's training views: give the dataset with --cameras DATA");
  if (a.threads > 0) ThreadPool::set_global_threads(a.threads);
  const Eigen::AlignedBox3d crop = a.crop.empty() ? Eigen::AlignedBox3d() : parse_crop(a.crop);
  check_writable(a.out);
  const double t0 = now_seconds();
  const Snapshot snap = load_snapshot(a.snapshot);
  std::unique_ptr<NerfModel> model = model_from_snapshot(snap);
  if (!crop.isEmpty() && model->aabb().intersection(crop).isEmpty())
    throw Error(error_text(a.snapshot, "--crop",
                           "the box " + box_text(crop) + " does not overlap the scene box " + box_text(model->aabb())));
  const bool is_ply = extension_of(a.out) == ".ply";

  std::unique_ptr<Dataset> data;
  if (!a.cameras.empty()) {
    DatasetOptions dopts;
    dopts.downscale = a.downscale;
    dopts.load_depth = false;
    data = std::make_unique<Dataset>(load_dataset(a.cameras, dopts));
  }
  std::vector<GltfCamera> cams;
  if (data && !is_ply) cams = dataset_cameras(*data);
  if (!a.path.empty()) {
    if (is_ply) throw UsageError("export-mesh: --path adds camera nodes, which only .glb files hold");
    const CameraPath path = load_camera_path(a.path);
    validate_camera_path(path, a.path);
    const std::vector<GltfCamera> keys = path_cameras(path, data.get(), model->aabb().sizes().maxCoeff());
    cams.insert(cams.end(), keys.begin(), keys.end());
  }
  if (data && is_ply && !a.points) std::printf("note: PLY files hold no cameras; --cameras is used only for .glb\n");

  if (a.points) {
    if (data->train.empty()) throw Error(error_text(a.cameras, "train", "the dataset has no training views"));
    PointCloudOptions po;
    po.max_points = a.max_points;
    po.box = crop;
    PointCloudStats ps;
    const std::vector<View> views = pick_views(data->train, a.max_views);
    std::printf("rendering %zu training views for the point cloud...\n", views.size());
    std::fflush(stdout);
    Mesh cloud = export_point_cloud(*model, views, po, &ps);
    write_output(a.out, cloud, cams, a.y_up);
    std::printf(
        "point cloud: %lld points (of %lld opaque pixels in %d views, %lld pixels), rendering %.1f s, total %.1f s, "
        "peak RSS %.0f MB\n",
        (long long)cloud.vertex_count(), (long long)ps.candidates, ps.views, (long long)ps.pixels, ps.seconds_render,
        now_seconds() - t0, peak_rss_mb());
    std::printf("wrote %s\n", a.out.c_str());
    return 0;
  }

  MeshExportOptions mo;
  mo.resolution = a.resolution;
  mo.refine_steps = a.refine_steps;
  mo.threshold = a.threshold;
  mo.box = crop;
  mo.skip_empty = !a.no_skip_empty;
  mo.colour_samples = a.colour_samples;
  MeshExportStats st;
  const double t1 = now_seconds();
  Mesh mesh = export_mesh(*model, mo, &st);
  int64_t removed = 0;
  if (a.min_component > 1) removed = remove_small_components(&mesh, a.min_component);
  const double t_mesh = now_seconds() - t1;
  const MeshTopology topo = mesh_topology(mesh);
  const MeshComponents comps = mesh_components(mesh);
  write_output(a.out, mesh, cams, a.y_up);
  const Eigen::AlignedBox3d box = crop.isEmpty() ? model->aabb() : model->aabb().intersection(crop);
  std::printf("marching cubes %d x %d x %d over %s at density %.4g (%s)\n", st.grid[0], st.grid[1], st.grid[2],
              box_text(box).c_str(), st.threshold, a.threshold > 0 ? "--threshold" : "default");
  std::string status;
  if (mesh.empty())
    status = strprintf("empty: no density above %.4g (the densest sample has %.4g); try a lower --threshold",
                       st.threshold, st.mc.max_value);
  else if (topo.closed())
    status = strprintf("closed (Euler characteristic %lld)", (long long)topo.euler_characteristic);
  else
    status = strprintf("%lld boundary edges", (long long)topo.boundary_edges);
  std::printf("mesh: %lld vertices, %lld triangles, %s\n", (long long)mesh.vertex_count(),
              (long long)mesh.triangle_count(), status.c_str());
  std::printf(
      "time: %.2f s (density %.2f s for %.1f%% of %lld samples and %lld vertex bisections, colours %.2f s), total "
      "%.2f s, peak RSS %.0f MB\n",
      t_mesh, st.mc.seconds_field,
      100.0 * double(st.mc.samples_evaluated) / (double(st.grid[0]) * st.grid[1] * st.grid[2]),
      (long long)(int64_t(st.grid[0]) * st.grid[1] * st.grid[2]), (long long)st.mc.samples_refined, st.seconds_colour,
      now_seconds() - t0, peak_rss_mb());
  if (!mesh.empty())
    std::printf("components: %zu (largest %lld triangles)%s\n", comps.triangles.size(), (long long)comps.triangles[0],
                a.min_component > 1 ? strprintf(", %lld smaller than %lld triangles removed", (long long)removed,
                                                (long long)a.min_component)
                                          .c_str()
                                    : "");
  if (!cams.empty()) std::printf("cameras: %zu camera nodes\n", cams.size());
  std::printf("wrote %s\n", a.out.c_str());
  return 0;
}

}  // namespace

Action add_export_mesh_command(CLI::App& root) {
  auto a = std::make_shared<ExportMeshArgs>();
  CLI::App* sub = root.add_subcommand(
      "export-mesh",
      "Export a snapshot's geometry: a marching-cubes mesh of its density with vertex normals and colours (.glb or "
      ".ply), or with --points a coloured point cloud from the depth of rendered training views");
  sub->add_option("SNAPSHOT", a->snapshot, "Snapshot file (.pleno)")->required();
  sub->add_option("--out", a->out, "Output file: .glb (glTF binary; y-up, cameras as camera nodes) or .ply (binary)")
      ->required()
      ->check(CLI::Validator(
          [](std::string& s) {
            const std::string e = extension_of(s);
            return e == ".glb" || e == ".ply" ? std::string() : "expected a .glb or .ply file name, got '" + s + "'";
          },
          "FILE.glb|FILE.ply"));
  sub->add_option("--resolution", a->resolution, "Marching-cubes samples along the longest side of the box")
      ->check(CLI::Range(2, 4096))
      ->capture_default_str();
  sub->add_option("--refine-steps", a->refine_steps,
                  "Bisection steps on the field per vertex, onto the iso-surface (0: linear interpolation between "
                  "grid samples)")
      ->check(CLI::Range(0, 16))
      ->capture_default_str();
  sub->add_option("--threshold", a->threshold,
                  "Iso-density sigma (per world unit); default: optical depth 0.05 per marching step, i.e. 0.05 / "
                  "(sqrt(3)/1024 * longest side of the scene box)")
      ->check(CLI::PositiveNumber);
  sub->add_option("--crop", a->crop, "World box to mesh, xmin,ymin,zmin,xmax,ymax,zmax (default: the scene box)");
  sub->add_option("--cameras", a->cameras,
                  "Dataset (folder or builtin:default) whose cameras go into the .glb as camera nodes; with --points, "
                  "the views rendered");
  sub->add_option("--path", a->path,
                  ".glb: add the keyframes of this camera path (Pleno, nerfstudio or instant-ngp JSON) as camera "
                  "nodes named path_key_NNN");
  sub->add_flag("--points", a->points,
                "Export a point cloud instead: one point per pixel of opacity > 0.5 at its rendered depth, for the "
                "training views of --cameras DATA");
  sub->add_option("--max-points", a->max_points, "--points: keep at most this many (uniform random subset)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--max-views", a->max_views,
                  "--points: render at most this many training views, evenly spaced (0: all)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  sub->add_option("--downscale", a->downscale, "--points: downscale the rendered views by this factor")
      ->check(CLI::Range(1, 64));
  sub->add_option("--colour-samples", a->colour_samples,
                  "Field samples per vertex colour, composited along the inward normal over 4 cells across the "
                  "surface (1: the colour at the vertex)")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  sub->add_option("--min-component", a->min_component,
                  "Drop connected pieces of fewer triangles than this (floaters, inner bubbles); 0: keep all")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  sub->add_flag("--no-skip-empty", a->no_skip_empty,
                "Evaluate the density everywhere instead of only near cells the occupancy grid marks occupied");
  sub->add_flag("--y-up", a->y_up,
                ".glb: write world coordinates unchanged (default: rotate Pleno's z-up world to glTF's y-up)");
  sub->add_option("--threads", a->threads, "Worker threads (0: all cores)")->capture_default_str();
  return [a] { return run_export_mesh(*a); };
}

}  // namespace pleno::app
