#include "core/data/process_runner.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <deque>

#include "core/util/error.h"
#include "core/util/log.h"

extern char** environ;

namespace pleno {
namespace {

constexpr size_t kTailLines = 40;

std::vector<std::string> child_environment(const std::vector<std::string>& extra) {
  std::vector<std::string> env;
  for (char** e = environ; e && *e; ++e) {
    const std::string kv(*e);
    bool replaced = false;
    for (const std::string& x : extra) {
      const size_t eq = x.find('=');
      if (eq != std::string::npos && kv.compare(0, eq + 1, x, 0, eq + 1) == 0) replaced = true;
    }
    if (!replaced) env.push_back(kv);
  }
  for (const std::string& x : extra) env.push_back(x);
  return env;
}

std::string describe_status(int status, int* exit_code) {
  *exit_code = -1;
  if (WIFEXITED(status)) {
    *exit_code = WEXITSTATUS(status);
    return *exit_code == 0 ? "" : strprintf("exit status %d", *exit_code);
  }
  if (WIFSIGNALED(status)) return strprintf("killed by signal %d", WTERMSIG(status));
  return "ended abnormally";
}

// Spawns argv with stdout -> out_fd and stderr -> err_fd (both dup'ed in the child).
pid_t spawn(const std::vector<std::string>& argv, const std::vector<std::string>& extra_env, int out_fd, int err_fd) {
  if (argv.empty()) throw_error("", "", "run_process: no program given");
  std::vector<std::string> args = argv, env = child_environment(extra_env);
  std::vector<char*> cargv, cenv;
  for (std::string& a : args) cargv.push_back(a.data());
  cargv.push_back(nullptr);
  for (std::string& e : env) cenv.push_back(e.data());
  cenv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_adddup2(&fa, out_fd, 1);
  posix_spawn_file_actions_adddup2(&fa, err_fd, 2);
  pid_t pid = -1;
  const int rc = ::posix_spawn(&pid, args[0].c_str(), &fa, nullptr, cargv.data(), cenv.data());
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) throw_error(args[0], "", std::string("cannot start the program: ") + std::strerror(rc));
  return pid;
}

void kill_child(pid_t pid) {
  ::kill(pid, SIGTERM);
  const auto t0 = std::chrono::steady_clock::now();
  int status = 0;
  while (::waitpid(pid, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() - t0 > std::chrono::seconds(2)) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      return;
    }
    ::usleep(20000);
  }
}

struct LineSink {
  FILE* log = nullptr;
  const ProcessOptions* options;
  std::string partial;
  std::deque<std::string> tail;
  void line(const std::string& l) {
    if (log) {
      std::fwrite(l.data(), 1, l.size(), log);
      std::fputc('\n', log);
    }
    tail.push_back(l);
    if (tail.size() > kTailLines) tail.pop_front();
    if (options->on_line) options->on_line(l);
  }
  void feed(const char* data, size_t n) {
    for (size_t i = 0; i < n; ++i) {
      const char c = data[i];
      if (c == '\n' || (c == '\r' && options->split_on_cr)) {
        if (!partial.empty() || c == '\n') line(partial);
        partial.clear();
      } else {
        partial.push_back(c);
      }
    }
  }
  void finish() {
    if (!partial.empty()) line(partial);
    partial.clear();
    if (log) std::fflush(log);
  }
  std::string tail_text() const {
    std::string t;
    for (const std::string& l : tail) t += l + "\n";
    return t;
  }
};

FILE* open_log(const std::string& path) {
  if (path.empty()) return nullptr;
  FILE* f = std::fopen(path.c_str(), "ab");
  if (!f) throw_error(path, "", std::string("cannot open the log for appending: ") + std::strerror(errno));
  return f;
}

// Reads fd until EOF, polling the cancel flag; on_chunk returns false to stop early.
// Returns true when cancelled or stopped.
bool pump(int fd, const std::atomic<bool>* cancel, const std::function<bool(const char*, size_t)>& on_chunk) {
  std::vector<char> buf(1 << 16);
  for (;;) {
    if (cancel && cancel->load()) return true;
    pollfd p{fd, POLLIN, 0};
    const int r = ::poll(&p, 1, 100);
    if (r < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    if (r == 0) continue;
    const ssize_t n = ::read(fd, buf.data(), buf.size());
    if (n < 0) {
      if (errno == EINTR || errno == EAGAIN) continue;
      return false;
    }
    if (n == 0) return false;
    if (!on_chunk(buf.data(), size_t(n))) return true;
  }
}

ProcessResult wait_child(pid_t pid, bool stopped, bool cancelled) {
  ProcessResult r;
  if (stopped) {
    kill_child(pid);
    r.cancelled = cancelled;
    r.how = cancelled ? "cancelled" : "";
    r.exit_code = cancelled ? -1 : 0;
    return r;
  }
  int status = 0;
  struct rusage ru {};
  while (::wait4(pid, &status, 0, &ru) < 0) {
    if (errno != EINTR) {
      r.how = std::string("cannot wait for the program: ") + std::strerror(errno);
      return r;
    }
  }
  r.cpu_seconds = double(ru.ru_utime.tv_sec) + 1e-6 * double(ru.ru_utime.tv_usec) + double(ru.ru_stime.tv_sec) +
                  1e-6 * double(ru.ru_stime.tv_usec);
  r.how = describe_status(status, &r.exit_code);
  return r;
}

}  // namespace

ProcessResult run_process(const std::vector<std::string>& argv, const ProcessOptions& options) {
  FILE* log = open_log(options.log_path);
  if (log) {
    std::string cmd = "$";
    for (const std::string& a : argv) cmd += " " + a;
    std::fprintf(log, "%s\n", cmd.c_str());
    std::fflush(log);
  }
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) {
    if (log) std::fclose(log);
    throw_error(argv.empty() ? "" : argv[0], "", std::string("cannot create a pipe: ") + std::strerror(errno));
  }
  pid_t pid = -1;
  try {
    pid = spawn(argv, options.extra_env, fds[1], fds[1]);
  } catch (...) {
    ::close(fds[0]);
    ::close(fds[1]);
    if (log) std::fclose(log);
    throw;
  }
  ::close(fds[1]);
  LineSink sink;
  sink.log = log;
  sink.options = &options;
  const bool stopped = pump(fds[0], options.cancel, [&](const char* d, size_t n) {
    sink.feed(d, n);
    return true;
  });
  ::close(fds[0]);
  sink.finish();
  ProcessResult r = wait_child(pid, stopped, stopped);
  if (log) {
    std::fprintf(log, "# %s\n", r.how.empty() ? "finished" : r.how.c_str());
    std::fclose(log);
  }
  r.tail = sink.tail_text();
  return r;
}

ProcessResult run_process_reading_stdout(const std::vector<std::string>& argv,
                                         const std::function<bool(const uint8_t*, size_t)>& on_bytes,
                                         const ProcessOptions& options) {
  int out[2];
  if (::pipe2(out, O_CLOEXEC) != 0)
    throw_error(argv.empty() ? "" : argv[0], "", std::string("cannot create a pipe: ") + std::strerror(errno));
  const std::string err_path = options.log_path.empty() ? "/dev/null" : options.log_path;
  const int err_fd = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (err_fd < 0) {
    ::close(out[0]);
    ::close(out[1]);
    throw_error(err_path, "", std::string("cannot open the log for appending: ") + std::strerror(errno));
  }
  pid_t pid = -1;
  try {
    pid = spawn(argv, options.extra_env, out[1], err_fd);
  } catch (...) {
    ::close(out[0]);
    ::close(out[1]);
    ::close(err_fd);
    throw;
  }
  ::close(out[1]);
  ::close(err_fd);
  bool user_stop = false;
  const bool stopped = pump(out[0], options.cancel, [&](const char* d, size_t n) {
    if (!on_bytes(reinterpret_cast<const uint8_t*>(d), n)) {
      user_stop = true;
      return false;
    }
    return true;
  });
  ::close(out[0]);
  const bool cancelled = stopped && !user_stop;
  ProcessResult r = wait_child(pid, stopped, cancelled);
  if (!options.log_path.empty()) {
    // The tail of the log (stderr) for error messages.
    if (FILE* f = std::fopen(options.log_path.c_str(), "rb")) {
      std::fseek(f, 0, SEEK_END);
      const long size = std::ftell(f);
      const long start = size > 3000 ? size - 3000 : 0;
      std::fseek(f, start, SEEK_SET);
      std::string text(size_t(size - start), '\0');
      text.resize(std::fread(text.data(), 1, text.size(), f));
      std::fclose(f);
      r.tail = text;
    }
  }
  return r;
}

}  // namespace pleno
