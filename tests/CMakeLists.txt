# One GoogleTest binary per library; files under tests/unit/<library>/.
include(GoogleTest)

function(loom_test_binary name folder)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/${folder}/*.cpp)
  if(NOT sources)
    return()
  endif()
  add_executable(${name} ${sources})
  target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    LOOM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    LOOM_BINARY_DIR="${PROJECT_BINARY_DIR}")
  loom_target_defaults(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS ${folder})
endfunction()

loom_test_binary(loom_common_tests common loom_common)
loom_test_binary(loom_formats_tests formats loom_formats loom_xxhash)  # xxhash: checkpoint_file_test seals forged files
loom_test_binary(loom_baker_tests baker loom_baker)
loom_test_binary(loom_renderer_tests renderer loom_renderer)
# bake_cli_test.cpp runs loom-bake as a program.
if(TARGET loom_baker_tests AND TARGET loom-bake)
  add_dependencies(loom_baker_tests loom-bake)
endif()
# render_cli_test.cpp runs loom-render (and loom-bake for a small pack) as programs;
# gather_test.cpp's lit walls generate the pebbles with loom-make-pebbles.
if(TARGET loom_renderer_tests AND TARGET loom-render AND TARGET loom-bake)
  add_dependencies(loom_renderer_tests loom-render loom-bake)
endif()
if(TARGET loom_renderer_tests AND TARGET loom-make-pebbles)
  add_dependencies(loom_renderer_tests loom-make-pebbles)
endif()

# Checks of the repository rather than of a library (label repo): nothing
# unknown at the repository root (tools/lint root: git only, well under a
# second; skipped outside a git checkout).
add_test(NAME lint.root COMMAND ${PROJECT_SOURCE_DIR}/tools/lint root)
set_tests_properties(lint.root PROPERTIES LABELS repo SKIP_RETURN_CODE 77 TIMEOUT 30)
# tools/demo (many minutes) is not run; tests/repo/check_demo.py reads it: every
# path it announces is written by one of its commands and the reverse, names
# without stray commas. The second test proves the check catches the mangled
# lines issue 13 found (tests/repo/demo_mangled.fixture).
# (Debian's /usr/bin/python3, which tools/install-deps installs.)
add_test(NAME demo.outputs COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/repo/check_demo.py ${PROJECT_SOURCE_DIR}/tools/demo)
add_test(NAME demo.outputs.catches_mangled
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/repo/check_demo.py ${CMAKE_CURRENT_SOURCE_DIR}/repo/demo_mangled.fixture)
set_tests_properties(demo.outputs demo.outputs.catches_mangled PROPERTIES LABELS repo TIMEOUT 30)
# check_demo.py exits 1 on the fixture; with PASS_REGULAR_EXPRESSION ctest ignores
# the status, so the test passes only when both mistakes are named.
set_tests_properties(demo.outputs.catches_mangled PROPERTIES
  PASS_REGULAR_EXPRESSION "echo has 3 arguments.*'[$]out/textured_room_radiosity[.]png,' is not one plain word")

if(LOOM_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
add_subdirectory(fuzz)
# Nothing tracked points outside the repository (the project's design is
# docs/design.md; the paper is cited by authors, title and venue in README.md).
add_test(NAME repo.self_contained COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/repo/check_self_contained.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(repo.self_contained PROPERTIES LABELS repo SKIP_RETURN_CODE 77 TIMEOUT 30)
