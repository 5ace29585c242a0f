# Third-party dependencies, all Debian 12 packages (see README "Dependencies").
# Order matters: the CONFIG finds for TBB, Imath and OpenEXR run before OpenVDB's
# module folder (which ships stale FindTBB/FindOpenEXR) joins CMAKE_MODULE_PATH.
find_package(Threads REQUIRED)
find_package(TBB CONFIG REQUIRED COMPONENTS tbb)
find_package(embree 3.13 CONFIG REQUIRED)
find_package(Imath CONFIG REQUIRED)
find_package(OpenEXR CONFIG REQUIRED)
find_package(FlatBuffers CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(fmt CONFIG REQUIRED)
find_package(tinyobjloader CONFIG REQUIRED)
find_package(GTest CONFIG REQUIRED)
if(LOOM_BUILD_BENCHMARKS)
  find_package(benchmark CONFIG REQUIRED)
endif()

# xxHash ships no CMake package in Debian 12: header + libxxhash.so.
find_path(XXHASH_INCLUDE_DIR xxhash.h REQUIRED)
find_library(XXHASH_LIBRARY xxhash REQUIRED)
add_library(loom_xxhash INTERFACE)
target_include_directories(loom_xxhash SYSTEM INTERFACE ${XXHASH_INCLUDE_DIR})
target_link_libraries(loom_xxhash INTERFACE ${XXHASH_LIBRARY})

# stb (PNG writing) is header-only under /usr/include/stb.
find_path(STB_INCLUDE_DIR stb_image_write.h PATH_SUFFIXES stb REQUIRED)
add_library(loom_stb INTERFACE)
target_include_directories(loom_stb SYSTEM INTERFACE ${STB_INCLUDE_DIR})

# Applies Loom's defaults to one of its own targets.
function(loom_target_defaults target)
  target_link_libraries(${target} PRIVATE loom_warnings)
endfunction()
