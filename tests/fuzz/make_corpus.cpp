// Writes the seed corpus of every fuzz target: `fuzz_make_corpus OUT_DIR` creates
// OUT_DIR/<target>/<seed>. The committed tests/fuzz/corpus/ was made with it; inputs that once
// crashed a target were added to it by hand (named after the bug). Every seed is a small valid input, so libFuzzer starts
// from inputs that reach deep into each loader.
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/data/dataset.h"
#include "core/image/image.h"
#include "core/image/image_io.h"
#include "core/util/log.h"
#include "core/nerf/snapshot.h"
#include "core/nerf/trainer.h"

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace pleno;

namespace {

fs::path g_out;

void write(const std::string& target, const std::string& name, const void* data, size_t size) {
  const fs::path p = g_out / target / name;
  fs::create_directories(p.parent_path());
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(static_cast<const char*>(data), std::streamsize(size));
  if (!out) {
    std::fprintf(stderr, "cannot write %s\n", p.c_str());
    std::exit(1);
  }
}
void write(const std::string& target, const std::string& name, const std::string& text) {
  write(target, name, text.data(), text.size());
}
void write(const std::string& target, const std::string& name, const std::vector<uint8_t>& bytes) {
  write(target, name, bytes.data(), bytes.size());
}

// ---- transforms.json ----

// Camera-to-world: rotation by angle about +y, camera at radius 4 looking at the origin
// (OpenGL: the camera looks down its -z axis).
json c2w_about_y(double angle, double height = 0.0) {
  const double c = std::cos(angle), s = std::sin(angle);
  return json::array({json::array({c, 0.0, s, 4.0 * s}), json::array({0.0, 1.0, 0.0, height}),
                      json::array({-s, 0.0, c, 4.0 * c}), json::array({0.0, 0.0, 0.0, 1.0})});
}

json frame(const std::string& path, double angle) { return {{"file_path", path}, {"transform_matrix", c2w_about_y(angle)}}; }

void transforms_seeds() {
  // instant-ngp: explicit intrinsics, a per-frame size (r_5 is 6x3), a frame whose image is
  // missing (skipped), scale / offset / aabb_scale.
  json ngp = {{"fl_x", 4.0}, {"fl_y", 4.2}, {"cx", 2.0}, {"cy", 2.0}, {"w", 4}, {"h", 4},
              {"aabb_scale", 2}, {"scale", 0.5}, {"offset", {0.5, 0.5, 0.5}}};
  ngp["frames"] = {frame("r_0.png", 0.0), frame("r_1.png", 0.5), frame("r_2.jpg", 1.0), frame("r_3.exr", 1.5),
                   frame("r_4", 2.0), frame("r_9.png", 2.2)};
  json f5 = frame("./r_5.png", 2.5);
  f5["w"] = 6;
  f5["h"] = 3;
  f5["cx"] = 3.0;
  f5["cy"] = 1.5;
  ngp["frames"].push_back(f5);
  write("transforms", "ngp.json", ngp.dump(1));

  // instant-ngp lens keys: field of view, radial-tangential distortion, a fisheye frame, aabb.
  json lens = {{"camera_angle_x", 0.9}, {"camera_angle_y", 0.8}, {"k1", 0.01}, {"k2", -0.002},
               {"p1", 0.001}, {"p2", 0.0}, {"aabb", {{-1, -1, -1}, {1, 2, 1}}}, {"aabb_scale", 4}};
  json fisheye = frame("r_1", 1.0);
  fisheye["is_fisheye"] = true;
  fisheye["k3"] = 0.001;
  fisheye["k4"] = 0.0;
  lens["frames"] = {frame("r_0", 0.0), fisheye, frame("train/r_0.png", 2.0)};
  write("transforms", "ngp_lens.json", lens.dump(1));

  // nerfstudio OPENCV with applied_transform (3x4).
  json ns = {{"camera_model", "OPENCV"}, {"fl_x", 3.5}, {"fl_y", 3.5}, {"cx", 2.0}, {"cy", 2.0}, {"w", 4}, {"h", 4},
             {"k1", 0.02}, {"k2", 0.0}, {"p1", 0.0}, {"p2", 0.001},
             {"applied_transform", {{1, 0, 0, 0}, {0, 0, 1, 0}, {0, -1, 0, 0}}}};
  ns["frames"] = {frame("r_0.png", 0.0), frame("r_2.jpg", 0.7), frame("r_4.png", 1.4), frame("r_1.png", 2.1)};
  write("transforms", "nerfstudio.json", ns.dump(1));

  // nerfstudio fisheye and pinhole, per-frame intrinsics.
  json nsf = {{"camera_model", "OPENCV_FISHEYE"}, {"fl_x", 2.0}, {"fl_y", 2.0}, {"k1", 0.1}, {"k2", 0.01},
              {"k3", 0.0}, {"k4", 0.0}};
  json g = frame("r_5.png", 1.0);
  g["fl_x"] = 3.0;
  g["fl_y"] = 3.0;
  g["w"] = 6;
  g["h"] = 3;
  nsf["frames"] = {frame("r_0.png", 0.0), g, frame("r_3.exr", 2.0)};
  write("transforms", "nerfstudio_fisheye.json", nsf.dump(1));
  json nsp = {{"camera_model", "PINHOLE"}, {"fl_x", 4.0}, {"fl_y", 4.0}, {"cx", 2.0}, {"cy", 2.0}};
  nsp["frames"] = {frame("r_0.png", 0.0), frame("r_1.png", 3.0)};
  write("transforms", "nerfstudio_pinhole.json", nsp.dump());

  // Blender / NeRF-synthetic: extension-less paths, a depth file, one size per split.
  json bl = {{"camera_angle_x", 0.6911}};
  json d = frame("./train/r_0", 0.0);
  d["depth_file_path"] = "./r_0_depth.exr";
  bl["frames"] = {d, frame("./r_0", 0.8), frame("./r_1", 1.6), frame("./r_2", 2.4)};
  write("transforms", "blender.json", bl.dump(1));
  json bk = {{"camera_angle_x", 0.7}, {"camera_angle_y", 0.7}, {"w", 4}, {"h", 4}};
  json k = frame("r_3", 1.0);
  k["fl_x"] = 4.5;
  k["cx"] = 2.1;
  k["cy"] = 1.9;
  bk["frames"] = {k, frame("r_4", 2.0)};
  write("transforms", "blender_keys.json", bk.dump(1));
}

// ---- COLMAP ----

template <class T>
void put(std::vector<uint8_t>& out, T v) {
  const auto* p = reinterpret_cast<const uint8_t*>(&v);
  out.insert(out.end(), p, p + sizeof(T));
}

struct Cam {
  uint32_t id;
  int model;
  const char* name;
  uint64_t w, h;
  std::vector<double> params;
};
struct Img {
  uint32_t id;
  double angle;  // world-to-camera rotation about +y
  uint32_t camera;
  const char* name;
  int points;
};

std::vector<uint8_t> cameras_bin(const std::vector<Cam>& cams) {
  std::vector<uint8_t> out;
  put<uint64_t>(out, cams.size());
  for (const Cam& c : cams) {
    put<uint32_t>(out, c.id);
    put<int32_t>(out, c.model);
    put<uint64_t>(out, c.w);
    put<uint64_t>(out, c.h);
    for (double p : c.params) put<double>(out, p);
  }
  return out;
}

std::string cameras_txt(const std::vector<Cam>& cams) {
  std::string s = "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
  for (const Cam& c : cams) {
    s += std::to_string(c.id) + " " + c.name + " " + std::to_string(c.w) + " " + std::to_string(c.h);
    for (double p : c.params) s += " " + json(p).dump();
    s += "\n";
  }
  return s;
}

// Cameras on a circle of radius 4 around the origin, looking at it (OpenCV axes, world-to-camera).
std::vector<double> qt(double angle) {
  return {std::cos(angle / 2), 0.0, std::sin(angle / 2), 0.0, 0.0, 0.0, 4.0};
}

std::vector<uint8_t> images_bin(const std::vector<Img>& ims) {
  std::vector<uint8_t> out;
  put<uint64_t>(out, ims.size());
  for (const Img& im : ims) {
    put<uint32_t>(out, im.id);
    for (double v : qt(im.angle)) put<double>(out, v);
    put<uint32_t>(out, im.camera);
    out.insert(out.end(), im.name, im.name + std::strlen(im.name) + 1);
    put<uint64_t>(out, uint64_t(im.points));
    for (int p = 0; p < im.points; ++p) {
      put<double>(out, 1.5 + p);
      put<double>(out, 2.5);
      put<int64_t>(out, p == 0 ? -1 : p);
    }
  }
  return out;
}

std::string images_txt(const std::vector<Img>& ims) {
  std::string s = "# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n";
  for (const Img& im : ims) {
    s += std::to_string(im.id);
    for (double v : qt(im.angle)) s += " " + json(v).dump();
    s += " " + std::to_string(im.camera) + " " + im.name + "\n";
    for (int p = 0; p < im.points; ++p) s += (p ? " " : "") + std::to_string(1.5 + p) + " 2.5 -1";
    s += "\n";
  }
  return s;
}

// The target's framing: [flags][u32 n][cameras: n bytes][images].
std::vector<uint8_t> colmap_input(uint8_t flags, const std::vector<uint8_t>& cameras, const std::vector<uint8_t>& images) {
  std::vector<uint8_t> out{flags};
  put<uint32_t>(out, uint32_t(cameras.size()));
  out.insert(out.end(), cameras.begin(), cameras.end());
  out.insert(out.end(), images.begin(), images.end());
  return out;
}
std::vector<uint8_t> bytes_of(const std::string& s) { return std::vector<uint8_t>(s.begin(), s.end()); }

void colmap_seeds() {
  // Fixture images: a.png 4x4, b.jpg 4x4, c.png 6x3.
  const std::vector<Cam> basic = {{1, 1, "PINHOLE", 4, 4, {4.0, 4.0, 2.0, 2.0}},
                                  {2, 2, "SIMPLE_RADIAL", 6, 3, {5.0, 3.0, 1.5, 0.01}}};
  const std::vector<Img> basic_ims = {{1, 0.0, 1, "a.png", 0}, {2, 0.6, 1, "b.jpg", 2}, {3, 1.2, 2, "c.png", 1}};
  const std::vector<Cam> lenses = {{1, 4, "OPENCV", 4, 4, {4.0, 4.1, 2.0, 2.0, 0.01, -0.001, 0.0005, 0.0}},
                                   {2, 5, "OPENCV_FISHEYE", 4, 4, {3.0, 3.0, 2.0, 2.0, 0.05, 0.01, 0.0, 0.0}},
                                   {3, 3, "RADIAL", 6, 3, {5.0, 3.0, 1.5, 0.01, 0.001}},
                                   {4, 0, "SIMPLE_PINHOLE", 4, 4, {4.0, 2.0, 2.0}},
                                   {7, 6, "FULL_OPENCV", 4, 4, {4, 4, 2, 2, 0, 0, 0, 0, 0, 0, 0, 0}}};
  const std::vector<Img> lens_ims = {{5, 2.0, 1, "a.png", 0}, {9, 2.5, 2, "b.jpg", 0}, {11, 3.0, 3, "c.png", 3},
                                     {12, 3.5, 4, "a.png", 0}};
  write("colmap", "bin_basic", colmap_input(0, cameras_bin(basic), images_bin(basic_ims)));
  write("colmap", "bin_lenses", colmap_input(0, cameras_bin(lenses), images_bin(lens_ims)));
  write("colmap", "txt_basic", colmap_input(3, bytes_of(cameras_txt(basic)), bytes_of(images_txt(basic_ims))));
  write("colmap", "txt_lenses", colmap_input(3, bytes_of(cameras_txt(lenses)), bytes_of(images_txt(lens_ims))));
  write("colmap", "txt_cameras_bin_images", colmap_input(1, bytes_of(cameras_txt(basic)), images_bin(basic_ims)));
  write("colmap", "bin_cameras_txt_images", colmap_input(2, cameras_bin(lenses), bytes_of(images_txt(lens_ims))));
}

// ---- images ----

template <class T>
Image<T> pattern(int w, int h, int c, int max) {
  Image<T> img(w, h, c);
  for (size_t i = 0; i < img.data.size(); ++i) img.data[i] = T((i * 97 + 13) % size_t(max + 1));
  return img;
}

std::vector<uint8_t> file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::vector<uint8_t>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

void image_seeds(const fs::path& tmp) {
  auto keep = [&](const std::string& name) {
    write(name.ends_with(".exr") ? "exr" : "image", name, file_bytes(tmp / name));
  };
  const std::string t = tmp.string() + "/";
  write_png(t + "rgb8.png", pattern<uint8_t>(5, 3, 3, 255));
  write_png(t + "rgba8.png", pattern<uint8_t>(3, 2, 4, 255));
  write_png(t + "grey8.png", pattern<uint8_t>(4, 4, 1, 255));
  write_png(t + "greya8.png", pattern<uint8_t>(2, 2, 2, 255));
  write_png(t + "rgb16.png", pattern<uint16_t>(3, 3, 3, 65535));
  write_png(t + "grey16.png", pattern<uint16_t>(2, 3, 1, 65535));
  write_jpeg(t + "rgb.jpg", pattern<uint8_t>(8, 8, 3, 255), 50);
  write_jpeg(t + "grey.jpg", pattern<uint8_t>(4, 4, 1, 255), 90);
  ImageF f(3, 2, 3);
  for (size_t i = 0; i < f.data.size(); ++i) f.data[i] = float(i) * 0.1f;
  write_image(t + "rgb32.exr", f);
  ImageF fa(2, 2, 4, 0.5f);
  write_exr(t + "rgba16.exr", make_exr(fa), /*half=*/true);
  ImageF y(2, 2, 1, 0.25f);
  std::vector<float> depth(4, 1.5f);
  write_exr(t + "y_depth.exr", make_exr(y, &depth));
  ExrImage other;  // neither RGB nor Y: read_exr reads it, read_image refuses it
  other.width = 2;
  other.height = 1;
  other.names = {"foo"};
  other.planes = {{1.0f, 2.0f}};
  write_exr(t + "other.exr", other);
  for (const char* n : {"rgb8.png", "rgba8.png", "grey8.png", "greya8.png", "rgb16.png", "grey16.png", "rgb.jpg",
                        "grey.jpg", "rgb32.exr", "rgba16.exr", "y_depth.exr", "other.exr"})
    keep(n);
}

// ---- snapshots ----

void snapshot_seeds() {
  auto ds = std::make_shared<Dataset>();
  View v;
  v.name = "train/0";
  v.intrinsics.width = v.intrinsics.height = 2;
  v.intrinsics.fx = v.intrinsics.fy = 2.0;
  v.intrinsics.cx = v.intrinsics.cy = 1.0;
  v.c2w = Pose::Identity();
  v.c2w(2, 3) = 3.0;
  v.image_u8 = ImageU8(2, 2, 3, 100);
  ds->source = "fuzz:tiny";
  ds->train.push_back(v);
  // The smallest ngp field the configs allow, so a seed is a few kilobytes.
  TrainerOptions o;
  o.occupancy_resolution = 2;
  o.target_samples = 256;
  o.max_rays = 64;
  o.field_overrides = {{"grid", {{"n_levels", 1}, {"log2_hashmap_size", 4}, {"base_resolution", 2}, {"finest_resolution", 2}}},
                       {"density_mlp", {{"n_neurons", 4}, {"n_output_dims", 2}}},
                       {"colour_mlp", {{"n_neurons", 4}, {"n_hidden_layers", 1}}},
                       {"direction_encoding", {{"degree", 1}}}};
  Trainer trainer(ds, o);
  trainer.step();
  write("snapshot", "tiny.pleno", serialize_snapshot(trainer.snapshot()));
  Snapshot bare = trainer.snapshot();  // no optimiser state, no occupancy grid
  bare.optimizer_state.clear();
  bare.occupancy_resolution = 0;
  bare.occupancy_updates = 0;
  bare.occupancy.clear();
  write("snapshot", "bare.pleno", serialize_snapshot(bare));
  TrainerOptions o2 = o;
  o2.field_overrides["view_dependent"] = false;
  o2.field_overrides["grid"]["n_levels"] = 2;
  o2.field_overrides["grid"]["n_features_per_level"] = 1;
  o2.field_overrides["grid"]["finest_resolution"] = 4;
  Trainer t2(ds, o2);
  write("snapshot", "no_view_dir.pleno", serialize_snapshot(t2.snapshot()));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUT_DIR\n", argv[0]);
    return 2;
  }
  set_log_level(LogLevel::kWarn);
  g_out = argv[1];
  const fs::path tmp = fs::temp_directory_path() / ("pleno_make_corpus_" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  transforms_seeds();
  colmap_seeds();
  image_seeds(tmp);
  snapshot_seeds();
  fs::remove_all(tmp);
  std::printf("wrote the seed corpus to %s\n", g_out.c_str());
  return 0;
}
