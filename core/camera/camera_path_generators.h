#pragma once
// Camera paths Pleno makes: an orbit, a forward-facing spiral, a walk along the training cameras.
#include <Eigen/Core>
#include <vector>

#include "core/camera/camera_path_spline.h"

namespace pleno {

// Camera-to-world pose at eye looking at target; `up` is the world direction that appears up in
// the image (must not be parallel to the view direction).
Pose look_at_pose(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up);

struct OrbitOptions {
  Eigen::Vector3d centre{0, 0, 0};
  Eigen::Vector3d up{0, 0, 1};
  double radius = 4.0;           // distance from the centre, world units
  double elevation_deg = 25.0;   // above the plane through the centre normal to up
  double start_azimuth_deg = 0;  // measured from the first horizontal axis towards the second
  int keys = 36;                 // keys on the circle (a loop)
  double duration = 6.0;         // seconds for one revolution
  double fov_y = 0.6911;         // radians
};
// One counter-clockwise (about up) revolution, every key looking at the centre. With as many keys
// as frames, every rendered frame is a key (exactly on the circle).
CameraPath orbit_path(const OrbitOptions& options);

struct SpiralOptions {
  int rotations = 2;
  double z_rate = 0.5;        // oscillations along the view axis per rotation
  double radius_scale = 1.0;  // times the 90th-percentile camera offsets from their mean
  double focus_distance = 0;  // 0: distance from the mean camera to `focus` along its view axis
  Eigen::Vector3d focus{0, 0, 0};
  int keys_per_rotation = 24;
  double duration = 8.0;
  double fov_y = 0.6911;
};
// Forward-facing (LLFF-style) spiral around the average of `cameras` (mean centre, mean axes made
// orthonormal), looking at the focus point on its view axis. A loop. Throws with no cameras.
CameraPath spiral_path(const std::vector<Pose>& cameras, const SpiralOptions& options);

struct TrainPathOptions {
  int max_keys = 0;  // 0: every camera; else every k-th camera of the chain, at most this many
  double duration = 10.0;
  double fov_y = 0.6911;  // used where fov_y per camera is not given
};
// Keys at the cameras, ordered by a greedy nearest-neighbour chain starting at the camera farthest
// from their centroid; key times proportional to the distance travelled. An open path.
CameraPath training_cameras_path(const std::vector<Pose>& cameras, const std::vector<double>& fov_y,
                                 const TrainPathOptions& options);

// The greedy nearest-neighbour order used above (indices into centres).
std::vector<int> nearest_neighbour_chain(const std::vector<Eigen::Vector3d>& centres);

}  // namespace pleno
