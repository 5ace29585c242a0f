# Google Benchmark targets (not tests: run by hand, results quoted in the README).
file(GLOB LOOM_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(LOOM_BENCH_SOURCES)
  add_executable(loom_bench ${LOOM_BENCH_SOURCES})
  target_link_libraries(loom_bench PRIVATE loom_renderer loom_baker benchmark::benchmark)
  target_compile_definitions(loom_bench PRIVATE LOOM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  loom_target_defaults(loom_bench)
endif()
