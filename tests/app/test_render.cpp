// pleno render as a user runs it: videos (checked with ffprobe), PNG and EXR frames, resume,
// camera path files and bad inputs.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "core/camera/camera_path_io.h"
#include "core/image/image_io.h"
#include "core/image/video_writer.h"
#include "tests/app/run_pleno.h"
#include "tests/temp_dir.h"

namespace {

namespace fs = std::filesystem;
using pleno::test::RunResult;
using pleno::test::TempDir;

RunResult run(const std::string& args) {
  return pleno::test::run_pleno(args);
}

// A tiny, briefly trained snapshot of the built-in scene (a couple of seconds).
std::string make_snapshot(const TempDir& dir) {
  const RunResult r =
      run("train \"builtin:default?size=24&views=12&test_views=2&supersample=1\" --steps 12 --batch 8192 --out " +
          dir.str() + "/run");
  EXPECT_EQ(r.code, 0) << r.out;
  return dir.str() + "/run/snapshot.pleno";
}

bool have_ffmpeg_tools() {
  return !pleno::find_program("ffmpeg").empty() && !pleno::find_program("ffprobe").empty();
}

// "width,height,frames" of the first video stream, counting decoded frames.
std::string probe_video(const std::string& file) {
  const std::string cmd =
      "ffprobe -v error -count_frames -select_streams v:0 -show_entries "
      "stream=width,height,nb_read_frames -of csv=p=0 '" +
      file + "' 2>&1";
  std::string out;
  if (FILE* p = popen(cmd.c_str(), "r")) {
    char buf[256];
    size_t n;
    while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
    pclose(p);
  }
  while (!out.empty() && (out.back() == '\n' || out.back() == ',')) out.pop_back();
  return out;
}

fs::file_time_type mtime(const std::string& f) {
  return fs::last_write_time(f);
}

TEST(Render, OrbitVideoHasTenFramesOfTheRightSize) {
  if (!have_ffmpeg_tools()) GTEST_SKIP() << "ffmpeg/ffprobe not installed (apt-get install ffmpeg)";
  TempDir dir("render_mp4");
  const std::string snap = make_snapshot(dir);
  const std::string video = dir.str() + "/orbit.mp4";
  RunResult r = run("render " + snap + " --orbit 10 --width 48 --height 32 --fps 10 --out " + video);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(probe_video(video), "48,32,10");
  EXPECT_FALSE(fs::exists(video + ".frames")) << "the frame cache is removed after encoding";
  // An odd size is padded to even (yuv420p).
  const std::string odd = dir.str() + "/odd.mp4";
  r = run("render " + snap + " --orbit 10 --width 33 --height 21 --out " + odd + " --keep-frames");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(probe_video(odd), "34,22,10");
  // Resume: with the cache kept, a second run re-encodes without rendering.
  fs::remove(odd);
  r = run("render " + snap + " --orbit 10 --width 33 --height 21 --out " + odd);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("rendered 0, resumed 10"), std::string::npos) << r.out;
  EXPECT_EQ(probe_video(odd), "34,22,10");
}

TEST(Render, ExrFramesCarryEveryChannel) {
  TempDir dir("render_exr");
  const std::string snap = make_snapshot(dir);
  const std::string out = dir.str() + "/exr";
  const RunResult r =
      run("render " + snap + " --orbit 3 --width 20 --height 14 --format exr --half --modes rgb,depth,normals --out " +
          out);
  ASSERT_EQ(r.code, 0) << r.out;
  for (int i = 0; i < 3; ++i) {
    const std::string f = out + "/frame_0000" + std::to_string(i) + ".exr";
    ASSERT_TRUE(fs::exists(f)) << f;
    const pleno::ExrImage img = pleno::read_exr(f);
    EXPECT_EQ(img.width, 20);
    EXPECT_EQ(img.height, 14);
    for (const char* c : {"R", "G", "B", "A", "Z", "N.X", "N.Y", "N.Z"}) EXPECT_GE(img.find(c), 0) << f << " " << c;
    // Opacity is in [0, 1]; Z is positive where anything was hit.
    const auto& a = img.planes[size_t(img.find("A"))];
    const auto& z = img.planes[size_t(img.find("Z"))];
    for (size_t p = 0; p < a.size(); ++p) {
      EXPECT_GE(a[p], 0.0f);
      EXPECT_LE(a[p], 1.0f + 1e-3f);
      if (a[p] > 0.01f) {
        EXPECT_GT(z[p], 0.0f);
      }
    }
  }
  // --half stores colour, alpha and normals as half floats (Z stays 32-bit): a smaller file.
  const std::string full = dir.str() + "/exr_float";
  ASSERT_EQ(
      run("render " + snap + " --orbit 3 --width 20 --height 14 --format exr --modes rgb,depth,normals --out " + full)
          .code,
      0);
  EXPECT_LT(fs::file_size(out + "/frame_00000.exr"), fs::file_size(full + "/frame_00000.exr"));
  EXPECT_EQ(pleno::probe_image(full + "/frame_00000.exr").bits, 32);
}

TEST(Render, PngModesAreSeparateFiles) {
  TempDir dir("render_png");
  const std::string snap = make_snapshot(dir);
  const std::string out = dir.str() + "/png";
  const RunResult r =
      run("render " + snap + " --orbit 2 --width 16 --height 12 --spp 4 --modes rgb,depth,opacity --out " + out);
  ASSERT_EQ(r.code, 0) << r.out;
  const pleno::ImageInfo rgb = pleno::probe_image(out + "/frame_00001.png");
  EXPECT_EQ(rgb.width, 16);
  EXPECT_EQ(rgb.height, 12);
  EXPECT_EQ(rgb.channels, 3);
  const pleno::ImageInfo depth = pleno::probe_image(out + "/frame_00001_depth.png");
  EXPECT_EQ(depth.bits, 16);
  EXPECT_EQ(depth.channels, 1);
  EXPECT_EQ(pleno::probe_image(out + "/frame_00001_opacity.png").channels, 1);
  EXPECT_TRUE(fs::exists(out + "/render.json"));
}

TEST(Render, ResumeSkipsFramesAlreadyWritten) {
  TempDir dir("render_resume");
  const std::string snap = make_snapshot(dir);
  const std::string out = dir.str() + "/frames";
  const std::string args = "render " + snap + " --orbit 4 --width 16 --height 16 --out " + out;
  RunResult r = run(args);
  ASSERT_EQ(r.code, 0) << r.out;
  const auto t0 = mtime(out + "/frame_00000.png"), t3 = mtime(out + "/frame_00003.png");
  fs::remove(out + "/frame_00002.png");
  r = run(args);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("rendered 1, resumed 3"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(out + "/frame_00002.png"));
  EXPECT_EQ(mtime(out + "/frame_00000.png"), t0);
  EXPECT_EQ(mtime(out + "/frame_00003.png"), t3);
  // Different settings into the same folder are refused; --overwrite starts again.
  r = run("render " + snap + " --orbit 4 --width 20 --height 16 --out " + out);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("different render"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("width"), std::string::npos) << r.out;
  r = run("render " + snap + " --orbit 4 --width 20 --height 16 --overwrite --out " + out);
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("rendered 4, resumed 0"), std::string::npos) << r.out;
  EXPECT_EQ(pleno::probe_image(out + "/frame_00000.png").width, 20);
}

TEST(Render, CameraPathFilesRoundTripThroughTheCli) {
  TempDir dir("render_path");
  const std::string snap = make_snapshot(dir);
  const std::string path = dir.str() + "/orbit_ns.json";
  RunResult r = run("render " + snap + " --orbit 6 --width 16 --height 16 --out " + dir.str() +
                    "/a --camera-path-out " + path + " --camera-path-format nerfstudio");
  ASSERT_EQ(r.code, 0) << r.out;
  const pleno::CameraPath p = pleno::load_camera_path(path);
  EXPECT_EQ(p.keys.size(), 6u);  // the dense frames of the orbit
  // Rendering the written nerfstudio path gives the same frames as the orbit.
  r = run("render " + snap + " --path " + path + " --out " + dir.str() + "/b");
  ASSERT_EQ(r.code, 0) << r.out;
  for (int i = 0; i < 6; ++i) {
    const std::string name = "/frame_0000" + std::to_string(i) + ".png";
    const pleno::ImageU8 a = pleno::read_image_u8(dir.str() + "/a" + name);
    const pleno::ImageU8 b = pleno::read_image_u8(dir.str() + "/b" + name);
    ASSERT_EQ(a.data.size(), b.data.size());
    int max_diff = 0;
    for (size_t k = 0; k < a.data.size(); ++k) max_diff = std::max(max_diff, std::abs(int(a.data[k]) - int(b.data[k])));
    EXPECT_LE(max_diff, 2) << name;
  }
}

TEST(Render, BadInputsFailWithClearMessages) {
  TempDir dir("render_bad");
  RunResult r = run("render " + dir.str() + "/missing.pleno --orbit 4 --out " + dir.str() + "/x");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("missing.pleno"), std::string::npos) << r.out;

  // A path whose second key lacks its field of view: the message names the field (checked
  // before the snapshot is read, so no snapshot is needed).
  const std::string bad = dir.str() + "/bad_path.json";
  std::ofstream(bad) << R"({"format": "pleno-camera-path", "version": 1, "keyframes": [
    {"time": 0, "position": [0, 0, 4], "rotation_wxyz": [1, 0, 0, 0], "fov_y_deg": 40},
    {"time": 1, "position": [0, 1, 4], "rotation_wxyz": [1, 0, 0, 0]}]})";
  r = run("render " + dir.str() + "/missing.pleno --path " + bad + " --out " + dir.str() + "/x");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("keyframes[1].fov_y_deg"), std::string::npos) << r.out;
  std::ofstream(bad) << "{ not json";
  r = run("render " + dir.str() + "/missing.pleno --path " + bad + " --out " + dir.str() + "/x");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("invalid JSON"), std::string::npos) << r.out;

  // Usage errors: no path source, two sources, a video of depth.
  r = run("render " + dir.str() + "/missing.pleno --out " + dir.str() + "/x");
  EXPECT_EQ(r.code, 2) << r.out;
  r = run("render " + dir.str() + "/missing.pleno --orbit 3 --path " + bad + " --out " + dir.str() + "/x");
  EXPECT_EQ(r.code, 2) << r.out;
  r = run("render " + dir.str() + "/missing.pleno --orbit 3 --modes depth --out " + dir.str() + "/x.mp4");
  EXPECT_EQ(r.code, 2) << r.out;
  r = run("render " + dir.str() + "/missing.pleno --orbit 3 --modes rgb,sparkles --out " + dir.str() + "/x");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("sparkles"), std::string::npos) << r.out;

  // ffmpeg missing.
  ::setenv("PLENO_FFMPEG", "/nonexistent/ffmpeg", 1);
  r = run("render " + dir.str() + "/missing.pleno --orbit 3 --out " + dir.str() + "/x.mp4");
  ::unsetenv("PLENO_FFMPEG");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("ffmpeg not found: install it (apt-get install ffmpeg)"), std::string::npos) << r.out;
}

}  // namespace
