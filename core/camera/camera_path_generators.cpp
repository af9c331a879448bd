#include "core/camera/camera_path_generators.h"

#include <algorithm>
#include <cmath>

#include "core/util/error.h"

namespace pleno {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

}  // namespace

// ---- generators ----

Pose look_at_pose(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (eye - target).normalized();  // the camera looks down -z
  Eigen::Vector3d x = up.cross(z);
  if (x.norm() < 1e-9) x = z.unitOrthogonal().cross(z);  // up parallel to the view: any horizon
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Pose p;
  p.col(0) = x;
  p.col(1) = y;
  p.col(2) = z;
  p.col(3) = eye;
  return p;
}

CameraPath orbit_path(const OrbitOptions& o) {
  if (!(o.radius > 0) || o.keys < 2 || !(o.duration > 0) || !(o.up.norm() > 0))
    throw Error("orbit: expected radius > 0, at least 2 keys, duration > 0 and a non-zero up vector");
  const Eigen::Vector3d up = o.up.normalized();
  // Horizontal axes: e1 along world x projected (or y when up is x), e2 = up x e1.
  Eigen::Vector3d e1 = Eigen::Vector3d::UnitX() - up * up.x();
  if (e1.norm() < 1e-6) e1 = Eigen::Vector3d::UnitY() - up * up.y();
  e1.normalize();
  const Eigen::Vector3d e2 = up.cross(e1);
  const double el = o.elevation_deg * kDeg;
  CameraPath path;
  path.loop = true;
  path.loop_duration = o.duration;
  for (int i = 0; i < o.keys; ++i) {
    const double az = o.start_azimuth_deg * kDeg + 2.0 * kPi * i / o.keys;
    const Eigen::Vector3d eye =
        o.centre + o.radius * (std::cos(el) * (std::cos(az) * e1 + std::sin(az) * e2) + std::sin(el) * up);
    path.keys.push_back(CameraKey::from_pose(look_at_pose(eye, o.centre, up), o.fov_y, o.duration * i / o.keys));
  }
  return path;
}

CameraPath spiral_path(const std::vector<Pose>& cameras, const SpiralOptions& o) {
  if (cameras.empty()) throw Error("spiral: expected at least one camera to spiral around");
  if (o.rotations < 1 || o.keys_per_rotation < 2 || !(o.duration > 0))
    throw Error("spiral: expected at least one rotation, 2 keys per rotation and duration > 0");
  // Average camera: mean centre, mean axes made orthonormal.
  Eigen::Vector3d centre = Eigen::Vector3d::Zero(), back = Eigen::Vector3d::Zero(), up = Eigen::Vector3d::Zero();
  for (const Pose& p : cameras) {
    centre += p.col(3);
    back += p.col(2);
    up += p.col(1);
  }
  centre /= double(cameras.size());
  back.normalize();
  Eigen::Vector3d right = up.cross(back).normalized();
  up = back.cross(right);
  Eigen::Matrix3d axes;
  axes << right, up, back;
  // Radii: 90th percentile of the offsets along each axis (at least a small fraction of the focus
  // distance, so a single camera still spirals).
  double focus = o.focus_distance;
  if (!(focus > 0)) focus = std::max(1e-3, (centre - o.focus).dot(back));
  Eigen::Vector3d radii;
  for (int a = 0; a < 3; ++a) {
    std::vector<double> off;
    for (const Pose& p : cameras) off.push_back(std::abs((p.col(3) - centre).dot(axes.col(a))));
    std::sort(off.begin(), off.end());
    radii[a] = std::max(off[size_t(0.9 * double(off.size() - 1) + 0.5)], 0.05 * focus) * o.radius_scale;
  }
  const Eigen::Vector3d target = centre - focus * back;
  CameraPath path;
  path.loop = true;
  path.loop_duration = o.duration;
  const int n = o.rotations * o.keys_per_rotation;
  for (int i = 0; i < n; ++i) {
    const double theta = 2.0 * kPi * o.rotations * i / n;
    const Eigen::Vector3d local(std::cos(theta) * radii.x(), -std::sin(theta) * radii.y(),
                                -std::sin(theta * o.z_rate) * radii.z());
    const Eigen::Vector3d eye = centre + axes * local;
    path.keys.push_back(CameraKey::from_pose(look_at_pose(eye, target, up), o.fov_y, o.duration * i / n));
  }
  return path;
}

std::vector<int> nearest_neighbour_chain(const std::vector<Eigen::Vector3d>& c) {
  const int n = int(c.size());
  std::vector<int> order;
  if (n == 0) return order;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : c) mean += p;
  mean /= n;
  int cur = 0;
  for (int i = 1; i < n; ++i)
    if ((c[size_t(i)] - mean).squaredNorm() > (c[size_t(cur)] - mean).squaredNorm()) cur = i;
  std::vector<bool> used(size_t(n), false);
  for (int step = 0; step < n; ++step) {
    order.push_back(cur);
    used[size_t(cur)] = true;
    int best = -1;
    for (int j = 0; j < n; ++j)
      if (!used[size_t(j)] && (best < 0 || (c[size_t(j)] - c[size_t(cur)]).squaredNorm() <
                                               (c[size_t(best)] - c[size_t(cur)]).squaredNorm()))
        best = j;
    if (best < 0) break;
    cur = best;
  }
  return order;
}

CameraPath training_cameras_path(const std::vector<Pose>& cameras, const std::vector<double>& fov_y,
                                 const TrainPathOptions& o) {
  if (cameras.empty()) throw Error("training-camera path: the dataset has no training cameras");
  if (!(o.duration > 0)) throw Error("training-camera path: expected duration > 0");
  std::vector<Eigen::Vector3d> centres;
  for (const Pose& p : cameras) centres.push_back(p.col(3));
  std::vector<int> order = nearest_neighbour_chain(centres);
  if (o.max_keys > 0 && int(order.size()) > o.max_keys) {
    const int stride = (int(order.size()) + o.max_keys - 1) / o.max_keys;
    std::vector<int> kept;
    for (size_t i = 0; i < order.size(); i += size_t(stride)) kept.push_back(order[i]);
    order = kept;
  }
  // Times proportional to the distance travelled (equal steps if every camera sits in one place).
  std::vector<double> dist(order.size(), 0.0);
  for (size_t i = 1; i < order.size(); ++i)
    dist[i] = dist[i - 1] + (centres[size_t(order[i])] - centres[size_t(order[i - 1])]).norm();
  const double total = dist.back();
  CameraPath path;
  for (size_t i = 0; i < order.size(); ++i) {
    const int c = order[i];
    const double fov = size_t(c) < fov_y.size() ? fov_y[size_t(c)] : o.fov_y;
    double t = order.size() > 1 ? o.duration * double(i) / double(order.size() - 1) : 0.0;
    if (total > 1e-12) t = o.duration * dist[i] / total;
    if (i > 0 && !(t > path.keys.back().time)) continue;  // two cameras at one place: keep the first
    path.keys.push_back(CameraKey::from_pose(cameras[size_t(c)], fov, t));
  }
  return path;
}

}  // namespace pleno
