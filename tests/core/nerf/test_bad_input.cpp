// The bad-input corpus (tests/bad_input_corpus.h) through the library: every entry is refused
// with one pleno::Error line naming the file, the entry and what was expected, and nothing is
// returned. Plus the inputs that look unusual but are valid (images of different sizes where the
// format has per-image intrinsics) and exhaustive truncation sweeps of every binary format.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>

#include "core/data/dataset_blender.h"
#include "core/data/dataset_io.h"
#include "core/util/error.h"
#include "core/image/image_io.h"
#include "core/util/log.h"
#include "core/nerf/nerf_model.h"
#include "core/nerf/snapshot.h"
#include "core/nerf/trainer.h"
#include "tests/bad_input_corpus.h"
#include "tests/temp_dir.h"

namespace pleno {
namespace {

using test::BadInput;
using test::TempDir;
namespace fs = std::filesystem;

std::string test_name() {
  std::string n = ::testing::UnitTest::GetInstance()->current_test_info()->name();
  for (char& ch : n)
    if (ch == '/') ch = '_';
  return n;
}

// The error of loading `what` as `kind`, or "" when it loaded.
std::string load_error(BadInput::Kind kind, const std::string& what) {
  try {
    if (kind == BadInput::Kind::kDataset) {
      const Dataset ds = load_dataset(what);
      (void)ds;
    } else {
      const Snapshot s = load_snapshot(what);
      const std::unique_ptr<NerfModel> m = model_from_snapshot(s);
    }
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

void expect_one_line_error(const std::string& m, const std::vector<std::string>& fragments, const std::string& what) {
  ASSERT_FALSE(m.empty()) << "the bad input loaded: " << what;
  EXPECT_EQ(m.find('\n'), std::string::npos) << "not one line: " << m;
  for (const std::string& f : fragments) EXPECT_NE(m.find(f), std::string::npos) << "'" << f << "' not in: " << m;
}

class BadInputCorpus : public ::testing::TestWithParam<BadInput> {
 protected:
  static void SetUpTestSuite() { set_log_level(LogLevel::kError); }
};

TEST_P(BadInputCorpus, RefusedWithOneLineNamingFileAndEntry) {
  const BadInput& b = GetParam();
  TempDir dir("bad_" + b.name);
  const std::string what = b.make(dir.path);
  expect_one_line_error(load_error(b.kind, what), b.expect, what);
}

INSTANTIATE_TEST_SUITE_P(Corpus, BadInputCorpus, ::testing::ValuesIn(test::bad_input_corpus()),
                         [](const ::testing::TestParamInfo<BadInput>& p) { return p.param.name; });

TEST(BadInputCorpusSize, CoversEveryFormat) {
  std::map<std::string, int> per_prefix;
  for (const BadInput& b : test::bad_input_corpus()) ++per_prefix[b.name.substr(0, b.name.find('_'))];
  std::string summary;
  for (const auto& [k, n] : per_prefix) summary += k + " " + std::to_string(n) + ", ";
  std::printf("bad-input corpus: %zu entries (%s)\n", test::bad_input_corpus().size(), summary.c_str());
  for (const char* k : {"blender", "ngp", "nerfstudio", "colmap", "snapshot"}) EXPECT_GE(per_prefix[k], 5) << k;
}

// ---- the fixtures every entry starts from are valid ----

TEST(BadInputFixtures, BaselinesLoad) {
  TempDir dir(test_name());
  EXPECT_EQ(load_dataset(test::blender_fixture(dir.path / "blender").spec()).train.size(), 2u);
  const Dataset ngp = load_dataset(test::ngp_fixture(dir.path / "ngp").spec());
  EXPECT_EQ(ngp.train.size() + ngp.test.size(), 4u);
  const Dataset ns = load_dataset(test::nerfstudio_fixture(dir.path / "ns").spec());
  EXPECT_EQ(ns.train[0].intrinsics.model, CameraModel::kOpenCV);
  for (bool binary : {false, true}) {
    const fs::path d = dir.path / (binary ? "colmap_bin" : "colmap_txt");
    const Dataset c = load_dataset(test::colmap_fixture(d, binary).spec());
    EXPECT_EQ(c.train.size() + c.test.size(), 3u);
  }
  const fs::path snap = dir.path / "snap.pleno";
  save_snapshot(snap.string(), test::tiny_snapshot());
  EXPECT_EQ(model_from_snapshot(load_snapshot(snap.string()))->params(), test::tiny_snapshot().params);
}

// ---- unusual but valid: images of different sizes where intrinsics are per image ----

TEST(BadInputValid, InstantNgpPerFrameSizesLoad) {
  TempDir dir(test_name());
  test::JsonFixture f = test::ngp_fixture(dir.path);
  test::write_test_image(dir.path / "images/3.png", 20, 10, 3);
  f.doc["frames"][3]["w"] = 20;
  f.doc["frames"][3]["h"] = 10;
  f.doc["frames"][3]["fl_x"] = 25.0;
  f.doc["frames"][3]["cx"] = 10.0;
  f.doc["frames"][3]["cy"] = 5.0;
  f.write();
  DatasetOptions o;
  o.holdout_every = 0;
  const Dataset ds = load_dataset(f.spec(), o);
  ASSERT_EQ(ds.train.size(), 4u);
  EXPECT_EQ(ds.train[0].width(), 16);
  EXPECT_EQ(ds.train[3].width(), 20);
  EXPECT_EQ(ds.train[3].height(), 10);
  EXPECT_EQ(ds.train[3].intrinsics.fx, 25.0);
  EXPECT_EQ(ds.train[3].image_u8.width, 20);
}

TEST(BadInputValid, ColmapPerCameraSizesLoad) {
  for (bool binary : {false, true}) {
    TempDir dir(test_name() + (binary ? "_bin" : "_txt"));
    test::ColmapFixture f = test::colmap_fixture(dir.path, binary);
    f.cameras[1].width = 24;
    f.cameras[1].height = 18;
    f.write();
    test::write_test_image(dir.path / "images/c.png", 24, 18, 7);
    DatasetOptions o;
    o.holdout_every = 0;
    const Dataset ds = load_dataset(f.spec(), o);
    ASSERT_EQ(ds.train.size(), 3u);
    EXPECT_EQ(ds.train[2].width(), 24);  // views are sorted by name: a, b, c
    EXPECT_EQ(ds.train[2].height(), 18);
    EXPECT_EQ(ds.train[0].width(), 16);
  }
}

TEST(BadInputValid, BlenderFramesWithTheirOwnSizeLoad) {
  TempDir dir(test_name());
  test::JsonFixture f = test::blender_fixture(dir.path);
  test::write_test_image(dir.path / "train/b.png", 12, 6, 2, 4);
  f.doc["frames"][1]["w"] = 12;
  f.doc["frames"][1]["h"] = 6;
  f.write();
  const Dataset ds = load_dataset(f.spec());
  ASSERT_EQ(ds.train.size(), 2u);
  EXPECT_EQ(ds.train[1].width(), 12);
  EXPECT_EQ(ds.train[1].height(), 6);
}

// What write_blender_dataset writes (views of different sizes get per-frame keys) reads back.
TEST(BadInputValid, BlenderWriterRoundTripsMixedSizes) {
  TempDir dir(test_name());
  TempDir src(test_name() + "_src");
  test::JsonFixture f = test::blender_fixture(src.path);
  test::write_test_image(src.path / "train/b.png", 10, 6, 2, 4);
  f.doc["frames"][1]["w"] = 10;
  f.doc["frames"][1]["h"] = 6;
  f.write();
  const Dataset ds = load_dataset(f.spec());
  write_blender_dataset(ds, dir.str());
  const Dataset back = load_dataset(dir.str());
  ASSERT_EQ(back.train.size(), 2u);
  EXPECT_EQ(back.train[1].width(), 10);
  EXPECT_EQ(back.train[1].image_u8.data, ds.train[1].image_u8.data);
}

TEST(BadInputValid, MissingImagesSkippedOnlyWhenAsked) {
  TempDir dir(test_name());
  test::JsonFixture f = test::ngp_fixture(dir.path, 6);
  fs::remove(dir.path / "images/1.png");
  fs::remove(dir.path / "images/4.png");
  const std::string m = load_error(BadInput::Kind::kDataset, f.spec());
  expect_one_line_error(m, {"transforms.json", "frames[1].file_path", "2 of the 6 frames", "--skip-missing"}, f.spec());
  DatasetOptions o;
  o.skip_missing_images = true;
  o.holdout_every = 0;
  const Dataset ds = load_dataset(f.spec(), o);
  ASSERT_EQ(ds.train.size(), 4u);
  EXPECT_EQ(ds.train[1].name, "images/2");
  // Still an error when nothing is left.
  for (int i : {0, 2, 3, 5}) fs::remove(dir.path / ("images/" + std::to_string(i) + ".png"));
  try {
    load_dataset(f.spec(), o);
    FAIL() << "loaded a dataset without images";
  } catch (const Error& e) {
    expect_one_line_error(e.what(), {"transforms.json", "frames", "none of the 6 frames' images exists"}, f.spec());
  }
}

// ---- truncation sweeps: every prefix of a valid file is refused (never decoded as if whole) ----

// Each prefix of `file` (written in place) must make `load` throw an Error naming `name`.
void expect_every_prefix_refused(const fs::path& file, const std::string& name, const std::function<void()>& load,
                                 size_t step = 1) {
  const std::vector<uint8_t> whole = test::read_bytes_file(file);
  ASSERT_GT(whole.size(), 8u);
  int refused = 0;
  for (size_t n = 0; n < whole.size(); n += step) {
    test::write_bytes_file(file, std::vector<uint8_t>(whole.begin(), whole.begin() + long(n)));
    try {
      load();
      ADD_FAILURE() << name << " cut to " << n << " of " << whole.size() << " bytes loaded";
    } catch (const Error& e) {
      ++refused;
      if (std::string(e.what()).find(name) == std::string::npos) ADD_FAILURE() << "no file name in: " << e.what();
    }
  }
  test::write_bytes_file(file, whole);
  EXPECT_NO_THROW(load()) << name << " whole";
  EXPECT_GT(refused, 0);
}

TEST(BadInputTruncation, EveryPrefixOfAPngIsRefused) {
  TempDir dir(test_name());
  const fs::path p = dir.path / "t.png";
  test::write_test_image(p, 7, 5, 1, 4);
  expect_every_prefix_refused(p, "t.png", [&] { read_image_u8(p.string()); });
}

TEST(BadInputTruncation, EveryPrefixOfA16BitPngIsRefused) {
  TempDir dir(test_name());
  const fs::path p = dir.path / "t16.png";
  ImageU16 img(6, 4, 3);
  for (size_t i = 0; i < img.data.size(); ++i) img.data[i] = uint16_t(i * 2111);
  write_png(p.string(), img);
  expect_every_prefix_refused(p, "t16.png", [&] { read_image(p.string()); });
}

TEST(BadInputTruncation, EveryPrefixOfAJpegIsRefused) {
  TempDir dir(test_name());
  const fs::path p = dir.path / "t.jpg";
  test::write_test_image(p, 16, 16, 3);
  expect_every_prefix_refused(p, "t.jpg", [&] { read_image_u8(p.string()); });
}

TEST(BadInputTruncation, EveryPrefixOfAnExrIsRefused) {
  TempDir dir(test_name());
  const fs::path p = dir.path / "t.exr";
  test::write_colour_exr(p, 6, 5, 0.25f, {"R", "G", "B", "A"});
  expect_every_prefix_refused(p, "t.exr", [&] { read_image(p.string()); });
}

TEST(BadInputTruncation, EveryPrefixOfColmapBinaryFilesIsRefused) {
  TempDir dir(test_name());
  test::ColmapFixture f = test::colmap_fixture(dir.path, true);
  set_log_level(LogLevel::kError);
  for (const fs::path& file : {f.cameras_file(), f.images_file()})
    expect_every_prefix_refused(file, file.filename().string(), [&] { load_dataset(f.spec()); });
}

TEST(BadInputTruncation, EveryPrefixOfASnapshotIsRefused) {
  TempDir dir(test_name());
  const fs::path p = dir.path / "s.pleno";
  save_snapshot(p.string(), test::tiny_snapshot());
  // The snapshot is ~30 KB: every 7th prefix plus the last 64 bytes one by one.
  const size_t size = fs::file_size(p);
  expect_every_prefix_refused(p, "s.pleno", [&] { load_snapshot(p.string()); }, 7);
  const std::vector<uint8_t> whole = test::read_bytes_file(p);
  for (size_t n = size - 64; n < size; ++n) {
    test::write_bytes_file(p, std::vector<uint8_t>(whole.begin(), whole.begin() + long(n)));
    EXPECT_THROW(load_snapshot(p.string()), Error) << n;
  }
}

// Every single-bit flip of a snapshot is caught (by the CRC, or a check before it).
TEST(BadInputTruncation, EveryBitFlipOfASnapshotHeaderIsRefused) {
  std::vector<uint8_t> b = serialize_snapshot(test::tiny_snapshot());
  for (size_t i = 0; i < 64; ++i)
    for (int bit = 0; bit < 8; ++bit) {
      std::vector<uint8_t> c = b;
      c[i] ^= uint8_t(1 << bit);
      EXPECT_THROW(parse_snapshot(c.data(), c.size(), "x.pleno"), Error) << i << ":" << bit;
    }
}

// ---- a failed load changes nothing it was given ----

TEST(BadInputNothingHalfLoaded, TrainerFromABadSnapshotThrowsAndTheOldTrainerStillWorks) {
  auto data = std::make_shared<const Dataset>(load_dataset("builtin:default?size=16&views=4&test_views=1"));
  TrainerOptions o;
  o.field_overrides = test::tiny_field_config();
  o.target_samples = 4096;
  o.occupancy_resolution = 16;
  Trainer trainer(data, o);
  trainer.step();
  const std::vector<float> before = trainer.model().params();
  Snapshot bad = trainer.snapshot();
  bad.params.pop_back();
  EXPECT_THROW(Trainer(data, bad), Error);
  EXPECT_THROW(model_from_snapshot(bad), Error);
  EXPECT_EQ(trainer.model().params(), before);
  EXPECT_NO_THROW(trainer.step());
}

}  // namespace
}  // namespace pleno
