// The bad-input corpus (tests/bad_input_corpus.h) through the pleno binary: every bad dataset
// makes `pleno train` exit 1, every bad snapshot makes `pleno eval` exit 1, each with exactly one
// line "pleno: error: ..." naming the file, the entry and what was expected, and nothing written.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include "core/util/log.h"
#include "tests/app/run_pleno.h"
#include "tests/bad_input_corpus.h"
#include "tests/temp_dir.h"

namespace pleno {
namespace {

using test::BadInput;
using test::run_pleno;
using test::TempDir;
namespace fs = std::filesystem;

constexpr const char* kScene = "'builtin:default?size=8&views=2&test_views=1'";

std::string quoted(const std::string& s) { return "'" + s + "'"; }

void expect_one_error_line(const test::RunResult& r, const std::vector<std::string>& fragments) {
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << "expected exactly one line:\n" << r.out;
  EXPECT_EQ(r.out.rfind("pleno: error: ", 0), 0u) << r.out;
  for (const std::string& f : fragments) EXPECT_NE(r.out.find(f), std::string::npos) << "'" << f << "' not in: " << r.out;
}

class BadInputCli : public ::testing::TestWithParam<BadInput> {};

TEST_P(BadInputCli, ExitsOneWithOneLineNamingFileAndEntry) {
  const BadInput& b = GetParam();
  TempDir dir("cli_bad_" + b.name);
  fs::create_directories(dir.path / "in");
  const std::string what = b.make(dir.path / "in");
  const fs::path out = dir.path / "out";
  const std::string args = b.kind == BadInput::Kind::kDataset
                               ? "train " + quoted(what) + " --steps 1 --out " + quoted(out.string())
                               : "eval " + quoted(what) + " " + kScene + " --out " + quoted(out.string());
  expect_one_error_line(run_pleno(args), b.expect);
  EXPECT_FALSE(fs::exists(out)) << "a refused input still wrote " << out;
}

INSTANTIATE_TEST_SUITE_P(Corpus, BadInputCli, ::testing::ValuesIn(test::bad_input_corpus()),
                         [](const ::testing::TestParamInfo<BadInput>& p) { return p.param.name; });

// The other commands that read datasets refuse the same way (a sample of the corpus).
TEST(BadInputCliCommands, EvalAndBenchRefuseBadDatasetsToo) {
  TempDir dir("cli_bad_commands");
  const fs::path snap = dir.path / "tiny.pleno";
  save_snapshot(snap.string(), test::tiny_snapshot());
  int tried = 0;
  for (const BadInput& b : test::bad_input_corpus()) {
    if (b.name != "ngp_matrix_singular" && b.name != "colmap_txt_zero_quaternion" &&
        b.name != "blender_exr_multipart" && b.name != "ngp_image_missing")
      continue;
    ++tried;
    const fs::path in = dir.path / b.name;
    fs::create_directories(in);
    const std::string what = b.make(in);
    SCOPED_TRACE(b.name);
    expect_one_error_line(run_pleno("eval " + quoted(snap.string()) + " " + quoted(what)), b.expect);
    expect_one_error_line(run_pleno("bench " + quoted(what) + " --budgets 1 --out " + quoted((dir.path / "bench").string())),
                          b.expect);
  }
  EXPECT_EQ(tried, 4);
}

// Missing images are an error by default; --skip-missing trains on the frames that exist.
TEST(BadInputCliCommands, SkipMissingTrainsOnTheFramesThatExist) {
  TempDir dir("cli_skip_missing");
  const test::JsonFixture f = test::ngp_fixture(dir.path / "in", 5);
  fs::remove(dir.path / "in/images/2.png");
  // Resuming from a snapshot of a tiny field keeps the run (and the snapshot it writes) small.
  const fs::path snap = dir.path / "tiny.pleno";
  save_snapshot(snap.string(), test::tiny_snapshot());
  const std::string out = quoted((dir.path / "out").string());
  const std::string base = "train " + quoted(f.spec()) + " --steps 1 --resume " + quoted(snap.string()) + " --out " + out;
  expect_one_error_line(run_pleno(base), {"transforms.json", "frames[2].file_path", "1 of the 5 frames", "--skip-missing"});
  const test::RunResult r = run_pleno(base + " --skip-missing");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("skipped 1 of 5 frames"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(dir.path / "out/snapshot.pleno"));
}

}  // namespace
}  // namespace pleno
