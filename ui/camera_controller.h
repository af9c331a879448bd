#pragma once
// The viewer's camera: orbit around a target (drag to rotate, pan, wheel to zoom) or fly
// (WASD + mouse look, Q/E down/up, wheel changes speed). Poses follow core/camera/camera.h: OpenGL
// camera axes (-z forward, +y up), world units. A pose snapped from a dataset view is kept
// exactly (roll and intrinsics included) until the user moves the camera.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <optional>

#include "core/camera/camera.h"

namespace pleno::ui {

// What the controller reads in one frame; filled by the viewer from ImGui / the script.
struct CameraInput {
  bool hovered = false;          // the pointer is over the viewport (not over a panel)
  Eigen::Vector2f mouse_delta{0, 0};  // pixels since the last frame, +y down
  bool drag_rotate = false;      // left button held on the viewport
  bool drag_pan = false;         // right/middle button, or shift + left
  float wheel = 0;               // notches, + away from the user
  // Held keys for fly mode.
  bool forward = false, back = false, left = false, right = false, down = false, up = false, fast = false;
  float viewport_height = 1;     // pixels, for pan scale
  double dt = 0;                 // seconds since the last frame
};

struct CameraState {
  Eigen::Vector3d target{0, 0, 0};  // orbit centre, world
  Eigen::Vector3d eye{0, -4, 2};    // world
  Eigen::Vector3d world_up{0, 0, 1};
  double fov_y = 0.7;               // vertical field of view, radians
  bool fly = false;
  double fly_speed = 1.0;           // world units per second
  std::optional<Pose> snapped;      // exact dataset pose while snapped
  std::optional<Intrinsics> snapped_intrinsics;
};

class CameraController {
 public:
  // Sets the home view: looking at `centre` from `distance` at a 30 degree elevation.
  void set_home(const Eigen::Vector3d& centre, double distance, const Eigen::Vector3d& world_up);
  void reset();
  // Applies one frame of input; returns true when the camera changed.
  bool update(const CameraInput& in);
  // Adopts a dataset camera exactly.
  void snap_to(const Pose& c2w, const Intrinsics& intrinsics);
  void set_fly(bool fly);
  void set_fov(double fov_y);
  void set_pose(const Eigen::Vector3d& eye, const Eigen::Vector3d& target);
  // Leaves a snapped dataset pose for the free camera at the same place and direction.
  void unsnap();

  const CameraState& state() const { return m_state; }
  bool snapped() const { return m_state.snapped.has_value(); }
  // Camera-to-world pose (OpenGL axes).
  Pose pose() const;
  // Pinhole intrinsics of a width x height image at the current field of view (or the snapped
  // view's intrinsics rescaled to that size).
  Intrinsics intrinsics(int width, int height) const;
  Eigen::Vector3d forward() const;

 private:
  void orbit(double d_yaw, double d_pitch);

  CameraState m_state;
  Eigen::Vector3d m_home_target{0, 0, 0};
  Eigen::Vector3d m_home_eye{0, -4, 2};
  double m_home_fov = 0.7;
};

// Intrinsics rescaled to a new image size (focal lengths and principal point scale with it).
Intrinsics scale_intrinsics(const Intrinsics& in, int width, int height);

// OpenGL projection (column-major) matching pinhole intrinsics exactly, so GL overlays line up
// with CPU-rendered pixels. Camera looks down -z.
Eigen::Matrix4f projection_from_intrinsics(const Intrinsics& in, float z_near, float z_far);
// World-to-camera view matrix of a camera-to-world pose.
Eigen::Matrix4f view_from_pose(const Pose& c2w);

}  // namespace pleno::ui
