find_package(benchmark REQUIRED)
# Each bench/*.cpp is one program (Google Benchmark kernels or an end-to-end run).
file(GLOB PLENO_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src ${PLENO_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_compile_options(${name} PRIVATE ${PLENO_WARNINGS})
  target_link_libraries(${name} PRIVATE pleno_core benchmark::benchmark)
endforeach()
