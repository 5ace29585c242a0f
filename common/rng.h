// A seeded, splittable random number generator (PCG32, O'Neill 2014).
//
// Determinism in Loom comes from giving every independent unit of work (a pixel,
// a bake cell) its own stream derived from (seed, unit index), never from the
// order in which threads run. `Rng(seed, stream)` does that; `split()` derives a
// child stream from the current state for nested work.
//
// The same seed must give the same numbers whatever the compiler: never draw
// twice in one call's arguments, `f(rng.uniform(), rng.uniform())`, whose
// evaluation order C++ leaves open (gcc goes right to left, clang left to
// right). Draw into named values first; Loom's draws the second coordinate
// first, the order gcc gave the packs and images made before this rule.
#pragma once

#include <cstdint>

namespace loom {

class Rng {
 public:
  explicit Rng(uint64_t seed = 0x853c49e6748fea9bULL, uint64_t stream = 0) { reseed(seed, stream); }

  void reseed(uint64_t seed, uint64_t stream) {
    state_ = 0;
    inc_ = (mix(stream) << 1u) | 1u;
    next_u32();
    state_ += mix(seed);
    next_u32();
  }

  uint32_t next_u32() {
    const uint64_t old = state_;
    state_ = old * 6364136223846793005ULL + inc_;
    const auto xorshifted = static_cast<uint32_t>(((old >> 18u) ^ old) >> 27u);
    const auto rot = static_cast<uint32_t>(old >> 59u);
    return (xorshifted >> rot) | (xorshifted << ((~rot + 1u) & 31u));
  }
  uint64_t next_u64() {
    const uint64_t high = next_u32();
    return (high << 32) | next_u32();
  }

  // Uniform in [0, 1), never 1.
  float uniform() {
    return static_cast<float>(next_u32() >> 8) * 0x1p-24f;
  }
  double uniform_double() { return static_cast<double>(next_u64() >> 11) * 0x1p-53; }
  // Uniform integer in [0, n), n > 0 (Lemire's nearly divisionless method, unbiased).
  uint32_t uniform_below(uint32_t n) {
    uint64_t m = uint64_t(next_u32()) * n;
    auto low = static_cast<uint32_t>(m);
    if (low < n) {
      const uint32_t threshold = (~n + 1u) % n;
      while (low < threshold) {
        m = uint64_t(next_u32()) * n;
        low = static_cast<uint32_t>(m);
      }
    }
    return static_cast<uint32_t>(m >> 32);
  }

  // An independent child generator; advances this one. The stream is drawn
  // before the seed, in every build.
  Rng split() {
    const uint64_t stream = next_u64();
    const uint64_t seed = next_u64();
    return Rng(seed, stream);
  }

  // SplitMix64 finalizer: spreads nearby seeds/streams over the whole state space.
  static uint64_t mix(uint64_t z) {
    z += 0x9e3779b97f4a7c15ULL;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }

 private:
  uint64_t state_ = 0;
  uint64_t inc_ = 1;
};

}  // namespace loom
