// loom-make-pebbles: writes the periodic pebbles sample as an OpenVDB level set.
//
//   loom-make-pebbles OUT.vdb [--seed S] [--count N] [--voxels-per-tile V] ...
//
// Pebbles (spheres) at random places in the tile, repeated across the tile's
// sides so that the union is periodic, on a ground slab whose top is z = 0; one
// level-set grid named "pebbles", written atomically. The geometry code is in
// baker/vdb_input.cpp; this program only parses options and reports.
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "baker/vdb_input.h"

int main(int argc, char** argv) {
  loom::bake::PebblesOptions options;
  std::string out;
  CLI::App app{
      "loom-make-pebbles: write a periodic pebbles texture sample as an OpenVDB level set (grid \"pebbles\"), "
      "ready for loom-bake. Same options and seed give the same geometry."};
  app.add_option("out", out, "Output .vdb file (written atomically)")->required();
  app.add_option("--seed", options.seed, "Random seed for the pebbles' sizes and places")->capture_default_str();
  app.add_option("--count", options.count, "Pebbles per tile (1..256)")->capture_default_str();
  app.add_option("--min-radius", options.min_radius, "Smallest pebble radius, tile units")->capture_default_str();
  app.add_option("--max-radius", options.max_radius, "Largest pebble radius, tile units (<= 0.5)")
      ->capture_default_str();
  app.add_option("--sink", options.sink, "Fraction of a pebble's radius below the ground (0..0.9)")
      ->capture_default_str();
  app.add_option("--ground-thickness", options.ground_thickness, "Thickness of the ground slab under z = 0")
      ->capture_default_str();
  app.add_option("--voxels-per-tile", options.voxels_per_tile,
                 "Level-set resolution: voxels across the tile (16..512; powers of two keep the seams exact)")
      ->capture_default_str();
  app.footer(
      "Example:\n"
      "  loom-make-pebbles assets/samples/pebbles.vdb --seed 1\n"
      "  loom-bake assets/samples/pebbles.vdb ...   (the baker meshes and clips it to the tile)");
  CLI11_PARSE(app, argc, argv);

  const loom::Status status = loom::bake::write_periodic_pebbles(out, options);
  if (!status) {
    std::fprintf(stderr, "loom-make-pebbles: %s\n", status.message().c_str());
    return 1;
  }
  std::printf("%s: %d pebbles, %d voxels per tile, seed %llu\n", out.c_str(), options.count, options.voxels_per_tile,
              static_cast<unsigned long long>(options.seed));
  return 0;
}
