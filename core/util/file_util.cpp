#include "core/util/file_util.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <charconv>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "core/util/error.h"
#include "core/util/fault_injection.h"

namespace fs = std::filesystem;

namespace pleno {
namespace {

struct Fd {
  int fd = -1;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

std::string errno_text() { return std::strerror(errno); }

const std::string kInjectedDiskFull = std::string(std::strerror(ENOSPC)) + " (injected fault)";

// fsync, rename, fsync the directory; removes tmp on failure.
void commit(const std::string& tmp, const std::string& path) {
  {
    Fd f;
    f.fd = ::open(tmp.c_str(), O_RDONLY | O_CLOEXEC);
    if (f.fd < 0 || ::fsync(f.fd) != 0) {
      std::string why = errno_text();
      std::remove(tmp.c_str());
      throw_error(path, "", "cannot flush temporary file: " + why);
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::string why = errno_text();
    std::remove(tmp.c_str());
    throw_error(path, "", "cannot replace file: " + why);
  }
  fs::path parent = fs::path(path).parent_path();
  Fd d;
  d.fd = ::open(parent.empty() ? "." : parent.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (d.fd >= 0) ::fsync(d.fd);
}

// ".NAME.tmp-" : the prefix of temp_path_for's names for a file NAME.
std::string temp_prefix(const fs::path& p) { return "." + p.filename().string() + ".tmp-"; }

}  // namespace

std::vector<uint8_t> read_file_bytes(const std::string& path, uint64_t max_bytes) {
  Fd f;
  f.fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (f.fd < 0) throw_error(path, "", "cannot open: " + errno_text());
  struct stat st {};
  if (::fstat(f.fd, &st) != 0) throw_error(path, "", "cannot stat: " + errno_text());
  if (S_ISDIR(st.st_mode)) throw_error(path, "", "is a directory; expected a file");
  if (static_cast<uint64_t>(st.st_size) > max_bytes)
    throw_error(path, "", "file of " + std::to_string(st.st_size) + " bytes exceeds the limit of " +
                              std::to_string(max_bytes) + " bytes");
  std::vector<uint8_t> out(static_cast<size_t>(st.st_size));
  size_t got = 0;
  while (got < out.size()) {
    ssize_t r = ::read(f.fd, out.data() + got, out.size() - got);
    if (r < 0) {
      if (errno == EINTR) continue;
      throw_error(path, "", "read failed: " + errno_text());
    }
    if (r == 0) break;
    got += static_cast<size_t>(r);
  }
  out.resize(got);
  return out;
}

std::string read_file_text(const std::string& path, uint64_t max_bytes) {
  std::vector<uint8_t> b = read_file_bytes(path, max_bytes);
  return std::string(b.begin(), b.end());
}

std::vector<uint8_t> read_file_prefix(const std::string& path, size_t n) {
  Fd f;
  f.fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (f.fd < 0) throw_error(path, "", "cannot open: " + errno_text());
  std::vector<uint8_t> out(n);
  size_t got = 0;
  while (got < n) {
    ssize_t r = ::read(f.fd, out.data() + got, n - got);
    if (r < 0) {
      if (errno == EINTR) continue;
      if (errno == EISDIR) throw_error(path, "", "is a directory; expected a file");
      throw_error(path, "", "read failed: " + errno_text());
    }
    if (r == 0) break;
    got += static_cast<size_t>(r);
  }
  out.resize(got);
  return out;
}

void ensure_parent_dir(const std::string& path) {
  fs::path parent = fs::path(path).parent_path();
  if (parent.empty()) return;
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (ec) throw_error(path, "", "cannot create its directory " + parent.string() + ": " + ec.message());
}

std::string temp_path_for(const std::string& path) {
  static std::atomic<uint64_t> counter{0};
  fs::path p(path);
  std::string name = temp_prefix(p) + std::to_string(::getpid()) + "-" + std::to_string(counter.fetch_add(1));
  return (p.parent_path() / name).string();
}

void commit_temp_file(const std::string& tmp, const std::string& path) {
  // Files written by other libraries (OpenEXR, stb) are charged to an injected disk-full fault
  // here, as a whole, before they replace anything.
  struct stat st {};
  if (::stat(tmp.c_str(), &st) == 0 && injected_write_allowance(uint64_t(st.st_size)) < uint64_t(st.st_size)) {
    std::remove(tmp.c_str());
    throw_error(path, "", "write failed: " + kInjectedDiskFull);
  }
  commit(tmp, path);
}

void write_file_atomic(const std::string& path, const void* data, size_t size) {
  ensure_parent_dir(path);
  const std::string tmp = temp_path_for(path);
  {
    Fd f;
    f.fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (f.fd < 0) throw_error(path, "", "cannot create temporary file: " + errno_text());
    const auto* p = static_cast<const uint8_t*>(data);
    size_t done = 0;
    while (done < size) {
      const size_t allowed = size_t(injected_write_allowance(size - done));
      if (allowed == 0) {
        std::remove(tmp.c_str());
        throw_error(path, "", "write failed: " + kInjectedDiskFull);
      }
      ssize_t w = ::write(f.fd, p + done, allowed);
      if (w < 0) {
        if (errno == EINTR) continue;
        std::string why = errno_text();
        std::remove(tmp.c_str());
        throw_error(path, "", "write failed: " + why);
      }
      done += static_cast<size_t>(w);
    }
  }
  commit(tmp, path);
}

void remove_stale_temp_files(const std::string& path) {
  const fs::path p(path);
  const fs::path dir = p.parent_path().empty() ? fs::path(".") : p.parent_path();
  const std::string prefix = temp_prefix(p);
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.rfind(prefix, 0) != 0) continue;
    // ".NAME.tmp-<pid>-<counter>": only files of processes that no longer exist.
    const std::string rest = name.substr(prefix.size());
    const size_t dash = rest.find('-');
    if (dash == std::string::npos || dash == 0) continue;
    long pid = 0;
    if (std::from_chars(rest.data(), rest.data() + dash, pid).ptr != rest.data() + dash) continue;
    if (pid <= 0 || pid == long(::getpid())) continue;
    if (::kill(pid_t(pid), 0) != 0 && errno == ESRCH) {
      std::error_code rec;
      fs::remove(it->path(), rec);
    }
  }
}

}  // namespace pleno
