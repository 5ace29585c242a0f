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

# CGAL (header-only, Polygon_mesh_processing) and OpenVDB, for sample preparation
# in the baker only. CGAL::CGAL adds -frounding-math to whatever links it, so only
# the small loom_baker_cgal library links it (PRIVATE). OpenVDB ships a Find
# module whose folder also holds stale FindTBB/FindOpenEXR: it joins
# CMAKE_MODULE_PATH here, after the CONFIG finds of TBB, Imath and OpenEXR above,
# and it needs Boost iostreams (libboost-iostreams-dev).
find_package(CGAL CONFIG REQUIRED)
find_path(LOOM_OPENVDB_MODULE_DIR FindOpenVDB.cmake
  PATHS /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/cmake/OpenVDB /usr/local/lib/cmake/OpenVDB /usr/lib/cmake/OpenVDB
  NO_DEFAULT_PATH REQUIRED)
list(APPEND CMAKE_MODULE_PATH ${LOOM_OPENVDB_MODULE_DIR})
find_package(OpenVDB REQUIRED COMPONENTS openvdb)
