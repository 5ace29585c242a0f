// Entry point of loom_bench (every *_bench.cpp registers its benchmarks).
#include <benchmark/benchmark.h>

BENCHMARK_MAIN();
