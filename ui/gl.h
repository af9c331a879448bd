#pragma once
// The OpenGL 3.3 core API for ui/. Mesa's and glvnd's libGL export every core entry point, so
// prototypes are linked directly (no loader); GLFW is told not to include its own GL header.
#ifndef GL_GLEXT_PROTOTYPES
#define GL_GLEXT_PROTOTYPES 1
#endif
#include <GL/glcorearb.h>
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
