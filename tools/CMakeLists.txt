# Command-line tools that drive the libraries: loom-pack (formats) and
# loom-compare (common).
add_executable(loom-pack pack/main.cpp)
target_link_libraries(loom-pack PRIVATE loom_formats CLI11::CLI11)
loom_target_defaults(loom-pack)

add_executable(loom-compare compare/main.cpp)
target_link_libraries(loom-compare PRIVATE loom_common CLI11::CLI11)
loom_target_defaults(loom-compare)
