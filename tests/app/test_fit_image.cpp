// `pleno fit-image` as a user runs it: outputs written, JSON last line, --compare, errors.
#include <gtest/gtest.h>

#include "tests/app/run_pleno.h"

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

#include "core/image/image.h"
#include "core/image/image_io.h"

namespace {

namespace fs = std::filesystem;

using Result = pleno::test::RunResult;

Result run(const std::string& args, bool merge_stderr = true) { return pleno::test::run_pleno(args, merge_stderr); }

std::string last_line(const std::string& s) {
  std::string t = s;
  while (!t.empty() && t.back() == '\n') t.pop_back();
  const size_t k = t.rfind('\n');
  return k == std::string::npos ? t : t.substr(k + 1);
}

class FitImageCli : public ::testing::Test {
 protected:
  void SetUp() override {
    m_dir = fs::temp_directory_path() / ("pleno_fit_image_" + std::to_string(::getpid()) + "_" +
                                         ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(m_dir);
    pleno::ImageF img(40, 30, 3);
    for (int y = 0; y < 30; ++y)
      for (int x = 0; x < 40; ++x) {
        img.at(x, y, 0) = 0.5f + 0.4f * std::sin(x * 0.9f);
        img.at(x, y, 1) = 0.5f + 0.4f * std::cos(y * 0.7f);
        img.at(x, y, 2) = (x + y) % 2 ? 0.8f : 0.2f;
      }
    m_image = (m_dir / "target.png").string();
    pleno::write_png(m_image, pleno::to_u8(img));
  }
  void TearDown() override { fs::remove_all(m_dir); }
  fs::path m_dir;
  std::string m_image;
};

TEST_F(FitImageCli, WritesOutputsAndJson) {
  const fs::path out = m_dir / "out";
  Result r = run("fit-image " + m_image + " --encoding pe --pe 4 --hidden 16 --layers 1 --iters 40 --width 0 --lr 0.01 --out " +
                     out.string() + " --json",
                 false);
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(last_line(r.out));
  EXPECT_EQ(j["iterations"], 40);
  EXPECT_GT(j["seconds"].get<double>(), 0.0);
  EXPECT_GT(j["psnr"].get<double>(), 10.0);
  EXPECT_EQ(j["width"], 40);
  EXPECT_NE(r.out.find("psnr"), std::string::npos);  // progress lines
  for (const char* f : {"reconstruction.png", "comparison.png", "psnr.png", "metrics.csv"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  const pleno::ImageInfo strip = pleno::probe_image((out / "comparison.png").string());
  EXPECT_EQ(strip.width, 3 * 40 + 2 * 4);
  EXPECT_EQ(strip.height, 30);
  std::ifstream csv(out / "metrics.csv");
  std::string header, row;
  std::getline(csv, header);
  EXPECT_EQ(header, "iteration,seconds,loss,psnr");
  int rows = 0;
  while (std::getline(csv, row)) ++rows;
  EXPECT_GE(rows, 5);
}

TEST_F(FitImageCli, ResizesToWidth) {
  const fs::path out = m_dir / "small";
  Result r = run("fit-image " + m_image + " --encoding none --hidden 16 --layers 1 --iters 5 --width 20 --quiet --out " +
                     out.string() + " --json",
                 false);
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(last_line(r.out));
  EXPECT_EQ(j["width"], 20);
  EXPECT_EQ(j["height"], 15);
  EXPECT_EQ(pleno::probe_image((out / "reconstruction.png").string()).width, 20);
}

TEST_F(FitImageCli, CompareRunsAllThreeEncodings) {
  const fs::path out = m_dir / "cmp";
  Result r = run("fit-image " + m_image +
                     " --compare --hidden 16 --layers 1 --iters 10 --width 0 --batch 256 --quiet --out " + out.string() +
                     " --json",
                 false);
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(last_line(r.out));
  ASSERT_EQ(j["runs"].size(), 3u);
  EXPECT_EQ(j["runs"][0]["encoding"], "none");
  EXPECT_EQ(j["runs"][1]["encoding"], "pe");
  EXPECT_EQ(j["runs"][2]["encoding"], "hash");
  EXPECT_TRUE(fs::exists(out / "compare_psnr.png"));
  for (const char* e : {"none", "pe", "hash"}) EXPECT_TRUE(fs::exists(out / e / "metrics.csv")) << e;
}

TEST_F(FitImageCli, TimeBudgetStopsEarly) {
  Result r = run("fit-image " + m_image + " --hidden 16 --layers 1 --iters 100000000 --seconds 0.3 --width 0 --quiet --out " +
                     (m_dir / "budget").string() + " --json",
                 false);
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(last_line(r.out));
  EXPECT_LT(j["iterations"].get<int64_t>(), 100000000);
  EXPECT_LT(j["seconds"].get<double>(), 5.0);
}

TEST_F(FitImageCli, ErrorsAreReported) {
  EXPECT_EQ(run("fit-image " + m_image + " --encoding fourier").code, 2);
  Result missing = run("fit-image " + (m_dir / "nope.png").string() + " --iters 1");
  EXPECT_EQ(missing.code, 1) << missing.out;
  EXPECT_NE(missing.out.find("nope.png"), std::string::npos) << missing.out;
}

}  // namespace
