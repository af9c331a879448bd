#pragma once
// Baking a field into a BakedScene (core/export/baked_scene.h) for real-time rasterisation:
//  1. surface: marching cubes over the density at the iso-density of mesh export (closed mesh;
//     each vertex bisected onto the field's iso-surface, MeshExportOptions::refine_steps);
//     components smaller than min_component_triangles dropped (floaters);
//  2. simplification to the triangle budget by quadric edge collapse (core/mesh/mesh_simplify.h);
//     optionally, with photographs, the triangles none of their cameras sees weigh little in the
//     quadrics, so the budget goes to the surfaces they show (BakeOptions::unseen_weight, off);
//  3. atlas: each triangle its own square cell of c x c texels (the largest c that fits the
//     texture, rounded down to a multiple of 4 from 8 up, so that the first mipmap levels of
//     the atlas average texels of one cell only; the viewer does not mipmap yet, since without
//     gutters bilinear filtering at a cell's edge still reads the next cell, bench/RESULTS.md;
//     on lego_half 8-texel cells measured as good as 9, 21.00 against 20.99 dB, and bake faster), a right triangle with its corners at the
//     centres of the cell's corner texels, so bilinear filtering never reads another triangle's
//     texels; the cell's other half (no texel of the triangle) is the mirror image of the baked
//     half across the hypotenuse, so a mipmap level's averages stay the triangle's colours;
//  4. texels: the surface point of each texel (barycentric, clamped to its triangle) is found
//     again in the field by a short ray along the inward normal (the density-weighted mean
//     point); there the field's colour is evaluated from `directions` view directions (from the
//     training cameras that face it when given, else spread over the hemisphere that sees the
//     surface), and the view model of the degree fitted to them
//     by least squares (ridge-regularised so that directions no sample covers stay tame);
//  5. refinement (when photographs are given): the textures fitted by least squares to the
//     training images as the rasteriser shows them (each pixel centre's bilinear texels and view
//     weights, from rasterise_mesh below), pulled towards step 4's values by a ridge prior, by
//     preconditioned conjugate gradients, with a smoothness term between neighbouring texels of
//     a triangle (refine_smooth) so that the few pixels that see a texel do not set it alone.
//     The mesh stays; its colours move to where the mesh shows them, which absorbs part of its
//     geometric error (a slightly misplaced surface, an edge the field renders soft) and fits
//     the view terms to the directions really seen.
#include <atomic>
#include <functional>
#include <string>

#include "core/camera/camera.h"
#include "core/data/dataset.h"
#include "core/export/baked_scene.h"
#include "core/nerf/nerf_model.h"
#include "core/util/error.h"

namespace pleno {

// What is baked: a density and a radiance at world points.
class BakeSource {
 public:
  virtual ~BakeSource() = default;
  virtual Eigen::AlignedBox3d box() const = 0;
  virtual float default_threshold() const = 0;
  // Marching cubes over the density at `threshold`, resolution samples along the box's longest
  // side, with outward normals.
  virtual Mesh surface(int resolution, float threshold) const = 0;
  // sigma [n] per world unit at world points pos [n, 3].
  virtual void density(const float* pos, int64_t n, float* sigma) const = 0;
  // rgb [n, 3] seen along unit directions dir [n, 3] at world points pos [n, 3].
  virtual void radiance(const float* pos, const float* dir, int64_t n, float* rgb) const = 0;
};

// A trained model (skips empty occupancy cells while meshing, as mesh export does).
class ModelBakeSource : public BakeSource {
 public:
  explicit ModelBakeSource(const NerfModel& model) : m_model(model) {}
  Eigen::AlignedBox3d box() const override { return m_model.aabb(); }
  float default_threshold() const override;
  Mesh surface(int resolution, float threshold) const override;
  void density(const float* pos, int64_t n, float* sigma) const override;
  void radiance(const float* pos, const float* dir, int64_t n, float* rgb) const override;

 private:
  const NerfModel& m_model;
};

// A photograph to refine the textures against (BakeOptions::refine_views).
struct BakeRefineView {
  Intrinsics intrinsics;  // pinhole (distortion is not rasterised)
  Pose c2w;
  ImageU8 rgb;            // [height, width, 3], composited on the scene's background
};

// Which triangle each pixel centre of a pinhole view sees, as GL draws the mesh (back faces
// culled: counter-clockwise seen from outside is the front; nearest wins).
struct MeshRaster {
  int width = 0, height = 0;
  std::vector<int32_t> triangle;  // [height * width], -1: nothing
  std::vector<float> bary;        // [height * width, 2]: perspective-correct weights of corners 1 and 2
  std::vector<float> depth;       // [height * width]: distance along the view axis, infinity where nothing
};
// Triangles with a corner closer to the camera plane than z_near are skipped.
MeshRaster rasterise_mesh(const Mesh& mesh, const Intrinsics& intrinsics, const Pose& c2w, float z_near = 1e-3f);

// Which vertices of the mesh some view sees: a vertex is seen by a view when it projects inside the
// image, faces the camera side (its normal, when the mesh has normals, within 90 degrees of the
// direction to the eye) and is no more than `tolerance` (world units) behind the nearest surface
// at one of the 3 x 3 pixels around its projection (so sub-pixel triangles of a visible surface
// count, although no pixel centre falls inside them). Returns [vertices], 1 = seen.
std::vector<uint8_t> seen_vertices(const Mesh& mesh, const std::vector<BakeRefineView>& views, float tolerance);

// 12 view directions a texel for degrees 0 and 1, 24 for degree 2 (at least twice its 9 unknowns).
int default_bake_directions(int degree);

struct BakeOptions {
  // Marching-cubes samples along the box's longest side. 512 places the surface better: on lego_half
  // (2000-step snapshot, refined, 50k triangles) 24.57 dB against 23.89 at 256, while 100k triangles
  // at 512 gave no more (24.52) (bench/RESULTS.md). 512 marches ~4x the triangles (2.5M on lego);
  // the simplification's parallel passes take them down to the budget in ~7 s (the priority-queue
  // simplification before them needed ~25 s of CPU, 450 s under load, for the same mesh).
  int resolution = 512;
  float threshold = 0;           // iso-density; <= 0: the source's default
  // Budget after simplification. 50k measured as good as 200k and 570k (unsimplified) on lego_half at
  // 400x400 (20.99, 20.93, 20.78 dB, bench/RESULTS.md) and draws in half the time.
  int64_t triangles = 50000;
  int texture_size = 2048;       // S: the textures are S x S
  // View-dependent term: 0 (diffuse only), 1 or 2. 2: 28.52 against 27.86 dB on lego_half (3,000-step
  // field, 32.27 dB), drawn at 37-45 fps against 48-57 at 1280x800 under llvmpipe, a 105 s bake
  // against 60 s, 37.9 MB against 20.1 (bench/RESULTS.md).
  int degree = 2;
  // View directions evaluated per texel (>= 2x the unknowns for degree > 0); 0:
  // default_bake_directions(degree).
  int directions = 0;
  int normal_samples = 8;        // density samples of the short ray along the normal
  // 0: each direction's colour is the field's radiance at the texel's surface point. N > 0: the
  // colour the field composites along that direction's ray through the surface point, N samples
  // over +-2 marching-cubes cells around it, divided by their opacity (what a render of the soft
  // field shows there, rather than the radiance of one point of it); N times the field
  // evaluations.
  int composite_samples = 0;
  int64_t min_component_triangles = 64;
  // World positions of the training cameras, when known: each texel's view directions are taken
  // from those that face it (the view model is fitted where training constrained the field);
  // texels no camera faces, or all texels without cameras, use the fixed hemisphere set.
  std::vector<Eigen::Vector3f> cameras;
  // Photographs (the training views) the textures are refined against (step 5); empty: none.
  std::vector<BakeRefineView> refine_views;
  int refine_iterations = 30;   // conjugate-gradient iterations
  // Weight of step 4's value of each texel, in units of one pixel seeing it with full weight.
  // Small: a texel that photographs see is theirs; one that none sees keeps its value.
  float refine_prior = 0.05f;
  // Weight of the differences between neighbouring texels of one triangle (all terms), in the same
  // units: a texel only a few pixels see follows its neighbours rather than those pixels' noise.
  // 0.4: +0.58 dB on lego_half (27.86 against 27.28 dB; 1: 27.80, 4: 27.47; bench/RESULTS.md).
  float refine_smooth = 0.4f;
  // With refine_views and a weight below 1: before simplification, the triangles none of their
  // cameras sees (no corner in seen_vertices: hidden cavities, the underside of an object
  // photographed from above) carry this weight in the simplification's quadrics, so the triangle
  // budget goes to the surfaces the photographs show. Off (1) by default: on lego_half 48% of a
  // 50k bake's triangles are seen by no training view, yet 0.01 moved the test views from 23.89 to
  // 23.64 dB at resolution 256 and from 24.57 to 24.51 at 512 (training pixels fitted better):
  // more triangles on the seen surfaces did not pay there (bench/RESULTS.md).
  float unseen_weight = 1.0f;
  // Called from the baking thread with (stage name, fraction of the whole bake done in [0, 1]).
  std::function<void(const std::string&, double)> progress;
  const std::atomic<bool>* cancel = nullptr;  // when set and true, bake() throws BakeCancelled
};

struct BakeStats {
  int64_t triangles_marched = 0, triangles = 0, texels = 0;
  // Marched triangles no refinement view sees (step 2's weighting; 0 without views), and of the
  // baked triangles.
  int64_t triangles_unseen_marched = 0, triangles_unseen = 0;
  double seconds_visibility = 0;
  // The marching-cubes resolution used: BakeOptions::resolution, or a coarser one when the
  // simplification could not meet the triangle budget at it (bake()).
  int resolution = 0;
  int cell = 0;  // texels per atlas cell side
  float threshold = 0;
  double seconds_surface = 0, seconds_simplify = 0, seconds_texels = 0, seconds_total = 0;
  double fit_rmse = 0;  // of the view model against the evaluated colours, over texels and directions
  // Refinement: pixels used, and their RMSE against the photographs before and after.
  int64_t refine_pixels = 0;
  double refine_rmse_before = 0, refine_rmse_after = 0, seconds_refine = 0;
};

struct BakeCancelled : Error {
  BakeCancelled() : Error("bake cancelled") {}
};

// The dataset's training views into o: their camera centres (o->cameras) and, when
// o->refine_iterations > 0, their pinhole photographs composited on the dataset's background
// (o->refine_views). Returns the number of photographs added.
size_t add_training_views(const Dataset& data, BakeOptions* o);

// Throws pleno::Error when there is nothing to bake (no surface above the threshold: the message
// says so and gives the densest value found), or on bad options; BakeCancelled when cancelled.
BakedScene bake(const BakeSource& source, const BakeOptions& options, BakeStats* stats = nullptr);

}  // namespace pleno
