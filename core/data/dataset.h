#pragma once
// The one in-memory form every dataset becomes, whether loaded from disk (Blender, instant-ngp,
// nerfstudio, COLMAP) or generated (builtin:default).
#include <Eigen/Geometry>
#include <limits>
#include <string>
#include <vector>

#include "core/camera/camera.h"
#include "core/image/image.h"

namespace pleno {

struct View {
  std::string name;        // e.g. "train/r_0", used in reports and file names
  Intrinsics intrinsics;   // image size and lens
  Pose c2w;                // camera-to-world, OpenGL axes, world units
  // Exactly one of these holds the pixels: 8-bit sources stay 8-bit (compact), 16-bit/EXR are
  // float. Channels: 3 (RGB) or 4 (RGBA, straight alpha). Values as stored (sRGB for PNG/JPEG).
  ImageU8 image_u8;
  ImageF image_f;
  // Ground-truth depth when the source has it: [height * width], distance from the camera
  // centre along the pixel's unit ray direction, world units; +inf where the ray hits nothing.
  std::vector<float> depth;

  int width() const { return intrinsics.width; }
  int height() const { return intrinsics.height; }
  int channels() const { return image_u8.empty() ? image_f.channels : image_u8.channels; }
  // Pixel value as float in [0, 1] (channel c of pixel x, y).
  float value(int x, int y, int c) const {
    return image_u8.empty() ? image_f.at(x, y, c) : image_u8.at(x, y, c) * (1.0f / 255.0f);
  }
};

struct Dataset {
  std::string source;  // path or "builtin:default"
  std::vector<View> train, val, test;
  // Scene bounds in world units: the region the field must represent.
  Eigen::AlignedBox3d aabb{Eigen::Vector3d(-1, -1, -1), Eigen::Vector3d(1, 1, 1)};
  // Colour RGBA images are composited on for evaluation (white, as the NeRF papers).
  Eigen::Vector3f background{1.0f, 1.0f, 1.0f};
  // aabb is this many times the side of the centred region holding the content (instant-ngp's
  // aabb_scale; 1 for a bounded object): the trainer gives the occupancy grid one cascade per
  // doubling and steps coarser outside the inner region.
  double aabb_scale = 1.0;
  // Near bound of rays, world units (rays start at max(near, entry into aabb)).
  double near = 0.0;

  bool empty() const { return train.empty(); }
};

}  // namespace pleno
