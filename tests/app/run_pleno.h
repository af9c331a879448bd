#pragma once
// Runs the pleno binary under test as a user would, for the CLI tests.
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace pleno::test {

struct RunResult {
  int code = -1;    // exit status, -1 if the process did not exit normally
  std::string out;  // stdout, plus stderr when merged
};

// `pleno ARGS` through the shell; stderr merged into out, or discarded.
inline RunResult run_pleno(const std::string& args, bool merge_stderr = true) {
  const std::string cmd = std::string(PLENO_BINARY) + " " + args + (merge_stderr ? " 2>&1" : " 2>/dev/null");
  RunResult r;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

}  // namespace pleno::test
