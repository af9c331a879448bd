# Headless GUI tests: the viewer driven by a script under Xvfb with Mesa's llvmpipe. Correctness
# only (it starts, trains, the view changes, every render mode and inspector draws something, a
# bad dataset shows an error and the app keeps running, it exits 0); performance is bench/'s job.
find_program(PLENO_XVFB_RUN xvfb-run)
if(NOT PLENO_XVFB_RUN)
  message(STATUS "xvfb-run not found: GUI tests are not registered (apt install xvfb xauth)")
  return()
endif()

set(PLENO_GUI_ENV "LIBGL_ALWAYS_SOFTWARE=1;GALLIUM_DRIVER=llvmpipe;LP_NUM_THREADS=1")
if(PLENO_SANITIZE)
  # Sanitizer build: ASan's memory-error checks and UBSan stay on in the GUI tests, leak checking
  # is off there. Every GUI run reports 112 bytes in two calloc'd blocks at exit whose caller lies
  # in a library unloaded by then (the GL driver, which GLX closes at glfwTerminate): LSan names
  # it "<unknown module>" or the nearest mapped one (libubsan, at a different offset in each
  # process), so no suppression can name it. The other tests, `pleno` included, check leaks.
  list(APPEND PLENO_GUI_ENV "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1")
endif()
set(PLENO_XVFB_ARGS -a -s "-screen 0 1600x1000x24")

function(pleno_gui_test name script)
  add_test(NAME ${name}
    COMMAND ${PLENO_XVFB_RUN} ${PLENO_XVFB_ARGS} $<TARGET_FILE:pleno> view builtin:default
            --script ${CMAKE_CURRENT_SOURCE_DIR}/${script} --width 1280 --height 800
            --screenshot-dir ${CMAKE_CURRENT_BINARY_DIR}/${name})
  set_tests_properties(${name} PROPERTIES TIMEOUT 150 ENVIRONMENT "${PLENO_GUI_ENV}" LABELS gui
    RUN_SERIAL TRUE)
endfunction()

pleno_gui_test(gui_viewer_smoke smoke.script)
pleno_gui_test(gui_bad_dataset bad_dataset.script)
# bad_dataset.script loads this: a transforms.json whose first camera is mirrored.
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/bad_dataset_reflection/transforms.json
  "{\"fl_x\": 20, \"w\": 16, \"h\": 12, \"frames\": [{\"file_path\": \"images/0.png\", "
  "\"transform_matrix\": [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 4], [0, 0, 0, 1]]}]}\n")
# A training step that throws (core/util/fault_injection.h) shows the error; the viewer keeps running.
pleno_gui_test(gui_step_fault step_fault.script)
set_property(TEST gui_step_fault APPEND PROPERTY ENVIRONMENT "PLENO_FAULT_STEP_AFTER=3")
# The camera-path editor: keys, orbit, save/reload, a video counted by ffprobe, cancel, bad output.
pleno_gui_test(gui_camera_path camera_path.script)
# Renders on a loaded machine: untrained models march dense rays.
set_tests_properties(gui_camera_path PROPERTIES TIMEOUT 300)
# Without ffmpeg a video render ends with a message; the viewer goes on.
pleno_gui_test(gui_camera_path_no_ffmpeg camera_path_no_ffmpeg.script)
set_property(TEST gui_camera_path_no_ffmpeg APPEND PROPERTY ENVIRONMENT "PLENO_FFMPEG=/nonexistent/pleno/ffmpeg")

# The dataset's sparse point cloud is drawn and toggles; a corrupt PLY is a message. The fixture
# writes the datasets (points_dataset.cmake) with pleno make-scene.
add_test(NAME gui_point_cloud_data
  COMMAND ${CMAKE_COMMAND} -DPLENO=$<TARGET_FILE:pleno> -DDIR=${CMAKE_CURRENT_BINARY_DIR}/points_data
          -P ${CMAKE_CURRENT_SOURCE_DIR}/points_dataset.cmake)
set_tests_properties(gui_point_cloud_data PROPERTIES FIXTURES_SETUP gui_points LABELS gui)
pleno_gui_test(gui_point_cloud point_cloud.script)
set_tests_properties(gui_point_cloud PROPERTIES FIXTURES_REQUIRED gui_points)

# Photos dropped on the window import with COLMAP (the real program, on 36 photos of the built-in
# scene written by make-scene --photos), show their cameras live, then load and train.
add_test(NAME gui_import_data
  COMMAND ${CMAKE_COMMAND} -DPLENO=$<TARGET_FILE:pleno> -DDIR=${CMAKE_CURRENT_BINARY_DIR}/import_data
          -P ${CMAKE_CURRENT_SOURCE_DIR}/import_dataset.cmake)
set_tests_properties(gui_import_data PROPERTIES FIXTURES_SETUP gui_import LABELS gui)
pleno_gui_test(gui_import import.script)
set_tests_properties(gui_import PROPERTIES FIXTURES_REQUIRED gui_import TIMEOUT 600)

# Not a test: regenerates the committed screenshots/ (cmake --build BUILD --target gui_screenshots).
# The scene is first trained headlessly for 150 s so the pictures show a formed scene on a busy
# 2-core machine; the viewer then resumes training from that snapshot while it takes them. It runs
# in this build folder with relative names, so the panels show screenshots_pretrain/snapshot.pleno
# and not where the build happened to be (the viewer also shows paths inside the working folder
# relative to it, ui/display_path.h).
add_custom_target(gui_screenshots
  COMMAND $<TARGET_FILE:pleno> train builtin:default --seconds 150 --out screenshots_pretrain
  COMMAND ${CMAKE_COMMAND} -E env ${PLENO_GUI_ENV}
          ${PLENO_XVFB_RUN} ${PLENO_XVFB_ARGS} $<TARGET_FILE:pleno> view screenshots_pretrain/snapshot.pleno
          --script ${CMAKE_CURRENT_SOURCE_DIR}/screenshots.script --width 1280 --height 800
          --screenshot-dir ${CMAKE_SOURCE_DIR}/screenshots
  COMMAND ${CMAKE_COMMAND} -E env ${PLENO_GUI_ENV}
          ${PLENO_XVFB_RUN} ${PLENO_XVFB_ARGS} $<TARGET_FILE:pleno> view builtin:default
          --script ${CMAKE_CURRENT_SOURCE_DIR}/curves.script --width 1280 --height 800
          --screenshot-dir ${CMAKE_SOURCE_DIR}/screenshots
  COMMAND ${CMAKE_COMMAND} -E env ${PLENO_GUI_ENV}
          ${PLENO_XVFB_RUN} ${PLENO_XVFB_ARGS} $<TARGET_FILE:pleno> view screenshots_pretrain/snapshot.pleno
          --script ${CMAKE_CURRENT_SOURCE_DIR}/path_screenshot.script --width 1280 --height 800
          --screenshot-dir ${CMAKE_SOURCE_DIR}/screenshots
  COMMAND ${CMAKE_COMMAND} -E env ${PLENO_GUI_ENV}
          ${PLENO_XVFB_RUN} ${PLENO_XVFB_ARGS} $<TARGET_FILE:pleno> view screenshots_pretrain/snapshot.pleno
          --script ${CMAKE_CURRENT_SOURCE_DIR}/baked_screenshot.script --width 1280 --height 800
          --screenshot-dir ${CMAKE_SOURCE_DIR}/screenshots
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
  DEPENDS pleno VERBATIM USES_TERMINAL)

# Not a test: UI frame time and preview fps while training (run: cmake --build BUILD --target gui_bench).
add_custom_target(gui_bench
  COMMAND ${CMAKE_COMMAND} -E env ${PLENO_GUI_ENV}
          ${PLENO_XVFB_RUN} ${PLENO_XVFB_ARGS} $<TARGET_FILE:pleno> view builtin:default
          --script ${CMAKE_CURRENT_SOURCE_DIR}/bench.script --width 1280 --height 800
          --screenshot-dir ${CMAKE_CURRENT_BINARY_DIR}/gui_bench
  DEPENDS pleno VERBATIM USES_TERMINAL)

# The baked renderer's GL checks (tests/ui/test_baked_gl.cpp: a constant-colour ball shows its
# colour at every covered pixel; the frame follows the CPU formula) with a display.
add_test(NAME gui_baked_gl
  COMMAND ${PLENO_XVFB_RUN} ${PLENO_XVFB_ARGS} $<TARGET_FILE:pleno_ui_tests> --gtest_filter=BakedGl.*)
set_tests_properties(gui_baked_gl PROPERTIES TIMEOUT 120 ENVIRONMENT "${PLENO_GUI_ENV}" LABELS gui RUN_SERIAL TRUE)
# Bake for fly-through in the viewer: a briefly trained built-in scene is baked on the bake
# thread, the Baked mode draws it and the frame is read back; a second bake is cancelled.
add_test(NAME gui_bake_snapshot
  COMMAND $<TARGET_FILE:pleno> train builtin:default --steps 120 --final-views 1
          --out ${CMAKE_CURRENT_BINARY_DIR}/gui_bake_snapshot)
set_tests_properties(gui_bake_snapshot PROPERTIES TIMEOUT 300 FIXTURES_SETUP gui_bake_snapshot LABELS gui)
add_test(NAME gui_bake
  COMMAND ${PLENO_XVFB_RUN} ${PLENO_XVFB_ARGS} $<TARGET_FILE:pleno> view
          ${CMAKE_CURRENT_BINARY_DIR}/gui_bake_snapshot/snapshot.pleno
          --script ${CMAKE_CURRENT_SOURCE_DIR}/bake.script --width 1280 --height 800
          --screenshot-dir ${CMAKE_CURRENT_BINARY_DIR}/gui_bake)
set_tests_properties(gui_bake PROPERTIES TIMEOUT 300 ENVIRONMENT "${PLENO_GUI_ENV}" LABELS gui RUN_SERIAL TRUE
  FIXTURES_REQUIRED gui_bake_snapshot)
