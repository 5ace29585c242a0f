# Command-line tools that drive the libraries: loom-pack (formats) and
# loom-compare (common).
add_executable(loom-pack pack/main.cpp pack/show.cpp pack/canvas.cpp)
target_link_libraries(loom-pack PRIVATE loom_formats CLI11::CLI11)
loom_target_defaults(loom-pack)

add_executable(loom-compare compare/main.cpp)
target_link_libraries(loom-compare PRIVATE loom_common CLI11::CLI11)
loom_target_defaults(loom-compare)

# loom-make-pebbles: writes the bundled periodic pebbles sample as an OpenVDB
# level set (the OpenVDB code is in baker/vdb_input.cpp).
add_executable(loom-make-pebbles samples/make_pebbles.cpp)
target_link_libraries(loom-make-pebbles PRIVATE loom_baker CLI11::CLI11)
loom_target_defaults(loom-make-pebbles)
