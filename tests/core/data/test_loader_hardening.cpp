// Fuzz findings of issue 8 turned into unit tests: COLMAP text fields separated by any
// whitespace std::isspace accepts (a vertical tab made images.txt throw std::out_of_range), and
// EXR headers walked before OpenEXR sees them (a 344-byte file made it allocate 1.9 GB).
#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfMatrixAttribute.h>
#include <ImfOutputFile.h>
#include <ImfPreviewImage.h>
#include <ImfStringAttribute.h>
#include <ImfStringVectorAttribute.h>
#include <ImfTiledOutputFile.h>
#include <ImfVecAttribute.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "core/data/dataset_colmap.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/image/image_io.h"
#include "tests/temp_dir.h"

namespace fs = std::filesystem;

namespace pleno {
namespace {

void write_text(const fs::path& p, const std::string& s) { write_file_atomic(p.string(), s.data(), s.size()); }

void write_bytes(const fs::path& p, const std::vector<uint8_t>& b) { write_file_atomic(p.string(), b.data(), b.size()); }

// Runs f, which must throw pleno::Error (not any other exception) whose message holds every
// piece.
void expect_error(const std::function<void()>& f, const std::vector<std::string>& pieces) {
  try {
    f();
    ADD_FAILURE() << "no error; expected one mentioning " << pieces[0];
  } catch (const Error& e) {
    for (const std::string& piece : pieces)
      EXPECT_NE(std::string(e.what()).find(piece), std::string::npos) << "\"" << piece << "\" not in: " << e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a pleno::Error: " << e.what();
  }
}

// ---- COLMAP text ----

TEST(ColmapTextWhitespace, EveryIsspaceCharacterSeparatesFields) {
  test::TempDir dir("colmap_ws");
  for (const char sep : {'\v', '\f', '\r', '\t'}) {
    const std::string s(1, sep);
    const fs::path p = dir.path / "images.txt";
    // Separators of every kind between the fields, around the name and at the end of the line.
    write_text(p, "# Number of images: 2" + s + "\n" + s + "1 0.5" + s + "0.5 0.5 0.5" + s + s + "1 2 3 7" + s +
                      "a b.png" + s + "\n\n2 1 0 0 0 0 0 0 7 c.png\n" + s + "\n");
    SCOPED_TRACE(int(sep));
    std::vector<ColmapImage> im;
    try {
      im = read_colmap_images_text(p.string());
    } catch (const std::exception& e) {
      FAIL() << e.what();
    }
    ASSERT_EQ(im.size(), 2u);
    EXPECT_EQ(im[0].id, 1u);
    EXPECT_EQ(im[0].qvec[3], 0.5);
    EXPECT_EQ(im[0].tvec[2], 3.0);
    EXPECT_EQ(im[0].camera_id, 7u);
    EXPECT_EQ(im[0].name, "a b.png");  // inner whitespace of a name kept, the separators around it not
    EXPECT_EQ(im[1].name, "c.png");

    write_text(dir.path / "cameras.txt", "3" + s + "PINHOLE 4" + s + "3 2 2 2" + s + "1.5\n");
    const auto cams = read_colmap_cameras_text((dir.path / "cameras.txt").string());
    ASSERT_EQ(cams.count(3), 1u);
    EXPECT_EQ(cams.at(3).height, 3);
    EXPECT_EQ(cams.at(3).params.back(), 1.5);
  }
}

TEST(ColmapTextWhitespace, FuzzReproducerAndShortLinesGivePlenoErrors) {
  test::TempDir dir("colmap_short");
  const fs::path p = dir.path / "images.txt";
  // The fuzz finding's line: a vertical tab after the ninth field, nothing after it.
  write_text(p, "1 1 0 0 0 0 0 0 1\v\n\n");
  expect_error([&] { read_colmap_images_text(p.string()); },
               {"images.txt", "line 1", "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME", "got 9 fields"});
  write_text(p, "\v\f\r\n1 1 0 0 0 0 0\f0 1 x.png\v\f\n");
  const std::vector<ColmapImage> im = read_colmap_images_text(p.string());  // a whitespace-only line is blank
  ASSERT_EQ(im.size(), 1u);
  EXPECT_EQ(im[0].name, "x.png");
  write_text(p, "1 1 0 0 0 0 0 0 x1 a.png\n\n");
  expect_error([&] { read_colmap_images_text(p.string()); }, {"images.txt", "line 1", "camera id", "x1"});
  write_text(p, "# Number of images: 2\n1 1 0 0 0 0 0 0 1 a.png\n\n");
  expect_error([&] { read_colmap_images_text(p.string()); }, {"images.txt", "declares 2 images but lists 1"});
}

TEST(ColmapBinary, TruncatedRecordsGivePlenoErrors) {
  test::TempDir dir("colmap_bin");
  std::vector<uint8_t> b;
  auto put = [&](const void* p, size_t n) { b.insert(b.end(), static_cast<const uint8_t*>(p), static_cast<const uint8_t*>(p) + n); };
  const uint64_t one = 1;
  const uint32_t id = 4;
  const double q[7] = {1, 0, 0, 0, 0, 0, 0};
  put(&one, 8);
  put(&id, 4);
  put(q, sizeof q);
  put(&id, 4);
  put("abcdefghi", 9);  // a name without its NUL, at the very end of the file
  const fs::path p = dir.path / "images.bin";
  write_bytes(p, b);
  expect_error([&] { read_colmap_images_binary(p.string()); }, {"images.bin", "image 4 name", "NUL-terminated"});
  b.resize(b.size() - 9);  // the file ends right where the name would start
  write_bytes(p, b);
  expect_error([&] { read_colmap_images_binary(p.string()); }, {"images.bin", "image count", "declares 1 records"});
}

// ---- EXR header pre-check ----

class ExrHeaderCheck : public ::testing::Test {
 protected:
  test::TempDir m_dir{"exr_header"};
  std::string path(const std::string& name) const { return (m_dir.path / name).string(); }

  // A valid 4x3 RGB scanline file with extra attributes of the variable-size types.
  std::vector<uint8_t> valid_bytes() {
    write_image(path("valid.exr"), ImageF(4, 3, 3, 0.5f));
    return read_file_bytes(path("valid.exr"));
  }
  // Offset of the 4-byte size of the attribute called name.
  static size_t size_offset(const std::vector<uint8_t>& b, const std::string& name, const std::string& type) {
    std::string key = name;
    key += '\0';
    key += type;
    key += '\0';
    const auto it = std::search(b.begin(), b.end(), key.begin(), key.end());
    EXPECT_NE(it, b.end()) << name;
    return size_t(it - b.begin()) + key.size();
  }
  static void put_i32(std::vector<uint8_t>& b, size_t at, int32_t v) {
    for (int i = 0; i < 4; ++i) b[at + size_t(i)] = uint8_t(uint32_t(v) >> (8 * i));
  }
  // Every reader refuses the file with pieces in its message.
  void expect_refused(const std::string& name, const std::vector<uint8_t>& b, std::vector<std::string> pieces) {
    write_bytes(path(name), b);
    pieces.insert(pieces.begin(), name);
    expect_error([&] { probe_image(path(name)); }, pieces);
    expect_error([&] { read_image(path(name)); }, pieces);
    expect_error([&] { read_exr(path(name)); }, pieces);
  }
};

TEST_F(ExrHeaderCheck, AttributeLargerThanTheFileIsRefusedBeforeOpenExr) {
  // The fuzz finding, rebuilt: an opaque attribute declaring ~1.9 GB in a tiny file.
  std::vector<uint8_t> b = valid_bytes();
  const size_t at = size_offset(b, "channels", "chlist") - std::strlen("channels") - std::strlen("chlist") - 2;
  const std::string attr("junk\0blob\0", 10);
  std::vector<uint8_t> extra(attr.begin(), attr.end());
  extra.resize(extra.size() + 4 + 8, 0);
  put_i32(extra, attr.size(), 1936286720);
  b.insert(b.begin() + std::ptrdiff_t(at), extra.begin(), extra.end());
  expect_refused("huge.exr", b, {"header attribute \"junk\"", "declares 1936286720 bytes", "left in the file"});
  // A negative size likewise.
  put_i32(b, at + attr.size(), -5);
  expect_refused("negative.exr", b, {"header attribute \"junk\"", "declares -5 bytes"});
}

TEST_F(ExrHeaderCheck, FixedSizeTypesMustDeclareTheirSize) {
  std::vector<uint8_t> b = valid_bytes();
  put_i32(b, size_offset(b, "dataWindow", "box2i"), 20);
  expect_refused("box.exr", b, {"header attribute \"dataWindow\"", "box2i declares 20 bytes; expected 16"});
}

TEST_F(ExrHeaderCheck, ChannelListMustFillItsDeclaredSize) {
  std::vector<uint8_t> b = valid_bytes();
  const size_t at = size_offset(b, "channels", "chlist");
  const int32_t size = int32_t(b[at]) | int32_t(b[at + 1]) << 8;
  put_i32(b, at, size - 1);
  expect_refused("chlist.exr", b, {"header attribute \"channels\"", "channel"});
}

TEST_F(ExrHeaderCheck, DataWindowOverTheLimitsAndMissingOffsetTable) {
  std::vector<uint8_t> b = valid_bytes();
  const size_t at = size_offset(b, "dataWindow", "box2i") + 4;
  put_i32(b, at + 12, 1 << 20);  // ymax
  expect_refused("tall.exr", b, {"size", "exceeds the limit"});
  ImageLimits small;
  small.max_dimension = 2;
  const std::vector<uint8_t> ok = valid_bytes();
  write_bytes(path("ok.exr"), ok);
  expect_error([&] { read_exr(path("ok.exr"), small); }, {"ok.exr", "size", "exceeds the limit"});
  // Cut right after the header: 40 ZIP-compressed scan lines (16 per chunk) need 24 bytes of
  // offsets.
  write_image(path("forty.exr"), ImageF(4, 40, 3, 0.5f));
  const std::vector<uint8_t> forty = read_file_bytes(path("forty.exr"));
  const size_t header_end = size_offset(forty, "screenWindowWidth", "float") + 8 + 1;
  ASSERT_EQ(forty[header_end - 1], 0);
  expect_refused("cut.exr", std::vector<uint8_t>(forty.begin(), forty.begin() + std::ptrdiff_t(header_end) + 10),
                 {"offset table", "truncated", "3 chunks need 24 bytes"});
}

TEST_F(ExrHeaderCheck, StringVectorAndPreviewInnerSizesChecked) {
  // Written by OpenEXR itself with attributes of every variable-size type: accepted.
  Imf::Header header(4, 3);
  header.channels().insert("Y", Imf::Channel(Imf::FLOAT));
  header.insert("note", Imf::StringAttribute("hello"));
  header.insert("list", Imf::StringVectorAttribute(Imf::StringVector{"ab", "", "cde"}));
  header.insert("m", Imf::M44fAttribute(Imath::M44f()));
  header.insert("v", Imf::V3fAttribute(Imath::V3f(1, 2, 3)));
  Imf::PreviewImage preview(2, 2);
  header.setPreviewImage(preview);
  std::vector<float> plane(12, 0.25f);
  {
    Imf::OutputFile out(path("attrs.exr").c_str(), header);
    Imf::FrameBuffer fb;
    fb.insert("Y", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(plane.data()), sizeof(float), sizeof(float) * 4));
    out.setFrameBuffer(fb);
    out.writePixels(3);
  }
  EXPECT_EQ(read_exr(path("attrs.exr")).planes[0], plane);
  const std::vector<uint8_t> good = read_file_bytes(path("attrs.exr"));

  std::vector<uint8_t> b = good;
  put_i32(b, size_offset(b, "list", "stringvector") + 4, 0x70000000);  // the first string's length
  expect_refused("list.exr", b, {"header attribute \"list\"", "string of 1879048192 bytes"});

  b = good;
  put_i32(b, size_offset(b, "preview", "preview") + 4, 30000);  // preview width
  expect_refused("preview.exr", b, {"header attribute \"preview\"", "preview of 30000x2 pixels"});
}

TEST_F(ExrHeaderCheck, TiledFilesWithMipmapsAccepted) {
  Imf::Header header(9, 5);
  header.channels().insert("Z", Imf::Channel(Imf::FLOAT));
  header.setTileDescription(Imf::TileDescription(4, 4, Imf::MIPMAP_LEVELS));
  std::vector<float> plane(45, 2.0f);
  {
    Imf::TiledOutputFile out(path("tiled.exr").c_str(), header);
    for (int level = 0; level < out.numLevels(); ++level) {
      Imf::FrameBuffer fb;
      fb.insert("Z", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(plane.data()), sizeof(float), sizeof(float) * 9));
      out.setFrameBuffer(fb);
      out.writeTiles(0, out.numXTiles(level) - 1, 0, out.numYTiles(level) - 1, level);
    }
  }
  const ExrImage exr = read_exr(path("tiled.exr"));
  EXPECT_EQ(exr.width, 9);
  EXPECT_EQ(exr.planes[0], plane);

  std::vector<uint8_t> b = read_file_bytes(path("tiled.exr"));
  const size_t at = size_offset(b, "tiles", "tiledesc") + 4;
  put_i32(b, at, 0);  // tile width 0
  expect_refused("tile0.exr", b, {"tiles", "tile size 0x4"});
}

// ---- JPEG scans using an undefined Huffman table (stb 2.27 decodes with uninitialised tables) ----

TEST(JpegHuffmanTables, ScanUsingAnUndefinedTableIsRefused) {
  test::TempDir dir("jpeg_tables");
  ImageU8 img(8, 8, 3);
  for (size_t i = 0; i < img.data.size(); ++i) img.data[i] = uint8_t(i * 37);
  const std::string good = (dir.path / "good.jpg").string();
  write_jpeg(good, img, 90);
  ASSERT_EQ(read_image_u8(good).width, 8);
  std::vector<uint8_t> b = read_file_bytes(good);
  // The first component's table selectors in the start-of-scan segment (FF DA, length, count, id).
  size_t sos = 0;
  for (size_t i = 2; i + 1 < b.size(); ++i)
    if (b[i] == 0xFF && b[i + 1] == 0xDA) {
      sos = i;
      break;
    }
  ASSERT_GT(sos, 0u);
  b[sos + 6] = 0x02;  // DC table 0, AC table 2: no DHT segment defines AC table 2
  const fs::path bad = dir.path / "bad.jpg";
  write_bytes(bad, b);
  expect_error([&] { read_image_u8(bad.string()); }, {"bad.jpg", "bad SOS", "Huffman table no DHT segment defines"});
  expect_error([&] { read_image(bad.string()); }, {"bad.jpg", "bad SOS"});
}

}  // namespace
}  // namespace pleno
