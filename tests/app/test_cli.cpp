// Runs the pleno binary as a user would and checks exit codes and messages.
#include <gtest/gtest.h>

#include "tests/app/run_pleno.h"

#include <array>
#include <cstdio>
#include <string>
#include <sys/wait.h>

namespace {

using Result = pleno::test::RunResult;

Result run(const std::string& args, bool merge_stderr = true) { return pleno::test::run_pleno(args, merge_stderr); }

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
