find_package(GTest REQUIRED)
include(GoogleTest)

# Unit tests of core/, one executable, each TEST registered with ctest.
file(GLOB_RECURSE PLENO_CORE_TESTS CONFIGURE_DEPENDS core/*.cpp)
add_executable(pleno_core_tests ${PLENO_CORE_TESTS})
target_compile_options(pleno_core_tests PRIVATE ${PLENO_WARNINGS})
# OpenEXR: the bad-input corpus (tests/bad_input_corpus.h) writes deep and multi-part files.
target_link_libraries(pleno_core_tests PRIVATE pleno_core GTest::gtest_main OpenEXR::OpenEXR)
target_compile_definitions(pleno_core_tests PRIVATE
  PLENO_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  PLENO_SHARED_DATA_DIR="${CMAKE_SOURCE_DIR}/../shared/data")
gtest_discover_tests(pleno_core_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# Tests that run the pleno binary as a user would (exit codes, files written).
file(GLOB PLENO_APP_TESTS CONFIGURE_DEPENDS app/*.cpp)
add_executable(pleno_cli_tests ${PLENO_APP_TESTS})
target_compile_options(pleno_cli_tests PRIVATE ${PLENO_WARNINGS})
target_link_libraries(pleno_cli_tests PRIVATE pleno_core GTest::gtest_main OpenEXR::OpenEXR)
target_compile_definitions(pleno_cli_tests PRIVATE PLENO_BINARY="$<TARGET_FILE:pleno>"
  PLENO_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(pleno_cli_tests pleno)
gtest_discover_tests(pleno_cli_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# core/ must never include GL, GLFW or ImGui.
add_test(NAME core_has_no_gl_includes
  COMMAND ${CMAKE_COMMAND} -DCORE_DIR=${CMAKE_SOURCE_DIR}/core -P ${CMAKE_CURRENT_SOURCE_DIR}/check_core_no_gl.cmake)
# core/'s folders form a DAG (docs/ARCHITECTURE.md): each may include only the folders below it.
add_test(NAME core_folder_rule
  COMMAND ${CMAKE_COMMAND} -DCORE_DIR=${CMAKE_SOURCE_DIR}/core -P ${CMAKE_CURRENT_SOURCE_DIR}/check_core_layers.cmake)

# Unit tests of ui/'s logic without a window: the render thread's progression, the camera
# controller, the path editor's edits and actions, the script language and its verb tables.
if(PLENO_BUILD_UI)
  file(GLOB PLENO_UI_TESTS CONFIGURE_DEPENDS ui/*.cpp)
  add_executable(pleno_ui_tests ${PLENO_UI_TESTS})
  target_compile_options(pleno_ui_tests PRIVATE ${PLENO_WARNINGS})
  # glfw: the key codes of ui/gl.h (no window is opened).
  target_link_libraries(pleno_ui_tests PRIVATE pleno_ui glfw GTest::gtest_main)
  target_compile_definitions(pleno_ui_tests PRIVATE PLENO_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  gtest_discover_tests(pleno_ui_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 LABELS ui)
endif()

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/gui/CMakeLists.txt AND PLENO_BUILD_UI)
  add_subdirectory(gui)
endif()
