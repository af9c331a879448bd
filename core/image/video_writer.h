#pragma once
// H.264 video through an ffmpeg subprocess: raw rgb24 frames go down a pipe into
//   ffmpeg -f rawvideo -pix_fmt rgb24 -s WxH -r FPS -i - -c:v libx264 -pix_fmt yuv420p ...
// ffmpeg is looked up on PATH (PLENO_FFMPEG, when set, names the program instead). The video is
// written to a temporary file beside the output and renamed when ffmpeg succeeds, so a failed or
// cancelled encode never leaves a truncated video at the output path.
//
// yuv420p needs even dimensions: an odd width or height is padded by repeating the last column
// or row (padded_width() / padded_height() tell the size of the video).
//
// Failures (ffmpeg missing, a write into a pipe ffmpeg closed, a non-zero exit status) throw
// pleno::Error with the tail of ffmpeg's stderr. Opening a writer sets SIGPIPE to be ignored for
// the whole process (a write to a dead ffmpeg must fail with EPIPE, not kill the program).
#include <sys/types.h>

#include <cstdint>
#include <string>
#include <vector>

namespace pleno {

struct VideoOptions {
  double fps = 30;
  int crf = 18;                   // x264 constant rate factor (0 lossless .. 51 worst)
  std::string preset = "medium";  // x264 speed preset
};

// Full path of `program` found on PATH (or PLENO_FFMPEG for "ffmpeg"), "" if not found.
std::string find_program(const std::string& program);

class VideoWriter {
 public:
  // Starts ffmpeg. Throws pleno::Error naming path: "ffmpeg not found: install it (apt-get install
  // ffmpeg)" when it is missing, or why it could not start.
  VideoWriter(const std::string& path, int width, int height, const VideoOptions& options = {});
  ~VideoWriter();  // without finish(): stops ffmpeg and removes the temporary file
  VideoWriter(const VideoWriter&) = delete;
  VideoWriter& operator=(const VideoWriter&) = delete;

  // rgb: [height, width, 3] bytes, row 0 at the top (width x height as given to the constructor).
  void write_frame(const uint8_t* rgb);
  // Closes the pipe, waits for ffmpeg and renames the video into place. Throws on failure.
  void finish();
  // Stops ffmpeg without keeping anything (cancel).
  void abort();

  int frames_written() const { return m_frames; }
  int padded_width() const { return m_pw; }
  int padded_height() const { return m_ph; }

 private:
  std::string stderr_tail() const;
  void cleanup_files();

  std::string m_path, m_tmp, m_log;
  int m_w = 0, m_h = 0, m_pw = 0, m_ph = 0;
  int m_fd = -1;
  pid_t m_pid = -1;
  int m_frames = 0;
  std::vector<uint8_t> m_row_buf;
};

}  // namespace pleno
