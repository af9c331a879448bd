// Runs the pleno binary as a user would and checks exit codes and messages.
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <string>
#include <sys/wait.h>

namespace {

struct Result {
  int code = -1;
  std::string out;  // stdout + stderr
};

Result run(const std::string& args) {
  std::string cmd = std::string(PLENO_BINARY) + " " + args + " 2>&1";
  Result r;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

TEST(Cli, HelpExitsZeroAndListsCommands) {
  Result r = run("--help");
  EXPECT_EQ(r.code, 0);
  for (const char* c : {"view", "train", "eval", "bench", "render", "export-mesh", "fit-image", "study", "make-scene"})
    EXPECT_NE(r.out.find(c), std::string::npos) << c;
}

TEST(Cli, UnknownCommandIsUsageError) {
  Result r = run("no-such-command");
  EXPECT_EQ(r.code, 2) << r.out;
}

TEST(Cli, UnknownOptionIsUsageError) {
  Result r = run("--no-such-option");
  EXPECT_EQ(r.code, 2) << r.out;
}

TEST(Cli, EveryCommandHasHelp) {
  for (const char* c : {"view", "train", "eval", "bench", "render", "export-mesh", "fit-image", "study", "make-scene"}) {
    Result r = run(std::string(c) + " --help");
    EXPECT_EQ(r.code, 0) << c << ": " << r.out;
    EXPECT_NE(r.out.find("Usage"), std::string::npos) << c << ": " << r.out;
  }
}

}  // namespace
