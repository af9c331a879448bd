cmake_minimum_required(VERSION 3.20)
project(pleno VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(PLENO_PORTABLE "Generic x86-64-v2 build instead of -march=native" OFF)
option(PLENO_SANITIZE "AddressSanitizer + UndefinedBehaviorSanitizer build" OFF)
option(PLENO_BUILD_UI "Build the OpenGL/ImGui viewer" ON)
option(PLENO_BUILD_BENCH "Build the benchmark programs" ON)
option(PLENO_FUZZ "libFuzzer targets in tests/fuzz (clang only; ./test.sh --fuzz)" OFF)

set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")
if(PLENO_PORTABLE)
  add_compile_options(-march=x86-64-v2)
else()
  add_compile_options(-march=native)
endif()
if(PLENO_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(PLENO_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "PLENO_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  # Everything gets coverage instrumentation and ASan + UBSan; the targets link libFuzzer.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer -Wno-unknown-warning-option)
  add_link_options(-fsanitize=address,undefined)
endif()
# -Wno-restrict: GCC 12 false positive on std::string concatenation (GCC bug 105329).
set(PLENO_WARNINGS -Wall -Wextra -Wshadow=local -Wno-unused-parameter -Wno-restrict)

find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(OpenEXR REQUIRED)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(glm REQUIRED)

# ---- core: no GL, GLFW or ImGui (tests/check_core_no_gl.cmake enforces it) ----
file(GLOB_RECURSE PLENO_CORE_SOURCES CONFIGURE_DEPENDS core/*.cpp)
add_library(pleno_core STATIC ${PLENO_CORE_SOURCES} third_party/stb_image_impl.cpp)
target_include_directories(pleno_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(pleno_core SYSTEM PRIVATE /usr/include/stb)
target_compile_options(pleno_core PRIVATE ${PLENO_WARNINGS})
target_link_libraries(pleno_core PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE OpenEXR::OpenEXR PNG::PNG ZLIB::ZLIB)
set(PLENO_STB_OPTIONS -w)
if(PLENO_SANITIZE OR PLENO_FUZZ)
  # Debian 12's stb 2.27 (stb_image.h:2065, stbi__grow_buffer_unsafe) shifts by 24 - code_bits
  # after a corrupt scan has used more bits than it held (its fast AC path does not check), e.g.
  # 0u << 33 (tests/fuzz/corpus/image/crash_jpeg_shift_exponent_33.jpg, found by fuzz_image). code_bits
  # only goes negative once the scan's data has ended, and from then on stb shifts in zero bytes:
  # the value shifted is always 0 and no memory is touched, so the file decodes to garbage pixels
  # as any corrupt scan does. Upstream fixed it after 2.27 by checking the length. This one UBSan
  # check is off for the stb translation unit only; ASan and every other check stay on in it.
  list(APPEND PLENO_STB_OPTIONS -fno-sanitize=shift-exponent)
endif()
set_source_files_properties(third_party/stb_image_impl.cpp PROPERTIES COMPILE_OPTIONS "${PLENO_STB_OPTIONS}")

# ---- ui: window, panels, GL viewport ----
if(PLENO_BUILD_UI)
  find_package(glfw3 REQUIRED)
  find_package(OpenGL REQUIRED)
  pkg_check_modules(IMGUI REQUIRED IMPORTED_TARGET imgui)
  file(GLOB PLENO_UI_SOURCES CONFIGURE_DEPENDS ui/*.cpp)
  file(GLOB PLENO_SHADERS CONFIGURE_DEPENDS shaders/*.glsl)
  # Shaders are embedded as C++ raw strings so the binary runs from anywhere.
  set(PLENO_SHADER_HEADER ${CMAKE_CURRENT_BINARY_DIR}/generated/pleno_shaders.h)
  add_custom_command(OUTPUT ${PLENO_SHADER_HEADER}
    COMMAND ${CMAKE_COMMAND} -DOUT=${PLENO_SHADER_HEADER} -DSRC_DIR=${CMAKE_CURRENT_SOURCE_DIR}/shaders
            -P ${CMAKE_CURRENT_SOURCE_DIR}/shaders/embed.cmake
    DEPENDS ${PLENO_SHADERS} shaders/embed.cmake)
  add_library(pleno_ui STATIC ${PLENO_UI_SOURCES} ${PLENO_SHADER_HEADER})
  target_include_directories(pleno_ui PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
  target_compile_options(pleno_ui PRIVATE ${PLENO_WARNINGS})
  target_link_libraries(pleno_ui PUBLIC pleno_core PRIVATE glfw OpenGL::GL PkgConfig::IMGUI glm::glm)
  target_compile_definitions(pleno_ui PUBLIC PLENO_HAVE_UI=1)
endif()

# ---- the pleno executable ----
file(GLOB PLENO_APP_SOURCES CONFIGURE_DEPENDS app/*.cpp)
add_executable(pleno ${PLENO_APP_SOURCES})
target_compile_options(pleno PRIVATE ${PLENO_WARNINGS})
target_link_libraries(pleno PRIVATE pleno_core CLI11::CLI11)
if(PLENO_BUILD_UI)
  target_link_libraries(pleno PRIVATE pleno_ui)
endif()

# ---- tests ----
include(CTest)
if(BUILD_TESTING)
  add_subdirectory(tests)
  # Fuzz targets' regression runs over the committed corpus (every build); libFuzzer binaries
  # only with PLENO_FUZZ.
  add_subdirectory(tests/fuzz)
endif()

# ---- benchmarks ----
if(PLENO_BUILD_BENCH)
  add_subdirectory(bench)
endif()
