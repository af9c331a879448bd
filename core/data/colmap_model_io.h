#pragma once
// The parts of a COLMAP sparse model the importer needs beyond core/data/dataset_colmap.h (which
// reads cameras and images): the 3D points (points3D.bin / points3D.txt) and writers for all
// three files in both forms (the tests round-trip through them; text and binary layouts as
// COLMAP 3.8 writes them, see https://colmap.github.io/format.html), and a PLY writer for the
// sparse point cloud of an import.
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/data/dataset_colmap.h"

namespace pleno {

struct ColmapPoint {
  uint64_t id = 0;
  Eigen::Vector3d xyz{0, 0, 0};
  uint8_t rgb[3] = {0, 0, 0};
  double error = 0;  // mean reprojection error, pixels
  uint32_t track_length = 0;  // images that observe the point (the track itself is not kept)
};

// Errors name the file and the record ("point record 12", "line 7"): truncated files, bad
// numbers, track counts that run past the end, non-finite coordinates.
std::vector<ColmapPoint> read_colmap_points_text(const std::string& path);
std::vector<ColmapPoint> read_colmap_points_binary(const std::string& path);
// points3D.bin when present, else points3D.txt; empty when the folder has neither.
std::vector<ColmapPoint> read_colmap_points(const std::string& model_dir);

// Writers (atomic: core/util/file_util.h). Images are written without 2D points, points with
// an empty track of track_length copies of (image 0, point 0) in binary and "" in text -- enough
// for the readers here and for COLMAP's own model_converter.
void write_colmap_model_text(const std::string& dir, const ColmapSparseModel& model,
                             const std::vector<ColmapPoint>& points);
void write_colmap_model_binary(const std::string& dir, const ColmapSparseModel& model,
                               const std::vector<ColmapPoint>& points);

// Binary little-endian PLY with float x y z and uchar red green blue per vertex.
void write_point_cloud_ply(const std::string& path, const std::vector<Eigen::Vector3d>& xyz,
                           const std::vector<std::array<uint8_t, 3>>& rgb);

// Reads a point cloud PLY: the vertex element (the first element) with x y z (float or double)
// and, when present, red green blue (uchar; white without them); other vertex properties of
// fixed size are skipped, elements after the vertices ignored. Formats: binary_little_endian and
// ascii. Errors name the file: missing, not a PLY, a header without x y z, list properties on
// vertices, a body shorter than the header says, non-finite coordinates.
void read_point_cloud_ply(const std::string& path, std::vector<Eigen::Vector3d>* xyz,
                          std::vector<std::array<uint8_t, 3>>* rgb);

}  // namespace pleno
