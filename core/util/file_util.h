#pragma once
// File helpers with errors that name the file. Writes that must not leave a half-written file
// go through a temporary in the same directory, fsync, then rename (atomic on POSIX). Every
// write here honours the injected disk-full fault of core/util/fault_injection.h.
#include <cstdint>
#include <string>
#include <vector>

namespace pleno {

// Whole file; refuses files larger than max_bytes before reading.
std::vector<uint8_t> read_file_bytes(const std::string& path, uint64_t max_bytes = uint64_t(1) << 31);
std::string read_file_text(const std::string& path, uint64_t max_bytes = uint64_t(1) << 28);
// Up to n first bytes (fewer if the file is shorter).
std::vector<uint8_t> read_file_prefix(const std::string& path, size_t n);

// Creates the parent directory of path if missing.
void ensure_parent_dir(const std::string& path);
// "dir/.name.tmp-<pid>-<counter>" beside path.
std::string temp_path_for(const std::string& path);
// fsyncs tmp, renames it onto path and fsyncs the directory. Removes tmp on failure. For files
// another library wrote to tmp: the whole file is charged to an injected disk-full fault first.
void commit_temp_file(const std::string& tmp, const std::string& path);
// Removes temp_path_for(path) files left beside path by processes that no longer exist (killed
// during a write). Never touches the temporaries of running processes.
void remove_stale_temp_files(const std::string& path);
// Writes data to a temporary file and commits it over path.
void write_file_atomic(const std::string& path, const void* data, size_t size);
inline void write_file_atomic(const std::string& path, const std::string& text) {
  write_file_atomic(path, text.data(), text.size());
}

}  // namespace pleno
