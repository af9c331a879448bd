#pragma once
// The whole camera-path API in one include: the spline (camera_path_spline.h), its files
// (camera_path_io.h) and the generators (camera_path_generators.h). Prefer the one you need.
#include "core/camera/camera_path_generators.h"
#include "core/camera/camera_path_io.h"
#include "core/camera/camera_path_spline.h"
