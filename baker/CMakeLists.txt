# loom_baker: sample preparation (CGAL, OpenVDB), the virtual goniophotometer,
# shadow maps and F_i, plus the loom-bake program. Depends on loom_formats; never
# on the renderer. CGAL and OpenVDB stay inside the few files named below so the
# rest rebuilds fast.
file(GLOB LOOM_BAKER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(FILTER LOOM_BAKER_SOURCES EXCLUDE REGEX ".*/main\\.cpp$")
add_library(loom_baker STATIC ${LOOM_BAKER_SOURCES})
target_link_libraries(loom_baker PUBLIC loom_formats)
loom_target_defaults(loom_baker)
