// libFuzzer target: the .vdb input path of loom-bake (baker/vdb_input.h): the
// file read by OpenVDB, the grid chosen, the level set meshed at its zero
// crossing. OpenVDB's reader is not Loom's code, but whatever it throws must
// become a Status naming the file; a crash, a hang or an unbounded allocation
// anywhere on this path is a bug to fix or to bound before OpenVDB is called.
//
// LOOM_FUZZ_WRITE_SEED=DIR: write small valid seeds (sphere level sets, a fog
// volume, an empty level set) into DIR and exit.
#include <cstdlib>
#include <filesystem>

#include "baker/vdb_input.h"
#include "tests/fuzz/fuzz_input.h"

namespace {

void write_seeds(const std::filesystem::path& dir) {
  using loom::bake::TestGrid;
  std::filesystem::create_directories(dir);
  bool ok = true;
  ok &= bool(loom::bake::write_test_level_set(dir / "sphere.vdb", TestGrid::kSphereLevelSet, {0.5f, 0.5f, 0.0f},
                                              0.3f, 0.1f));
  ok &= bool(loom::bake::write_test_level_set(dir / "fog.vdb", TestGrid::kSphereFogVolume, {0.5f, 0.5f, 0.0f}, 0.3f,
                                              0.1f, "fog"));
  ok &= bool(loom::bake::write_test_level_set(dir / "empty.vdb", TestGrid::kEmptyLevelSet, {0.5f, 0.5f, 0.0f}, 0.3f,
                                              0.1f, "empty"));
  std::exit(ok ? 0 : 1);
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  if (const char* dir = std::getenv("LOOM_FUZZ_WRITE_SEED")) write_seeds(dir);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto mesh = loom::bake::load_vdb_level_set(loom::fuzz::write_input(data, size, "input.vdb"));
  if (mesh) (void)mesh->triangle_count();
  return 0;
}
