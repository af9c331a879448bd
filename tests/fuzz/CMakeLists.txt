# Fuzz targets (see tests/fuzz/fuzz_targets.h).
#   every build:  fuzz_regression runs each target over its committed corpus (ctest
#                 fuzz_regression_<target>); fuzz_make_corpus regenerates the seeds.
#   PLENO_FUZZ:   fuzz_<target> libFuzzer binaries (clang; ./test.sh --fuzz SECONDS).
set(PLENO_FUZZ_TARGETS transforms colmap image exr snapshot)
set(PLENO_FUZZ_CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus)

add_library(pleno_fuzz_targets STATIC fuzz_util.cpp fuzz_transforms.cpp fuzz_colmap.cpp fuzz_image.cpp
  fuzz_snapshot.cpp)
target_compile_options(pleno_fuzz_targets PRIVATE ${PLENO_WARNINGS})
target_link_libraries(pleno_fuzz_targets PUBLIC pleno_core)

add_executable(fuzz_make_corpus make_corpus.cpp)
target_compile_options(fuzz_make_corpus PRIVATE ${PLENO_WARNINGS})
target_link_libraries(fuzz_make_corpus PRIVATE pleno_core)

if(PLENO_FUZZ)
  foreach(t ${PLENO_FUZZ_TARGETS})
    add_executable(fuzz_${t} libfuzzer_entry.cpp)
    target_compile_definitions(fuzz_${t} PRIVATE PLENO_FUZZ_TARGET="${t}")
    target_link_libraries(fuzz_${t} PRIVATE pleno_fuzz_targets)
    target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  endforeach()
else()
  add_executable(fuzz_regression regression_main.cpp)
  target_compile_options(fuzz_regression PRIVATE ${PLENO_WARNINGS})
  target_link_libraries(fuzz_regression PRIVATE pleno_fuzz_targets)
  foreach(t ${PLENO_FUZZ_TARGETS})
    add_test(NAME fuzz_regression_${t} COMMAND fuzz_regression ${t} ${PLENO_FUZZ_CORPUS}/${t})
    set_tests_properties(fuzz_regression_${t} PROPERTIES TIMEOUT 300)
  endforeach()
endif()
