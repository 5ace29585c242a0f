# loom_baker: sample preparation (CGAL, OpenVDB), the virtual goniophotometer,
# shadow maps and F_i, plus the loom-bake program. Depends on loom_formats; never
# on the renderer. Its sources arrive with the baker issue; until then the target
# is an interface so the house keeps its shape.
file(GLOB LOOM_BAKER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(FILTER LOOM_BAKER_SOURCES EXCLUDE REGEX ".*/main\\.cpp$")
if(LOOM_BAKER_SOURCES)
  add_library(loom_baker STATIC ${LOOM_BAKER_SOURCES})
  target_link_libraries(loom_baker PUBLIC loom_formats)
  loom_target_defaults(loom_baker)
else()
  add_library(loom_baker INTERFACE)
  target_link_libraries(loom_baker INTERFACE loom_formats)
endif()
