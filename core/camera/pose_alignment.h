#pragma once
// Comparing two sets of camera poses of the same images (e.g. an import against the poses a
// capture ships with): the reconstructions differ by a similarity transform (COLMAP's world has
// an arbitrary scale, rotation and origin), so the camera centres are aligned first by the
// least-squares similarity (Umeyama 1991: scale s, rotation R, translation t minimising
// sum |s R a_i + t - b_i|^2), then each camera is compared:
//   rotation error  = angle of R_b^T (R R_a), degrees (the camera-to-world rotations; both sets
//                     in the same camera convention);
//   centre error    = |s R c_a + t - c_b| / spread, where spread is the RMS distance of the
//                     reference centres b_i from their centroid (so 0.02 = 2% of the spread).
#include <string>
#include <vector>

#include "core/camera/camera.h"

namespace pleno {

struct Similarity {
  double scale = 1;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  Eigen::Vector3d apply(const Eigen::Vector3d& p) const { return scale * (rotation * p) + translation; }
};

// The similarity taking points a onto b (same count, at least 3, not all collinear for a unique
// answer). Throws pleno::Error when the counts differ or fewer than 3 points are given.
Similarity align_points_similarity(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b);

// Angle between two rotations in degrees, in [0, 180].
double rotation_angle_degrees(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b);

struct PoseComparison {
  Similarity alignment;             // test -> reference
  std::vector<double> rotation_deg;  // per pose
  std::vector<double> centre_rel;    // per pose, fraction of the reference spread
  double spread = 0;                 // RMS distance of the reference centres from their centroid
  double median_rotation_deg = 0, max_rotation_deg = 0;
  double median_centre_rel = 0, max_centre_rel = 0;
};

// test[i] and reference[i] are the same image's camera-to-world poses (at least 3).
PoseComparison compare_poses(const std::vector<Pose>& test, const std::vector<Pose>& reference);

double median(std::vector<double> v);

}  // namespace pleno
