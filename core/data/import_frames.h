#pragma once
// The first stage of `pleno import` (core/data/import_capture.h): the input photos or video
// frames, copied into DATASET_DIR/images.
//
// Photos: every *.jpg / *.jpeg / *.png (any case) directly in the folder, sorted by name, headers
// checked (an unreadable image is an error naming it). Without downscale the files are copied
// byte for byte; with downscale K each is box-filtered to floor(w / K) x floor(h / K) and written
// as JPEG (quality 95) or PNG (as the source).
//
// Video: ffprobe gives the frame count (nb_frames, or duration x frame rate); ffmpeg decodes the
// frames once, as rgb24 through a pipe, and the frames are split into N windows of equal length
// (N = min(frames, count)); in each window the frame with the highest sharpness is kept and written
// as images/frame_NNNNN.jpg (its index in the video; JPEG quality 95). Sharpness is the variance of the Laplacian
// (4-neighbour kernel [0 1 0; 1 -4 1; 0 1 0]) over the interior of the luma image (BT.601
// weights, 0..255), the usual blur measure: blur removes high frequencies, so the variance drops.
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/image/image.h"

namespace pleno {

// Variance of the 4-neighbour Laplacian of the luma of an 8-bit RGB/RGBA/grey image, over the
// pixels whose four neighbours exist; 0 for images smaller than 3x3.
double laplacian_variance(const ImageU8& image);
// Same on packed rgb24 rows (width * 3 bytes per row).
double laplacian_variance_rgb24(const uint8_t* rgb, int width, int height);

// Index of the sharpest frame per window: frames [0, n) split into `windows` consecutive windows
// of (nearly) equal size, window w covering [floor(w n / windows), floor((w + 1) n / windows)).
// sharpness[i] is frame i's score. windows > n is treated as n. Ties pick the earliest frame.
std::vector<int64_t> sharpest_per_window(const std::vector<double>& sharpness, int64_t windows);

bool is_image_file_name(const std::string& name);
bool is_video_file_name(const std::string& name);

// Sorted image files in a folder (not recursive). Throws when the folder does not exist, has no
// images (naming the folder and what it looked for), or two names differ only in case.
std::vector<std::string> list_photos(const std::string& folder);

struct FrameProgress {
  // stage fraction in [0, 1] (negative: unknown), and a short text ("12/50 images")
  std::function<void(double, const std::string&)> report;
  const std::atomic<bool>* cancel = nullptr;
};

struct ImportedImage {
  std::string name;       // file name inside DATASET_DIR/images
  std::string source;     // the photo it came from, or "video frame N"
  double sharpness = -1;  // video frames: the Laplacian variance; photos: -1 (not measured)
};

// Copies (or downscales) the photos into out_images (created). Returns them in name order.
std::vector<ImportedImage> import_photos(const std::string& folder, const std::string& out_images, int downscale,
                                         const FrameProgress& progress = {});

// Extracts about `frames` sharpest-per-window frames of a video into out_images. log_path
// receives ffmpeg's stderr. Errors: ffmpeg/ffprobe missing, a file ffprobe cannot read (naming
// it), a video without frames.
std::vector<ImportedImage> import_video(const std::string& video, const std::string& out_images, int frames,
                                        int downscale, const std::string& log_path,
                                        const FrameProgress& progress = {});

}  // namespace pleno
