#pragma once
// Runs an external program (COLMAP, ffmpeg, ffprobe) for the importer: the one place in core/data
// that starts processes. The child's stdout and stderr are merged into one pipe; every line is
// appended to a log file (when given) and handed to a callback, so a caller can parse progress
// ("Processed file [12/50]") while the program runs. A cancel flag, polled every 100 ms, kills
// the child (SIGTERM, then SIGKILL after 2 s). Extra environment variables (e.g.
// QT_QPA_PLATFORM=offscreen for COLMAP) are added to the parent's environment for the child.
#include <atomic>
#include <functional>
#include <string>
#include <vector>

namespace pleno {

struct ProcessResult {
  int exit_code = -1;        // exit status; -1 when killed by a signal or not started
  std::string how;           // "" on exit status 0, else "exit status 3", "killed by signal 9", "cancelled"
  std::string tail;          // the last ~40 output lines, for error messages
  bool cancelled = false;
  double cpu_seconds = 0;    // user + system CPU time of the child (and its waited-for children)
  bool ok() const { return how.empty(); }
};

struct ProcessOptions {
  std::string log_path;                           // appended to; "" = no log
  std::vector<std::string> extra_env;             // "NAME=value"
  std::function<void(const std::string&)> on_line;  // each output line, without the newline
  const std::atomic<bool>* cancel = nullptr;
  // Also splits lines at '\r' (ffmpeg and some progress bars rewrite a line in place).
  bool split_on_cr = true;
};

// argv[0] must be a full path (find_program in core/image/video_writer.h). Throws pleno::Error
// only when the program cannot be started; a failing program is reported in the result.
ProcessResult run_process(const std::vector<std::string>& argv, const ProcessOptions& options = {});

// Runs argv and streams its stdout (only) to on_bytes in chunks; stderr goes to the log file (or
// is dropped). on_bytes returns false to stop early (the child is then killed; not an error).
ProcessResult run_process_reading_stdout(const std::vector<std::string>& argv,
                                         const std::function<bool(const uint8_t*, size_t)>& on_bytes,
                                         const ProcessOptions& options = {});

}  // namespace pleno
