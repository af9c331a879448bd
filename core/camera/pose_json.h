#pragma once
// Camera-to-world matrices as JSON files store them (dataset transforms, camera paths): the one
// parser and the one rigidity check, so a dataset and a camera path refuse the same matrices with
// the same words.
#include "core/camera/camera.h"
#include "core/util/json.h"

namespace pleno {

struct PoseMatrixLayout {
  bool flat = false;        // also 16 numbers, row-major (nerfstudio's camera paths)
  bool three_rows = false;  // also 3 rows of 4, the last row [0, 0, 0, 1] implied
};

// A 4x4 camera-to-world matrix at `m`: 4 rows of 4 numbers (or the layouts `layout` allows),
// finite, last row [0, 0, 0, 1], the rotation orthonormal (|R^T R - I| <= 1e-3) with determinant
// +1; the error says which (singular, reflection, scaled or sheared). Returns the top 3 rows, as
// stored (no convention change, no re-orthonormalisation).
Pose parse_pose_matrix(const JsonField& m, const PoseMatrixLayout& layout = {});

// 16 numbers, row-major, last row [0, 0, 0, 1] (the flat layout).
nlohmann::json pose_to_flat_json(const Pose& p);

}  // namespace pleno
