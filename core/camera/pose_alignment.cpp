#include "core/camera/pose_alignment.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "core/util/error.h"

namespace pleno {

Similarity align_points_similarity(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b) {
  if (a.size() != b.size())
    throw_error("", "", "pose alignment: " + std::to_string(a.size()) + " against " + std::to_string(b.size()) +
                            " points (expected the same images in both sets)");
  if (a.size() < 3) throw_error("", "", "pose alignment: needs at least 3 common cameras");
  Eigen::Matrix3Xd A(3, long(a.size())), B(3, long(b.size()));
  for (size_t i = 0; i < a.size(); ++i) {
    A.col(long(i)) = a[i];
    B.col(long(i)) = b[i];
  }
  const Eigen::Matrix4d T = Eigen::umeyama(A, B, true);
  Similarity s;
  const Eigen::Matrix3d sr = T.topLeftCorner<3, 3>();
  s.scale = std::cbrt(sr.determinant());
  s.rotation = sr / s.scale;
  s.translation = T.topRightCorner<3, 1>();
  return s;
}

double rotation_angle_degrees(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const Eigen::Matrix3d d = a.transpose() * b;
  const double c = std::clamp((d.trace() - 1.0) / 2.0, -1.0, 1.0);
  // acos loses precision near 0: use atan2 of the sine (from the skew part) and the cosine.
  const Eigen::Vector3d w(d(2, 1) - d(1, 2), d(0, 2) - d(2, 0), d(1, 0) - d(0, 1));
  return std::atan2(0.5 * w.norm(), c) * 180.0 / M_PI;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

PoseComparison compare_poses(const std::vector<Pose>& test, const std::vector<Pose>& reference) {
  std::vector<Eigen::Vector3d> a, b;
  for (const Pose& p : test) a.push_back(p.col(3));
  for (const Pose& p : reference) b.push_back(p.col(3));
  PoseComparison c;
  c.alignment = align_points_similarity(a, b);
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const auto& p : b) centroid += p;
  centroid /= double(b.size());
  double ss = 0;
  for (const auto& p : b) ss += (p - centroid).squaredNorm();
  c.spread = std::sqrt(ss / double(b.size()));
  for (size_t i = 0; i < test.size(); ++i) {
    const Eigen::Matrix3d r = c.alignment.rotation * test[i].leftCols<3>();
    c.rotation_deg.push_back(rotation_angle_degrees(reference[i].leftCols<3>(), r));
    const double d = (c.alignment.apply(a[i]) - b[i]).norm();
    c.centre_rel.push_back(c.spread > 0 ? d / c.spread : d);
  }
  c.median_rotation_deg = median(c.rotation_deg);
  c.median_centre_rel = median(c.centre_rel);
  c.max_rotation_deg = *std::max_element(c.rotation_deg.begin(), c.rotation_deg.end());
  c.max_centre_rel = *std::max_element(c.centre_rel.begin(), c.centre_rel.end());
  return c;
}

}  // namespace pleno
