cmake_minimum_required(VERSION 3.25)

# Loom: bakes periodic texture samples into BTF packs and renders scenes that use
# them (hierarchical radiosity + final gathering), with a reference path tracer.
project(loom VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE OFF)

find_program(LOOM_CCACHE ccache)
if(LOOM_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${LOOM_CCACHE})
endif()

# Sanitizers (CMakePresets.json: asan, tsan; tools/sanitize runs the suite under one):
#   LOOM_SANITIZE=address  AddressSanitizer + UndefinedBehaviorSanitizer (ON means address)
#   LOOM_SANITIZE=thread   ThreadSanitizer
set(LOOM_SANITIZE "" CACHE STRING "Sanitizers for Loom's own targets: address (ASan+UBSan), thread (TSan), or empty")
option(LOOM_BUILD_BENCHMARKS "Build the Google Benchmark targets" ON)
option(LOOM_FUZZ "Build the libFuzzer targets of tests/fuzz (clang; implies LOOM_SANITIZE=address)" OFF)
if(LOOM_SANITIZE STREQUAL "ON")
  set(LOOM_SANITIZE address)
elseif(LOOM_SANITIZE STREQUAL "OFF")
  set(LOOM_SANITIZE "")
endif()
if(LOOM_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "LOOM_FUZZ needs clang: configure with CXX=clang++ (cmake --preset asan, tools/fuzz)")
  endif()
  if(LOOM_SANITIZE STREQUAL "")
    set(LOOM_SANITIZE address)
  elseif(NOT LOOM_SANITIZE STREQUAL "address")
    message(FATAL_ERROR "LOOM_FUZZ runs under AddressSanitizer; it cannot be combined with LOOM_SANITIZE=${LOOM_SANITIZE}")
  endif()
endif()

# Project-wide warnings, applied to Loom's own targets only (see loom_target_defaults).
add_library(loom_warnings INTERFACE)
target_compile_options(loom_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
  -Wnon-virtual-dtor -Wcast-align -Wunused -Woverloaded-virtual -Wnull-dereference
  -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough)
if(LOOM_SANITIZE STREQUAL "address")
  target_compile_options(loom_warnings INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer
    -fno-sanitize-recover=all)
  target_link_options(loom_warnings INTERFACE -fsanitize=address,undefined)
elseif(LOOM_SANITIZE STREQUAL "thread")
  # oneTBB's header templates (tbb::detail) are left uninstrumented: their tasks are
  # handed between threads inside the uninstrumented libtbb. TBB tells TSan of its
  # hand-offs through ITT (TBB_USE_PROFILING_TOOLS=2, TBB_USE_ASSERT=1 and the
  # collector loom_tsan_itt that every program links; tests/sanitizers/tsan_itt.cpp).
  target_compile_options(loom_warnings INTERFACE -fsanitize=thread -fno-omit-frame-pointer
    -fsanitize-ignorelist=${PROJECT_SOURCE_DIR}/tests/sanitizers/tsan-ignorelist.txt)
  target_compile_definitions(loom_warnings INTERFACE TBB_USE_PROFILING_TOOLS=2 TBB_USE_ASSERT=1)
  # --no-as-needed: programs call nothing in the collector; its constructor and
  # libtbb's dlopen use it.
  target_link_options(loom_warnings INTERFACE -fsanitize=thread "LINKER:--no-as-needed")
  target_link_libraries(loom_warnings INTERFACE loom_tsan_itt)
elseif(NOT LOOM_SANITIZE STREQUAL "")
  message(FATAL_ERROR "LOOM_SANITIZE must be address, thread or empty, not '${LOOM_SANITIZE}'")
endif()
if(LOOM_FUZZ)
  # Coverage instrumentation everywhere; only the fuzz_* executables link libFuzzer's main.
  target_compile_options(loom_warnings INTERFACE -fsanitize=fuzzer-no-link)
endif()

include(cmake/dependencies.cmake)

enable_testing()

add_subdirectory(common)
add_subdirectory(formats)
add_subdirectory(baker)
add_subdirectory(renderer)
add_subdirectory(tools)
if(LOOM_SANITIZE STREQUAL "thread")
  add_subdirectory(tests/sanitizers)
endif()
add_subdirectory(tests)
