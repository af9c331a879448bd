#pragma once
// Rendering a trained model along a camera path into frame files or a video: the work behind
// `pleno render` and the viewer's Render-video button.
//
// One frame = spp renders of NerfModel::render with the principal point shifted by a sub-pixel
// offset, averaged: the centres of an m x m sub-pixel grid when spp = m^2, else a deterministic
// R2 low-discrepancy pattern centred on the pixel; spp 1 renders the pixel centres.
// Frames are rendered on black (premultiplied colour) and composited on the background after,
// so one render gives both the PNG/video colour and the EXR channels.
//
// Outputs:
// - a folder of frames, frame_00000.png ...: per mode its own file, frame_00000.png (rgb,
//   composited on the background, 8-bit), frame_00000_depth.png (16-bit, depth * depth_scale,
//   0 where nothing was hit, clipped at 65535), frame_00000_opacity.png (8-bit grey),
//   frame_00000_normals.png (8-bit, world normal * 0.5 + 0.5);
//   or frame_00000.exr with every mode as channels: R, G, B (linear: the model's sRGB output
//   decoded, premultiplied by alpha), A (opacity), Z (mean hit distance along the unit ray, world
//   units, +inf where nothing was hit) and with normals N.X, N.Y, N.Z (world space, unit, 0 where
//   no surface); half or float.
// - OUT.mp4: H.264 of the rgb mode (core/image/video_writer.h).
//
// Resume: frames are written atomically, and a folder holds a manifest (render.json: size,
// frame count, spp, modes, format, background, checksums of the path and of the model). A job
// whose manifest matches skips every frame whose files all exist; a different manifest (or
// frame files without one) is refused unless `overwrite` or `restart_if_different` (the viewer:
// a changed path starts over, an unchanged one resumes). A video renders its frames into the
// sibling cache folder OUT.mp4.frames/ (PNG, resumable the same way), encodes them when all are
// there, and removes the cache unless keep_frames.
#include <Eigen/Core>
#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "core/camera/camera.h"
#include "core/camera/camera_path_spline.h"
#include "core/image/image.h"
#include "core/nerf/nerf_model.h"
#include "core/image/video_writer.h"

namespace pleno {

enum class FrameMode { kRgb, kDepth, kOpacity, kNormals };

// "rgb,depth,opacity,normals" (any subset, any order, no repeats). Throws pleno::Error naming the
// bad entry.
std::vector<FrameMode> parse_frame_modes(const std::string& list);
const char* frame_mode_name(FrameMode mode);

// Sub-pixel offsets in [-0.5, 0.5)^2 of spp samples, mean (0, 0); spp 1 -> {(0, 0)}.
std::vector<Eigen::Vector2d> subpixel_offsets(int spp);

struct FrameOptions {
  int spp = 1;
  bool normals = false;                       // also estimate surface normals
  RenderOptions render;                       // its background is ignored (frames are rendered on black)
  const std::atomic<bool>* cancel = nullptr;  // checked between the spp renders
};

struct Frame {
  int width = 0, height = 0;
  std::vector<float> rgb;      // [h * w * 3], premultiplied (rendered on black), model (sRGB) values
  std::vector<float> alpha;    // [h * w], opacity
  std::vector<float> depth;    // [h * w], opacity-weighted mean hit distance; +inf where nothing
  std::vector<float> normals;  // [h * w * 3], world space, unit, 0 where no surface; empty unless asked
  // Colour composited on `background`: [h, w, 3].
  ImageF composited(const Eigen::Vector3f& background) const;
};

// Renders one frame (parallel inside NerfModel::render); the shift moves the principal point of
// `intrinsics`. Returns an empty frame (width 0) when cancelled.
Frame render_frame(const NerfModel& model, const Intrinsics& intrinsics, const Pose& c2w, const FrameOptions& options);

enum class FrameFileFormat { kPng, kExr };

struct RenderJob {
  CameraPath path;
  int width = 512, height = 512;
  double fps = 30;
  int frames = 0;  // 0: path_frame_count(path, fps)
  int spp = 1;
  std::vector<FrameMode> modes{FrameMode::kRgb};
  std::string out;  // ends in .mp4: a video (rgb only); otherwise a folder of frames
  FrameFileFormat format = FrameFileFormat::kPng;
  bool half = false;  // EXR half floats
  Eigen::Vector3f background{1, 1, 1};
  double depth_scale = 1000;          // PNG depth value per world unit
  bool overwrite = false;             // re-render everything (removes earlier frames of this folder)
  bool restart_if_different = false;  // a folder of another render is cleared instead of refused
  bool keep_frames = false;           // video: keep the frame cache after encoding
  VideoOptions video;                 // fps is taken from the job
};

struct RenderProgress {
  int done = 0;  // frames finished (rendered or skipped)
  int total = 0;
  int skipped = 0;               // found already written
  double seconds = 0;            // since the job started
  double seconds_per_frame = 0;  // mean over the frames rendered in this run
  bool encoding = false;         // video: all frames rendered, ffmpeg running
};

struct RenderResult {
  int total = 0, rendered = 0, skipped = 0;
  double seconds = 0;
  double render_seconds = 0;  // spent rendering (not writing or encoding)
  bool cancelled = false;
  std::string output;  // the video file or the frame folder
};

bool is_video_path(const std::string& out);
// The cache folder of a video output: OUT + ".frames".
std::string video_cache_dir(const std::string& video);
// File of one mode of frame `index` in `dir` (EXR: every mode in one file).
std::string frame_file(const std::string& dir, int index, FrameMode mode, FrameFileFormat format);

// Checks a job's settings (sizes, fps, spp, modes against the output kind) and throws
// pleno::Error naming the setting before any work starts.
void validate_render_job(const RenderJob& job);

// Runs a job. progress (optional) is called from this thread after every frame and once before
// encoding; cancel (optional) is checked between frames and between spp samples. A cancelled
// job keeps what it has written (it resumes) and returns cancelled = true. Throws pleno::Error on
// bad settings, an incompatible existing folder, a write failure or a failed encode.
RenderResult run_render_job(const NerfModel& model, const RenderJob& job,
                            const std::function<void(const RenderProgress&)>& progress = {},
                            const std::atomic<bool>* cancel = nullptr);

}  // namespace pleno
