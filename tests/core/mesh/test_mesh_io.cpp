// PLY and glTF binary files: what is written reads back (counts, positions, normals, colours,
// cameras), tinygltf itself accepts the .glb, and bad files give errors naming the file.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <fstream>

#include "core/util/error.h"
#include "core/mesh/marching_cubes.h"
#include "core/mesh/mesh.h"
#include "tests/temp_dir.h"

// The same configuration as the implementation in core/mesh/mesh_gltf.cpp (no image codecs).
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wshadow"
#include <tiny_gltf.h>
#pragma GCC diagnostic pop

namespace {

using namespace pleno;
using pleno::test::TempDir;

Mesh test_mesh() {
  const double lo[3] = {-1, -1, -1}, hi[3] = {1, 1, 1};
  MarchingCubesOptions o;
  o.outside_value = -1.0f;
  Mesh m = marching_cubes(
      [](const float* p, int64_t n, float* v) {
        for (int64_t i = 0; i < n; ++i)
          v[i] = 0.6f - std::sqrt(p[i * 3] * p[i * 3] + p[i * 3 + 1] * p[i * 3 + 1] + p[i * 3 + 2] * p[i * 3 + 2]);
      },
      grid_for_box(lo, hi, 20), o);
  m.colours.resize(m.positions.size());
  for (size_t i = 0; i < m.colours.size(); ++i) m.colours[i] = float(i % 256) / 255.0f;
  return m;
}

void expect_same_geometry(const Mesh& a, const Mesh& b, float colour_tol) {
  ASSERT_EQ(a.vertex_count(), b.vertex_count());
  ASSERT_EQ(a.indices, b.indices);
  EXPECT_EQ(a.positions, b.positions);
  ASSERT_EQ(a.normals.size(), b.normals.size());
  for (size_t i = 0; i < a.normals.size(); ++i) ASSERT_FLOAT_EQ(a.normals[i], b.normals[i]);
  ASSERT_EQ(a.colours.size(), b.colours.size());
  for (size_t i = 0; i < a.colours.size(); ++i) ASSERT_NEAR(a.colours[i], b.colours[i], colour_tol) << i;
}

TEST(MeshIo, PlyRoundTrip) {
  TempDir dir("ply_round_trip");
  const Mesh m = test_mesh();
  ASSERT_GT(m.triangle_count(), 0);
  const std::string path = dir.str() + "/mesh.ply";
  write_ply(path, m);
  const Mesh r = read_ply(path);
  expect_same_geometry(m, r, 0.5f / 255.0f + 1e-6f);
  EXPECT_TRUE(mesh_topology(r).closed());
}

TEST(MeshIo, PlyPointCloudHasNoFaces) {
  TempDir dir("ply_points");
  Mesh m;
  m.positions = {0, 0, 0, 1, 2, 3};
  m.colours = {1, 0, 0, 0, 1, 0};
  const std::string path = dir.str() + "/points.ply";
  write_ply(path, m);
  std::ifstream in(path, std::ios::binary);
  std::string header((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(header.find("element face"), std::string::npos);
  EXPECT_NE(header.find("format binary_little_endian 1.0"), std::string::npos);
  const Mesh r = read_ply(path);
  EXPECT_EQ(r.positions, m.positions);
  EXPECT_EQ(r.colours, m.colours);
  EXPECT_TRUE(r.normals.empty());
  EXPECT_EQ(r.triangle_count(), 0);
}

TEST(MeshIo, PlyReadsAsciiQuads) {
  TempDir dir("ply_ascii");
  const std::string path = dir.str() + "/quad.ply";
  std::ofstream(path) << "ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\nproperty double y\n"
                         "property double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
                         "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                         "0 0 0 255 0 0\n1 0 0 0 255 0\n1 1 0 0 0 255\n0 1 0 255 255 255\n4 0 1 2 3\n";
  const Mesh r = read_ply(path);
  EXPECT_EQ(r.vertex_count(), 4);
  EXPECT_EQ(r.indices, (std::vector<uint32_t>{0, 1, 2, 0, 2, 3}));
  EXPECT_FLOAT_EQ(r.colours[4], 1.0f);
  EXPECT_NEAR(mesh_area(r), 1.0, 1e-12);
}

TEST(MeshIo, PlyErrorsNameTheFile) {
  TempDir dir("ply_errors");
  const std::string missing = dir.str() + "/missing.ply";
  try {
    read_ply(missing);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos) << e.what();
  }
  // Truncated body: header promises more vertices than there are bytes.
  const std::string trunc = dir.str() + "/trunc.ply";
  write_ply(trunc, test_mesh());
  std::vector<char> bytes;
  {
    std::ifstream in(trunc, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  std::ofstream(trunc, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size() / 2));
  try {
    read_ply(trunc);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
  }
  // Out-of-range index.
  Mesh bad;
  bad.positions = {0, 0, 0};
  bad.indices = {0, 0, 5};
  EXPECT_THROW(write_ply(dir.str() + "/bad.ply", bad), Error);
}

std::vector<GltfCamera> test_cameras() {
  std::vector<GltfCamera> cams;
  for (int i = 0; i < 3; ++i) {
    GltfCamera c;
    c.name = "cam_" + std::to_string(i);
    const Eigen::Matrix3d R =
        (Eigen::AngleAxisd(0.3 * i, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(1.1, Eigen::Vector3d::UnitX()))
            .toRotationMatrix();
    c.c2w.leftCols<3>() = R;
    c.c2w.col(3) = Eigen::Vector3d(1.0 + i, -2.0, 0.5 * i);
    c.yfov = 0.5 + 0.1 * i;
    c.aspect = 1.5;
    cams.push_back(c);
  }
  return cams;
}

TEST(MeshIo, GlbRoundTripWithCameras) {
  TempDir dir("glb_round_trip");
  const Mesh m = test_mesh();
  GlbOptions o;
  o.cameras = test_cameras();
  const std::string path = dir.str() + "/mesh.glb";
  write_glb(path, m, o);
  const GlbContents r = read_glb(path);
  // Colours go through linear float and back: well within one 8-bit step.
  expect_same_geometry(m, r.mesh, 1e-4f);
  EXPECT_TRUE(r.z_up);
  ASSERT_EQ(r.cameras.size(), o.cameras.size());
  for (size_t i = 0; i < o.cameras.size(); ++i) {
    EXPECT_EQ(r.cameras[i].name, o.cameras[i].name);
    EXPECT_NEAR(r.cameras[i].yfov, o.cameras[i].yfov, 1e-12);
    EXPECT_NEAR(r.cameras[i].aspect, 1.5, 1e-12);
    EXPECT_NEAR(r.cameras[i].znear, o.cameras[i].znear, 1e-12);
    EXPECT_NEAR(r.cameras[i].zfar, o.cameras[i].zfar, 1e-9);
    EXPECT_LT((r.cameras[i].c2w - o.cameras[i].c2w).cwiseAbs().maxCoeff(), 1e-9) << i;
  }
}

TEST(MeshIo, GlbIsValidForTinygltfAndYUp) {
  TempDir dir("glb_tinygltf");
  const Mesh m = test_mesh();
  GlbOptions o;
  o.cameras = test_cameras();
  const std::string path = dir.str() + "/mesh.glb";
  write_glb(path, m, o);

  tinygltf::Model model;
  tinygltf::TinyGLTF io;
  std::string err, warn;
  ASSERT_TRUE(io.LoadBinaryFromFile(&model, &err, &warn, path)) << err;
  ASSERT_EQ(model.meshes.size(), 1u);
  const tinygltf::Primitive& prim = model.meshes[0].primitives.at(0);
  EXPECT_EQ(prim.mode, TINYGLTF_MODE_TRIANGLES);
  for (const char* a : {"POSITION", "NORMAL", "COLOR_0"}) {
    ASSERT_TRUE(prim.attributes.count(a)) << a;
    EXPECT_EQ(model.accessors[size_t(prim.attributes.at(a))].count, size_t(m.vertex_count())) << a;
  }
  EXPECT_EQ(model.accessors[size_t(prim.indices)].count, size_t(m.indices.size()));
  EXPECT_EQ(model.accessors[size_t(prim.attributes.at("POSITION"))].minValues.size(), 3u);
  EXPECT_EQ(model.cameras.size(), 3u);
  for (const auto& c : model.cameras) {
    EXPECT_EQ(c.type, "perspective");
    EXPECT_GT(c.perspective.zfar, c.perspective.znear);  // the glTF spec's rule for a given zfar
  }
  // The root node turns Pleno's z-up world into glTF's y-up one: world +z becomes +y.
  ASSERT_EQ(model.scenes.at(0).nodes.size(), 1u);
  const tinygltf::Node& root = model.nodes[size_t(model.scenes[0].nodes[0])];
  ASSERT_EQ(root.rotation.size(), 4u);
  const Eigen::Quaterniond q(root.rotation[3], root.rotation[0], root.rotation[1], root.rotation[2]);
  EXPECT_LT((q * Eigen::Vector3d::UnitZ() - Eigen::Vector3d::UnitY()).norm(), 1e-12);
  EXPECT_EQ(root.children.size(), 4u);  // mesh + 3 cameras
}

TEST(MeshIo, GlbPointsWithoutRootRotation) {
  TempDir dir("glb_points");
  Mesh m;
  m.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  GlbOptions o;
  o.z_up = false;
  const std::string path = dir.str() + "/points.glb";
  write_glb(path, m, o);
  const GlbContents r = read_glb(path);
  EXPECT_FALSE(r.z_up);
  EXPECT_EQ(r.mesh.positions, m.positions);
  EXPECT_EQ(r.mesh.triangle_count(), 0);
}

TEST(MeshIo, GlbErrorsNameTheFile) {
  TempDir dir("glb_errors");
  const std::string path = dir.str() + "/not_a.glb";
  std::ofstream(path) << "this is not glTF";
  try {
    read_glb(path);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  // Unwritable: a directory where the file should go.
  try {
    write_glb(dir.str(), test_mesh());
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(dir.str()), std::string::npos) << e.what();
  }
}

TEST(MeshIo, SrgbRoundTrip) {
  for (int i = 0; i <= 255; ++i) {
    const float c = i / 255.0f;
    EXPECT_NEAR(linear_to_srgb(srgb_to_linear(c)), c, 1e-5f);
  }
  EXPECT_NEAR(srgb_to_linear(0.5f), 0.21404f, 1e-4f);
}

}  // namespace
