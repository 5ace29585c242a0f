# libFuzzer targets (LOOM_FUZZ=ON with clang; tools/fuzz builds and runs them).
foreach(target pack_reader scene_parser obj ply)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_libraries(fuzz_${target} PRIVATE loom_formats)
  target_compile_definitions(fuzz_${target} PRIVATE LOOM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
  loom_target_defaults(fuzz_${target})
endforeach()
