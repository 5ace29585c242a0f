# loom_baker: sample preparation (CGAL, OpenVDB), the virtual goniophotometer,
# shadow maps and F_i, plus the loom-bake program. Depends on loom_formats; never
# on the renderer. CGAL and OpenVDB stay inside the few files named below so the
# rest rebuilds fast.
file(GLOB LOOM_BAKER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(FILTER LOOM_BAKER_SOURCES EXCLUDE REGEX ".*/main\\.cpp$")
# The CGAL files of sample preparation build in their own small library: CGAL is
# slow to compile (clipping ~75 s) and adds -frounding-math to what links it.
set(LOOM_BAKER_CGAL_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/sample_clip.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/sample_fidelity.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/sample_remesh.cpp)
list(REMOVE_ITEM LOOM_BAKER_SOURCES ${LOOM_BAKER_CGAL_SOURCES})
add_library(loom_baker_cgal STATIC ${LOOM_BAKER_CGAL_SOURCES})
target_link_libraries(loom_baker_cgal PUBLIC loom_common PRIVATE CGAL::CGAL)
loom_target_defaults(loom_baker_cgal)
# GCC's -Wnull-dereference fires inside CGAL's inlined code, where being a
# system header does not silence it (a source property, to come after the
# project's warning flags).
set_source_files_properties(${LOOM_BAKER_CGAL_SOURCES} PROPERTIES COMPILE_OPTIONS -Wno-null-dereference)

add_library(loom_baker STATIC ${LOOM_BAKER_SOURCES})
target_link_libraries(loom_baker PUBLIC loom_formats PRIVATE loom_baker_cgal OpenVDB::openvdb loom_xxhash)
loom_target_defaults(loom_baker)

add_executable(loom-bake main.cpp)
target_link_libraries(loom-bake PRIVATE loom_baker CLI11::CLI11)
loom_target_defaults(loom-bake)

# ASan+UBSan: oneTBB 2021.8's concurrent_hash_map, which OpenVDB's trees use and
# which is instantiated in this OpenVDB wrapper, static_casts its 0x3 bucket
# sentinel to a node pointer ("downcast of misaligned address 0x3", in TBB's
# header; never dereferenced). The build stops at the first UBSan report
# (-fno-sanitize-recover), where runtime suppressions cannot apply, so only this
# file is built without the alignment check (docs/sanitizers.md).
# And without the bool check: OpenVDB 10's RootNode::readTopology reads a tile's
# active flag from the file straight into a bool, so a corrupt .vdb makes
# OpenVDB load a bool that is neither 0 nor 1 (found by tools/fuzz vdb; the
# input is tests/fuzz/regressions/vdb/tile-active-byte-128).
if(LOOM_SANITIZE STREQUAL "address")
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/vdb_input.cpp PROPERTIES COMPILE_OPTIONS
    "-fno-sanitize=alignment,bool")
endif()
