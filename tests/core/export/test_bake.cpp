// Baking analytic fields with known answers (core/export/bake.h): a sphere of constant colour
// bakes to that colour; a colour depending only on the view direction is reproduced within the
// error of the view model's degree; the .glb carries the textures and Pleno's extension for
// tinygltf and for read_baked_glb; plain and truncated glTF files; empty space.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "core/export/bake.h"
#include "core/export/baked_scene.h"
#include "core/image/image_io.h"
#include "core/mesh/marching_cubes.h"
#include "core/mesh/mesh_simplify.h"
#include "core/util/error.h"
#include "tests/analytic_bake_sources.h"
#include "tests/temp_dir.h"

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

using pleno::test::BallSource;

BakeOptions small_options(int degree) {
  BakeOptions o;
  o.resolution = 48;
  o.triangles = 3000;
  o.texture_size = 256;
  o.degree = degree;
  o.directions = degree == 2 ? 24 : 12;
  return o;
}

// Largest colour error of the baked scene against `truth` over random surface points (inside
// their triangles) and view directions that see the front of the surface at least at 30 degrees
// from grazing (the bake samples directions down to ~81 degrees from the normal).
double max_error(const BakedScene& s, const std::function<Eigen::Vector3f(const Eigen::Vector3f&)>& truth) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0, 1);
  double worst = 0;
  const int64_t nt = s.triangle_count();
  for (int k = 0; k < 4000; ++k) {
    const int64_t t = int64_t(u(rng) * float(nt - 1));
    float b1 = u(rng), b2 = u(rng);
    if (b1 + b2 > 1) {
      b1 = 1 - b1;
      b2 = 1 - b2;
    }
    const float b[3] = {1 - b1 - b2, b1, b2};
    Eigen::Vector2f uv(0, 0);
    Eigen::Vector3f n(0, 0, 0);
    for (int c = 0; c < 3; ++c) {
      const uint32_t v = s.mesh.indices[size_t(t * 3 + c)];
      uv += b[c] * Eigen::Map<const Eigen::Vector2f>(&s.uvs[size_t(v) * 2]);
      n += b[c] * Eigen::Map<const Eigen::Vector3f>(&s.mesh.normals[size_t(v) * 3]);
    }
    n.normalize();
    Eigen::Vector3f d;
    do {
      d = Eigen::Vector3f(u(rng) * 2 - 1, u(rng) * 2 - 1, u(rng) * 2 - 1);
    } while (d.norm() > 1 || d.norm() < 0.1f || -d.normalized().dot(n) < 0.5f);
    d.normalize();
    const Eigen::Vector3f got = baked_colour(s, uv, n, d), want = truth(d);
    worst = std::max(worst, double((got - want).cwiseAbs().maxCoeff()));
  }
  return worst;
}

TEST(BakeSimplify, SphereStaysClosedAndOnTheSurface) {
  // A distance-like field, so marching cubes itself lies on the sphere of radius r0.
  const double r0 = 0.5;
  const double lo[3] = {-1, -1, -1}, hi[3] = {1, 1, 1};
  const Mesh m = marching_cubes(
      [](const float* p, int64_t n, float* v) {
        for (int64_t i = 0; i < n; ++i) v[i] = 0.5f - Eigen::Map<const Eigen::Vector3f>(p + i * 3).norm();
      },
      grid_for_box(lo, hi, 64));
  ASSERT_GT(m.triangle_count(), 8000);
  SimplifyOptions o;
  o.target_triangles = 2000;
  SimplifyStats st;
  const Mesh s = simplify_mesh(m, o, &st);
  EXPECT_LE(s.triangle_count(), 2000);
  EXPECT_GT(s.triangle_count(), 1500);
  const MeshTopology topo = mesh_topology(s);
  EXPECT_TRUE(topo.closed()) << topo.boundary_edges << " boundary, " << topo.non_manifold_edges << " non-manifold";
  EXPECT_EQ(topo.euler_characteristic, 2);
  double worst_in = 0, worst = 0;
  for (int64_t i = 0; i < m.vertex_count(); ++i)
    worst_in = std::max(worst_in, std::abs(double(Eigen::Map<const Eigen::Vector3f>(&m.positions[size_t(i) * 3]).norm()) - r0));
  for (int64_t i = 0; i < s.vertex_count(); ++i)
    worst = std::max(worst, std::abs(double(Eigen::Map<const Eigen::Vector3f>(&s.positions[size_t(i) * 3]).norm()) - r0));
  std::printf("distance to the sphere: marching cubes %.5f, simplified %.5f\n", worst_in, worst);
  EXPECT_LT(worst, 0.005);  // 1% of the radius
  EXPECT_NEAR(mesh_signed_volume(s), 4.0 / 3.0 * M_PI * r0 * r0 * r0, 0.01);
}

TEST(Bake, ConstantColourSphereBakesToThatColour) {
  const Eigen::Vector3f colour(51 / 255.0f, 153 / 255.0f, 204 / 255.0f);
  BallSource src([&](const Eigen::Vector3f&) { return colour; });
  BakeStats st;
  const BakedScene s = bake(src, small_options(1), &st);
  EXPECT_LE(st.triangles, 3000);
  EXPECT_GT(st.texels, 0);
  EXPECT_LT(st.fit_rmse, 1e-4);
  EXPECT_LE(max_error(s, [&](const Eigen::Vector3f&) { return colour; }), 0.5 / 255 + 1e-5);
}

TEST(Bake, LinearDirectionalColourNeedsDegreeOne) {
  auto colour = [](const Eigen::Vector3f& d) {
    return Eigen::Vector3f(0.5f + 0.3f * d.x(), 0.5f - 0.2f * d.z(), 0.5f + 0.15f * d.y() - 0.1f * d.x());
  };
  BallSource src(colour);
  const double e1 = max_error(bake(src, small_options(1)), colour);
  const double e0 = max_error(bake(src, small_options(0)), colour);
  // Degree 1 holds this colour exactly: what is left is 8-bit quantisation (diffuse and three
  // view terms) and the texel interpolation of the normal.
  EXPECT_LE(e1, 4.0 / 255) << "degree 1";
  EXPECT_GT(e0, 0.1) << "degree 0 cannot follow the direction";
}

TEST(Bake, ViewDirectionsFromCamerasFitTheSameColour) {
  auto colour = [](const Eigen::Vector3f& d) {
    return Eigen::Vector3f(0.5f + 0.3f * d.x(), 0.5f - 0.2f * d.z(), 0.5f + 0.15f * d.y() - 0.1f * d.x());
  };
  BallSource src(colour);
  BakeOptions o = small_options(1);
  // 40 cameras on a sphere of radius 3 around the ball (a golden-angle spiral).
  for (int i = 0; i < 40; ++i) {
    const float z = 1 - 2 * (i + 0.5f) / 40, r = std::sqrt(1 - z * z), a = 2.39996f * float(i);
    o.cameras.push_back(3 * Eigen::Vector3f(r * std::cos(a), r * std::sin(a), z));
  }
  BakeStats st;
  const BakedScene s = bake(src, o, &st);
  EXPECT_LT(st.fit_rmse, 2e-3);
  EXPECT_LE(max_error(s, colour), 4.0 / 255);
}

TEST(Bake, QuadraticDirectionalColourNeedsDegreeTwo) {
  auto colour = [](const Eigen::Vector3f& d) {
    return Eigen::Vector3f(0.5f + 0.4f * d.x() * d.y(), 0.5f + 0.2f * (d.x() * d.x() - d.y() * d.y()), 0.5f);
  };
  BallSource src(colour);
  const double e2 = max_error(bake(src, small_options(2)), colour);
  const double e1 = max_error(bake(src, small_options(1)), colour);
  EXPECT_LE(e2, 6.0 / 255) << "degree 2";
  EXPECT_GT(e1, 2 * e2) << "degree 1 has no quadratic terms";
}

// The atlas cells are multiples of 4 texels (mipmap levels 1 and 2 average one cell's texels)
// and every texel of a used cell holds its triangle's colours, the unbaked half mirrored: a
// constant colour has no other value anywhere in the used cells.
TEST(Bake, AtlasCellsAreWholeAndAlignedForMipmaps) {
  const Eigen::Vector3f colour(0.2f, 0.6f, 0.8f);
  BallSource src([&](const Eigen::Vector3f&) { return colour; });
  BakeOptions o = small_options(1);
  o.texture_size = 512;  // 3000 triangles: 9 x 9 texels would fit, rounded down to 8
  BakeStats st;
  const BakedScene s = bake(src, o, &st);
  EXPECT_EQ(st.cell, 8);
  EXPECT_EQ(s.atlas_cell, 8);
  const int c = s.atlas_cell, per_row = s.diffuse.width / c;
  // The diffuse colour is the colour everywhere in a used cell, and the view terms' unbaked half
  // mirrors the baked one.
  int bad_diffuse = 0, bad_mirror = 0;
  for (int64_t t = 0; t < s.triangle_count(); ++t) {
    const int ox = int(t % per_row) * c, oy = int(t / per_row) * c;
    for (int j = 0; j < c; ++j)
      for (int i = 0; i < c; ++i)
        for (int a = 0; a < 3; ++a) {
          if (std::abs(int(s.diffuse.at(ox + i, oy + j, a)) - int(std::lround(colour[a] * 255))) > 1) ++bad_diffuse;
          if (i + j > c)
            for (const ImageU8& v : s.view_terms)
              bad_mirror += v.at(ox + i, oy + j, a) != v.at(ox + c - 1 - j, oy + c - 1 - i, a);
        }
  }
  EXPECT_EQ(bad_diffuse, 0);
  EXPECT_EQ(bad_mirror, 0);
}

// A soft ball whose radiance turns from blue inside to orange outside across its density edge:
// what a render of the field shows at the surface is the composite of both. With
// composite_samples the baked colour follows a fine volume render of the field along the view
// ray through the texel; the radiance at one surface point misses it.
class SoftShellSource : public pleno::test::UnitBoxSource {
 public:
  static float sigma_at(const Eigen::Vector3f& p) { return 60.0f / (1 + std::exp((p.norm() - 0.5f) / 0.02f)); }
  static Eigen::Vector3f colour_at(const Eigen::Vector3f& p) {
    const float w = 1 / (1 + std::exp(-(p.norm() - 0.47f) / 0.01f));  // 1 outside
    return w * Eigen::Vector3f(0.9f, 0.5f, 0.1f) + (1 - w) * Eigen::Vector3f(0.1f, 0.3f, 0.9f);
  }
  void density(const float* pos, int64_t n, float* sigma) const override {
    for (int64_t i = 0; i < n; ++i) sigma[i] = sigma_at(Eigen::Map<const Eigen::Vector3f>(pos + i * 3));
  }
  void radiance(const float* pos, const float*, int64_t n, float* rgb) const override {
    for (int64_t i = 0; i < n; ++i) {
      const Eigen::Vector3f c = colour_at(Eigen::Map<const Eigen::Vector3f>(pos + i * 3));
      for (int a = 0; a < 3; ++a) rgb[i * 3 + a] = c[a];
    }
  }
};

TEST(Bake, CompositedTexelsFollowTheFieldsRenderOfASoftSurface) {
  SoftShellSource src;
  BakeOptions o = small_options(1);  // degree 1: the head-on colour below is the fit's, not a hemisphere mean
  const BakedScene point = bake(src, o);
  o.composite_samples = 16;
  const BakedScene composite = bake(src, o);
  // Reference: texels of triangles seen head-on from outside along the normal, rendered by fine
  // quadrature along the ray through the surface point from 1.5 units out, normalised by opacity.
  auto reference = [&](const Eigen::Vector3f& p, const Eigen::Vector3f& n) {
    double T = 1;
    Eigen::Vector3d acc(0, 0, 0);
    const double dt = 1e-3;
    for (double t = -1.0; t < 0.5; t += dt) {
      const Eigen::Vector3f q = p - float(t) * n;
      const double alpha = -std::expm1(-double(SoftShellSource::sigma_at(q)) * dt);
      acc += T * alpha * SoftShellSource::colour_at(q).cast<double>();
      T *= 1 - alpha;
    }
    return Eigen::Vector3f((acc / (1 - T)).cast<float>());
  };
  double err_point = 0, err_composite = 0;
  int checked = 0;
  for (int64_t t = 0; t < point.triangle_count(); t += 37) {
    Eigen::Vector3f p(0, 0, 0), n(0, 0, 0);
    Eigen::Vector2f uv(0, 0);
    for (int k = 0; k < 3; ++k) {
      const uint32_t v = point.mesh.indices[size_t(t * 3 + k)];
      p += Eigen::Map<const Eigen::Vector3f>(&point.mesh.positions[size_t(v) * 3]) / 3;
      n += Eigen::Map<const Eigen::Vector3f>(&point.mesh.normals[size_t(v) * 3]) / 3;
      uv += Eigen::Map<const Eigen::Vector2f>(&point.uvs[size_t(v) * 2]) / 3;
    }
    n.normalize();
    const Eigen::Vector3f want = reference(p, n);
    // The same triangles in both bakes (the surface does not depend on the colours).
    err_point = std::max(err_point, double((baked_colour(point, uv, n, -n) - want).cwiseAbs().maxCoeff()));
    err_composite = std::max(err_composite, double((baked_colour(composite, uv, n, -n) - want).cwiseAbs().maxCoeff()));
    ++checked;
  }
  EXPECT_GT(checked, 30);
  EXPECT_LE(err_composite, 0.04);
  EXPECT_GT(err_point, 2 * err_composite);
}

// The ball pierced along z by thin tunnels on a square lattice: a handle each, which a fine grid
// resolves and a coarse one mostly misses.
class PiercedBallSource : public BallSource {
 public:
  PiercedBallSource() : BallSource([](const Eigen::Vector3f&) { return Eigen::Vector3f(0.5f, 0.5f, 0.5f); }) {}
  void density(const float* pos, int64_t n, float* sigma) const override {
    BallSource::density(pos, n, sigma);
    const float spacing = 0.125f, radius = 0.03f;  // density 10 (the iso) at 0.023 from the axis
    for (int64_t i = 0; i < n; ++i) {
      const float dx = pos[i * 3] - spacing * std::round(pos[i * 3] / spacing);
      const float dy = pos[i * 3 + 1] - spacing * std::round(pos[i * 3 + 1] / spacing);
      sigma[i] /= 1 + std::exp(-(std::sqrt(dx * dx + dy * dy) - radius) / 0.002f);
    }
  }
};

TEST(Bake, ABudgetTheTopologyCannotMeetMarchesCoarser) {
  // ~45 tunnels, each a handle the simplification keeps: a closed mesh of genus g has 2V + 4g - 4
  // triangles, so at 128 samples (all resolved) 150 cannot hold them and the bake marches again
  // coarser until the budget is met; the plain ball meets it at 128.
  BakeOptions o = small_options(0);
  o.resolution = 128;
  o.triangles = 150;
  o.directions = 4;
  BakeStats st;
  const BakedScene pierced = bake(PiercedBallSource(), o, &st);
  std::printf("pierced ball: resolution %d, %lld triangles (%lld marched)\n", st.resolution, (long long)st.triangles,
              (long long)st.triangles_marched);
  EXPECT_LT(st.resolution, 128);
  EXPECT_GE(st.resolution, 32);
  EXPECT_LE(st.triangles, 150);
  EXPECT_EQ(pierced.triangle_count(), st.triangles);
  bake(BallSource([](const Eigen::Vector3f&) { return Eigen::Vector3f(0.5f, 0.5f, 0.5f); }), o, &st);
  EXPECT_EQ(st.resolution, 128);
  EXPECT_LE(st.triangles, 150);
}

TEST(Bake, EmptySpaceIsAClearError) {
  BallSource src([](const Eigen::Vector3f&) { return Eigen::Vector3f(1, 1, 1); }, 0.0f);
  try {
    bake(src, small_options(1));
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("nothing to bake"), std::string::npos) << e.what();
  }
}

TEST(BakeGlb, ReloadsWithTinygltfAndReadBack) {
  TempDir dir("bake_glb");
  BallSource src([](const Eigen::Vector3f& d) { return Eigen::Vector3f(0.5f + 0.3f * d.x(), 0.4f, 0.6f); });
  BakedScene s = bake(src, small_options(1));
  s.background = Eigen::Vector3f(0, 0, 0);
  const std::string path = dir.str() + "/ball.glb";
  write_baked_glb(path, s);

  tinygltf::Model model;
  tinygltf::TinyGLTF io;
  io.SetImageLoader([](tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int,
                       void*) { return true; },
                    nullptr);
  std::string err, warn;
  ASSERT_TRUE(io.LoadBinaryFromFile(&model, &err, &warn, path)) << err;
  ASSERT_EQ(model.images.size(), 4u);  // diffuse + 3 linear view terms
  for (const auto& img : model.images) {
    EXPECT_EQ(img.mimeType, "image/png");
    EXPECT_GE(img.bufferView, 0);
  }
  ASSERT_EQ(model.materials.size(), 1u);
  const tinygltf::Material& mat = model.materials[0];
  ASSERT_GE(mat.pbrMetallicRoughness.baseColorTexture.index, 0);
  EXPECT_EQ(model.textures.at(size_t(mat.pbrMetallicRoughness.baseColorTexture.index)).source, 0);
  EXPECT_TRUE(mat.extensions.count("KHR_materials_unlit"));
  ASSERT_TRUE(mat.extensions.count(kBakedExtension));
  EXPECT_EQ(mat.extensions.at(kBakedExtension).Get("degree").GetNumberAsInt(), 1);
  EXPECT_EQ(mat.extensions.at(kBakedExtension).Get("view_images").ArrayLen(), 3u);
  const auto& used = model.extensionsUsed;
  EXPECT_NE(std::find(used.begin(), used.end(), kBakedExtension), used.end());
  EXPECT_TRUE(model.extensionsRequired.empty());  // plain viewers open it
  EXPECT_TRUE(model.meshes.at(0).primitives.at(0).attributes.count("TEXCOORD_0"));

  const BakedScene r = read_baked_glb(path);
  EXPECT_TRUE(r.pleno_extension);
  EXPECT_EQ(r.degree, 1);
  EXPECT_EQ(r.triangle_count(), s.triangle_count());
  EXPECT_EQ(r.diffuse.data, s.diffuse.data);
  ASSERT_EQ(r.view_terms.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(r.view_terms[size_t(k)].data, s.view_terms[size_t(k)].data);
    EXPECT_FLOAT_EQ(r.view_scales[size_t(k)], s.view_scales[size_t(k)]);
  }
  EXPECT_EQ(r.uvs, s.uvs);
  EXPECT_EQ(r.atlas_cell, s.atlas_cell);
  EXPECT_GT(r.atlas_cell, 0);
  EXPECT_EQ(r.background, Eigen::Vector3f(0, 0, 0));
  EXPECT_TRUE(r.box.isApprox(s.box));

  // Degree 0: Pleno's extension with no view images.
  write_baked_glb(dir.str() + "/ball0.glb", bake(src, small_options(0)));
  const BakedScene r0 = read_baked_glb(dir.str() + "/ball0.glb");
  EXPECT_TRUE(r0.pleno_extension);
  EXPECT_EQ(r0.degree, 0);
  EXPECT_TRUE(r0.view_terms.empty());
}

TEST(BakeGlb, PlainGltfOpensAsATexturedMeshWithoutViewTerms) {
  TempDir dir("bake_plain");
  BallSource src([](const Eigen::Vector3f&) { return Eigen::Vector3f(0.2f, 0.4f, 0.6f); });
  const BakedScene s = bake(src, small_options(0));
  // The same mesh and texture, written as any glTF exporter would: no Pleno extension.
  GlbOptions o;
  o.material.uvs = s.uvs;
  o.material.images.push_back({"diffuse", "image/png", encode_png_bytes(s.diffuse, "diffuse")});
  o.material.base_colour = 0;
  const std::string path = dir.str() + "/plain.glb";
  write_glb(path, s.mesh, o);
  const BakedScene r = read_baked_glb(path);
  EXPECT_FALSE(r.pleno_extension);
  EXPECT_EQ(r.degree, 0);
  EXPECT_EQ(r.diffuse.data, s.diffuse.data);
  EXPECT_LE(max_error(r, [](const Eigen::Vector3f&) { return Eigen::Vector3f(0.2f, 0.4f, 0.6f); }), 1.0 / 255);

  // No texture at all: vertex colours (or white) and no texture coordinates.
  Mesh m = s.mesh;
  m.colours.assign(m.positions.size(), 0.5f);
  write_glb(dir.str() + "/coloured.glb", m);
  const BakedScene c = read_baked_glb(dir.str() + "/coloured.glb");
  EXPECT_TRUE(c.diffuse.empty());
  EXPECT_EQ(c.mesh.colours.size(), m.positions.size());
}

TEST(BakeGlb, TruncatedFileIsRefusedWithItsName) {
  TempDir dir("bake_truncated");
  BallSource src([](const Eigen::Vector3f&) { return Eigen::Vector3f(0.2f, 0.4f, 0.6f); });
  const std::string path = dir.str() + "/whole.glb", cut = dir.str() + "/cut.glb";
  write_baked_glb(path, bake(src, small_options(1)));
  const auto size = std::filesystem::file_size(path);
  std::vector<char> bytes(size);
  std::ifstream(path, std::ios::binary).read(bytes.data(), std::streamsize(size));
  for (size_t keep : {size_t(10), size_t(size / 2), size_t(size - 7)}) {
    std::ofstream(cut, std::ios::binary | std::ios::trunc).write(bytes.data(), std::streamsize(keep));
    try {
      read_baked_glb(cut);
      FAIL() << "a file cut to " << keep << " of " << size << " bytes was accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(cut), std::string::npos) << e.what();
    }
  }
}

}  // namespace

namespace {

// A pinhole camera at `eye` looking at the origin (OpenGL axes), z up.
pleno::Pose look_at_origin(const Eigen::Vector3d& eye) {
  const Eigen::Vector3d back = eye.normalized();  // camera +z
  Eigen::Vector3d up(0, 0, 1);
  if (std::abs(back.dot(up)) > 0.95) up = Eigen::Vector3d(0, 1, 0);
  const Eigen::Vector3d right = up.cross(back).normalized();
  pleno::Pose c2w;
  c2w.col(0) = right;
  c2w.col(1) = back.cross(right);
  c2w.col(2) = back;
  c2w.col(3) = eye;
  return c2w;
}

pleno::Intrinsics small_pinhole(int size, double focal) {
  pleno::Intrinsics in;
  in.width = in.height = size;
  in.fx = in.fy = focal;
  in.cx = in.cy = size / 2.0;
  return in;
}

// World direction of pixel (x, y)'s centre.
Eigen::Vector3d pixel_dir(const pleno::Intrinsics& in, const pleno::Pose& c2w, int x, int y) {
  const Eigen::Vector3d c((x + 0.5 - in.cx) / in.fx, -(y + 0.5 - in.cy) / in.fy, -1);
  return (c2w.block<3, 3>(0, 0) * c).normalized();
}

// The baked scene's mesh photographed: at each pixel centre the colour(surface point, ray
// direction) of the point the rasteriser shows there (so a perfect texture fit reproduces it),
// white elsewhere; or, with `scene` given, the baked scene drawn on the CPU as the GL renderer draws it
// (rasterise_mesh, then baked_colour at each pixel centre).
pleno::ImageU8 photograph(const pleno::BakedScene& s, const pleno::Intrinsics& in, const pleno::Pose& c2w,
                          const std::function<Eigen::Vector3f(const Eigen::Vector3f&, const Eigen::Vector3f&)>& colour,
                          bool baked = false) {
  const pleno::MeshRaster r = pleno::rasterise_mesh(s.mesh, in, c2w);
  pleno::ImageU8 img(in.width, in.height, 3, 255);
  for (int y = 0; y < in.height; ++y)
    for (int x = 0; x < in.width; ++x) {
      const size_t i = size_t(y) * size_t(in.width) + size_t(x);
      const int32_t t = r.triangle[i];
      if (t < 0) continue;
      const float b[3] = {1 - r.bary[i * 2] - r.bary[i * 2 + 1], r.bary[i * 2], r.bary[i * 2 + 1]};
      Eigen::Vector2f uv(0, 0);
      Eigen::Vector3f p(0, 0, 0), nn(0, 0, 0);
      for (int k = 0; k < 3; ++k) {
        const uint32_t v = s.mesh.indices[size_t(t) * 3 + size_t(k)];
        uv += b[k] * Eigen::Map<const Eigen::Vector2f>(&s.uvs[size_t(v) * 2]);
        p += b[k] * Eigen::Map<const Eigen::Vector3f>(&s.mesh.positions[size_t(v) * 3]);
        nn += b[k] * Eigen::Map<const Eigen::Vector3f>(&s.mesh.normals[size_t(v) * 3]);
      }
      const Eigen::Vector3f d = pixel_dir(in, c2w, x, y).cast<float>();
      const Eigen::Vector3f rgb = baked ? pleno::baked_colour(s, uv, nn.normalized(), d) : colour(p, d);
      for (int a = 0; a < 3; ++a) img.at(x, y, a) = uint8_t(std::lround(std::clamp(rgb[a], 0.0f, 1.0f) * 255));
    }
  return img;
}

double rmse(const pleno::ImageU8& a, const pleno::ImageU8& b) {
  double sq = 0;
  for (size_t k = 0; k < a.data.size(); ++k) {
    const double e = (double(a.data[k]) - double(b.data[k])) / 255.0;
    sq += e * e;
  }
  return std::sqrt(sq / double(a.data.size()));
}

// Cameras on a sphere of radius 3 around the ball (a golden-angle spiral, both hemispheres).
std::vector<pleno::Pose> cameras_around(int n) {
  std::vector<pleno::Pose> out;
  for (int i = 0; i < n; ++i) {
    const double z = 0.9 - 1.8 * (i + 0.5) / n, r = std::sqrt(1 - z * z), a = i * M_PI * (3 - std::sqrt(5.0));
    out.push_back(look_at_origin(3.0 * Eigen::Vector3d(r * std::cos(a), r * std::sin(a), z)));
  }
  return out;
}

}  // namespace

TEST(BakeRaster, PixelsSeeTheNearSideOfTheBallOnTheirRays) {
  // The ball's marching-cubes mesh seen from the +x side: every pixel whose ray hits the
  // analytic ball (away from its rim) is covered, its barycentric point lies on that ray, at the
  // near intersection (back faces are culled, the nearest front face wins), and pixels whose ray
  // misses by a margin are empty.
  pleno::test::BallSource src([](const Eigen::Vector3f&) { return Eigen::Vector3f(0.5f, 0.5f, 0.5f); });
  const Mesh m = src.surface(64, 10);
  const Intrinsics in = small_pinhole(64, 80);
  const Pose c2w = look_at_origin(Eigen::Vector3d(2.5, 0.4, 0.3));
  const MeshRaster r = rasterise_mesh(m, in, c2w);
  const Eigen::Vector3d o = c2w.col(3);
  int covered = 0;
  for (int y = 0; y < in.height; ++y)
    for (int x = 0; x < in.width; ++x) {
      const Eigen::Vector3d d = pixel_dir(in, c2w, x, y);
      const double b = o.dot(d), miss = std::sqrt(std::max(0.0, o.squaredNorm() - b * b));  // ray's distance to the centre
      const size_t i = size_t(y) * size_t(in.width) + size_t(x);
      // The iso-surface of density 10 is the sphere of radius 0.5 + 0.005 ln(39) = 0.518.
      const double radius = 0.5 + 0.005 * std::log(39.0);
      if (miss > radius + 0.02) {
        EXPECT_EQ(r.triangle[i], -1) << x << ", " << y;
        continue;
      }
      if (miss > radius - 0.02) continue;  // the rim: the mesh's polygon may differ from the ball there
      ASSERT_GE(r.triangle[i], 0) << x << ", " << y;
      ++covered;
      const float bb[3] = {1 - r.bary[i * 2] - r.bary[i * 2 + 1], r.bary[i * 2], r.bary[i * 2 + 1]};
      Eigen::Vector3d p(0, 0, 0);
      for (int k = 0; k < 3; ++k)
        p += double(bb[k]) * Eigen::Map<const Eigen::Vector3f>(&m.positions[size_t(m.indices[size_t(r.triangle[i]) * 3 + size_t(k)]) * 3]).cast<double>();
      const Eigen::Vector3d v = p - o;
      EXPECT_LT((v - v.dot(d) * d).norm(), 1e-4) << "off the pixel's ray at " << x << ", " << y;
      const double t_near = -b - std::sqrt(radius * radius - miss * miss);
      // Within a marching-cubes cell (2 / 64) of the sphere; the far side is >= 0.5 further.
      if (miss < radius - 0.1) EXPECT_NEAR(v.dot(d), t_near, 0.035) << "not the near side at " << x << ", " << y;
    }
  EXPECT_GT(covered, 300);
}

TEST(BakeRefine, PhotographsCorrectAWrongFieldColour) {
  // The field says grey everywhere; the photographs (of the bake's own mesh, so that a perfect
  // fit exists) show a colour that varies over the surface. Refined against 24 of them, the
  // bake draws a held-out view as its photograph shows it; unrefined it is off by the grey's
  // error.
  auto truth = [](const Eigen::Vector3f& p, const Eigen::Vector3f&) {
    return Eigen::Vector3f(0.5f + 0.8f * p.x(), 0.5f + 0.8f * p.y(), 0.5f - 0.8f * p.z());
  };
  pleno::test::BallSource src([](const Eigen::Vector3f&) { return Eigen::Vector3f(0.5f, 0.5f, 0.5f); });
  const Intrinsics in = small_pinhole(128, 300);
  BakeOptions o = small_options(0);
  o.texture_size = 128;  // 2 x 2 texels a triangle: the photographs' ~8k pixels each see them all
  const BakedScene plain = bake(src, o);
  for (const Pose& c2w : cameras_around(24)) o.refine_views.push_back({in, c2w, photograph(plain, in, c2w, truth)});
  BakeStats st;
  const BakedScene refined = bake(src, o, &st);
  EXPECT_GT(st.refine_pixels, 24 * 6000);
  EXPECT_LT(st.refine_rmse_after, 0.1 * st.refine_rmse_before);
  const Pose held_out = look_at_origin(Eigen::Vector3d(1.3, -2.2, 1.1));
  const ImageU8 want = photograph(plain, in, held_out, truth);
  const double e_plain = rmse(photograph(plain, in, held_out, truth, true), want);
  const double e_refined = rmse(photograph(refined, in, held_out, truth, true), want);
  std::printf("held-out view RMSE: unrefined %.4f, refined %.4f (training pixels %.4f -> %.4f)\n", e_plain, e_refined,
              st.refine_rmse_before, st.refine_rmse_after);
  EXPECT_GT(e_plain, 0.08);
  EXPECT_LT(e_refined, 0.01);
}

TEST(BakeRefine, SmoothnessKeepsPhotographNoiseOutOfTheTexture) {
  // Few noisy photographs of a smoothly coloured ball and many texels a triangle: fitted texel by
  // texel, each texel takes the noise of the few pixels that see it; with the smoothness term it
  // follows its neighbours, so a held-out view (drawn against its noiseless truth) is closer.
  // Noiseless photographs of the same colour are still fitted as closely with it.
  auto truth = [](const Eigen::Vector3f& p, const Eigen::Vector3f&) {
    return Eigen::Vector3f(0.5f + 0.8f * p.x(), 0.5f + 0.8f * p.y(), 0.5f - 0.8f * p.z());
  };
  pleno::test::BallSource src([](const Eigen::Vector3f&) { return Eigen::Vector3f(0.5f, 0.5f, 0.5f); });
  const Intrinsics in = small_pinhole(128, 300);
  BakeOptions o = small_options(0);
  o.texture_size = 512;  // 8 x 8 texels a triangle, ~3 pixels of a photograph
  const BakedScene plain = bake(src, o);
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> noise(-40, 40);
  std::vector<BakeRefineView> clean, noisy;
  for (const Pose& c2w : cameras_around(12)) {
    clean.push_back({in, c2w, photograph(plain, in, c2w, truth)});
    noisy.push_back(clean.back());
    for (uint8_t& v : noisy.back().rgb.data)
      if (v != 255) v = uint8_t(std::clamp(int(v) + noise(rng), 0, 254));
  }
  const Pose held_out = look_at_origin(Eigen::Vector3d(1.3, -2.2, 1.1));
  const ImageU8 want = photograph(plain, in, held_out, truth);
  auto held_out_error = [&](const std::vector<BakeRefineView>& views, float smooth, BakeStats* st) {
    BakeOptions r = o;
    r.refine_views = views;
    r.refine_smooth = smooth;
    return rmse(photograph(bake(src, r, st), in, held_out, truth, true), want);
  };
  BakeStats st0, st1, sc;
  const double e_rough = held_out_error(noisy, 0.0f, &st0);
  const double e_smooth = held_out_error(noisy, 1.0f, &st1);
  const double e_clean = held_out_error(clean, 1.0f, &sc);
  std::printf("held-out RMSE from noisy photographs: %.4f without, %.4f with smoothness (training %.4f, %.4f); "
              "clean %.4f\n", e_rough, e_smooth, st0.refine_rmse_after, st1.refine_rmse_after, e_clean);
  EXPECT_LT(e_smooth, 0.7 * e_rough);
  EXPECT_GT(st1.refine_rmse_after, st0.refine_rmse_after);  // it fits the noise less
  EXPECT_LT(e_clean, 0.02);
  EXPECT_LT(sc.refine_rmse_after, 0.1 * sc.refine_rmse_before);
}

TEST(BakeRefine, SmoothnessActsOnTheTextureNotOnTheCorrection) {
  // The field's colour is rough at the texel scale (a fine 3D checker) and the photographs show
  // a plain colour. The smoothness term is on the refined texture x0 + delta, so it pulls the
  // same way as the photographs and the held-out view improves; had it been put on the
  // correction delta alone (or with its sign flipped) it would resist the rough correction the
  // photographs ask for, and the held-out view would get worse than without it.
  class RoughBall : public pleno::test::BallSource {
   public:
    RoughBall() : BallSource([](const Eigen::Vector3f&) { return Eigen::Vector3f(0.5f, 0.5f, 0.5f); }) {}
    void radiance(const float* pos, const float*, int64_t n, float* rgb) const override {
      for (int64_t i = 0; i < n; ++i) {
        const float* p = pos + i * 3;
        const float s = std::sin(160 * p[0]) * std::sin(160 * p[1]) * std::sin(160 * p[2]);
        for (int a = 0; a < 3; ++a) rgb[i * 3 + a] = s > 0 ? 0.75f : 0.25f;
      }
    }
  };
  auto truth = [](const Eigen::Vector3f&, const Eigen::Vector3f&) { return Eigen::Vector3f(0.5f, 0.5f, 0.5f); };
  const RoughBall src;
  const Intrinsics in = small_pinhole(128, 300);
  BakeOptions o = small_options(0);
  o.texture_size = 512;
  o.refine_smooth = 0.0f;
  const BakedScene plain = bake(src, o);
  for (const Pose& c2w : cameras_around(12)) o.refine_views.push_back({in, c2w, photograph(plain, in, c2w, truth)});
  const Pose held_out = look_at_origin(Eigen::Vector3d(1.3, -2.2, 1.1));
  const ImageU8 want = photograph(plain, in, held_out, truth);
  auto held_out_error = [&](float smooth) {
    BakeOptions r = o;
    r.refine_smooth = smooth;
    return rmse(photograph(bake(src, r), in, held_out, truth, true), want);
  };
  const double e_plain = rmse(photograph(plain, in, held_out, truth, true), want);
  const double e_rough = held_out_error(0.0f), e_smooth = held_out_error(1.0f);
  std::printf("held-out RMSE: unrefined %.4f, refined %.4f without smoothness, %.4f with\n", e_plain, e_rough, e_smooth);
  EXPECT_GT(e_plain, 0.1);
  EXPECT_LT(e_smooth, 0.8 * e_rough);
}

TEST(BakeRefine, PhotographsFitTheViewTermsOfADirectionalColour) {
  // A colour of the view direction only, which degree 1 holds exactly, and a field that has no
  // view dependence: refinement must put it into the view terms (the basis and its hemisphere
  // mean as baked_colour and the shader evaluate them), so a held-out direction comes out right.
  auto truth = [](const Eigen::Vector3f&, const Eigen::Vector3f& d) {
    return Eigen::Vector3f(0.5f + 0.3f * d.x(), 0.5f - 0.25f * d.z(), 0.5f + 0.2f * d.y());
  };
  pleno::test::BallSource src([](const Eigen::Vector3f&) { return Eigen::Vector3f(0.5f, 0.5f, 0.5f); });
  const Intrinsics in = small_pinhole(128, 300);
  BakeOptions o = small_options(1);
  o.texture_size = 128;
  const BakedScene plain = bake(src, o);
  for (const Pose& c2w : cameras_around(32)) o.refine_views.push_back({in, c2w, photograph(plain, in, c2w, truth)});
  const BakedScene refined = bake(src, o);
  const Pose held_out = look_at_origin(Eigen::Vector3d(-1.9, 1.5, -1.4));
  const ImageU8 want = photograph(plain, in, held_out, truth);
  const double e_plain = rmse(photograph(plain, in, held_out, truth, true), want);
  const double e_refined = rmse(photograph(refined, in, held_out, truth, true), want);
  std::printf("held-out view RMSE: unrefined %.4f, refined %.4f\n", e_plain, e_refined);
  EXPECT_GT(e_plain, 0.05);
  EXPECT_LT(e_refined, 0.015);
}

namespace {

// Marching cubes over the union of two balls (radius 0.3 at x = +0.5 and at x = -0.5), a
// distance-like field so the mesh lies on the spheres.
Mesh two_balls(int resolution) {
  const double lo[3] = {-1, -1, -1}, hi[3] = {1, 1, 1};
  Mesh m = marching_cubes(
      [](const float* p, int64_t n, float* v) {
        for (int64_t i = 0; i < n; ++i) {
          const Eigen::Vector3f q = Eigen::Map<const Eigen::Vector3f>(p + i * 3);
          v[i] = 0.3f - std::min((q - Eigen::Vector3f(0.5f, 0, 0)).norm(), (q - Eigen::Vector3f(-0.5f, 0, 0)).norm());
        }
      },
      grid_for_box(lo, hi, resolution));
  return m;
}

}  // namespace

TEST(BakeRaster, NoCracksBetweenTrianglesOfAClosedMesh) {
  // A fine closed mesh in a coarse image: many pixel centres fall on edges shared by two
  // triangles. Each must be covered by the near ball (exactly opposite edge functions on a shared
  // edge); a crack would show the far ball behind it, 1 further away.
  const Mesh m = two_balls(96);
  const Intrinsics in = small_pinhole(24, 120);
  const MeshRaster r = rasterise_mesh(m, in, look_at_origin(Eigen::Vector3d(4, 0, 0)));
  int inside = 0;
  for (int y = 0; y < 24; ++y)
    for (int x = 0; x < 24; ++x) {
      if (std::hypot(x + 0.5 - 12, y + 0.5 - 12) > 9) continue;  // the near ball's disc has radius 10.3
      ++inside;
      EXPECT_LT(r.depth[size_t(y) * 24 + size_t(x)], 3.6f) << "crack at " << x << ", " << y;
    }
  EXPECT_GT(inside, 200);
}

TEST(BakeSimplify, TriangleWeightsSpendTheBudgetWhereTheyAreLarge) {
  // The same sphere simplified with the triangles of its lower half (z < 0) weighted 0.01: the
  // budget goes to the upper half, which keeps nearly all of it and stays closer to the sphere
  // than with equal weights; the mesh stays closed. Equal weights split it evenly.
  const double lo[3] = {-1, -1, -1}, hi[3] = {1, 1, 1};
  const Mesh m = marching_cubes(
      [](const float* p, int64_t n, float* v) {
        for (int64_t i = 0; i < n; ++i) v[i] = 0.5f - Eigen::Map<const Eigen::Vector3f>(p + i * 3).norm();
      },
      grid_for_box(lo, hi, 64));
  auto centroid_z = [](const Mesh& s, int64_t t) {
    float z = 0;
    for (int c = 0; c < 3; ++c) z += s.positions[size_t(s.indices[size_t(t) * 3 + size_t(c)]) * 3 + 2];
    return z / 3;
  };
  auto upper_share_and_error = [&](const Mesh& s, double* worst_upper) {
    int64_t up = 0;
    for (int64_t t = 0; t < s.triangle_count(); ++t) up += centroid_z(s, t) > 0;
    *worst_upper = 0;
    for (int64_t i = 0; i < s.vertex_count(); ++i) {
      const Eigen::Vector3f p = Eigen::Map<const Eigen::Vector3f>(&s.positions[size_t(i) * 3]);
      if (p.z() > 0.05f) *worst_upper = std::max(*worst_upper, std::abs(double(p.norm()) - 0.5));
    }
    return double(up) / double(s.triangle_count());
  };
  SimplifyOptions o;
  o.target_triangles = 1000;
  const Mesh even = simplify_mesh(m, o);
  o.triangle_weights.assign(size_t(m.triangle_count()), 1.0f);
  for (int64_t t = 0; t < m.triangle_count(); ++t)
    if (centroid_z(m, t) < 0) o.triangle_weights[size_t(t)] = 0.01f;
  const Mesh weighted = simplify_mesh(m, o);
  double err_even = 0, err_weighted = 0;
  const double share_even = upper_share_and_error(even, &err_even);
  const double share_weighted = upper_share_and_error(weighted, &err_weighted);
  std::printf("upper half's share of the triangles: equal weights %.2f, lower half weighted 0.01: %.2f; its worst "
              "distance to the sphere %.5f against %.5f\n",
              share_even, share_weighted, err_weighted, err_even);
  EXPECT_NEAR(share_even, 0.5, 0.05);
  EXPECT_GT(share_weighted, 0.75);
  EXPECT_LT(err_weighted, 0.8 * err_even);
  EXPECT_LE(weighted.triangle_count(), 1000);
  EXPECT_TRUE(mesh_topology(weighted).closed());
  o.triangle_weights.pop_back();
  EXPECT_THROW(simplify_mesh(m, o), Error);  // one weight per triangle
}

TEST(BakeVisibility, SeenVerticesAreTheFrontOfTheNearBallOnly) {
  // Two balls on the x axis, a camera far out on +x: it sees the front of the near ball (x = +0.5)
  // and nothing of the far one (hidden behind the near one, as seen from there) nor the back of the
  // near one. A coarse image (triangles smaller than a pixel) must still find every front vertex.
  const Mesh m = [] {
    Mesh mm = two_balls(96);
    compute_vertex_normals(&mm);
    return mm;
  }();
  const Intrinsics in = small_pinhole(24, 120);  // the near ball spans ~20 pixels
  const Pose c2w = look_at_origin(Eigen::Vector3d(4, 0, 0));
  const std::vector<uint8_t> seen = seen_vertices(m, {{in, c2w, ImageU8(24, 24, 3)}}, 0.05f);
  ASSERT_EQ(int64_t(seen.size()), m.vertex_count());
  int front = 0, front_seen = 0, hidden_seen = 0, hidden = 0;
  for (int64_t i = 0; i < m.vertex_count(); ++i) {
    const Eigen::Vector3f p = Eigen::Map<const Eigen::Vector3f>(&m.positions[size_t(i) * 3]);
    const Eigen::Vector3f c = p.x() > 0 ? Eigen::Vector3f(0.5f, 0, 0) : Eigen::Vector3f(-0.5f, 0, 0);
    const float facing = (p - c).normalized().dot((Eigen::Vector3f(4, 0, 0) - p).normalized());
    if (p.x() > 0 && facing > 0.2f) {
      ++front;
      front_seen += seen[size_t(i)];
    } else if (p.x() < 0 || facing < -0.2f) {
      ++hidden;
      hidden_seen += seen[size_t(i)];
    }
  }
  std::printf("front vertices seen %d of %d; hidden ones seen %d of %d\n", front_seen, front, hidden_seen, hidden);
  EXPECT_GT(front, 500);
  EXPECT_EQ(front_seen, front);
  EXPECT_EQ(hidden_seen, 0);
}

TEST(BakeVisibility, TheBudgetGoesToWhatThePhotographsSee) {
  // Photographs of the ball from high above only (75 degrees up): below 6 degrees south of its
  // equator it is seen by none of them, so the refined bake puts most of its triangles on the upper half; weighting all
  // alike (unseen_weight 1) splits them about evenly.
  pleno::test::BallSource src([](const Eigen::Vector3f&) { return Eigen::Vector3f(0.5f, 0.5f, 0.5f); });
  const Intrinsics in = small_pinhole(64, 150);
  BakeOptions o = small_options(0);
  o.triangles = 1500;
  for (int i = 0; i < 8; ++i) {
    const double a = i * M_PI / 4;
    o.refine_views.push_back({in, look_at_origin(Eigen::Vector3d(0.8 * std::cos(a), 0.8 * std::sin(a), 3)),
                              ImageU8(64, 64, 3, 128)});
  }
  auto upper_share = [](const BakedScene& s) {
    int64_t up = 0;
    for (int64_t t = 0; t < s.triangle_count(); ++t) {
      float z = 0;
      for (int c = 0; c < 3; ++c) z += s.mesh.positions[size_t(s.mesh.indices[size_t(t) * 3 + size_t(c)]) * 3 + 2];
      up += z > 0;
    }
    return double(up) / double(s.triangle_count());
  };
  BakeStats st;
  o.unseen_weight = 0.01f;
  const BakedScene weighted = bake(src, o, &st);
  o.unseen_weight = 1;
  BakeStats st_even;
  const BakedScene even = bake(src, o, &st_even);
  std::printf("upper half's share: %.2f weighted (%lld of %lld marched triangles unseen), %.2f alike\n",
              upper_share(weighted), (long long)st.triangles_unseen_marched, (long long)st.triangles_marched,
              upper_share(even));
  EXPECT_GT(st.triangles_unseen_marched, st.triangles_marched / 3);
  EXPECT_EQ(st_even.triangles_unseen_marched, 0);
  EXPECT_GT(upper_share(weighted), 0.7);
  EXPECT_LT(upper_share(even), 0.6);
  EXPECT_GT(st.triangles_unseen, 0);
  EXPECT_LT(st.triangles_unseen, st_even.triangles_unseen);
}
