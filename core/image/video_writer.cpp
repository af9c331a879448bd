#include "core/image/video_writer.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/log.h"

extern char** environ;

namespace pleno {
namespace {

std::string errno_text() {
  return std::strerror(errno);
}

bool is_executable_file(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode) && ::access(p.c_str(), X_OK) == 0;
}

// Waits for the child; returns a description of how it ended ("" when it exited with status 0).
std::string wait_status(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return "cannot wait for ffmpeg: " + errno_text();
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status) == 0 ? "" : strprintf("exit status %d", WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return strprintf("killed by signal %d", WTERMSIG(status));
  return "ended abnormally";
}

}  // namespace

std::string find_program(const std::string& program) {
  if (program == "ffmpeg") {
    if (const char* env = std::getenv("PLENO_FFMPEG"); env && *env) return is_executable_file(env) ? env : "";
  }
  if (program.find('/') != std::string::npos) return is_executable_file(program) ? program : "";
  const char* path = std::getenv("PATH");
  if (!path) return "";
  const std::string p(path);
  size_t begin = 0;
  while (begin <= p.size()) {
    size_t end = p.find(':', begin);
    if (end == std::string::npos) end = p.size();
    const std::string dir = end > begin ? p.substr(begin, end - begin) : ".";
    const std::string candidate = dir + "/" + program;
    if (is_executable_file(candidate)) return candidate;
    begin = end + 1;
  }
  return "";
}

VideoWriter::VideoWriter(const std::string& path, int width, int height, const VideoOptions& options)
    : m_path(path), m_w(width), m_h(height) {
  if (width < 1 || height < 1 || width > 16384 || height > 16384)
    throw_error(path, "",
                strprintf("cannot encode a %d x %d video (expected 1 .. 16384 pixels a side)", width, height));
  if (!(options.fps > 0 && options.fps <= 1000))
    throw_error(path, "fps", strprintf("expected a frame rate in (0, 1000], got %g", options.fps));
  const std::string ffmpeg = find_program("ffmpeg");
  if (ffmpeg.empty()) throw_error(path, "", "ffmpeg not found: install it (apt-get install ffmpeg)");
  m_pw = width + (width & 1);
  m_ph = height + (height & 1);
  if (m_pw != width || m_ph != height)
    log_info(strprintf("%s: padding %d x %d frames to %d x %d (H.264 yuv420p needs even sizes)", path.c_str(), width,
                       height, m_pw, m_ph));
  ensure_parent_dir(path);
  m_tmp = temp_path_for(path);
  m_log = m_tmp + ".log";
  // A dead ffmpeg must make write() fail with EPIPE instead of killing the process.
  ::signal(SIGPIPE, SIG_IGN);

  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) throw_error(path, "", "cannot create a pipe to ffmpeg: " + errno_text());
  const std::string size = strprintf("%dx%d", m_pw, m_ph);
  const std::string fps = strprintf("%.9g", options.fps);
  const std::string crf = std::to_string(options.crf);
  std::vector<std::string> args = {
      ffmpeg,     "-hide_banner", "-nostats",   "-loglevel", "error",        "-y",   "-f", "rawvideo",
      "-pix_fmt", "rgb24",        "-s",         size,        "-r",           fps,    "-i", "pipe:0",
      "-an",      "-c:v",         "libx264",    "-preset",   options.preset, "-crf", crf,  "-pix_fmt",
      "yuv420p",  "-movflags",    "+faststart", "-f",        "mp4",          m_tmp};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);

  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, fds[0], 0);
  posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 2, m_log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  const int rc = ::posix_spawn(&m_pid, ffmpeg.c_str(), &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  ::close(fds[0]);
  if (rc != 0) {
    ::close(fds[1]);
    m_pid = -1;
    cleanup_files();
    throw_error(path, "", "cannot start " + ffmpeg + ": " + std::strerror(rc));
  }
  m_fd = fds[1];
  m_row_buf.resize(size_t(m_pw) * 3);
  log_debug(strprintf("%s: ffmpeg pid %d encoding %s at %s fps", path.c_str(), int(m_pid), size.c_str(), fps.c_str()));
}

VideoWriter::~VideoWriter() {
  if (m_pid > 0 || m_fd >= 0) abort();
}

std::string VideoWriter::stderr_tail() const {
  std::string text;
  if (FILE* f = std::fopen(m_log.c_str(), "rb")) {
    char buf[4096];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) text.append(buf, n);
    std::fclose(f);
  }
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r' || text.back() == ' ')) text.pop_back();
  if (text.size() > 600) text = "..." + text.substr(text.size() - 600);
  for (char& c : text)
    if (c == '\n') c = ' ';
  return text.empty() ? "(ffmpeg printed nothing)" : text;
}

void VideoWriter::cleanup_files() {
  std::error_code ec;
  std::filesystem::remove(m_tmp, ec);
  std::filesystem::remove(m_log, ec);
}

void VideoWriter::write_frame(const uint8_t* rgb) {
  if (m_fd < 0) throw_error(m_path, "", "the video is already finished");
  auto write_all = [&](const uint8_t* data, size_t n) {
    while (n > 0) {
      const ssize_t w = ::write(m_fd, data, n);
      if (w < 0) {
        if (errno == EINTR) continue;
        const std::string why = errno == EPIPE ? "ffmpeg closed its input" : errno_text();
        ::close(m_fd);
        m_fd = -1;
        const std::string status = m_pid > 0 ? wait_status(m_pid) : "";
        m_pid = -1;
        const std::string tail = stderr_tail();
        cleanup_files();
        throw_error(m_path, "",
                    "ffmpeg failed at frame " + std::to_string(m_frames) + " (" + why +
                        (status.empty() ? "" : ", " + status) + "): " + tail);
      }
      data += w;
      n -= size_t(w);
    }
  };
  const size_t row = size_t(m_w) * 3;
  for (int y = 0; y < m_ph; ++y) {
    const uint8_t* src = rgb + size_t(std::min(y, m_h - 1)) * row;
    if (m_pw == m_w) {
      write_all(src, row);
    } else {
      std::memcpy(m_row_buf.data(), src, row);
      std::memcpy(m_row_buf.data() + row, src + row - 3, 3);  // repeat the last column
      write_all(m_row_buf.data(), m_row_buf.size());
    }
  }
  ++m_frames;
}

void VideoWriter::finish() {
  if (m_fd < 0 && m_pid < 0) throw_error(m_path, "", "the video is already finished");
  if (m_fd >= 0) ::close(m_fd);
  m_fd = -1;
  const std::string status = wait_status(m_pid);
  m_pid = -1;
  if (!status.empty()) {
    const std::string tail = stderr_tail();
    cleanup_files();
    throw_error(m_path, "", "ffmpeg failed (" + status + "): " + tail);
  }
  if (m_frames == 0) {
    cleanup_files();
    throw_error(m_path, "", "no frames were written");
  }
  commit_temp_file(m_tmp, m_path);
  std::error_code ec;
  std::filesystem::remove(m_log, ec);
}

void VideoWriter::abort() {
  if (m_fd >= 0) ::close(m_fd);
  m_fd = -1;
  if (m_pid > 0) {
    ::kill(m_pid, SIGTERM);
    wait_status(m_pid);
    m_pid = -1;
  }
  cleanup_files();
}

}  // namespace pleno
