// pleno bake, and the baked scene through pleno eval and pleno view, as a user runs them: a bake
// of the built-in scene scores within a stated margin of the field it came from; an empty-space
// snapshot and a truncated .glb are refused with the file named. The GL parts run under
// xvfb-run when it is installed (skipped otherwise).
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sys/wait.h>
#include <nlohmann/json.hpp>

#include "core/nerf/field.h"
#include "core/nerf/nerf_model.h"
#include "core/nerf/snapshot.h"
#include "tests/app/run_pleno.h"
#include "tests/temp_dir.h"

namespace {

using pleno::test::run_pleno;
using pleno::test::TempDir;

bool have_xvfb() { return std::system("command -v xvfb-run >/dev/null 2>&1") == 0; }

nlohmann::json last_json_line(const std::string& out) {
  size_t end = out.find_last_not_of("\n");
  if (end == std::string::npos) return nullptr;
  size_t begin = out.rfind('\n', end);
  begin = begin == std::string::npos ? 0 : begin + 1;
  return nlohmann::json::parse(out.substr(begin, end - begin + 1), nullptr, false);
}

std::string xvfb(const std::string& args) {
  return "LIBGL_ALWAYS_SOFTWARE=1 GALLIUM_DRIVER=llvmpipe xvfb-run -a -s '-screen 0 1280x800x24' " +
         std::string(PLENO_BINARY) + " " + args;
}

pleno::test::RunResult shell(const std::string& cmd) {
  pleno::test::RunResult r;
  FILE* p = popen((cmd + " 2>/dev/null").c_str(), "r");
  if (!p) return r;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof(buf), p)) > 0) r.out.append(buf, n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

TEST(BakeCli, BuiltinSceneBakesAndScoresNearItsField) {
  TempDir dir("bake_cli");
  const std::string snap = dir.str() + "/run/snapshot.pleno", glb = dir.str() + "/scene.glb";
  auto r = run_pleno("train builtin:default --steps 120 --final-views 1 --out " + dir.str() + "/run");
  ASSERT_EQ(r.code, 0) << r.out;
  ASSERT_TRUE(std::filesystem::exists(snap)) << r.out;
  r = run_pleno("bake " + snap + " --out " + glb + " --triangles 30000 --texture-size 512 --resolution 160 --json", false);
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json b = last_json_line(r.out);
  ASSERT_TRUE(b.is_object()) << r.out;
  EXPECT_LE(b["triangles"].get<int64_t>(), 30000);
  EXPECT_GT(b["triangles"].get<int64_t>(), 1000);
  EXPECT_LT(b["bytes"].get<int64_t>(), 50 * 1000 * 1000);
  // Without --data the bake refines against the dataset the snapshot names; --data none does not.
  EXPECT_GT(b["refine_pixels"].get<int64_t>(), 1000) << r.out;
  const auto plain = run_pleno("bake " + snap + " --out " + dir.str() + "/plain.glb --triangles 30000 --texture-size 512 "
                               "--resolution 160 --data none --json", false);
  ASSERT_EQ(plain.code, 0) << plain.out;
  EXPECT_EQ(last_json_line(plain.out)["refine_pixels"].get<int64_t>(), 0) << plain.out;
  {
    // A snapshot whose dataset has moved still bakes, from the field alone, and says so.
    pleno::Snapshot moved = pleno::load_snapshot(snap);
    moved.config["dataset"] = dir.str() + "/moved-away";
    pleno::save_snapshot(dir.str() + "/moved.pleno", moved);
    const auto m = run_pleno("bake " + dir.str() + "/moved.pleno --out " + dir.str() + "/moved.glb --triangles 30000 "
                             "--texture-size 512 --resolution 160 --json");
    ASSERT_EQ(m.code, 0) << m.out;
    EXPECT_NE(m.out.find("moved-away"), std::string::npos) << m.out;
    EXPECT_NE(m.out.find("baking from the field alone"), std::string::npos) << m.out;
    EXPECT_EQ(last_json_line(m.out)["refine_pixels"].get<int64_t>(), 0) << m.out;
  }
  if (!have_xvfb()) GTEST_SKIP() << "xvfb-run is not installed: the GL evaluation and the bench are not run";

  const auto field = run_pleno("eval " + snap + " builtin:default --max-views 2 --json", false);
  ASSERT_EQ(field.code, 0) << field.out;
  const auto baked = shell(xvfb("eval " + glb + " builtin:default --max-views 2 --json"));
  ASSERT_EQ(baked.code, 0) << baked.out;
  const double pf = last_json_line(field.out)["psnr"].get<double>();
  const double pb = last_json_line(baked.out)["psnr"].get<double>();
  std::printf("built-in scene, 120 steps: field %.2f dB, baked %.2f dB\n", pf, pb);
  // The margin stated in bench/RESULTS.md for this short run: within 4 dB of the field (measured
  // 2.92 dB: field 24.41, baked 21.49 on 2 views, 2026-12-20 under load).
  EXPECT_GT(pb, pf - 4.0) << "field " << pf << " dB, baked " << pb << " dB";
  EXPECT_GT(pb, 15.0);

  const auto bench = shell(xvfb("view " + glb + " --bench 2 --json --width 640 --height 480"));
  ASSERT_EQ(bench.code, 0) << bench.out;
  const nlohmann::json j = last_json_line(bench.out);
  ASSERT_TRUE(j.is_object()) << bench.out;
  for (const char* k : {"fps", "frame_ms_median", "frame_ms_p99", "width", "height", "triangles"})
    EXPECT_TRUE(j.contains(k)) << k << ": " << bench.out;
  EXPECT_GT(j["fps"].get<double>(), 0);
  EXPECT_EQ(j["width"].get<int>(), 640);
  EXPECT_EQ(j["triangles"].get<int64_t>(), b["triangles"].get<int64_t>());
}

TEST(BakeCli, TheSnapshotsDatasetLoadsAsItWasTrained) {
  // Trained at --downscale 2: a plain bake refines against the photographs at that size (the
  // snapshot records it), not at full size; --downscale overrides it.
  TempDir dir("bake_downscale");
  const std::string snap = dir.str() + "/run/snapshot.pleno";
  auto r = run_pleno("train 'builtin:default?size=64&views=30' --downscale 2 --steps 80 --final-views 1 --out " +
                     dir.str() + "/run");
  ASSERT_EQ(r.code, 0) << r.out;
  const pleno::Snapshot s = pleno::load_snapshot(snap);
  EXPECT_EQ(s.config["dataset"], "builtin:default?size=64&views=30");
  ASSERT_TRUE(s.config.contains("dataset_options")) << s.config.dump();
  EXPECT_EQ(s.config["dataset_options"]["downscale"], 2);
  const std::string common = " --triangles 5000 --texture-size 256 --resolution 64 --json";
  r = run_pleno("bake " + snap + " --out " + dir.str() + "/a.glb" + common);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("at downscale 2"), std::string::npos) << r.out;
  const int64_t small = last_json_line(r.out)["refine_pixels"].get<int64_t>();
  r = run_pleno("bake " + snap + " --out " + dir.str() + "/b.glb --downscale 1" + common);
  ASSERT_EQ(r.code, 0) << r.out;
  const int64_t full = last_json_line(r.out)["refine_pixels"].get<int64_t>();
  EXPECT_GT(small, 0);
  EXPECT_LE(small, 30 * 32 * 32);
  EXPECT_GT(full, 3 * small) << "downscale 2: " << small << " pixels, 1: " << full;
}

TEST(BakeCli, EmptySpaceSnapshotIsAClearErrorNamingTheFile) {
  TempDir dir("bake_empty");
  // A model whose occupancy grid says every cell is empty: nothing can be meshed.
  const Eigen::AlignedBox3d box(Eigen::Vector3d(-1, -1, -1), Eigen::Vector3d(1, 1, 1));
  pleno::NerfModel model(pleno::default_field_config("ngp"), box, 16);
  model.init_params(1);
  pleno::Snapshot s;
  s.config = {{"field", model.field().config()}, {"aabb", {-1, -1, -1, 1, 1, 1}}};
  s.params = model.params();
  s.occupancy_resolution = 16;
  s.occupancy_updates = 1;
  s.occupancy.assign(16 * 16 * 16, 0.0f);
  const std::string path = dir.str() + "/empty.pleno";
  pleno::save_snapshot(path, s);
  const auto r = run_pleno("bake " + path + " --out " + dir.str() + "/x.glb --resolution 32");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(path), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("nothing to bake"), std::string::npos) << r.out;
  EXPECT_FALSE(std::filesystem::exists(dir.str() + "/x.glb"));
}

TEST(BakeCli, TruncatedGlbIsRefusedNamingTheFile) {
  TempDir dir("bake_cut");
  const std::string path = dir.str() + "/cut.glb";
  {
    std::ofstream f(path, std::ios::binary);
    const char head[] = {'g', 'l', 'T', 'F', 2, 0, 0, 0, 0x40, 0x1f, 0, 0, 0x20, 0, 0, 0, 'J', 'S', 'O', 'N'};
    f.write(head, sizeof(head));
  }
  auto r = run_pleno("view " + path);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(path), std::string::npos) << r.out;
  r = run_pleno("eval " + path + " builtin:default");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(path), std::string::npos) << r.out;
}

// `view SCENE.glb --json` without --bench used to open an interactive window that ignored the
// flag: now it is a usage error that says what --json needs, before any file or window is opened.
TEST(BakeCli, ViewJsonWithoutBenchIsAUsageError) {
  const auto r = run_pleno("view does-not-exist.glb --json");
  EXPECT_NE(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("--bench"), std::string::npos) << r.out;
}

}  // namespace
