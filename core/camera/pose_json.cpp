#include "core/camera/pose_json.h"

#include <Eigen/LU>
#include <cmath>

#include "core/util/log.h"

namespace pleno {

using json = nlohmann::json;

Pose parse_pose_matrix(const JsonField& at, const PoseMatrixLayout& layout) {
  const json& m = at.value();
  std::string layouts = "array of 4 rows";
  if (layout.three_rows) layouts = "array of 3 or 4 rows";
  if (layout.flat) layouts += ", or 16 numbers row-major";
  Eigen::Matrix4d mat = Eigen::Matrix4d::Identity();
  auto entry = [&](const json& v, int r, int c) {
    const std::string where = "entry [" + std::to_string(r) + "][" + std::to_string(c) + "]";
    if (!v.is_number()) at.fail("expected numbers; " + where + " is " + v.dump());
    mat(r, c) = v.get<double>();
    if (!std::isfinite(mat(r, c))) at.fail("expected finite numbers; " + where + " is not");
  };
  if (layout.flat && m.is_array() && m.size() == 16) {
    for (int i = 0; i < 16; ++i) entry(m[size_t(i)], i / 4, i % 4);
  } else if (m.is_array() && (m.size() == 4 || (layout.three_rows && m.size() == 3))) {
    for (size_t r = 0; r < m.size(); ++r) {
      if (!m[r].is_array() || m[r].size() != 4)
        at.fail("expected a 4x4 matrix; row " + std::to_string(r) + " is not an array of 4 numbers");
      for (int c = 0; c < 4; ++c) entry(m[r][size_t(c)], int(r), c);
    }
  } else {
    at.fail("expected a 4x4 matrix (" + layouts + ")");
  }
  const Eigen::Vector4d last = mat.row(3);
  if ((last - Eigen::Vector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-6)
    at.fail(strprintf("last row is [%g, %g, %g, %g]; expected [0, 0, 0, 1]", last[0], last[1], last[2], last[3]));
  const Eigen::Matrix3d rot = mat.topLeftCorner<3, 3>();
  const double det = rot.determinant();
  const double off = (rot.transpose() * rot - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const char* expected = "; expected a rigid camera-to-world transform (orthonormal rotation, no scale or mirror)";
  if (std::abs(det) < 1e-6) at.fail(strprintf("rotation is singular (determinant %g)%s", det, expected));
  if (det < 0) at.fail(strprintf("rotation is a reflection (determinant %g)%s", det, expected));
  if (off > 1e-3)
    at.fail(strprintf("rotation is not orthonormal (|R^T R - I| up to %g, determinant %g)%s", off, det, expected));
  return mat.topRows<3>();
}

json pose_to_flat_json(const Pose& p) {
  json a = json::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) a.push_back(p(r, c));
  for (double x : {0.0, 0.0, 0.0, 1.0}) a.push_back(x);
  return a;
}

}  // namespace pleno
