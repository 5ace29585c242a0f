# The tsan preset's ITT collector (tsan_itt.cpp). Not instrumented and without
# loom_warnings: it is linked into every Loom program through loom_warnings.
add_library(loom_tsan_itt SHARED tsan_itt.cpp)
target_link_libraries(loom_tsan_itt PRIVATE ${CMAKE_DL_LIBS})

# The canary: a real race between TBB tasks is reported, ordinary loops are not
# (tsan_canary.cpp). Their TSan options are set here so that a plain ctest runs
# them as tools/sanitize does.
add_executable(tsan_canary tsan_canary.cpp)
target_link_libraries(tsan_canary PRIVATE TBB::tbb)
loom_target_defaults(tsan_canary)
set(loom_canary_env "TSAN_OPTIONS=halt_on_error=1:atexit_sleep_ms=0")
add_test(NAME tsan_canary.clean COMMAND tsan_canary clean)
set_tests_properties(tsan_canary.clean PROPERTIES ENVIRONMENT "${loom_canary_env}" LABELS sanitizers)
add_test(NAME tsan_canary.race COMMAND tsan_canary race)
set_tests_properties(tsan_canary.race PROPERTIES ENVIRONMENT "${loom_canary_env}" LABELS sanitizers
  PASS_REGULAR_EXPRESSION "WARNING: ThreadSanitizer: data race")
