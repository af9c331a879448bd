# Writes every shaders/*.glsl into one header as `constexpr const char* k_shader_<name>`.
file(GLOB shaders "${SRC_DIR}/*.glsl")
set(out "// Generated from shaders/*.glsl by shaders/embed.cmake. Do not edit.\n#pragma once\n")
foreach(s ${shaders})
  get_filename_component(name ${s} NAME_WE)
  file(READ ${s} body)
  string(APPEND out "constexpr const char* k_shader_${name} = R\"PLENO_GLSL(${body})PLENO_GLSL\";\n")
endforeach()
file(WRITE ${OUT} "${out}")
