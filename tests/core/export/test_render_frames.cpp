// Frames along camera paths: sub-pixel sampling, compositing, frame jobs (resume, restart) and
// the ffmpeg video writer (exit status, broken pipe, missing program).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "core/camera/camera_path_generators.h"
#include "core/util/error.h"
#include "core/nerf/field.h"
#include "core/image/image_io.h"
#include "core/export/render_frames.h"
#include "core/nerf/probes.h"
#include "core/image/video_writer.h"
#include "tests/temp_dir.h"

namespace pleno {
namespace {

namespace fs = std::filesystem;

// An untrained (randomly initialised) small hash-grid model: enough density to render.
std::unique_ptr<NerfModel> small_model() {
  nlohmann::json cfg = default_field_config("ngp");
  cfg.merge_patch({{"grid", {{"log2_hashmap_size", 12}, {"n_levels", 4}, {"finest_resolution", 64}}}});
  return std::make_unique<NerfModel>(
      cfg, Eigen::AlignedBox3d(Eigen::Vector3d::Constant(-1.5), Eigen::Vector3d::Constant(1.5)), 16);
}

Intrinsics small_intrinsics(int w, int h) {
  CameraSample s;
  s.fov_y = 0.7;
  return s.intrinsics(w, h);
}

Pose front_pose() {
  return look_at_pose(Eigen::Vector3d(0, -4, 1), Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 0, 1));
}

TEST(RenderFrames, SubpixelOffsetsAreSpreadOverThePixel) {
  const auto one = subpixel_offsets(1);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0], Eigen::Vector2d(0, 0));
  const auto many = subpixel_offsets(16);
  ASSERT_EQ(many.size(), 16u);
  Eigen::Vector2d mean(0, 0);
  int quadrant[4] = {0, 0, 0, 0};
  for (const auto& o : many) {
    EXPECT_GE(o.x(), -0.5);
    EXPECT_LT(o.x(), 0.5);
    EXPECT_GE(o.y(), -0.5);
    EXPECT_LT(o.y(), 0.5);
    mean += o / 16.0;
    ++quadrant[(o.x() >= 0) + 2 * (o.y() >= 0)];
  }
  EXPECT_LT(mean.norm(), 1e-9);
  for (int q : quadrant) EXPECT_EQ(q, 4);  // a 4 x 4 grid
  // A non-square count: centred, spread, no quadrant left out.
  const auto seven = subpixel_offsets(7);
  ASSERT_EQ(seven.size(), 7u);
  Eigen::Vector2d m7(0, 0);
  int q7[4] = {0, 0, 0, 0};
  for (const auto& o : seven) {
    EXPECT_GE(o.minCoeff(), -0.5);
    EXPECT_LT(o.maxCoeff(), 0.5);
    m7 += o / 7.0;
    ++q7[(o.x() >= 0) + 2 * (o.y() >= 0)];
  }
  EXPECT_LT(m7.norm(), 1e-6);
  for (int q : q7) EXPECT_GE(q, 1);
}

TEST(RenderFrames, SppAveragesRendersShiftedBySubpixelOffsets) {
  const auto model = small_model();
  const Intrinsics intr = small_intrinsics(12, 10);
  const Pose pose = front_pose();
  FrameOptions fo;
  fo.spp = 3;
  fo.render.max_samples_per_ray = 128;
  const Frame f = render_frame(*model, intr, pose, fo);
  ASSERT_EQ(f.width, 12);
  const size_t n = 120;
  std::vector<double> rgb(n * 3, 0.0), alpha(n, 0.0);
  RenderOptions ro = fo.render;
  ro.background = Eigen::Vector3f::Zero();
  for (const Eigen::Vector2d& off : subpixel_offsets(3)) {
    Intrinsics k = intr;
    k.cx -= off.x();
    k.cy -= off.y();
    const RenderedImage r = model->render(k, pose, ro);
    for (size_t p = 0; p < n; ++p) {
      for (int c = 0; c < 3; ++c) rgb[p * 3 + c] += r.rgb.data[p * 3 + c] / 3.0;
      alpha[p] += r.opacity[p] / 3.0;
    }
  }
  double max_alpha = 0;
  for (size_t p = 0; p < n; ++p) {
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(f.rgb[p * 3 + c], rgb[p * 3 + c], 1e-5);
    EXPECT_NEAR(f.alpha[p], alpha[p], 1e-5);
    max_alpha = std::max(max_alpha, alpha[p]);
  }
  EXPECT_GT(max_alpha, 0.01) << "the model must show something for the test to mean anything";
  // The three offsets give three different pictures (the shift reaches the rays).
  Intrinsics shifted = intr;
  shifted.cx -= subpixel_offsets(3)[1].x();
  shifted.cy -= subpixel_offsets(3)[1].y();
  const RenderedImage a = model->render(intr, pose, ro), b = model->render(shifted, pose, ro);
  double diff = 0;
  for (size_t i = 0; i < a.rgb.data.size(); ++i) diff += std::abs(a.rgb.data[i] - b.rgb.data[i]);
  EXPECT_GT(diff, 1e-4);
}

TEST(RenderFrames, CompositingEqualsRenderingOnTheBackground) {
  const auto model = small_model();
  const Intrinsics intr = small_intrinsics(10, 8);
  FrameOptions fo;
  fo.render.max_samples_per_ray = 128;
  const Frame f = render_frame(*model, intr, front_pose(), fo);
  RenderOptions ro = fo.render;
  ro.background = Eigen::Vector3f(0.2f, 0.6f, 1.0f);
  const RenderedImage r = model->render(intr, front_pose(), ro);
  const ImageF c = f.composited(ro.background);
  for (size_t i = 0; i < c.data.size(); ++i) EXPECT_NEAR(c.data[i], r.rgb.data[i], 1e-5);
  for (size_t p = 0; p < f.depth.size(); ++p) {
    if (f.alpha[p] > 0) {
      EXPECT_NEAR(f.depth[p], r.depth[p], 1e-4 * r.depth[p]);
    } else {
      EXPECT_TRUE(std::isinf(f.depth[p]));
    }
  }
}

TEST(RenderFrames, ModesParseAndRefuseUnknownOrRepeated) {
  const auto m = parse_frame_modes("rgb, depth,opacity,normals");
  ASSERT_EQ(m.size(), 4u);
  EXPECT_EQ(m[1], FrameMode::kDepth);
  EXPECT_THROW(parse_frame_modes("rgb,rgb"), Error);
  EXPECT_THROW(parse_frame_modes("rgb,glow"), Error);
  EXPECT_THROW(parse_frame_modes(""), Error);
}

RenderJob small_job(const std::string& out) {
  OrbitOptions o;
  o.keys = 3;
  o.duration = 0.1;
  RenderJob job;
  job.path = orbit_path(o);
  job.width = 8;
  job.height = 6;
  job.frames = 3;
  job.out = out;
  return job;
}

TEST(RenderFrames, JobsResumeAndRestartWhenTheRenderChanged) {
  test::TempDir dir("render_frames_job");
  const auto model = small_model();
  const std::string out = dir.str() + "/frames";
  RenderJob job = small_job(out);
  RenderResult r = run_render_job(*model, job);
  EXPECT_EQ(r.rendered, 3);
  EXPECT_TRUE(fs::exists(frame_file(out, 2, FrameMode::kRgb, FrameFileFormat::kPng)));
  r = run_render_job(*model, job);
  EXPECT_EQ(r.rendered, 0);
  EXPECT_EQ(r.skipped, 3);
  // Another size: refused, or started over when allowed.
  job.width = 10;
  EXPECT_THROW(run_render_job(*model, job), Error);
  job.restart_if_different = true;
  r = run_render_job(*model, job);
  EXPECT_EQ(r.rendered, 3);
  EXPECT_EQ(probe_image(frame_file(out, 0, FrameMode::kRgb, FrameFileFormat::kPng)).width, 10);
  // Cancelled before the first frame: nothing rendered, reported as cancelled.
  std::atomic<bool> cancel{true};
  job.overwrite = true;
  r = run_render_job(*model, job, {}, &cancel);
  EXPECT_TRUE(r.cancelled);
  EXPECT_EQ(r.rendered, 0);
}

TEST(RenderFrames, VideoJobsRefuseModesOtherThanRgb) {
  RenderJob job = small_job("x.mp4");
  job.modes = {FrameMode::kRgb, FrameMode::kDepth};
  EXPECT_THROW(validate_render_job(job), Error);
}

// Runs `cmd`, returns its stdout.
std::string command_output(const std::string& cmd) {
  std::string out;
  if (FILE* p = popen(cmd.c_str(), "r")) {
    char buf[256];
    size_t k;
    while ((k = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, k);
    pclose(p);
  }
  while (!out.empty() && (out.back() == '\n' || out.back() == ',')) out.pop_back();
  return out;
}

TEST(VideoWriter, OddSizesArePaddedAndEveryFrameArrives) {
  if (find_program("ffmpeg").empty() || find_program("ffprobe").empty())
    GTEST_SKIP() << "ffmpeg/ffprobe not installed (apt-get install ffmpeg)";
  test::TempDir dir("video_writer");
  const std::string file = dir.str() + "/v.mp4";
  {
    VideoWriter w(file, 9, 7, VideoOptions{12, 18, "ultrafast"});
    EXPECT_EQ(w.padded_width(), 10);
    EXPECT_EQ(w.padded_height(), 8);
    std::vector<uint8_t> rgb(9 * 7 * 3);
    for (int f = 0; f < 5; ++f) {
      for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = uint8_t((i * 7 + f * 40) & 255);
      w.write_frame(rgb.data());
    }
    w.finish();
  }
  EXPECT_EQ(command_output("ffprobe -v error -count_frames -select_streams v:0 -show_entries "
                           "stream=width,height,nb_read_frames -of csv=p=0 '" +
                           file + "'"),
            "10,8,5");
  // Nothing but the video is left behind (no temporary, no log).
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir.path)) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
}

TEST(VideoWriter, MissingOrFailingFfmpegIsAClearError) {
  test::TempDir dir("video_writer_fail");
  const std::string file = dir.str() + "/v.mp4";
  ::setenv("PLENO_FFMPEG", "/nonexistent/ffmpeg", 1);
  try {
    VideoWriter w(file, 8, 8);
    ADD_FAILURE() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("ffmpeg not found: install it (apt-get install ffmpeg)"), std::string::npos)
        << e.what();
  }
  // A program that exits at once with status 1: the pipe breaks (SIGPIPE must not kill us) or
  // the exit status is reported; either way no video appears.
  if (!find_program("false").empty()) {
    ::setenv("PLENO_FFMPEG", find_program("false").c_str(), 1);
    try {
      VideoWriter w(file, 64, 64);
      std::vector<uint8_t> rgb(64 * 64 * 3, 128);
      for (int f = 0; f < 200; ++f) w.write_frame(rgb.data());
      w.finish();
      ADD_FAILURE() << "expected an error";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("ffmpeg failed"), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(file));
  }
  ::unsetenv("PLENO_FFMPEG");
}

}  // namespace
}  // namespace pleno

namespace pleno {
namespace {

// The viewer (ui/render_worker.cpp: opacity in an RGBA buffer, depth in a 2-float aux buffer, a
// band of rows at a time) and `pleno render --modes normals` (render_frame) must give the same
// normals and mask the same pixels for the same camera: they used 0.3 and 0.5 opacity before.
TEST(RenderFrames, NormalsMatchTheViewersProbePath) {
  // The untrained field has opaque pixels, pixels between the old thresholds and empty ones.
  const auto model = small_model();
  const Intrinsics intr = small_intrinsics(24, 16);
  FrameOptions fo;
  fo.normals = true;
  const Frame f = render_frame(*model, intr, front_pose(), fo);
  const size_t n = size_t(f.width) * size_t(f.height);
  ASSERT_EQ(f.normals.size(), n * 3);

  std::vector<float> rgba(n * 4), aux(n * 2), viewer(n * 3, 7.0f);
  for (size_t i = 0; i < n; ++i) {
    rgba[i * 4 + 3] = f.alpha[i];
    aux[i * 2] = f.depth[i];
  }
  for (int y0 = 0; y0 < f.height; y0 += 5)
    pixel_normals(*model, intr, front_pose(), y0, std::min(f.height, y0 + 5), rgba.data() + 3, 4, aux.data(), 2,
                      viewer.data());
  int masked = 0, shown = 0, between = 0;
  for (size_t i = 0; i < n; ++i) {
    const bool has = has_surface_normal(f.alpha[i], f.depth[i]);
    const Eigen::Vector3f a(&f.normals[i * 3]), b(&viewer[i * 3]);
    EXPECT_EQ(a, b) << "pixel " << i;
    if (has) {
      ++shown;
      EXPECT_NEAR(a.norm(), 1.0f, 1e-4f) << "pixel " << i;
    } else {
      ++masked;
      EXPECT_EQ(a, Eigen::Vector3f::Zero()) << "pixel " << i;
    }
    between += f.alpha[i] >= 0.3f && f.alpha[i] < kNormalMinOpacity;
  }
  EXPECT_GT(shown, 0);
  EXPECT_GT(masked, 0);
  EXPECT_GT(between, 0);  // pixels the viewer's old 0.3 threshold would have given a normal
}

}  // namespace
}  // namespace pleno
