// Image I/O round trips and bad-input handling.
#include "core/image/image_io.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include "core/util/error.h"
#include "core/util/file_util.h"

namespace fs = std::filesystem;

namespace pleno {
namespace {

class ImageIo : public ::testing::Test {
 protected:
  void SetUp() override {
    m_dir = fs::temp_directory_path() / ("pleno_image_io_" + std::to_string(::getpid()) + "_" +
                                         ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(m_dir);
  }
  void TearDown() override { fs::remove_all(m_dir); }
  std::string path(const std::string& name) const { return (m_dir / name).string(); }
  fs::path m_dir;
};

template <class T>
Image<T> gradient_image(int w, int h, int c, int max) {
  Image<T> img(w, h, c);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int k = 0; k < c; ++k) img.at(x, y, k) = static_cast<T>((x * 7919 + y * 104729 + k * 31337) % (max + 1));
  return img;
}

TEST_F(ImageIo, Png8RoundTripAllChannelCounts) {
  for (int c = 1; c <= 4; ++c) {
    ImageU8 img = gradient_image<uint8_t>(37, 23, c, 255);
    write_png(path("a.png"), img);
    ImageInfo info = probe_image(path("a.png"));
    EXPECT_EQ(info.format, ImageFormat::kPng);
    EXPECT_EQ(info.width, 37);
    EXPECT_EQ(info.height, 23);
    EXPECT_EQ(info.channels, c);
    EXPECT_EQ(info.bits, 8);
    ImageU8 back = read_image_u8(path("a.png"));
    ASSERT_EQ(back.channels, c);
    EXPECT_EQ(back.data, img.data);
  }
}

TEST_F(ImageIo, Png16RoundTripIsExact) {
  for (int c : {1, 3, 4}) {
    ImageU16 img = gradient_image<uint16_t>(19, 11, c, 65535);
    write_png(path("a16.png"), img);
    ImageInfo info = probe_image(path("a16.png"));
    EXPECT_EQ(info.bits, 16);
    EXPECT_EQ(info.channels, c);
    ImageU16 back = read_image_u16(path("a16.png"));
    EXPECT_EQ(back.data, img.data);
    ImageF f = read_image(path("a16.png"));
    EXPECT_NEAR(f.at(5, 3, 0), img.at(5, 3, 0) / 65535.0f, 1e-7f);
  }
}

TEST_F(ImageIo, JpegRoundTripIsClose) {
  ImageU8 img(32, 32, 3);
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 32; ++x)
      for (int c = 0; c < 3; ++c) img.at(x, y, c) = static_cast<uint8_t>(100 + 50 * c + x);
  write_jpeg(path("a.jpg"), img, 95);
  EXPECT_EQ(sniff_image_format(path("a.jpg")), ImageFormat::kJpeg);
  ImageU8 back = read_image_u8(path("a.jpg"));
  ASSERT_EQ(back.width, 32);
  double err = 0;
  for (size_t i = 0; i < img.data.size(); ++i) err += std::abs(int(img.data[i]) - int(back.data[i]));
  EXPECT_LT(err / img.data.size(), 3.0);
}

TEST_F(ImageIo, ExrRoundTripWithDepthChannel) {
  ImageF img(13, 7, 4);
  for (size_t i = 0; i < img.data.size(); ++i) img.data[i] = 0.001f * i - 0.2f;
  std::vector<float> depth(13 * 7);
  for (size_t i = 0; i < depth.size(); ++i) depth[i] = i % 5 == 0 ? std::numeric_limits<float>::infinity() : 1.5f * i;
  write_exr(path("a.exr"), make_exr(img, &depth));
  ExrImage exr = read_exr(path("a.exr"));
  ASSERT_EQ(exr.names.size(), 5u);
  ASSERT_GE(exr.find("Z"), 0);
  EXPECT_EQ(exr.planes[exr.find("Z")], depth);
  ImageF back = read_image(path("a.exr"));
  ASSERT_EQ(back.channels, 4);
  EXPECT_EQ(back.data, img.data);
  // Half precision: within half's relative precision, depth kept in float.
  write_exr(path("h.exr"), make_exr(img, &depth), /*half=*/true);
  ExrImage h = read_exr(path("h.exr"));
  EXPECT_EQ(h.planes[h.find("Z")], depth);
  EXPECT_NEAR(h.planes[h.find("R")][50], exr.planes[exr.find("R")][50], 1e-3);
  EXPECT_EQ(probe_image(path("h.exr")).format, ImageFormat::kExr);
}

TEST_F(ImageIo, ExrGreyIsYChannel) {
  ImageF img(4, 4, 1, 0.25f);
  write_image(path("y.exr"), img);
  ExrImage exr = read_exr(path("y.exr"));
  ASSERT_EQ(exr.names.size(), 1u);
  EXPECT_EQ(exr.names[0], "Y");
  EXPECT_EQ(read_image(path("y.exr")).channels, 1);
}

TEST_F(ImageIo, ExrWithoutColourChannelsIsRefused) {
  ExrImage exr;
  exr.width = exr.height = 2;
  exr.names = {"Z"};
  exr.planes = {std::vector<float>(4, 1.0f)};
  write_exr(path("z.exr"), exr);
  try {
    read_image(path("z.exr"));
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("z.exr"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("R,G,B or Y"), std::string::npos);
  }
}

TEST_F(ImageIo, NonFiniteExrPixelsAreRejected) {
  ImageF img(2, 2, 3, 0.5f);
  img.data[4] = std::numeric_limits<float>::quiet_NaN();
  write_image(path("nan.exr"), img);
  EXPECT_THROW(read_image(path("nan.exr")), Error);
}

TEST_F(ImageIo, BadFilesGiveErrorsNamingTheFile) {
  auto expect_error = [&](const std::string& p, const std::string& fragment) {
    try {
      read_image(p);
      FAIL() << p;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  };
  expect_error(path("missing.png"), "cannot open");
  write_file_atomic(path("empty.png"), "", 0);
  expect_error(path("empty.png"), "not a PNG, JPEG or EXR");
  write_file_atomic(path("text.png"), std::string("hello, this is not an image"));
  expect_error(path("text.png"), "not a PNG, JPEG or EXR");
  // A real PNG cut in half.
  write_png(path("full.png"), gradient_image<uint8_t>(64, 64, 3, 255));
  std::vector<uint8_t> bytes = read_file_bytes(path("full.png"));
  write_file_atomic(path("trunc.png"), bytes.data(), bytes.size() / 2);
  expect_error(path("trunc.png"), "cannot decode");
  // A truncated EXR.
  write_image(path("full.exr"), ImageF(16, 16, 3, 0.5f));
  bytes = read_file_bytes(path("full.exr"));
  write_file_atomic(path("trunc.exr"), bytes.data(), bytes.size() / 2);
  expect_error(path("trunc.exr"), "trunc.exr");
  fs::create_directories(path("dir.png"));
  expect_error(path("dir.png"), "directory");
}

TEST_F(ImageIo, OversizedHeaderIsRefusedBeforeAllocation) {
  // A PNG whose header claims 30000 x 30000: must be refused from the header alone.
  ImageU8 small(1, 1, 3, 7);
  write_png(path("s.png"), small);
  std::vector<uint8_t> b = read_file_bytes(path("s.png"));
  // IHDR data starts at byte 16: width (4 bytes BE), height (4 bytes BE).
  auto put = [&](size_t at, uint32_t v) {
    b[at] = uint8_t(v >> 24);
    b[at + 1] = uint8_t(v >> 16);
    b[at + 2] = uint8_t(v >> 8);
    b[at + 3] = uint8_t(v);
  };
  put(16, 30000);
  put(20, 30000);
  write_file_atomic(path("huge.png"), b.data(), b.size());
  ImageLimits limits;
  limits.max_pixels = 1 << 20;
  EXPECT_THROW(read_image(path("huge.png"), limits), Error);
}

TEST_F(ImageIo, ResizeKeepsConstantImagesConstant) {
  ImageF img(40, 30, 3, 0.3f);
  ImageF r = resize(img, 17, 9);
  EXPECT_EQ(r.width, 17);
  EXPECT_EQ(r.height, 9);
  for (float v : r.data) EXPECT_NEAR(v, 0.3f, 1e-5f);
}

}  // namespace
}  // namespace pleno
