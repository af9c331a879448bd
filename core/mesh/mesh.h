#pragma once
// Indexed triangle meshes and point clouds (a mesh without triangles), their topology/geometry
// checks, and their files: binary PLY and glTF binary (.glb, through tinygltf).
#include <cstdint>
#include <string>
#include <vector>

#include "core/camera/camera.h"

namespace pleno {

struct Mesh {
  std::vector<float> positions;  // [n_vertices, 3], world units
  std::vector<float> normals;    // [n_vertices, 3], unit, pointing outside; or empty
  // [n_vertices, 3] in [0, 1], in the encoding of the field's colours (that of the training images,
  // sRGB for PNG/JPEG datasets); or empty.
  std::vector<float> colours;
  std::vector<uint32_t> indices;  // [n_triangles, 3], counter-clockwise seen from outside

  int64_t vertex_count() const { return int64_t(positions.size() / 3); }
  int64_t triangle_count() const { return int64_t(indices.size() / 3); }
  bool empty() const { return positions.empty(); }
};

struct MeshTopology {
  int64_t vertices = 0, triangles = 0, edges = 0;  // distinct undirected edges
  int64_t boundary_edges = 0;                      // used by one triangle
  int64_t non_manifold_edges = 0;                  // used by more than two triangles
  // Edges used twice in the same direction: the two triangles disagree on orientation.
  int64_t misoriented_edges = 0;
  int64_t degenerate_triangles = 0;  // a repeated vertex index
  int64_t euler_characteristic = 0;  // V - E + F over the vertices triangles use
  // Every edge shared by exactly two consistently oriented triangles (and at least one triangle).
  bool closed() const {
    return triangles > 0 && boundary_edges == 0 && non_manifold_edges == 0 && misoriented_edges == 0;
  }
};

// Edge counts by hashing; O(triangles) memory.
MeshTopology mesh_topology(const Mesh& mesh);
// Surface area (world units^2) and signed enclosed volume (divergence theorem; positive for a
// closed mesh whose triangles face outside), both summed in double.
double mesh_area(const Mesh& mesh);
double mesh_signed_volume(const Mesh& mesh);

// Connected components: triangles sharing a vertex belong together. Components are numbered by
// size, largest first.
struct MeshComponents {
  std::vector<int32_t> of_triangle;  // [n_triangles] component id
  std::vector<int64_t> triangles;    // [n_components] triangle count
};
MeshComponents mesh_components(const Mesh& mesh);
// Drops components with fewer than min_triangles triangles and the vertices only they used
// (order of the rest kept). Returns the number of components removed.
int64_t remove_small_components(Mesh* mesh, int64_t min_triangles);

// Throws pleno::Error naming `name` unless the arrays agree (sizes, indices in range).
void validate_mesh(const Mesh& mesh, const std::string& name);

// ---- PLY (binary little endian) ----
// Vertices: float x, y, z; float nx, ny, nz (when the mesh has normals); uchar red, green, blue
// (when it has colours, round(255 c)). Faces (when it has triangles): "list uchar int
// vertex_indices". Written to a temporary file and renamed. Throws pleno::Error naming the path.
void write_ply(const std::string& path, const Mesh& mesh);
// Reads binary little-endian and ASCII PLY with float/double/(u)char/(u)short/(u)int vertex
// properties x, y, z [, nx, ny, nz] [, red, green, blue] and polygon faces (fan-triangulated).
// Other properties and elements are skipped. Throws pleno::Error naming the path and the problem.
Mesh read_ply(const std::string& path);

// ---- glTF binary ----

struct GltfCamera {
  std::string name;
  Pose c2w = Pose::Identity();  // world units, OpenGL camera axes (= glTF's: looks down -z, +y up)
  double yfov = 0.6911;         // vertical field of view, radians
  double aspect = 1.0;          // width / height
  double znear = 0.01;          // world units
  double zfar = 1000.0;         // world units, > znear (glTF requires a finite far plane > znear when given)
};

// An image embedded in the glTF binary as its encoded file (PNG or JPEG bytes); decoding is the
// caller's business (core/mesh does not depend on core/image).
struct GlbImage {
  std::string name;
  std::string mime_type = "image/png";
  std::vector<uint8_t> bytes;
};

// A textured material for the mesh: TEXCOORD_0 per vertex, the images as glTF textures (texture
// i samples image i), image `base_colour` as the material's baseColorTexture (sRGB, as glTF
// says), optionally unlit (KHR_materials_unlit: viewers show the texture as it is, without
// shading), and an extension object of the caller's on the material (its name listed in
// extensionsUsed, not extensionsRequired, so viewers that do not know it still open the file).
struct GlbMaterial {
  std::vector<float> uvs;  // [n_vertices, 2], glTF convention: (0, 0) the top-left of the image
  std::vector<GlbImage> images;
  int base_colour = -1;  // index into images, or -1
  bool unlit = false;
  bool nearest_filter = false;  // magnification/minification without interpolation
  std::string extension_name;   // e.g. "PLENO_baked_radiance"; empty: none
  std::string extension_json;   // a JSON object (texture indices in it are indices into images)
};

struct GlbOptions {
  std::vector<GltfCamera> cameras;
  GlbMaterial material;  // used when it has images or uvs; else the vertex-colour material
  // Pleno worlds of Blender / NeRF-synthetic / instant-ngp scenes and the built-in scene are z-up;
  // glTF is y-up. true puts everything under a root node rotating z-up to y-up (-90 degrees about
  // x), so importers that convert glTF to z-up (Blender) show the scene as the dataset has it.
  bool z_up = true;
};

// One mesh (POSITION, NORMAL, COLOR_0, indices; TRIANGLES, or POINTS when it has no triangles)
// and one perspective camera node per camera. COLOR_0 is float linear RGB: the mesh colours are
// decoded from sRGB, as glTF requires linear vertex colours. Throws pleno::Error naming the path.
void write_glb(const std::string& path, const Mesh& mesh, const GlbOptions& options = {});

struct GlbContents {
  Mesh mesh;                        // colours re-encoded to sRGB, positions in Pleno world (the root rotation undone)
  std::vector<GltfCamera> cameras;  // c2w in Pleno world
  bool z_up = false;                // whether the root rotation was found
  // The first primitive's material: TEXCOORD_0, the file's images in order (bytes as stored),
  // base_colour = the image its baseColorTexture samples (-1: none), unlit, and the extension
  // object named `extension_name` when the caller asks read_glb for one and the material has it.
  GlbMaterial material;
};
// Reads what write_glb writes (the first mesh primitive; camera nodes at the root or under the
// root rotation node). Throws pleno::Error naming the path.
// extension_name: a material extension to return (as JSON text) in material.extension_json.
GlbContents read_glb(const std::string& path, const std::string& extension_name = "");

float srgb_to_linear(float c);
float linear_to_srgb(float c);

}  // namespace pleno
