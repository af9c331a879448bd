#pragma once
// The bad-input corpus: datasets (Blender, instant-ngp, nerfstudio, COLMAP text and binary) and
// snapshots that are broken in one way each, generated into a test's own folder (nothing from
// ../shared). Every entry says which fragments the error must contain: the file, the entry and
// what was expected. Used by tests/core/nerf/test_bad_input.cpp (through the library) and
// tests/app/test_bad_input_cli.cpp (through `pleno train` / `pleno eval`).
//
// Each entry starts from a fixture that loads (tests check the fixtures too), so it fails for the
// reason it names and not because of a mistake in the fixture.
#include <ImfChannelList.h>
#include <ImfDeepFrameBuffer.h>
#include <ImfDeepScanLineOutputFile.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfMultiPartOutputFile.h>
#include <ImfOutputPart.h>
#include <ImfPartType.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <nlohmann/json.hpp>
#include <ostream>
#include <string>
#include <vector>

#include "core/util/crc32.h"
#include "core/nerf/field.h"
#include "core/image/image_io.h"
#include "core/nerf/snapshot.h"

namespace pleno::test {

namespace fs = std::filesystem;
using json = nlohmann::json;

// ---- file writers ----

inline void write_text_file(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
}

inline void write_bytes_file(const fs::path& p, const std::vector<uint8_t>& b) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

inline std::vector<uint8_t> read_bytes_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}

inline std::string read_file_text_for_test(const fs::path& p) {
  const std::vector<uint8_t> b = read_bytes_file(p);
  return std::string(b.begin(), b.end());
}

// Keeps the first `keep` bytes of a file (keep < 0: drops -keep bytes from the end).
inline void truncate_file(const fs::path& p, int64_t keep) {
  std::vector<uint8_t> b = read_bytes_file(p);
  const int64_t n = keep >= 0 ? std::min<int64_t>(keep, int64_t(b.size())) : std::max<int64_t>(0, int64_t(b.size()) + keep);
  b.resize(size_t(n));
  write_bytes_file(p, b);
}

// An image whose pixels tell images apart; channels 3 or 4.
inline void write_test_image(const fs::path& p, int w, int h, int seed, int channels = 3) {
  ImageU8 img(w, h, channels);
  for (size_t i = 0; i < img.data.size(); ++i) img.data[i] = uint8_t((i * 13 + size_t(seed) * 41) & 0xff);
  if (channels == 4)
    for (size_t i = 3; i < img.data.size(); i += 4) img.data[i] = 255;
  fs::create_directories(p.parent_path());
  if (p.extension() == ".jpg")
    write_jpeg(p.string(), img);
  else
    write_png(p.string(), img);
}

inline void put_be32(std::vector<uint8_t>& b, uint32_t v) {
  for (int s = 24; s >= 0; s -= 8) b.push_back(uint8_t(v >> s));
}

inline void put_png_chunk(std::vector<uint8_t>& b, const char* type, const std::vector<uint8_t>& data) {
  put_be32(b, uint32_t(data.size()));
  const size_t start = b.size();
  b.insert(b.end(), type, type + 4);
  b.insert(b.end(), data.begin(), data.end());
  put_be32(b, crc32(b.data() + start, b.size() - start));
}

// A well-formed PNG header claiming w x h 8-bit RGBA pixels, with a token IDAT: what a crafted
// "decompression bomb" looks like to a header check.
inline void write_png_header_only(const fs::path& p, uint32_t w, uint32_t h) {
  std::vector<uint8_t> b = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  std::vector<uint8_t> ihdr;
  put_be32(ihdr, w);
  put_be32(ihdr, h);
  ihdr.insert(ihdr.end(), {8, 6, 0, 0, 0});
  put_png_chunk(b, "IHDR", ihdr);
  put_png_chunk(b, "IDAT", {0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01});
  put_png_chunk(b, "IEND", {});
  write_bytes_file(p, b);
}

inline void write_colour_exr(const fs::path& p, int w, int h, float value = 0.5f,
                             const std::vector<std::string>& names = {"R", "G", "B"}) {
  ExrImage exr;
  exr.width = w;
  exr.height = h;
  exr.names = names;
  exr.planes.assign(names.size(), std::vector<float>(size_t(w) * size_t(h), value));
  fs::create_directories(p.parent_path());
  write_exr(p.string(), exr);
}

// Two scanline parts, each RGB.
inline void write_multipart_exr(const fs::path& p, int w, int h) {
  fs::create_directories(p.parent_path());
  std::vector<Imf::Header> headers(2, Imf::Header(w, h));
  std::vector<float> plane(size_t(w) * size_t(h), 0.25f);
  for (int i = 0; i < 2; ++i) {
    headers[i].setName("part" + std::to_string(i));
    headers[i].setType(Imf::SCANLINEIMAGE);
    for (const char* c : {"R", "G", "B"}) headers[i].channels().insert(c, Imf::Channel(Imf::FLOAT));
  }
  Imf::MultiPartOutputFile file(p.c_str(), headers.data(), 2);
  for (int i = 0; i < 2; ++i) {
    Imf::OutputPart part(file, i);
    Imf::FrameBuffer fb;
    for (const char* c : {"R", "G", "B"})
      fb.insert(c, Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(plane.data()), sizeof(float), sizeof(float) * size_t(w)));
    part.setFrameBuffer(fb);
    part.writePixels(h);
  }
}

// A deep scanline image, one RGB sample per pixel.
inline void write_deep_exr(const fs::path& p, int w, int h) {
  fs::create_directories(p.parent_path());
  Imf::Header header(w, h);
  header.setType(Imf::DEEPSCANLINE);
  header.compression() = Imf::NO_COMPRESSION;
  for (const char* c : {"R", "G", "B"}) header.channels().insert(c, Imf::Channel(Imf::FLOAT));
  Imf::DeepScanLineOutputFile file(p.c_str(), header);
  const size_t n = size_t(w) * size_t(h);
  std::vector<unsigned int> counts(n, 1);
  std::vector<float> values(n, 0.5f);
  std::vector<float*> pointers(n);
  for (size_t i = 0; i < n; ++i) pointers[i] = &values[i];
  Imf::DeepFrameBuffer fb;
  fb.insertSampleCountSlice(Imf::Slice(Imf::UINT, reinterpret_cast<char*>(counts.data()), sizeof(unsigned int),
                                       sizeof(unsigned int) * size_t(w)));
  for (const char* c : {"R", "G", "B"})
    fb.insert(c, Imf::DeepSlice(Imf::FLOAT, reinterpret_cast<char*>(pointers.data()), sizeof(float*),
                                sizeof(float*) * size_t(w), sizeof(float)));
  file.setFrameBuffer(fb);
  file.writePixels(h);
}

// ---- poses ----

// OpenGL camera-to-world looking from eye at the origin, z up.
inline json look_at_matrix(double x, double y, double z) {
  const double e[3] = {x, y, z};
  double n = std::sqrt(x * x + y * y + z * z);
  const double back[3] = {x / n, y / n, z / n};
  double right[3] = {-back[1], back[0], 0};  // (0, 0, 1) x back
  n = std::hypot(right[0], right[1]);
  right[0] /= n;
  right[1] /= n;
  const double up[3] = {back[1] * right[2] - back[2] * right[1], back[2] * right[0] - back[0] * right[2],
                        back[0] * right[1] - back[1] * right[0]};
  json m = json::array();
  for (int r = 0; r < 3; ++r) m.push_back({right[r], up[r], back[r], e[r]});
  m.push_back({0.0, 0.0, 0.0, 1.0});
  return m;
}

inline json ring_matrix(int i, int n) {
  const double phi = 2 * M_PI * i / n;
  return look_at_matrix(4 * std::cos(phi), 4 * std::sin(phi), 1.5 + 0.3 * i);
}

// ---- transforms.json fixtures ----

struct JsonFixture {
  fs::path dir;   // the dataset folder (the spec)
  fs::path file;  // the JSON written by write()
  json doc;
  void write() const { write_text_file(file, doc.dump(2)); }
  std::string spec() const { return dir.string(); }
};

// Blender: DIR/transforms_train.json with frames ./train/a (extension omitted, as the NeRF data)
// and train/b.png, 8x8 RGBA, camera_angle_x.
inline JsonFixture blender_fixture(const fs::path& dir) {
  JsonFixture f{dir, dir / "transforms_train.json", {}};
  write_test_image(dir / "train/a.png", 8, 8, 1, 4);
  write_test_image(dir / "train/b.png", 8, 8, 2, 4);
  f.doc = {{"camera_angle_x", 0.7},
           {"frames",
            {{{"file_path", "./train/a"}, {"transform_matrix", ring_matrix(0, 2)}},
             {{"file_path", "train/b.png"}, {"transform_matrix", ring_matrix(1, 2)}}}}};
  f.write();
  return f;
}

// instant-ngp: DIR/transforms.json, four 16x12 frames images/0..3.png, fl_x etc. at the top level.
inline JsonFixture ngp_fixture(const fs::path& dir, int frames = 4) {
  JsonFixture f{dir, dir / "transforms.json", {}};
  f.doc = {{"fl_x", 20.0}, {"fl_y", 20.0}, {"cx", 8.0}, {"cy", 6.0}, {"w", 16}, {"h", 12}, {"aabb_scale", 2}};
  for (int i = 0; i < frames; ++i) {
    const std::string name = "images/" + std::to_string(i) + ".png";
    write_test_image(dir / name, 16, 12, i);
    f.doc["frames"].push_back({{"file_path", name}, {"transform_matrix", ring_matrix(i, frames)}});
  }
  f.write();
  return f;
}

// nerfstudio: as instant-ngp plus camera_model (so the flavour is nerfstudio).
inline JsonFixture nerfstudio_fixture(const fs::path& dir) {
  JsonFixture f = ngp_fixture(dir);
  f.doc["camera_model"] = "OPENCV";
  f.doc["k1"] = 0.01;
  f.doc.erase("aabb_scale");
  f.write();
  return f;
}

// ---- COLMAP fixture ----

struct ColmapCam {
  uint32_t id;
  int32_t model;  // COLMAP's id: 0 SIMPLE_PINHOLE, 1 PINHOLE, 2 SIMPLE_RADIAL, 6 FULL_OPENCV
  std::string model_name;
  uint64_t width, height;
  std::vector<double> params;
};

struct ColmapImg {
  uint32_t id;
  double q[4];
  double t[3];
  uint32_t camera_id;
  std::string name;
};

// DIR/sparse/0/{cameras,images}.{bin or txt} + DIR/images/{a,b,c}.png (16x12). Camera 1 PINHOLE,
// camera 2 SIMPLE_RADIAL, both 16x12; a, b use camera 1, c camera 2.
struct ColmapFixture {
  fs::path dir;
  bool binary = true;
  std::vector<ColmapCam> cameras;
  std::vector<ColmapImg> images;

  fs::path model_dir() const { return dir / "sparse/0"; }
  fs::path cameras_file() const { return model_dir() / (binary ? "cameras.bin" : "cameras.txt"); }
  fs::path images_file() const { return model_dir() / (binary ? "images.bin" : "images.txt"); }
  std::string spec() const { return dir.string(); }

  template <class T>
  static void put(std::vector<uint8_t>& b, T v) {
    const size_t n = b.size();
    b.resize(n + sizeof(T));
    std::memcpy(b.data() + n, &v, sizeof(T));
  }

  void write() const {
    fs::remove(model_dir() / "cameras.bin");
    fs::remove(model_dir() / "images.bin");
    fs::remove(model_dir() / "cameras.txt");
    fs::remove(model_dir() / "images.txt");
    if (binary) {
      std::vector<uint8_t> c;
      put<uint64_t>(c, cameras.size());
      for (const ColmapCam& cam : cameras) {
        put<uint32_t>(c, cam.id);
        put<int32_t>(c, cam.model);
        put<uint64_t>(c, cam.width);
        put<uint64_t>(c, cam.height);
        for (double p : cam.params) put<double>(c, p);
      }
      write_bytes_file(cameras_file(), c);
      std::vector<uint8_t> m;
      put<uint64_t>(m, images.size());
      for (const ColmapImg& im : images) {
        put<uint32_t>(m, im.id);
        for (double v : im.q) put<double>(m, v);
        for (double v : im.t) put<double>(m, v);
        put<uint32_t>(m, im.camera_id);
        m.insert(m.end(), im.name.begin(), im.name.end());
        m.push_back(0);
        put<uint64_t>(m, 1);  // one 2D point: x, y, point3D id
        put<double>(m, 1.5);
        put<double>(m, 2.5);
        put<int64_t>(m, -1);
      }
      write_bytes_file(images_file(), m);
    } else {
      std::string c = "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
      c += "# Number of cameras: " + std::to_string(cameras.size()) + "\n";
      for (const ColmapCam& cam : cameras) {
        c += std::to_string(cam.id) + " " + cam.model_name + " " + std::to_string(cam.width) + " " +
             std::to_string(cam.height);
        for (double p : cam.params) c += " " + std::to_string(p);
        c += "\n";
      }
      write_text_file(cameras_file(), c);
      std::string m =
          "# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, "
          "NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
      m += "# Number of images: " + std::to_string(images.size()) + ", mean observations per image: 1\n";
      for (const ColmapImg& im : images) {
        m += std::to_string(im.id);
        for (double v : im.q) m += " " + std::to_string(v);
        for (double v : im.t) m += " " + std::to_string(v);
        m += " " + std::to_string(im.camera_id) + " " + im.name + "\n1.5 2.5 -1\n";
      }
      write_text_file(images_file(), m);
    }
  }
};

inline ColmapFixture colmap_fixture(const fs::path& dir, bool binary) {
  ColmapFixture f{dir, binary, {}, {}};
  f.cameras = {{1, 1, "PINHOLE", 16, 12, {20, 20, 8, 6}}, {2, 2, "SIMPLE_RADIAL", 16, 12, {18, 8, 6, 0.01}}};
  const double s = std::sqrt(0.5);
  f.images = {{1, {1, 0, 0, 0}, {0, 0, 4}, 1, "a.png"},
              {2, {s, 0, s, 0}, {0, 0, 4}, 1, "b.png"},
              {3, {s, s, 0, 0}, {0, 0, 4}, 2, "c.png"}};
  for (int i = 0; i < 3; ++i) write_test_image(dir / "images" / f.images[size_t(i)].name, 16, 12, i);
  f.write();
  return f;
}

// ---- snapshot fixture ----

// A small field (two hash levels of 2^6 entries), so a consistent snapshot is a few tens of KB.
inline json tiny_field_config() {
  return {{"type", "ngp"},
          {"grid",
           {{"type", "hash_grid"}, {"n_levels", 2}, {"log2_hashmap_size", 6}, {"base_resolution", 4},
            {"finest_resolution", 8}}},
          {"density_mlp", {{"n_neurons", 16}, {"n_hidden_layers", 1}, {"n_output_dims", 16}}},
          {"colour_mlp", {{"n_neurons", 16}, {"n_hidden_layers", 1}}}};
}

// A consistent snapshot of the tiny field: loads and restores a model.
inline Snapshot tiny_snapshot() {
  Snapshot s;
  const auto field = make_field(tiny_field_config());
  s.config = {{"field", field->config()}, {"aabb", {-1.5, -1.5, -1.5, 1.5, 1.5, 1.5}}, {"step", 7}};
  s.params.resize(field->n_params());
  for (size_t i = 0; i < s.params.size(); ++i) s.params[i] = 0.01f * float(int(i % 97) - 48);
  s.occupancy_resolution = 8;
  s.occupancy_updates = 1;
  s.occupancy.assign(512, 0.5f);
  return s;
}

// The bytes of a snapshot with its CRC recomputed (so an edit reaches the checks after the CRC).
inline void fix_snapshot_crc(std::vector<uint8_t>& b) {
  const uint32_t c = crc32(b.data(), b.size() - 4);
  std::memcpy(b.data() + b.size() - 4, &c, 4);
}

// ---- the corpus ----

struct BadInput {
  enum class Kind { kDataset, kSnapshot };
  std::string name;  // [A-Za-z0-9_], unique
  Kind kind;
  // Writes the input into dir (an empty folder); returns the dataset spec or the snapshot path.
  std::function<std::string(const fs::path& dir)> make;
  std::vector<std::string> expect;  // fragments of the error: the file, the entry, what was expected
};

inline void PrintTo(const BadInput& b, std::ostream* os) { *os << b.name; }

inline std::vector<BadInput> bad_input_corpus() {
  using K = BadInput::Kind;
  std::vector<BadInput> c;
  // Shorthands: an edit of a fixture's JSON, then written.
  auto blender = [&](const std::string& name, std::function<void(JsonFixture&)> edit, std::vector<std::string> expect) {
    c.push_back({"blender_" + name, K::kDataset,
                 [edit](const fs::path& d) {
                   JsonFixture f = blender_fixture(d);
                   edit(f);
                   f.write();
                   return f.spec();
                 },
                 std::move(expect)});
  };
  auto ngp = [&](const std::string& name, std::function<void(JsonFixture&)> edit, std::vector<std::string> expect) {
    c.push_back({"ngp_" + name, K::kDataset,
                 [edit](const fs::path& d) {
                   JsonFixture f = ngp_fixture(d);
                   edit(f);
                   f.write();
                   return f.spec();
                 },
                 std::move(expect)});
  };
  auto nerfstudio = [&](const std::string& name, std::function<void(JsonFixture&)> edit,
                        std::vector<std::string> expect) {
    c.push_back({"nerfstudio_" + name, K::kDataset,
                 [edit](const fs::path& d) {
                   JsonFixture f = nerfstudio_fixture(d);
                   edit(f);
                   f.write();
                   return f.spec();
                 },
                 std::move(expect)});
  };
  // COLMAP: edit the model (written afterwards) or the files (after writing).
  auto colmap = [&](const std::string& name, bool binary, std::function<void(ColmapFixture&)> edit,
                    std::function<void(ColmapFixture&)> after, std::vector<std::string> expect) {
    c.push_back({std::string("colmap_") + (binary ? "bin_" : "txt_") + name, K::kDataset,
                 [binary, edit, after](const fs::path& d) {
                   ColmapFixture f = colmap_fixture(d, binary);
                   if (edit) edit(f);
                   f.write();
                   if (after) after(f);
                   return f.spec();
                 },
                 std::move(expect)});
  };
  // Snapshots: an edit of the serialised bytes (fix_crc: recompute the CRC afterwards).
  auto snapshot = [&](const std::string& name, std::function<void(std::vector<uint8_t>&)> edit, bool fix_crc,
                      std::vector<std::string> expect) {
    c.push_back({"snapshot_" + name, K::kSnapshot,
                 [edit, fix_crc](const fs::path& d) {
                   std::vector<uint8_t> b = serialize_snapshot(tiny_snapshot());
                   edit(b);
                   if (fix_crc) fix_snapshot_crc(b);
                   write_bytes_file(d / "snap.pleno", b);
                   return (d / "snap.pleno").string();
                 },
                 std::move(expect)});
  };
  auto snapshot_of = [&](const std::string& name, std::function<void(Snapshot&)> edit, std::vector<std::string> expect) {
    c.push_back({"snapshot_" + name, K::kSnapshot,
                 [edit](const fs::path& d) {
                   Snapshot s = tiny_snapshot();
                   edit(s);
                   write_bytes_file(d / "snap.pleno", serialize_snapshot(s));
                   return (d / "snap.pleno").string();
                 },
                 std::move(expect)});
  };
  const std::string kTrain = "transforms_train.json", kNgp = "transforms.json";
  auto frame_matrix = [](JsonFixture& f, size_t i) -> json& { return f.doc["frames"][i]["transform_matrix"]; };

  // ---- Blender: JSON structure ----
  c.push_back({"blender_invalid_json", K::kDataset,
               [](const fs::path& d) {
                 blender_fixture(d);
                 write_text_file(d / "transforms_train.json", "{ \"frames\": [");
                 return d.string();
               },
               {kTrain, "invalid JSON"}});
  c.push_back({"blender_invalid_json_in_test_split", K::kDataset,
               [](const fs::path& d) {
                 blender_fixture(d);
                 write_text_file(d / "transforms_test.json", "{\"camera_angle_x\": 0.7, \"frames\": [}");
                 return d.string();
               },
               {"transforms_test.json", "invalid JSON"}});
  blender("top_level_not_object", [](JsonFixture& f) { f.doc = json::array(); }, {kTrain, "expected a JSON object"});
  blender("frames_missing", [](JsonFixture& f) { f.doc.erase("frames"); }, {kTrain, "frames", "missing"});
  blender("frames_empty", [](JsonFixture& f) { f.doc["frames"] = json::array(); }, {kTrain, "frames", "empty"});
  blender("frames_not_array", [](JsonFixture& f) { f.doc["frames"] = {{"a", 1}}; }, {kTrain, "frames", "expected an array"});
  blender("frame_not_object", [](JsonFixture& f) { f.doc["frames"][1] = 5; }, {kTrain, "frames[1]", "expected an object"});
  blender("frame_without_file_path", [](JsonFixture& f) { f.doc["frames"][1].erase("file_path"); },
          {kTrain, "frames[1].file_path", "missing", "expected the image path"});
  blender("frame_without_transform_matrix", [](JsonFixture& f) { f.doc["frames"][0].erase("transform_matrix"); },
          {kTrain, "frames[0].transform_matrix", "missing", "4x4"});
  blender("file_path_not_string", [](JsonFixture& f) { f.doc["frames"][0]["file_path"] = 3; },
          {kTrain, "frames[0].file_path", "expected a string path"});
  // ---- Blender: matrices ----
  blender("matrix_three_rows", [&](JsonFixture& f) { frame_matrix(f, 0).erase(3); },
          {kTrain, "frames[0].transform_matrix", "expected a 4x4 matrix"});
  blender("matrix_row_of_three", [&](JsonFixture& f) { frame_matrix(f, 0)[2].erase(3); },
          {kTrain, "frames[0].transform_matrix", "row 2", "4 numbers"});
  blender("matrix_not_array", [&](JsonFixture& f) { frame_matrix(f, 1) = "identity"; },
          {kTrain, "frames[1].transform_matrix", "4x4"});
  // JSON has no NaN or infinity: a NaN written by a careless exporter arrives as null, an
  // infinity as an out-of-range literal.
  blender("matrix_nan_as_null", [&](JsonFixture& f) { frame_matrix(f, 0)[1][2] = nullptr; },
          {kTrain, "frames[0].transform_matrix", "[1][2]", "expected numbers"});
  c.push_back({"blender_matrix_infinite_literal", K::kDataset,
               [](const fs::path& d) {
                 JsonFixture f = blender_fixture(d);
                 f.doc["frames"][0]["transform_matrix"][0][3] = 12345.0;
                 std::string text = f.doc.dump();
                 text.replace(text.find("12345.0"), 7, "1e999");
                 write_text_file(f.file, text);
                 return f.spec();
               },
               {kTrain, "invalid JSON"}});
  blender("matrix_string_entry", [&](JsonFixture& f) { frame_matrix(f, 1)[0][0] = "1"; },
          {kTrain, "frames[1].transform_matrix", "[0][0]", "expected numbers"});
  blender("matrix_last_row", [&](JsonFixture& f) { frame_matrix(f, 1)[3] = {0, 0, 1, 1}; },
          {kTrain, "frames[1].transform_matrix", "last row", "expected [0, 0, 0, 1]"});
  blender("matrix_singular",
          [&](JsonFixture& f) {
            for (int r = 0; r < 3; ++r) frame_matrix(f, 0)[r][2] = 0.0;
          },
          {kTrain, "frames[0].transform_matrix", "singular", "expected a rigid"});
  blender("matrix_reflection",
          [&](JsonFixture& f) {
            for (int r = 0; r < 3; ++r) frame_matrix(f, 0)[r][0] = -frame_matrix(f, 0)[r][0].get<double>();
          },
          {kTrain, "frames[0].transform_matrix", "reflection", "expected a rigid"});
  blender("matrix_scaled",
          [&](JsonFixture& f) {
            for (int r = 0; r < 3; ++r)
              for (int k = 0; k < 3; ++k) frame_matrix(f, 1)[r][k] = 2 * frame_matrix(f, 1)[r][k].get<double>();
          },
          {kTrain, "frames[1].transform_matrix", "not orthonormal", "expected a rigid"});
  blender("matrix_sheared", [&](JsonFixture& f) { frame_matrix(f, 1)[0][1] = frame_matrix(f, 1)[0][1].get<double>() + 0.3; },
          {kTrain, "frames[1].transform_matrix", "not orthonormal"});
  // ---- Blender: lens and sizes ----
  blender("camera_angle_missing", [](JsonFixture& f) { f.doc.erase("camera_angle_x"); },
          {kTrain, "camera_angle_x", "missing", "field of view"});
  blender("camera_angle_zero", [](JsonFixture& f) { f.doc["camera_angle_x"] = 0; }, {kTrain, "camera_angle_x", "(0, pi)"});
  blender("camera_angle_negative", [](JsonFixture& f) { f.doc["camera_angle_x"] = -0.5; },
          {kTrain, "camera_angle_x", "(0, pi)"});
  blender("camera_angle_over_pi", [](JsonFixture& f) { f.doc["camera_angle_x"] = 3.2; },
          {kTrain, "camera_angle_x", "(0, pi)"});
  blender("camera_angle_string", [](JsonFixture& f) { f.doc["camera_angle_x"] = "wide"; },
          {kTrain, "camera_angle_x", "expected a number"});
  blender("frame_camera_angle_y_zero", [](JsonFixture& f) { f.doc["frames"][1]["camera_angle_y"] = 0; },
          {kTrain, "frames[1].camera_angle_y", "(0, pi)"});
  blender("frame_fl_x_negative", [](JsonFixture& f) { f.doc["frames"][1]["fl_x"] = -10; },
          {kTrain, "frames[1].fl_x", "positive focal length"});
  blender("fl_y_zero", [](JsonFixture& f) { f.doc["fl_y"] = 0; }, {kTrain, "fl_y", "positive focal length"});
  blender("w_zero", [](JsonFixture& f) { f.doc["w"] = 0; }, {kTrain, "w", "positive whole number"});
  blender("h_fractional", [](JsonFixture& f) { f.doc["h"] = 8.5; }, {kTrain, "h", "positive whole number"});
  blender("w_differs_from_image", [](JsonFixture& f) { f.doc["w"] = 9; },
          {kTrain, "w", "says 9 pixels", "a.png is 8x8", "expected the image's size"});
  blender("frame_h_differs_from_image", [](JsonFixture& f) { f.doc["frames"][1]["h"] = 7; },
          {kTrain, "frames[1].h", "says 7 pixels", "b.png is 8x8"});
  blender("images_of_different_sizes", [](JsonFixture& f) { write_test_image(f.dir / "train/b.png", 9, 8, 2, 4); },
          {"b.png", "size", "9x8", "a.png", "one size per split"});
  // ---- Blender: paths ----
  blender("path_parent", [](JsonFixture& f) { f.doc["frames"][1]["file_path"] = "../escape.png"; },
          {kTrain, "frames[1].file_path", "leaves the dataset folder"});
  blender("path_nested_parent", [](JsonFixture& f) { f.doc["frames"][1]["file_path"] = "train/../../escape.png"; },
          {kTrain, "frames[1].file_path", "leaves the dataset folder"});
  blender("path_absolute", [](JsonFixture& f) { f.doc["frames"][1]["file_path"] = "/etc/passwd"; },
          {kTrain, "frames[1].file_path", "absolute"});
  blender("path_control_character", [](JsonFixture& f) { f.doc["frames"][1]["file_path"] = "train/b\n.png"; },
          {kTrain, "frames[1].file_path", "control character"});
  blender("path_empty", [](JsonFixture& f) { f.doc["frames"][0]["file_path"] = ""; },
          {kTrain, "frames[0].file_path", "non-empty path"});
  blender("depth_path_parent", [](JsonFixture& f) { f.doc["frames"][0]["depth_file_path"] = "../d.exr"; },
          {kTrain, "frames[0].depth_file_path", "leaves the dataset folder"});
  blender("depth_missing", [](JsonFixture& f) { f.doc["frames"][0]["depth_file_path"] = "train/a_depth.exr"; },
          {kTrain, "frames[0].depth_file_path", "not found"});
  blender("depth_without_z",
          [](JsonFixture& f) {
            write_colour_exr(f.dir / "train/a_depth.exr", 8, 8, 2.0f, {"R"});
            f.doc["frames"][0]["depth_file_path"] = "train/a_depth.exr";
          },
          {"a_depth.exr", "channels", "Z"});
  blender("depth_wrong_size",
          [](JsonFixture& f) {
            write_colour_exr(f.dir / "train/a_depth.exr", 4, 4, 2.0f, {"Z"});
            f.doc["frames"][0]["depth_file_path"] = "train/a_depth.exr";
          },
          {"a_depth.exr", "size", "4x4", "8x8"});
  blender("depth_negative",
          [](JsonFixture& f) {
            write_colour_exr(f.dir / "train/a_depth.exr", 8, 8, -1.0f, {"Z"});
            f.doc["frames"][0]["depth_file_path"] = "train/a_depth.exr";
          },
          {"a_depth.exr", "Z", "expected depths >= 0"});
  // ---- Blender: images ----
  blender("image_missing", [](JsonFixture& f) { fs::remove(f.dir / "train/a.png"); },
          {kTrain, "frames[0].file_path", "image not found", "a.png"});
  blender("image_empty", [](JsonFixture& f) { write_text_file(f.dir / "train/a.png", ""); }, {"a.png", "empty file"});
  blender("image_text", [](JsonFixture& f) { write_text_file(f.dir / "train/b.png", "not an image at all"); },
          {"b.png", "not a PNG, JPEG or EXR"});
  blender("image_truncated_png", [](JsonFixture& f) { truncate_file(f.dir / "train/b.png", 60); },
          {"b.png", "truncated"});
  blender("image_truncated_before_iend", [](JsonFixture& f) { truncate_file(f.dir / "train/b.png", -12); },
          {"b.png", "truncated", "IEND"});
  blender("image_undecodable_png",
          [](JsonFixture& f) {
            // Garbage inside the IDAT data (the chunk structure stays whole): the header is fine,
            // the pixels cannot be decoded. The encoder writes one IDAT chunk after IHDR (byte 33).
            std::vector<uint8_t> b = read_bytes_file(f.dir / "train/b.png");
            for (size_t i = 33 + 8; i + 16 < b.size(); ++i) b[i] = uint8_t(i * 77);
            write_bytes_file(f.dir / "train/b.png", b);
          },
          {"b.png", "cannot decode"});
  blender("image_header_too_large", [](JsonFixture& f) { write_png_header_only(f.dir / "train/a.png", 20000, 20000); },
          {"a.png", "size", "20000x20000", "exceeds the limit"});
  blender("image_dimension_too_large", [](JsonFixture& f) { write_png_header_only(f.dir / "train/a.png", 8, 1u << 20); },
          {"a.png", "size", "8x1048576", "exceeds the limit"});
  c.push_back({"blender_images_over_memory_budget", K::kDataset,
               [](const fs::path& d) {
                 // 18 frames of 11000^2 RGBA: each passes the per-image limit, together 8.1 GiB.
                 JsonFixture f = blender_fixture(d);
                 f.doc["frames"] = json::array();
                 for (int i = 0; i < 18; ++i) {
                   const std::string name = "train/big" + std::to_string(i) + ".png";
                   write_png_header_only(d / name, 11000, 11000);
                   f.doc["frames"].push_back({{"file_path", name}, {"transform_matrix", ring_matrix(i, 18)}});
                 }
                 f.write();
                 return f.spec();
               },
               {"images", "18 images need", "over the budget", "--downscale 2"}});
  // ---- Blender: EXR images ----
  auto exr_frame = [](JsonFixture& f) { f.doc["frames"][1]["file_path"] = "train/b.exr"; };
  blender("exr_deep",
          [&](JsonFixture& f) {
            write_deep_exr(f.dir / "train/b.exr", 8, 8);
            exr_frame(f);
          },
          {"b.exr", "deep EXR", "expected a flat image"});
  blender("exr_multipart",
          [&](JsonFixture& f) {
            write_multipart_exr(f.dir / "train/b.exr", 8, 8);
            exr_frame(f);
          },
          {"b.exr", "multi-part", "expected a single-part image"});
  blender("exr_without_colour",
          [&](JsonFixture& f) {
            write_colour_exr(f.dir / "train/b.exr", 8, 8, 1.0f, {"Z", "mask"});
            exr_frame(f);
          },
          {"b.exr", "channels", "expected R,G,B or Y", "Z, mask"});
  blender("exr_only_red_green",
          [&](JsonFixture& f) {
            write_colour_exr(f.dir / "train/b.exr", 8, 8, 1.0f, {"R", "G"});
            exr_frame(f);
          },
          {"b.exr", "channels", "expected R,G,B or Y"});
  blender("exr_non_finite",
          [&](JsonFixture& f) {
            write_colour_exr(f.dir / "train/b.exr", 8, 8, std::numeric_limits<float>::infinity());
            exr_frame(f);
          },
          {"b.exr", "non-finite", "expected finite pixels"});
  blender("exr_truncated",
          [&](JsonFixture& f) {
            write_colour_exr(f.dir / "train/b.exr", 8, 8);
            truncate_file(f.dir / "train/b.exr", -40);
            exr_frame(f);
          },
          {"b.exr", "cannot read EXR"});
  blender("exr_header_truncated",
          [&](JsonFixture& f) {
            write_colour_exr(f.dir / "train/b.exr", 8, 8);
            truncate_file(f.dir / "train/b.exr", 30);
            exr_frame(f);
          },
          {"b.exr", "EXR"});
  c.push_back({"builtin_size_zero", K::kDataset, [](const fs::path&) { return std::string("builtin:default?size=0"); },
               {"builtin:default?size=0", "size", "expected 1 to"}});
  c.push_back({"builtin_over_memory_budget", K::kDataset,
               [](const fs::path&) { return std::string("builtin:default?size=16000&views=10000"); },
               {"builtin:default", "size", "over the budget"}});
  c.push_back({"builtin_option_not_a_number", K::kDataset,
               [](const fs::path&) { return std::string("builtin:default?views=many"); },
               {"builtin:default", "views", "expected an integer"}});
  c.push_back({"dataset_does_not_exist", K::kDataset, [](const fs::path& d) { return (d / "nothing_here").string(); },
               {"nothing_here", "no such file or folder", "expected"}});
  c.push_back({"dataset_folder_unrecognised", K::kDataset,
               [](const fs::path& d) {
                 write_text_file(d / "notes.txt", "hello");
                 return d.string();
               },
               {"unrecognised dataset", "expected"}});

  // ---- instant-ngp ----
  c.push_back({"ngp_invalid_json", K::kDataset,
               [](const fs::path& d) {
                 ngp_fixture(d);
                 write_text_file(d / "transforms.json", "{\"fl_x\": 20, \"frames\": [ {\"file_path\": }");
                 return d.string();
               },
               {kNgp, "invalid JSON"}});
  ngp("frames_missing", [](JsonFixture& f) { f.doc.erase("frames"); }, {kNgp, "frames", "missing"});
  ngp("frames_empty", [](JsonFixture& f) { f.doc["frames"] = json::array(); }, {kNgp, "frames", "empty"});
  ngp("frame_without_file_path", [](JsonFixture& f) { f.doc["frames"][3].erase("file_path"); },
      {kNgp, "frames[3].file_path", "missing"});
  ngp("frame_without_transform_matrix", [](JsonFixture& f) { f.doc["frames"][3].erase("transform_matrix"); },
      {kNgp, "frames[3].transform_matrix", "missing"});
  ngp("matrix_not_4x4", [](JsonFixture& f) { f.doc["frames"][2]["transform_matrix"] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}; },
      {kNgp, "frames[2].transform_matrix", "4x4"});
  ngp("matrix_nan_as_null", [](JsonFixture& f) { f.doc["frames"][3]["transform_matrix"][0][3] = nullptr; },
      {kNgp, "frames[3].transform_matrix", "[0][3]", "expected numbers"});
  ngp("matrix_last_row", [](JsonFixture& f) { f.doc["frames"][3]["transform_matrix"][3][0] = 0.5; },
      {kNgp, "frames[3].transform_matrix", "last row"});
  ngp("matrix_reflection",
      [](JsonFixture& f) {
        json& m = f.doc["frames"][2]["transform_matrix"];
        for (int r = 0; r < 3; ++r) m[r][1] = -m[r][1].get<double>();
      },
      {kNgp, "frames[2].transform_matrix", "reflection"});
  ngp("matrix_singular",
      [](JsonFixture& f) {
        json& m = f.doc["frames"][1]["transform_matrix"];
        for (int r = 0; r < 3; ++r) m[r][0] = m[r][1];
      },
      {kNgp, "frames[1].transform_matrix", "singular"});
  ngp("focal_missing",
      [](JsonFixture& f) {
        f.doc.erase("fl_x");
        f.doc.erase("fl_y");
      },
      {kNgp, "camera_angle_x", "missing", "fl_x"});
  ngp("fl_x_negative", [](JsonFixture& f) { f.doc["fl_x"] = -20; }, {kNgp, "fl_x", "positive focal length"});
  ngp("frame_fl_x_zero", [](JsonFixture& f) { f.doc["frames"][2]["fl_x"] = 0; },
      {kNgp, "frames[2].fl_x", "positive focal length"});
  ngp("fl_y_string", [](JsonFixture& f) { f.doc["fl_y"] = "20"; }, {kNgp, "fl_y", "expected a number"});
  ngp("w_negative", [](JsonFixture& f) { f.doc["w"] = -16; }, {kNgp, "w", "positive whole number"});
  ngp("w_differs_from_images", [](JsonFixture& f) { f.doc["w"] = 17; },
      {kNgp, "w", "says 17 pixels", "16x12", "expected the image's size"});
  ngp("frame_h_differs_from_image", [](JsonFixture& f) { f.doc["frames"][1]["h"] = 13; },
      {kNgp, "frames[1].h", "says 13 pixels", "1.png is 16x12"});
  ngp("image_size_differs_from_declared", [](JsonFixture& f) { write_test_image(f.dir / "images/2.png", 20, 10, 2); },
      {kNgp, "w", "says 16 pixels", "2.png is 20x10"});
  ngp("distortion_not_number", [](JsonFixture& f) { f.doc["frames"][0]["k1"] = "big"; },
      {kNgp, "frames[0].k1", "expected a number"});
  ngp("aabb_scale_zero", [](JsonFixture& f) { f.doc["aabb_scale"] = 0; }, {kNgp, "aabb_scale", "positive"});
  ngp("scale_negative", [](JsonFixture& f) { f.doc["scale"] = -1; }, {kNgp, "scale", "positive"});
  ngp("offset_wrong_shape", [](JsonFixture& f) { f.doc["offset"] = {1, 2}; }, {kNgp, "offset", "expected a number or an array of 3"});
  ngp("aabb_inverted", [](JsonFixture& f) { f.doc["aabb"] = {{1, 1, 1}, {0, 0, 0}}; }, {kNgp, "aabb", "max > min"});
  ngp("is_fisheye_string", [](JsonFixture& f) { f.doc["is_fisheye"] = "yes"; }, {kNgp, "is_fisheye", "true or false"});
  ngp("image_missing", [](JsonFixture& f) { fs::remove(f.dir / "images/2.png"); },
      {kNgp, "frames[2].file_path", "image not found", "2.png", "1 of the 4 frames", "--skip-missing"});
  ngp("images_missing_counted",
      [](JsonFixture& f) {
        fs::remove(f.dir / "images/1.png");
        fs::remove(f.dir / "images/3.png");
      },
      {kNgp, "frames[1].file_path", "1.png", "2 of the 4 frames"});
  ngp("image_empty", [](JsonFixture& f) { write_text_file(f.dir / "images/1.png", ""); }, {"1.png", "empty file"});
  ngp("image_truncated_png", [](JsonFixture& f) { truncate_file(f.dir / "images/3.png", -30); }, {"3.png", "truncated"});
  ngp("image_truncated_jpeg",
      [](JsonFixture& f) {
        write_test_image(f.dir / "images/3.jpg", 16, 12, 3);
        truncate_file(f.dir / "images/3.jpg", -20);
        f.doc["frames"][3]["file_path"] = "images/3.jpg";
      },
      {"3.jpg", "truncated", "end-of-image"});
  ngp("image_jpeg_cut_in_header",
      [](JsonFixture& f) {
        write_test_image(f.dir / "images/3.jpg", 16, 12, 3);
        truncate_file(f.dir / "images/3.jpg", 100);
        f.doc["frames"][3]["file_path"] = "images/3.jpg";
      },
      {"3.jpg"});
  ngp("image_undecodable", [](JsonFixture& f) { write_text_file(f.dir / "images/0.png", "\x89PNG\r\n\x1a\ngarbage garbage"); },
      {"0.png", "cannot decode"});
  ngp("image_header_too_large", [](JsonFixture& f) { write_png_header_only(f.dir / "images/0.png", 30000, 30000); },
      {"0.png", "exceeds the limit"});
  ngp("exr_without_colour",
      [](JsonFixture& f) {
        write_colour_exr(f.dir / "images/0.exr", 16, 12, 1.0f, {"depth"});
        f.doc["frames"][0]["file_path"] = "images/0.exr";
      },
      {"0.exr", "channels", "expected R,G,B or Y"});
  ngp("exr_deep",
      [](JsonFixture& f) {
        write_deep_exr(f.dir / "images/0.exr", 16, 12);
        f.doc["frames"][0]["file_path"] = "images/0.exr";
      },
      {"0.exr", "deep EXR"});
  ngp("exr_multipart",
      [](JsonFixture& f) {
        write_multipart_exr(f.dir / "images/0.exr", 16, 12);
        f.doc["frames"][0]["file_path"] = "images/0.exr";
      },
      {"0.exr", "multi-part"});
  ngp("path_parent", [](JsonFixture& f) { f.doc["frames"][2]["file_path"] = "../../etc/passwd"; },
      {kNgp, "frames[2].file_path", "leaves the dataset folder"});
  ngp("path_absolute", [](JsonFixture& f) { f.doc["frames"][2]["file_path"] = "/tmp/x.png"; },
      {kNgp, "frames[2].file_path", "absolute"});
  ngp("path_nul", [](JsonFixture& f) { f.doc["frames"][2]["file_path"] = std::string("images/2.png\0.txt", 17); },
      {kNgp, "frames[2].file_path", "control character 0x00"});
  c.push_back({"ngp_json_file_spec_missing", K::kDataset, [](const fs::path& d) { return (d / "capture.json").string(); },
               {"capture.json", "no such file or folder"}});

  // ---- nerfstudio ----
  nerfstudio("camera_model_unknown", [](JsonFixture& f) { f.doc["camera_model"] = "EQUIRECTANGULAR"; },
             {kNgp, "camera_model", "EQUIRECTANGULAR", "expected PINHOLE, OPENCV or OPENCV_FISHEYE"});
  nerfstudio("camera_model_not_string", [](JsonFixture& f) { f.doc["camera_model"] = 3; },
             {kNgp, "camera_model", "expected a string"});
  nerfstudio("pinhole_with_distortion", [](JsonFixture& f) { f.doc["camera_model"] = "PINHOLE"; },
             {kNgp, "camera_model", "PINHOLE with non-zero distortion"});
  nerfstudio("fisheye_with_tangential",
             [](JsonFixture& f) {
               f.doc["camera_model"] = "OPENCV_FISHEYE";
               f.doc["p1"] = 0.01;
             },
             {kNgp, "p1", "OPENCV_FISHEYE", "expected p1 = p2 = 0"});
  nerfstudio("applied_transform_bad", [](JsonFixture& f) { f.doc["applied_transform"] = {{1, 0, 0}}; },
             {kNgp, "applied_transform", "expected"});
  nerfstudio("focal_missing",
             [](JsonFixture& f) {
               f.doc.erase("fl_x");
               f.doc.erase("fl_y");
             },
             {kNgp, "fl_x", "missing"});
  nerfstudio("frame_matrix_reflection",
             [](JsonFixture& f) {
               json& m = f.doc["frames"][0]["transform_matrix"];
               for (int r = 0; r < 3; ++r) m[r][2] = -m[r][2].get<double>();
             },
             {kNgp, "frames[0].transform_matrix", "reflection"});

  // ---- COLMAP ----
  const std::string kCamBin = "cameras.bin", kImBin = "images.bin", kCamTxt = "cameras.txt", kImTxt = "images.txt";
  colmap("cameras_truncated", true, nullptr, [](ColmapFixture& f) { truncate_file(f.cameras_file(), -5); },
         {kCamBin, "camera 2", "truncated"});
  colmap("images_truncated", true, nullptr, [](ColmapFixture& f) { truncate_file(f.images_file(), -10); },
         {kImBin, "truncated"});
  colmap("images_truncated_in_name", true, nullptr,
         [](ColmapFixture& f) {
           // Image 3's record ends with "c.png\0" + one 2D point (8 + 24 bytes): cut inside the name.
           truncate_file(f.images_file(), -(8 + 24 + 3));
         },
         {kImBin, "image 3", "truncated"});
  colmap("images_count_too_large", true, nullptr,
         [](ColmapFixture& f) {
           std::vector<uint8_t> b = read_bytes_file(f.images_file());
           const uint64_t n = uint64_t(1) << 60;
           std::memcpy(b.data(), &n, 8);
           write_bytes_file(f.images_file(), b);
         },
         {kImBin, "image count", "declares", "truncated or corrupt"});
  colmap("cameras_trailing_bytes", true, nullptr,
         [](ColmapFixture& f) {
           std::vector<uint8_t> b = read_bytes_file(f.cameras_file());
           b.insert(b.end(), {1, 2, 3});
           write_bytes_file(f.cameras_file(), b);
         },
         {kCamBin, "3 unexpected bytes"});
  colmap("cameras_truncated_lines", false, nullptr,
         [](ColmapFixture& f) {
           std::string t = read_file_text_for_test(f.cameras_file());
           t.erase(t.rfind("2 SIMPLE_RADIAL"));
           write_text_file(f.cameras_file(), t);
         },
         {kCamTxt, "header", "declares 2 cameras but lists 1", "truncated"});
  colmap("images_truncated_lines", false, nullptr,
         [](ColmapFixture& f) {
           std::string t = read_file_text_for_test(f.images_file());
           t.erase(t.find("\n3 ") + 1);
           write_text_file(f.images_file(), t);
         },
         {kImTxt, "header", "declares 3 images but lists 2"});
  colmap("images_truncated_mid_line", false, nullptr,
         [](ColmapFixture& f) {
           std::string t = read_file_text_for_test(f.images_file());
           t.erase(t.rfind(" 2 c.png") - 6);
           write_text_file(f.images_file(), t);
         },
         {kImTxt, "line", "expected IMAGE_ID", "truncated"});
  colmap("camera_params_missing", false, nullptr,
         [](ColmapFixture& f) {
           std::string t = read_file_text_for_test(f.cameras_file());
           t.erase(t.rfind(" 0.010000"));
           write_text_file(f.cameras_file(), t + "\n");
         },
         {kCamTxt, "line", "camera 2", "SIMPLE_RADIAL takes 4 parameters, got 3"});
  colmap("unknown_camera_model", false, [](ColmapFixture& f) { f.cameras[0].model_name = "WEIRD_LENS"; }, nullptr,
         {kCamTxt, "camera 1", "unknown camera model \"WEIRD_LENS\"", "expected SIMPLE_PINHOLE"});
  colmap("unknown_camera_model", true, [](ColmapFixture& f) { f.cameras[1].model = 99; }, nullptr,
         {kCamBin, "camera 2", "unknown camera model id 99"});
  colmap("unsupported_camera_model", true,
         [](ColmapFixture& f) {
           f.cameras[0].model = 6;  // FULL_OPENCV, 12 parameters
           f.cameras[0].params = {20, 20, 8, 6, 0, 0, 0, 0, 0, 0, 0, 0};
         },
         nullptr, {kCamBin, "camera 1", "FULL_OPENCV is not supported", "expected"});
  colmap("missing_camera_id", true, [](ColmapFixture& f) { f.images[1].camera_id = 42; }, nullptr,
         {kImBin, "image 2", "b.png", "camera id 42", "cameras.bin"});
  colmap("missing_camera_id", false, [](ColmapFixture& f) { f.images[2].camera_id = 7; }, nullptr,
         {kImTxt, "image 3", "camera id 7", "cameras.txt"});
  colmap("zero_quaternion", false, [](ColmapFixture& f) { f.images[0].q[0] = 0; }, nullptr,
         {kImTxt, "image 1", "a.png", "zero quaternion", "expected a unit rotation quaternion"});
  colmap("zero_quaternion", true, [](ColmapFixture& f) { f.images[2] = {3, {0, 0, 0, 0}, {1, 2, 3}, 2, "c.png"}; },
         nullptr, {kImBin, "image 3", "zero quaternion"});
  colmap("nan_quaternion", true, [](ColmapFixture& f) { f.images[1].q[2] = std::nan(""); }, nullptr,
         {kImBin, "image 2", "finite quaternion"});
  colmap("nan_translation", false, nullptr,
         [](ColmapFixture& f) {
           std::string t = read_file_text_for_test(f.images_file());
           t.replace(t.find(" 4.000000 1 a.png"), 9, " nan");
           write_text_file(f.images_file(), t);
         },
         {kImTxt, "image 1", "translation", "finite number"});
  colmap("image_size_differs_from_camera", true, [](ColmapFixture& f) { f.cameras[1].width = 20; }, nullptr,
         {kImBin, "image 3", "c.png is 16x12 but its camera 2 is 20x12", "expected the calibrated size"});
  colmap("camera_width_zero", true, [](ColmapFixture& f) { f.cameras[0].width = 0; }, nullptr,
         {kCamBin, "camera 1", "size 0x12", "expected 1 to"});
  colmap("camera_height_huge", false, [](ColmapFixture& f) { f.cameras[0].height = 1u << 20; }, nullptr,
         {kCamTxt, "camera 1", "expected 1 to 32768"});
  colmap("negative_focal", true, [](ColmapFixture& f) { f.cameras[0].params[1] = -20; }, nullptr,
         {kCamBin, "camera 1", "positive focal lengths"});
  colmap("image_name_parent", true, [](ColmapFixture& f) { f.images[0].name = "../a.png"; }, nullptr,
         {kImBin, "image 1", "leaves the dataset folder"});
  colmap("image_name_absolute", false, [](ColmapFixture& f) { f.images[0].name = "/etc/passwd"; }, nullptr,
         {kImTxt, "image 1", "absolute"});
  colmap("image_missing", true, nullptr, [](ColmapFixture& f) { fs::remove(f.dir / "images/b.png"); },
         {kImBin, "image 2", "b.png", "image file not found"});
  colmap("image_truncated", true, nullptr, [](ColmapFixture& f) { truncate_file(f.dir / "images/c.png", -40); },
         {"c.png", "truncated"});
  colmap("duplicate_image_id", true, [](ColmapFixture& f) { f.images[2].id = 1; }, nullptr,
         {kImBin, "image 1", "duplicate image id"});
  colmap("duplicate_camera_id", false, [](ColmapFixture& f) { f.cameras[1].id = 1; }, nullptr,
         {kCamTxt, "camera 1", "duplicate camera id"});
  colmap("no_images", false, [](ColmapFixture& f) { f.images.clear(); }, nullptr, {kImTxt, "no images"});
  colmap("no_image_folder", true, nullptr, [](ColmapFixture& f) { fs::remove_all(f.dir / "images"); },
         {"images", "no image folder", "expected the images beside the sparse model"});

  // ---- snapshots ----
  snapshot("empty", [](std::vector<uint8_t>& b) { b.clear(); }, false, {"snap.pleno", "magic", "not a Pleno snapshot"});
  snapshot("bad_magic", [](std::vector<uint8_t>& b) { b[0] = 'X'; }, false, {"snap.pleno", "magic", "PLENOSNP"});
  snapshot("truncated_in_header", [](std::vector<uint8_t>& b) { b.resize(10); }, false, {"snap.pleno", "truncated"});
  snapshot("truncated_in_params", [](std::vector<uint8_t>& b) { b.resize(b.size() / 2); }, false,
           {"snap.pleno", "truncated"});
  snapshot("truncated_checksum", [](std::vector<uint8_t>& b) { b.resize(b.size() - 2); }, false,
           {"snap.pleno", "truncated"});
  snapshot("bad_crc", [](std::vector<uint8_t>& b) { b[b.size() / 2] ^= 0x40; }, false,
           {"snap.pleno", "crc", "checksum mismatch"});
  snapshot("newer_version", [](std::vector<uint8_t>& b) { b[8] = uint8_t(kSnapshotVersion + 1); }, true,
           {"snap.pleno", "format_version", "newer Pleno", "reads up to"});
  snapshot("version_zero", [](std::vector<uint8_t>& b) { std::memset(b.data() + 8, 0, 4); }, true,
           {"snap.pleno", "format_version", "expected 1 or later"});
  snapshot("trailing_bytes", [](std::vector<uint8_t>& b) { b.insert(b.end(), 16, 0); }, false,
           {"snap.pleno", "crc", "trailing bytes"});
  snapshot("config_size_huge",
           [](std::vector<uint8_t>& b) {
             const uint64_t n = uint64_t(1) << 62;
             std::memcpy(b.data() + 12, &n, 8);
           },
           true, {"snap.pleno", "config", "truncated"});
  snapshot("config_not_json",
           [](std::vector<uint8_t>& b) {
             b[20] = '[';  // the JSON's opening brace
             b[21] = '!';
           },
           true, {"snap.pleno", "config", "not a valid JSON object"});
  snapshot_of("param_count_differs", [](Snapshot& s) { s.params.resize(s.params.size() - 3); },
              {"snap.pleno", "params", "parameters but its field configuration needs"});
  snapshot_of("param_count_of_another_field",
              [](Snapshot& s) { s.config["field"]["grid"]["log2_hashmap_size"] = 7; },
              {"snap.pleno", "params", "needs"});
  snapshot_of("field_type_unknown", [](Snapshot& s) { s.config["field"]["type"] = "warp_drive"; },
              {"snap.pleno", "config.field", "unknown field type"});
  snapshot_of("field_config_out_of_range", [](Snapshot& s) { s.config["field"]["grid"]["n_levels"] = 1000; },
              {"snap.pleno", "config.field", "n_levels"});
  snapshot_of("field_missing", [](Snapshot& s) { s.config.erase("field"); },
              {"snap.pleno", "config.field", "missing"});
  snapshot_of("aabb_missing", [](Snapshot& s) { s.config.erase("aabb"); }, {"snap.pleno", "config.aabb", "expected 6"});
  snapshot_of("aabb_inverted", [](Snapshot& s) { s.config["aabb"] = {1, 1, 1, -1, -1, -1}; },
              {"snap.pleno", "config.aabb", "max > min"});
  snapshot_of("occupancy_too_fine", [](Snapshot& s) { s.occupancy_resolution = 5000; },
              {"snap.pleno", "occupancy", "resolution above 1024"});
  c.push_back({"snapshot_missing", K::kSnapshot, [](const fs::path& d) { return (d / "snap.pleno").string(); },
               {"snap.pleno", "cannot open"}});
  c.push_back({"snapshot_is_directory", K::kSnapshot,
               [](const fs::path& d) {
                 fs::create_directories(d / "snap.pleno");
                 return (d / "snap.pleno").string();
               },
               {"snap.pleno", "is a directory"}});
  return c;
}

}  // namespace pleno::test
