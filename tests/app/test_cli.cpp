// Runs the pleno binary as a user would and checks exit codes and messages.
#include <gtest/gtest.h>

#include "tests/app/run_pleno.h"

#include <array>
#include <cstdio>
#include <string>
#include <sys/wait.h>

#include <nlohmann/json.hpp>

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

namespace {

// The final evaluation covers --final-views views (all by default) and says how far it is.
TEST(Cli, TrainFinalViewsLimitsTheFinalEvaluation) {
  const std::string out = ::testing::TempDir() + "pleno_cli_final_views";
  const std::string scene = "builtin:default?size=16&views=4&test_views=3&supersample=1";
  Result r = run("train '" + scene + "' --steps 2 --batch 4096 --final-views 2 --json --out " + out);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("\"test_views\":2"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("final evaluation: 2/2 views"), std::string::npos) << r.out;
  r = run("train '" + scene + "' --steps 2 --batch 4096 --json --out " + out);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("\"test_views\":3"), std::string::npos) << r.out;
  EXPECT_EQ(run("train '" + scene + "' --steps 2 --final-views -1 --out " + out).code, 2);
}

// bench --steps evaluates at step counts (the JSON rows carry them), draws PSNR against steps,
// and --trainer sets any trainer option (the resolved config shows it).
TEST(Cli, BenchAtStepCheckpointsWithTrainerOptions) {
  const std::string out = ::testing::TempDir() + "pleno_cli_bench_steps";
  const std::string scene = "builtin:default?size=16&views=4&test_views=2&supersample=1";
  Result r = run("bench '" + scene + "' --steps 2,3 --batch 4096 --json --out " + out +
                 " --trainer '{\"compact\": false, \"lr_final_factor\": 0.5}'");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("\"steps\":2"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"steps\":3"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("compaction: off"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("decay to x0.5"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("budget (3 steps)"), std::string::npos) << r.out;
  for (const char* f : {"/bench_psnr.png", "/bench_psnr_steps.png", "/bench.json"}) {
    FILE* fp = std::fopen((out + f).c_str(), "rb");
    EXPECT_NE(fp, nullptr) << f;
    if (fp) std::fclose(fp);
  }
  EXPECT_EQ(run("bench '" + scene + "' --steps 2 --out " + out + " --trainer '{not json'").code, 2);
  EXPECT_EQ(run("bench '" + scene + "' --steps 0 --out " + out).code, 2);
}

// bench --train-views also scores training views (the over-fitting gap), and --save writes the
// final snapshot: eval of that snapshot on the same training views gives the same PSNR.
TEST(Cli, BenchTrainViewsAndSavedSnapshotAgreeWithEval) {
  const std::string out = ::testing::TempDir() + "pleno_cli_bench_save";
  const std::string scene = "builtin:default?size=16&views=4&test_views=2&supersample=1";
  Result r = run("bench '" + scene + "' --steps 3 --batch 4096 --train-views 2 --save --json --out " + out, false);
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json bench = nlohmann::json::parse(r.out.substr(r.out.rfind("\n{") + 1));
  ASSERT_TRUE(bench["results"][0].contains("train_view_psnr")) << r.out;
  const double train_psnr = bench["results"][0]["train_view_psnr"].get<double>();
  r = run("eval " + out + "/snapshot.pleno '" + scene + "' --split train --max-views 2 --json", false);
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json eval = nlohmann::json::parse(r.out.substr(r.out.rfind("\n{") + 1));
  EXPECT_NEAR(eval["psnr"].get<double>(), train_psnr, 1e-6);
  EXPECT_EQ(eval["views"].get<int>(), 2);
  // Without --train-views the rows carry no training-view score.
  r = run("bench '" + scene + "' --steps 2 --batch 4096 --json --out " + out, false);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(r.out.find("train_view_psnr"), std::string::npos) << r.out;
}

}  // namespace
