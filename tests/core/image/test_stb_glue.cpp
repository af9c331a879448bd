// Hardening of the stb decoders in third_party/stb_image_impl.cpp, as seen through image_io.
#include <gtest/gtest.h>

#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/image/image.h"
#include "core/image/image_io.h"
#include "tests/temp_dir.h"

namespace pleno {
namespace {

ImageU8 pattern(int w, int h, int c) {
  ImageU8 img(w, h, c);
  for (size_t i = 0; i < img.data.size(); ++i) img.data[i] = uint8_t(i * 37 % 251);
  return img;
}

// Offset of the first DHT segment's marker (0xFF 0xC4) in a JPEG, or npos.
size_t find_dht(const std::vector<uint8_t>& b) {
  for (size_t i = 2; i + 1 < b.size(); ++i)
    if (b[i] == 0xFF && b[i + 1] == 0xC4) return i;
  return std::string::npos;
}

std::string error_of(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(StbGlue, JpegHuffmanTableWithMoreThan256CodesIsRefused) {
  test::TempDir dir("stb_dht");
  const std::string good = dir.str() + "/good.jpg", bad = dir.str() + "/bad.jpg";
  write_jpeg(good, pattern(8, 8, 3));
  std::vector<uint8_t> bytes = read_file_bytes(good);
  const size_t dht = find_dht(bytes);
  ASSERT_NE(dht, std::string::npos) << "stb's writer always emits Huffman tables";
  // Counts of the first table: marker(2) length(2) class/id(1), then 16 counts. Raising the
  // 16-bit-code count to 255 makes the table declare more than 256 codes, which stb 2.27 writes
  // past its 257-entry size list.
  bytes[dht + 5 + 15] = 255;
  bytes[dht + 5 + 14] = 255;
  write_file_atomic(bad, bytes.data(), bytes.size());

  EXPECT_EQ(read_image_u8(good).width, 8);  // the check does not refuse valid files
  for (const std::string& msg : {error_of([&] { probe_image(bad); }), error_of([&] { read_image_u8(bad); }),
                                 error_of([&] { read_image(bad); }), error_of([&] { read_image_u16(bad); })}) {
    EXPECT_NE(msg.find("Huffman table declares more than 256 codes"), std::string::npos) << msg;
    EXPECT_NE(msg.find("bad.jpg"), std::string::npos) << msg;
  }
}

TEST(StbGlue, PngChunkLongerThanTheFileIsRefused) {
  test::TempDir dir("stb_png_chunk");
  const std::string good = dir.str() + "/good.png", bad = dir.str() + "/bad.png";
  write_png(good, pattern(3, 2, 4));
  std::vector<uint8_t> bytes = read_file_bytes(good);
  size_t idat = std::string::npos;
  for (size_t i = 8; i + 8 <= bytes.size(); ++i)
    if (std::memcmp(&bytes[i + 4], "IDAT", 4) == 0) {
      idat = i;
      break;
    }
  ASSERT_NE(idat, std::string::npos);
  // A 1 GiB IDAT length in a file of a hundred bytes: stb 2.27 would reserve the gigabyte first.
  bytes[idat] = 0x40;
  bytes[idat + 1] = bytes[idat + 2] = bytes[idat + 3] = 0;
  write_file_atomic(bad, bytes.data(), bytes.size());

  EXPECT_EQ(read_image_u8(good).channels, 4);
  const std::string msg = error_of([&] { read_image_u8(bad); });
  EXPECT_NE(msg.find("a chunk declares more bytes than the file holds"), std::string::npos) << msg;
  EXPECT_NE(msg.find("bad.png"), std::string::npos) << msg;
}

}  // namespace
}  // namespace pleno
