#pragma once
// Camera path files: Pleno's own JSON, nerfstudio camera_path.json and instant-ngp base_cam.json,
// read into and written from a CameraPath (core/camera/camera_path_spline.h).
//
// Pleno's own file format (version 1), times in seconds, angles in degrees:
//   {
//     "format": "pleno-camera-path", "version": 1,
//     "loop": false,              // optional, default false
//     "constant_speed": false,    // optional, default false
//     "duration": 8.0,            // loop: seconds from the first key round back to it (required
//                                 // when "loop" is true); open paths: ignored (last - first time)
//     "render": {"width": 640, "height": 480, "fps": 30},   // optional defaults for rendering
//     "keyframes": [
//       {"time": 0.0, "position": [x, y, z],
//        "rotation_wxyz": [w, x, y, z],  // camera-to-world rotation, OpenGL camera axes
//        "fov_y_deg": 40.0}              // vertical field of view
//     ]
//   }
// Positions are Pleno world coordinates (those of the dataset the snapshot was trained on).
//
// nerfstudio camera_path.json (its viewer's export, read by ns-render): "camera_path" is the list
// of rendered frames, each {"camera_to_world": 16 numbers (4x4 row-major, OpenGL axes), "fov":
// vertical degrees, "aspect"}, with "render_width", "render_height", "fps", "seconds",
// "is_cycle"; "keyframes" hold the editable keys ({"matrix", "fov", "aspect",
// "override_transition_enabled", "override_transition_sec"} with "default_transition_sec": the
// seconds from the previous key; key 0's transition closes a cycle). Reading takes the dense
// "camera_path" frames as keys (frame i at i / fps, an open path: rendering it at the file's fps
// reproduces ns-render's frames), or the "keyframes" (times from the transitions, loop from
// "is_cycle") when asked or when "camera_path" is absent. Writing gives both: the keys and the
// path sampled at its frame times. Poses are taken as Pleno world coordinates unchanged. That is
// exact for Blender-style scenes (nerfstudio's blender parser keeps the poses); captures that
// nerfstudio re-centred and scaled (its dataparser_transforms.json) live in a different world
// than Pleno's own normalisation of the same capture.
//
// instant-ngp base_cam.json: {"path": [{"R": [x, y, z, w], "T": [x, y, z], "fov": vertical
// degrees (instant-ngp's default fov axis), "scale", "slice", "aperture_size" (older files:
// "dof")}], "time": playback position in [0, 1]}. instant-ngp stores cameras in its own "ngp
// space": from a NeRF-space (transforms.json, = Pleno world for instant-ngp and Blender datasets,
// core/data/dataset_transforms.cpp) camera-to-world [R | t] it flips the camera's y and z axes
// (OpenGL -> OpenCV), maps the centre to t * scale + offset and cycles the world axes
// (x, y, z) -> (y, z, x):
//   R_ngp = P R diag(1, -1, -1),  T_ngp = P (scale t + offset),  P (x, y, z) = (y, z, x),
// with the dataset's scale and offset (instant-ngp defaults 0.33 and 0.5, NgpSpace). Reading
// applies the inverse. Keys get uniform times (seconds_per_key apart); "scale", "slice" and the
// aperture are ignored on reading and written as 1, 0, 0. instant-ngp itself plays a path as a
// uniform cubic B-spline, which passes near, not through, its keys.
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>

#include "core/camera/camera_path_spline.h"

namespace pleno {

enum class CameraPathFormat { kPleno, kNerfstudio, kInstantNgp };

struct NgpSpace {
  double scale = 0.33;
  Eigen::Vector3d offset{0.5, 0.5, 0.5};
};

struct CameraPathIoOptions {
  // nerfstudio: read the editable "keyframes" instead of the dense "camera_path" frames.
  bool nerfstudio_keyframes = false;
  NgpSpace ngp;
  double ngp_seconds_per_key = 1.0;  // instant-ngp keys get times 0, s, 2s, ...
  // Writing nerfstudio files: size and rate for the dense frames when the path has none.
  int default_width = 512, default_height = 512;
  double default_fps = 30;
};

// The format of a parsed document: "format": "pleno-camera-path" -> kPleno; "camera_path" or
// "keyframes" with "render_width"/"matrix" -> kNerfstudio; "path" of {"R", "T"} -> kInstantNgp.
// Throws pleno::Error naming `name` when it is none of them.
CameraPathFormat detect_camera_path_format(const nlohmann::json& doc, const std::string& name);
// By file extension-free content; the format of a save is chosen by the caller.
CameraPath camera_path_from_json(const nlohmann::json& doc, const std::string& name,
                                 const CameraPathIoOptions& options = {});
nlohmann::json camera_path_to_json(const CameraPath& path, CameraPathFormat format,
                                   const CameraPathIoOptions& options = {});
CameraPath load_camera_path(const std::string& file, const CameraPathIoOptions& options = {});
// Written atomically (temporary file + rename).
void save_camera_path(const std::string& file, const CameraPath& path, CameraPathFormat format,
                      const CameraPathIoOptions& options = {});
// "pleno", "nerfstudio" ("ns"), "instant-ngp" ("ngp"); throws pleno::Error otherwise.
CameraPathFormat parse_camera_path_format(const std::string& text);

}  // namespace pleno
