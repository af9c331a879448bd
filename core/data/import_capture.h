#pragma once
// `pleno import`: photos or a video in, a dataset Pleno (and instant-ngp / nerfstudio) can train
// on out. Drives COLMAP 3.8 on the CPU through core/data/process_runner.h:
//
//   1. frames      photos copied (or downscaled) / video frames picked by sharpness into
//                  DATASET_DIR/images (core/data/import_frames.h)
//   2. features    colmap feature_extractor: one shared OPENCV camera (when all images have one
//                  size), SIFT on images shrunk to sift_max_image_size, at most sift_max_features
//   3. matching    colmap exhaustive_matcher (photos, up to kExhaustiveMaxImages) or
//                  sequential_matcher (video frames, or more photos)
//   4. mapping     colmap mapper; the largest reconstruction is kept
//   5. refinement  colmap bundle_adjuster, refining the principal point as well
//   6. export      transforms.json + sparse_points.ply (core/data/import_transforms.h)
//
// Files in DATASET_DIR: images/, transforms.json, sparse_points.ply, colmap.log (every COLMAP and
// ffmpeg command with its output), colmap/database.db, colmap/sparse/0 (the refined model, the
// layout nerfstudio uses), import_state.json (finished stages). Re-running the same import
// resumes after the last finished stage; a stage whose inputs or options changed runs again with
// every stage after it. transforms.json is removed when an import starts over and written
// atomically at the very end, so a failed import never leaves a half-written or stale one.
//
// Failures are pleno::Error with one line each: colmap (or ffmpeg for videos) missing and how to
// install it; an empty folder; a file that is not a video ffmpeg reads; fewer than 3 or under half
// of the images registered (naming the dropped images, with hints); a COLMAP step that failed
// (its exit status and the last lines of its output; the full log is in colmap.log).
#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "core/data/import_frames.h"
#include "core/camera/pose_alignment.h"
#include "core/data/import_transforms.h"

namespace pleno {

inline constexpr int kExhaustiveMaxImages = 150;
// The COLMAP camera models an import can estimate (those the dataset loaders read).
inline constexpr const char* kImportCameraModels[] = {"SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL",
                                                       "OPENCV", "OPENCV_FISHEYE"};

enum class ImportMatcher { kAuto, kExhaustive, kSequential };
bool parse_import_matcher(const std::string& s, ImportMatcher* m);
const char* import_matcher_name(ImportMatcher m);

struct ImportProgress {
  int stage = 0, stage_count = 6;  // 1-based index of the running stage
  std::string name;                // "frames", "features", ...
  double fraction = -1;            // of this stage, [0, 1]; < 0 unknown
  std::string detail;              // "37/50 images"
  double elapsed = 0;              // seconds in this stage
  double eta = -1;                 // seconds left in this stage; < 0 unknown
  bool finished = false;           // the stage just ended (or was skipped: resumed)
  bool resumed = false;            // finished because a previous run had done it
};

struct ImportOptions {
  std::string input;    // a folder of photos or a video file
  std::string out_dir;  // DATASET_DIR
  int frames = 150;     // video: frames to keep (one per window)
  ImportMatcher matcher = ImportMatcher::kAuto;
  int downscale = 1;  // image copies shrunk by this integer factor
  // SIFT: the longer image side features are extracted at (COLMAP default 3200) and the feature
  // cap (COLMAP default 8192; COLMAP keeps up to ~1.5x this with the extra orientations). The
  // defaults come from the fox measurements in bench/RESULTS.md ("Import"): 800 px / 1024
  // features registered all 50 photos at 0.095 degrees median rotation error for half the CPU time
  // of 1024 px / 2048 features (0.033 degrees). Harder captures (little texture, wide baselines)
  // may need more: the registration error says so.
  int sift_max_image_size = 800;
  int sift_max_features = 1024;
  int sequential_overlap = 10;  // sequential matcher: neighbours matched per image
  // The lens model COLMAP estimates (kImportCameraModels). OPENCV (focal lengths, principal
  // point, k1 k2 p1 p2) suits phone photos; for images known to be undistorted PINHOLE or
  // SIMPLE_RADIAL estimate fewer numbers, which a capture with little depth range (a turntable
  // orbit) pins down better: on the built-in turntable OPENCV's focal length wanders 7% from run
  // to run, traded against k1 (tests/core/data/test_import.cpp).
  std::string camera_model = "OPENCV";
  int threads = -1;             // COLMAP threads (-1: all cores)
  std::string colmap;           // program; "" = PLENO_COLMAP or `colmap` on PATH
  const std::atomic<bool>* cancel = nullptr;
  std::function<void(const ImportProgress&)> progress;
  // Called when a sparse model exists, for a viewer to show cameras and points as they appear:
  // during mapping for each mapper snapshot (every few registered images, MapperSnapshots), then
  // after mapping and after refinement. Arguments: the scene as it would be exported, normalised
  // like transforms.json from the cameras registered so far (so the frame settles as the
  // reconstruction grows; the last call's frame is transforms.json's).
  std::function<void(const ImportedScene&)> on_model;
};

struct ImportResult {
  std::string transforms_path, ply_path, log_path;
  ImportedScene scene;
  std::vector<double> stage_seconds;  // per stage, this run (0 when resumed)
  // CPU seconds (user + system) of the COLMAP processes per stage: a figure that other load on
  // the machine distorts less than wall time.
  std::vector<double> stage_cpu_seconds;
  std::vector<bool> stage_resumed;
  std::vector<std::string> stage_names;
  ImportMatcher matcher_used = ImportMatcher::kExhaustive;
  bool from_video = false;
  size_t input_images = 0;
};

// `colmap mapper --Mapper.snapshot_path DIR --Mapper.snapshot_images_freq N` writes the growing
// model (binary) into a new subfolder of DIR every N registered images. poll() reads the newest
// subfolder not read before; a snapshot COLMAP is still writing fails to read and is tried again
// on a later poll, and older unread ones are skipped once a newer one reads. Never throws.
class MapperSnapshots {
 public:
  explicit MapperSnapshots(std::string dir) : m_dir(std::move(dir)) {}
  // all_images: every image given to COLMAP. True with *out set when a new snapshot was read.
  bool poll(const std::vector<std::string>& all_images, ImportedScene* out);
  size_t read_count() const { return m_read; }

 private:
  std::string m_dir;
  std::string m_newest;  // the newest folder read so far (names are zero-padded timestamps)
  size_t m_read = 0;
};

// The snapshot interval the importer gives the mapper for `images` input images: about 15
// snapshots over the reconstruction, at least every 2 images.
int mapper_snapshot_interval(size_t images);

// The COLMAP program to run, or throws the "colmap not found: install it" error.
std::string find_colmap(const std::string& override_path = "");

ImportResult run_import(const ImportOptions& options);

// Reads frames of a transforms.json (file_path -> camera-to-world, OpenGL) without touching the
// images; keys are the file names without folder and extension ("images/0001.jpg" -> "0001").
std::vector<std::pair<std::string, Pose>> read_transforms_poses(const std::string& path);

// The cameras of the `imported` transforms.json whose image (named as read_transforms_poses names
// it) is also in `reference`, compared by compare_poses (similarity alignment, then rotation and
// centre errors). Throws pleno::Error naming `reference` when fewer than 3 match.
struct TransformsComparison {
  PoseComparison poses;
  std::vector<std::string> names;  // the matched cameras, in poses' order
  size_t imported = 0, reference = 0;  // cameras in each file
};
TransformsComparison compare_transforms(const std::string& imported, const std::string& reference);

}  // namespace pleno
