// pleno export-mesh as a user runs it: a briefly trained snapshot of the built-in scene exported
// to .glb (with cameras), .ply and a point cloud; the files re-load; bad inputs exit 1 naming the
// file or option, usage errors exit 2.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <memory>
#include <regex>

#include "core/camera/camera_path_generators.h"
#include "core/camera/camera_path_io.h"
#include "core/data/dataset_io.h"
#include "core/mesh/marching_cubes.h"
#include "core/mesh/mesh.h"
#include "core/nerf/snapshot.h"
#include "core/nerf/trainer.h"
#include "tests/app/run_pleno.h"
#include "tests/temp_dir.h"

namespace {

using pleno::test::run_pleno;
using pleno::test::RunResult;
using pleno::test::TempDir;

// A small, quickly trained scene: 32-pixel views, a small hash table (a small snapshot loads
// fast), few steps. Its density is far from converged, so the exports use an iso-density of half
// the densest sample of the meshed grid, which surely gives a surface.
const char* kData = "'builtin:default?size=32&views=8&test_views=2&supersample=1'";

class ExportMesh : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    s_dir = new TempDir("export_mesh");
    pleno::TrainerOptions o;
    o.field_overrides = {{"grid", {{"log2_hashmap_size", 14}, {"finest_resolution", 256}}}};
    o.target_samples = 1 << 14;
    o.max_rays = 1 << 12;
    auto data = std::make_shared<const pleno::Dataset>(
        pleno::load_dataset("builtin:default?size=32&views=8&test_views=2&supersample=1"));
    pleno::Trainer trainer(data, o);
    for (int i = 0; i < 40; ++i) trainer.step();
    s_snapshot = s_dir->str() + "/snapshot.pleno";
    pleno::save_snapshot(s_snapshot, trainer.snapshot());
    // Half the densest sample of the grid the crop test meshes (the same samples).
    const pleno::NerfModel& model = trainer.model();
    const double lo[3] = {-1, -1, -1}, hi[3] = {1, 1, 0.5};
    const pleno::GridSpec g = pleno::grid_for_box(lo, hi, 48);
    float max_sigma = 0;
    std::vector<float> pos, sigma(size_t(g.n[0]) * size_t(g.n[1]));
    for (int k = 0; k < g.n[2]; ++k) {
      pos.clear();
      for (int j = 0; j < g.n[1]; ++j)
        for (int i = 0; i < g.n[0]; ++i)
          for (int a = 0; a < 3; ++a) {
            const int idx[3] = {i, j, k};
            pos.push_back(float(g.origin[a] + idx[a] * g.spacing[a]));
          }
      model.density_world(pos.data(), int64_t(sigma.size()), sigma.data());
      for (float v : sigma) max_sigma = std::max(max_sigma, v);
    }
    ASSERT_GT(max_sigma, 0.0f);
    s_threshold = " --threshold " + std::to_string(0.5f * max_sigma);
  }
  static void TearDownTestSuite() {
    delete s_dir;
    s_dir = nullptr;
  }
  static std::string out(const std::string& name) { return s_dir->str() + "/" + name; }
  static TempDir* s_dir;
  static std::string s_snapshot, s_threshold;
};
TempDir* ExportMesh::s_dir = nullptr;
std::string ExportMesh::s_snapshot, ExportMesh::s_threshold;

int64_t printed_count(const std::string& text, const std::string& what) {
  std::smatch m;
  if (!std::regex_search(text, m, std::regex("(\\d+) " + what))) return -1;
  return std::stoll(m[1]);
}

TEST_F(ExportMesh, GlbWithCamerasReloads) {
  const std::string glb = out("mesh.glb");
  const RunResult r = run_pleno("export-mesh " + s_snapshot + " --out " + glb + " --resolution 48" + s_threshold +
                                " --cameras " + kData);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("wrote " + glb), std::string::npos) << r.out;
  const pleno::GlbContents g = pleno::read_glb(glb);
  ASSERT_GT(g.mesh.vertex_count(), 0) << r.out;
  EXPECT_EQ(g.mesh.vertex_count(), printed_count(r.out, "vertices")) << r.out;
  EXPECT_EQ(g.mesh.triangle_count(), printed_count(r.out, "triangles")) << r.out;
  EXPECT_EQ(g.mesh.normals.size(), g.mesh.positions.size());
  EXPECT_EQ(g.mesh.colours.size(), g.mesh.positions.size());
  EXPECT_EQ(g.cameras.size(), 10u);  // 8 train + 2 test views
  EXPECT_TRUE(g.z_up);
  // The mesh lies in (or, at the capped faces, half a cell outside) the scene box [-1.5, 1.5]^3.
  for (float p : g.mesh.positions) ASSERT_LE(std::abs(p), 1.5f + 3.0f / 47);
}

TEST_F(ExportMesh, GlbWithCameraPathKeys) {
  pleno::OrbitOptions oo;
  oo.keys = 5;
  const pleno::CameraPath path = pleno::orbit_path(oo);
  const std::string json = out("orbit.json");
  pleno::save_camera_path(json, path, pleno::CameraPathFormat::kPleno);
  const std::string glb = out("path.glb");
  const RunResult r =
      run_pleno("export-mesh " + s_snapshot + " --out " + glb + " --resolution 24" + s_threshold + " --path " + json);
  ASSERT_EQ(r.code, 0) << r.out;
  const pleno::GlbContents g = pleno::read_glb(glb);
  ASSERT_EQ(g.cameras.size(), 5u) << r.out;
  for (size_t i = 0; i < 5; ++i) {
    EXPECT_EQ(g.cameras[i].name, "path_key_00" + std::to_string(i));
    EXPECT_LT((g.cameras[i].c2w - path.keys[i].pose()).cwiseAbs().maxCoeff(), 1e-9) << i;
    EXPECT_NEAR(g.cameras[i].yfov, path.keys[i].fov_y, 1e-12);
  }
  // PLY holds no cameras: asking for them there is a usage error.
  EXPECT_EQ(run_pleno("export-mesh " + s_snapshot + " --out " + out("p.ply") + " --path " + json).code, 2);
  // A missing path file names it.
  const RunResult m = run_pleno("export-mesh " + s_snapshot + " --out " + glb + " --path " + out("none.json"));
  EXPECT_EQ(m.code, 1);
  EXPECT_NE(m.out.find(out("none.json")), std::string::npos) << m.out;
}

TEST_F(ExportMesh, PlyIsClosedAndCropped) {
  const std::string ply = out("mesh.ply");
  const RunResult r = run_pleno("export-mesh " + s_snapshot + " --out " + ply + " --resolution 48" + s_threshold +
                                " --crop -1,-1,-1,1,1,0.5");
  ASSERT_EQ(r.code, 0) << r.out;
  const pleno::Mesh m = pleno::read_ply(ply);
  ASSERT_GT(m.triangle_count(), 0) << r.out;
  EXPECT_EQ(m.vertex_count(), printed_count(r.out, "vertices"));
  EXPECT_TRUE(pleno::mesh_topology(m).closed()) << r.out;
  const float margin = 2.0f / 47;  // caps lie within one cell outside the crop box
  for (int64_t i = 0; i < m.vertex_count(); ++i) {
    ASSERT_LE(std::abs(m.positions[size_t(i) * 3]), 1 + margin);
    ASSERT_LE(m.positions[size_t(i) * 3 + 2], 0.5f + margin);
  }
}

TEST_F(ExportMesh, PointCloudFromRenderedViews) {
  const std::string ply = out("cloud.ply");
  const RunResult r = run_pleno("export-mesh " + s_snapshot + " --points --cameras " + kData +
                                " --max-points 300 --max-views 3 --out " + ply);
  ASSERT_EQ(r.code, 0) << r.out;
  const pleno::Mesh m = pleno::read_ply(ply);
  EXPECT_GT(m.vertex_count(), 0) << r.out;
  EXPECT_LE(m.vertex_count(), 300);
  EXPECT_EQ(m.triangle_count(), 0);
  EXPECT_EQ(m.colours.size(), m.positions.size());
  EXPECT_EQ(m.normals.size(), m.positions.size());
}

TEST_F(ExportMesh, MissingSnapshotExitsOneNamingIt) {
  const std::string missing = out("no_such.pleno");
  const RunResult r = run_pleno("export-mesh " + missing + " --out " + out("x.glb"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(missing), std::string::npos) << r.out;
}

TEST_F(ExportMesh, BadCropExitsOne) {
  RunResult r = run_pleno("export-mesh " + s_snapshot + " --out " + out("x.glb") + " --crop 1,2,3");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("--crop"), std::string::npos) << r.out;
  r = run_pleno("export-mesh " + s_snapshot + " --out " + out("x.glb") + " --crop 0,0,0,1,-1,1");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("min < max"), std::string::npos) << r.out;
  r = run_pleno("export-mesh " + s_snapshot + " --out " + out("x.glb") + " --crop 5,5,5,6,6,6");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("does not overlap"), std::string::npos) << r.out;
  EXPECT_FALSE(std::filesystem::exists(out("x.glb")));
}

TEST_F(ExportMesh, UnwritableOutputExitsOneNamingIt) {
  // The parent "folder" is a regular file.
  const std::string bad = s_snapshot + "/mesh.glb";
  const RunResult r = run_pleno("export-mesh " + s_snapshot + " --out " + bad + " --resolution 16");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(bad), std::string::npos) << r.out;
}

TEST_F(ExportMesh, UsageErrorsExitTwo) {
  EXPECT_EQ(run_pleno("export-mesh " + s_snapshot + " --out " + out("mesh.obj")).code, 2);
  EXPECT_EQ(run_pleno("export-mesh " + s_snapshot).code, 2);                                      // --out is required
  EXPECT_EQ(run_pleno("export-mesh " + s_snapshot + " --points --out " + out("c.ply")).code, 2);  // needs --cameras
  EXPECT_EQ(run_pleno("export-mesh " + s_snapshot + " --out " + out("m.glb") + " --resolution 1").code, 2);
  const RunResult help = run_pleno("export-mesh --help");
  EXPECT_EQ(help.code, 0);
  for (const char* opt : {"--resolution", "--threshold", "--crop", "--cameras", "--points", "--max-points"})
    EXPECT_NE(help.out.find(opt), std::string::npos) << opt;
}

}  // namespace
