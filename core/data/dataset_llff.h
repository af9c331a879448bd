#pragma once
// LLFF forward-facing captures (Mildenhall et al. 2019, the NeRF "real forward-facing" scenes):
//   DIR/poses_bounds.npy   N x 17 float64 (or float32), C order: per image a 3 x 5 matrix
//                          [c0 c1 c2 | t | hwf] row-major, then the near and far depth bounds.
//                          c0, c1, c2 are the camera's down, right and backwards axes in the
//                          world, t its centre, hwf = (height, width, focal) of the full-size images.
//   DIR/images/            the images, sorted by name (row i = i-th image);
//   DIR/images_4/, images_8/ (optional) copies shrunk by 4 and 8.
// DatasetOptions::downscale K uses DIR/images_K when it exists (as the images are, no further
// shrinking), else DIR/images shrunk by K. Intrinsics: pinhole, focal scaled by the image width /
// w, principal point at the image centre. OpenGL camera-to-world = [c1, -c0, c2 | t] (right, up,
// back), as the NeRF code's reordering.
//
// Normalisation (forward-facing cameras hardly converge, so the COLMAP loaders' look-at centre
// does not apply): the mean camera up onto +Z; the centre is the camera centroid moved along the
// mean viewing direction by the mean of (near + far) / 2; the scale puts the cameras at a mean
// distance kCaptureCameraRadius (4) from it, so the content between the bounds lies within 4 of
// the centre; the box is the default capture box (kCaptureDefaultAabbScale unless
// DatasetOptions::aabb_scale). Pleno has no NDC or scene contraction: content far beyond the
// far bound is not modelled.
//
// Every DatasetOptions::holdout_every-th image is a test view (LLFF's convention is every 8th).
// Errors name the file and the entry: not an .npy (magic), unsupported dtype or Fortran order, a
// shape other than N x 17, data shorter than the shape (truncated), non-finite values, bounds not
// 0 < near < far, rows differing from the image count, images whose aspect differs from hwf.
#include <string>
#include <vector>

#include "core/data/dataset.h"
#include "core/data/dataset_io.h"

namespace pleno {

struct NpyArray {
  std::vector<size_t> shape;
  std::vector<double> data;  // C order, converted to double
};
// Reads a float32/float64 little-endian .npy file (format versions 1-3).
NpyArray read_npy(const std::string& path);

bool is_llff_dataset(const std::string& spec);
Dataset load_llff_dataset(const std::string& spec, const DatasetOptions& options = {});

}  // namespace pleno
