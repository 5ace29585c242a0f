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

option(LOOM_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(LOOM_BUILD_BENCHMARKS "Build the Google Benchmark targets" ON)

# Project-wide warnings, applied to Loom's own targets only (see loom_target_defaults).
add_library(loom_warnings INTERFACE)
target_compile_options(loom_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
  -Wnon-virtual-dtor -Wcast-align -Wunused -Woverloaded-virtual -Wnull-dereference
  -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough)
if(LOOM_SANITIZE)
  target_compile_options(loom_warnings INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  target_link_options(loom_warnings INTERFACE -fsanitize=address,undefined)
endif()

option(LOOM_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only; instruments every Loom target)" OFF)
if(LOOM_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "LOOM_FUZZ needs clang: configure with CXX=clang++ (tools/fuzz does)")
  endif()
  target_compile_options(loom_warnings INTERFACE -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  target_link_options(loom_warnings INTERFACE -fsanitize=address,undefined)
endif()

include(cmake/dependencies.cmake)

enable_testing()

add_subdirectory(common)
add_subdirectory(formats)
add_subdirectory(baker)
add_subdirectory(renderer)
add_subdirectory(tools)
add_subdirectory(tests)
