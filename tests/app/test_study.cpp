// pleno study quadrature as a user runs it: exit codes, the files it writes, the JSON last line.
#include <gtest/gtest.h>

#include "tests/app/run_pleno.h"
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

namespace {

using Result = pleno::test::RunResult;

Result run(const std::string& args, bool merge_stderr = true) { return pleno::test::run_pleno(args, merge_stderr); }

TEST(StudyCommand, QuadratureWritesTableCsvPlotAndJson) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("pleno-study-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  Result r =
      run("study quadrature --rays 24 --field slab --field small_object --grid 16 --json --out " + dir.string(), false);
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f : {"quadrature.md", "quadrature.csv", "quadrature.png"})
    EXPECT_TRUE(std::filesystem::exists(dir / f)) << f;
  EXPECT_GT(std::filesystem::file_size(dir / "quadrature.png"), 1000u);
  EXPECT_NE(r.out.find("| slab | uniform | 4096 |"), std::string::npos) << r.out;
  // The last line is one JSON object with the rows.
  std::string s = r.out;
  while (!s.empty() && s.back() == '\n') s.pop_back();
  const std::string last = s.substr(s.rfind('\n') + 1);
  nlohmann::json j = nlohmann::json::parse(last);
  ASSERT_TRUE(j.is_object());
  ASSERT_TRUE(j["rows"].is_array());
  EXPECT_GT(j["rows"].size(), 20u);
  EXPECT_TRUE(j["rows"][0].contains("colour_mae"));
  EXPECT_TRUE(j["rows"][0].contains("seconds_per_mray"));
  std::filesystem::remove_all(dir);
}

TEST(StudyCommand, UsageErrors) {
  EXPECT_EQ(run("study").code, 2);
  EXPECT_EQ(run("study quadrature --rays 0").code, 2);
  EXPECT_EQ(run("study quadrature --field nonsense").code, 2);
  EXPECT_EQ(run("study no-such-study").code, 2);
}

}  // namespace
