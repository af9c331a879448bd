#pragma once
// Mesh simplification by quadric edge collapse (Garland and Heckbert 1997): each vertex carries
// the sum of the squared distances to the planes of its original triangles (area weighted); the
// edge whose collapse to its quadric-optimal point adds the least error goes first. Collapses
// that would flip a triangle, make a sliver, or join two sheets (the link condition) are refused,
// so a closed manifold mesh stays closed and manifold (its genus too: a surface with many handles
// may stop above the target). The collapses run in passes: every edge's cost in parallel, then the
// cheapest collapses in cost order, each checked against the current mesh, at most one per vertex
// a pass (mesh_simplify.cpp says why that matches one global queue closely); the result depends on
// the input and options only, not on the thread count.
#include <cstdint>
#include <vector>

#include "core/mesh/mesh.h"

namespace pleno {

class ThreadPool;

struct SimplifyOptions {
  int64_t target_triangles = 100000;  // stop at or below this many
  // Refuse collapses whose quadric error (squared world distance) exceeds this; <= 0: no limit.
  double max_error = 0;
  // Refuse collapses after which a triangle's normal turns by more than this (cosine below it).
  double min_normal_cosine = 0.2;
  // Optional, one per input triangle (else empty): the weight of its plane in the quadrics of its
  // corners. A small weight makes moving the triangle cheap, so collapses spend the budget where
  // the weights are large (the bake gives triangles no photograph sees a small weight). Must be
  // positive and finite.
  std::vector<float> triangle_weights;
  ThreadPool* pool = nullptr;  // nullptr: ThreadPool::global()
};

struct SimplifyStats {
  int64_t triangles_in = 0, triangles_out = 0;
  int64_t collapses = 0, refused = 0;
  double max_error = 0;  // largest quadric error of a performed collapse, world units^2
  int passes = 0;
  double seconds = 0;
};

// Returns the simplified mesh: positions moved, indices renumbered, unused vertices dropped;
// normals recomputed (area-weighted, pointing the way the triangles face) when the input had
// normals; colours carried from the surviving vertex. Throws pleno::Error on an invalid mesh.
Mesh simplify_mesh(const Mesh& mesh, const SimplifyOptions& options, SimplifyStats* stats = nullptr);

// Area-weighted vertex normals from the triangles (counter-clockwise = outside).
void compute_vertex_normals(Mesh* mesh);

}  // namespace pleno
