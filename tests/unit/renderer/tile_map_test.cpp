// The one tile -> world map (renderer/tile_map.h): exact inverses, affine on
// parallelograms, and virtual ray tracing seeing the surfaces of the explicit
// scene placed by the same map, on a trapezoid (where the map is not affine:
// the affine tile frame virtual ray tracing used before, built from three of
// a tile's corners, misplaces the fourth by the tile's twist, 1/6 of a tile
// side on the quad below).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "common/embree.h"
#include "common/periodic_tracer.h"
#include "common/rng.h"
#include "renderer/gather/virtual_tracing.h"
#include "renderer/tile_map.h"

namespace loom::render {
namespace {

// A trapezoid in the plane z = 1 (not a parallelogram: v0 - v1 + v2 - v3 = (-1, 0, 0)).
const std::array<Vec3, 4> kTrapezoid = {Vec3(0, 0, 1), Vec3(3, 0, 1), Vec3(2.5f, 2, 1), Vec3(0.5f, 2, 1)};
constexpr int kM = 3, kN = 2;

// A periodic heightfield sample, z = 0.15 + 0.1 sin(2 pi x) cos(2 pi y) on a
// 6 x 6 grid (seams match), in the slab [0, 0.3].
void heightfield(std::vector<Vec3>& positions, std::vector<uint32_t>& indices) {
  constexpr int kGrid = 6;
  for (int j = 0; j <= kGrid; ++j)
    for (int i = 0; i <= kGrid; ++i) {
      const float x = float(i) / kGrid, y = float(j) / kGrid;
      positions.emplace_back(x, y, 0.15f + 0.1f * std::sin(2 * kPi * x) * std::cos(2 * kPi * y));
    }
  for (int j = 0; j < kGrid; ++j)
    for (int i = 0; i < kGrid; ++i) {
      const auto a = uint32_t(j * (kGrid + 1) + i), b = a + 1, c = a + kGrid + 2, d = a + kGrid + 1;
      indices.insert(indices.end(), {a, b, c, a, c, d});
    }
}

TEST(TileMap, InvertsItselfOnATrapezoid) {
  const TileMap map(kTrapezoid, kM, kN);
  Rng rng(7);
  for (int k = 0; k < 1000; ++k) {
    const int i = int(rng.uniform_below(kM)), j = int(rng.uniform_below(kN));
    const Vec3 t(rng.uniform(), rng.uniform(), 0.3f * rng.uniform());
    const Vec3 back = map.tile_from_world(i, j, map.world_from_tile(i, j, t));
    ASSERT_NEAR(back.x, t.x, 1e-4f) << "tile " << i << "," << j;
    ASSERT_NEAR(back.y, t.y, 1e-4f);
    ASSERT_NEAR(back.z, t.z, 1e-4f);
  }
}

TEST(TileMap, TilesShareTheirEdgesAndAreAffineOnParallelograms) {
  const TileMap trapezoid(kTrapezoid, kM, kN);
  // Tile (1, 0)'s x = 1 edge is tile (2, 0)'s x = 0 edge, at every height.
  for (float y : {0.0f, 0.3f, 1.0f})
    for (float z : {0.0f, 0.2f}) {
      const Vec3 a = trapezoid.world_from_tile(1, 0, {1, y, z}), b = trapezoid.world_from_tile(2, 0, {0, y, z});
      EXPECT_LT(length(a - b), 1e-5f);
    }
  const std::array<Vec3, 4> parallelogram = {Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(3, 1, 0.5f), Vec3(1, 1, 0.5f)};
  const TileMap map(parallelogram, 4, 2);
  const Vec3 a(0.1f, 0.8f, 0.2f), b(0.7f, 0.3f, -0.1f);
  const Vec3 mid = map.world_from_tile(2, 1, (a + b) * 0.5f);
  EXPECT_LT(length(mid - (map.world_from_tile(2, 1, a) + map.world_from_tile(2, 1, b)) * 0.5f), 1e-5f);
}

// Virtual ray tracing over tile (i, j) and the explicit form (the sample's
// triangles mapped tile by tile) hit the same surface: the same point within
// a hundredth of a tile for 99% of the rays, the same orientation.
// The explicit form: the sample's triangles placed on every tile of `map`.
void place_explicit(const TileMap& map, const std::vector<Vec3>& positions, const std::vector<uint32_t>& indices,
                    RayScene& scene) {
  std::vector<Vec3> placed;
  std::vector<uint32_t> placed_indices;
  for (int j = 0; j < kN; ++j)
    for (int i = 0; i < kM; ++i) {
      const auto base = uint32_t(placed.size());
      for (const Vec3& p : positions) placed.push_back(map.world_from_tile(i, j, p));
      for (uint32_t k : indices) placed_indices.push_back(base + k);
    }
  ASSERT_TRUE(scene.add_triangles(placed, placed_indices));
  ASSERT_TRUE(scene.commit());
}

TEST(TileMap, VirtualRayTracingSeesTheExplicitSurfaceOnATrapezoid) {
  std::vector<Vec3> positions;
  std::vector<uint32_t> indices;
  heightfield(positions, indices);
  auto tracer = PeriodicTracer::build(positions, indices, 0.0f, 0.3f);
  ASSERT_TRUE(tracer) << tracer.message();
  const TileMap map(kTrapezoid, kM, kN);
  auto device = RayDevice::create();
  ASSERT_TRUE(device) << device.message();
  RayScene explicit_form(*device);
  place_explicit(map, positions, indices, explicit_form);

  Rng rng(3);
  int rays = 0, close = 0, same_triangle = 0;
  float worst = 0;
  std::vector<float> errors;
  for (int k = 0; k < 2000; ++k) {
    // From above the quad toward a point of the slab's top, away from the quad's sides.
    const int i = int(rng.uniform_below(kM)), j = int(rng.uniform_below(kN));
    const Vec3 target_tile(0.05f + 0.9f * rng.uniform(), 0.05f + 0.9f * rng.uniform(), 0.3f);
    if ((i == 0 && target_tile.x < 0.3f) || (i == kM - 1 && target_tile.x > 0.7f) ||
        (j == 0 && target_tile.y < 0.3f) || (j == kN - 1 && target_tile.y > 0.7f))
      continue;
    const Vec3 target = map.world_from_tile(i, j, target_tile);
    const Vec3 eye(1.5f + 2 * (rng.uniform() - 0.5f), 1 + 2 * (rng.uniform() - 0.5f), 3);
    Ray ray;
    ray.origin = eye;
    ray.dir = normalize(target - eye);
    const Hit reference = explicit_form.intersect(ray);
    const VirtualHit h = trace_virtual(map, i, j, *tracer, ray);
    ASSERT_EQ(reference.valid(), h.end == TraceEnd::kHit) << "ray " << k;
    if (!reference.valid()) continue;
    ++rays;
    const Vec3 expected = ray.origin + ray.dir * reference.t;
    const float error = length(h.point - expected) / map.tile_size();
    worst = std::max(worst, error);
    errors.push_back(error);
    if (error < 0.01f) ++close;
    // The same triangle of the sample seen the same way up (the rays that
    // differ met a crease, a triangle edge, that the two forms place a little
    // apart).
    if (reference.prim_id % uint32_t(indices.size() / 3) == h.triangle) {
      ++same_triangle;
      EXPECT_GT(dot(normalize(reference.ng), h.normal), 0.99f) << "ray " << k;
    }
  }
  ASSERT_GT(rays, 500);
  std::sort(errors.begin(), errors.end());
  const float median = errors[errors.size() / 2];
  std::printf("virtual vs explicit on a trapezoid: %d rays, %d on the same triangle; distance median %.2g, 99th "
              "percentile %.2g, worst %.2g tiles\n",
              rays, same_triangle, double(median), double(errors[errors.size() * 99 / 100]), double(worst));
  EXPECT_GE(double(same_triangle), 0.98 * double(rays));
  EXPECT_LT(median, 1e-3f);
  EXPECT_GE(double(close), 0.98 * double(rays)) << "worst " << worst << " tiles";
  EXPECT_LT(worst, 0.1f);
}

}  // namespace
}  // namespace loom::render

namespace loom::render {
namespace {

// A square bar along y (x in [0.4, 0.6], z in [-0.05, 0.05]), outward normals,
// in the slab [-0.05, 0.05]: its top face lies on the slab's top.
void bar(std::vector<Vec3>& positions, std::vector<uint32_t>& indices) {
  const float x0 = 0.4f, x1 = 0.6f, z0 = -0.05f, z1 = 0.05f;
  // Four long faces, each two triangles, corners at y = 0 and y = 1.
  const std::array<std::array<Vec3, 2>, 4> rims = {{{Vec3(x0, 0, z1), Vec3(x1, 0, z1)},    // top, normal +z
                                                    {Vec3(x1, 0, z1), Vec3(x1, 0, z0)},    // right, +x
                                                    {Vec3(x1, 0, z0), Vec3(x0, 0, z0)},    // bottom, -z
                                                    {Vec3(x0, 0, z0), Vec3(x0, 0, z1)}}};  // left, -x
  for (const auto& rim : rims) {
    const auto base = uint32_t(positions.size());
    positions.push_back(rim[0]);
    positions.push_back(rim[1]);
    positions.push_back(rim[1] + Vec3(0, 1, 0));
    positions.push_back(rim[0] + Vec3(0, 1, 0));
    // (v1 - v0) x (v2 - v0) = rim x (rim + y) = rim x y: outward for these rims.
    indices.insert(indices.end(), {base, base + 1, base + 2, base, base + 2, base + 3});
  }
}

// Regression: a face lying on the slab's top (a flat top, a wire's upper side)
// sat at the very start of the traced segment, where the rounding of the
// mapped entry point put it behind the ray: the ray went on inside the bar and
// hit its faces from within (a wire grid under a lamp read 7% of the path
// tracer's radiance). Every ray from above that meets the bar must hit a face
// turned toward it, the face Embree finds on the explicit form.
TEST(TileMap, VirtualRayTracingSeesFacesOnTheSlabTop) {
  std::vector<Vec3> positions;
  std::vector<uint32_t> indices;
  bar(positions, indices);
  auto tracer = PeriodicTracer::build(positions, indices, -0.05f, 0.05f);
  ASSERT_TRUE(tracer) << tracer.message();
  // A rectangle: the map is affine there, so both forms place the bar alike.
  const TileMap map({Vec3(0, 0, 1), Vec3(3, 0, 1), Vec3(3, 2, 1), Vec3(0, 2, 1)}, kM, kN);
  auto device = RayDevice::create();
  ASSERT_TRUE(device) << device.message();
  RayScene explicit_form(*device);
  place_explicit(map, positions, indices, explicit_form);
  Rng rng(5);
  int hits = 0, facing = 0, agree = 0;
  for (int k = 0; k < 2000; ++k) {
    const int i = 1, j = int(rng.uniform_below(kN));  // the middle column: away from the quad's sides
    const Vec3 target = map.world_from_tile(i, j, Vec3(0.3f + 0.4f * rng.uniform(), 0.1f + 0.8f * rng.uniform(), 0));
    const Vec3 eye(1.5f + 2 * (rng.uniform() - 0.5f), 1 + 2 * (rng.uniform() - 0.5f), 3);
    Ray ray;
    ray.origin = eye;
    ray.dir = normalize(target - eye);
    const VirtualHit h = trace_virtual(map, i, j, *tracer, ray);
    if (h.end != TraceEnd::kHit) continue;
    ++hits;
    if (dot(h.normal, ray.dir) < 0) ++facing;
    const Hit reference = explicit_form.intersect(ray);
    if (reference.valid() && reference.prim_id % uint32_t(indices.size() / 3) == h.triangle) ++agree;
  }
  std::printf("bar on the slab top: %d hits, %d on a face turned toward the ray, %d on Embree's triangle\n", hits,
              facing, agree);
  ASSERT_GT(hits, 500);
  EXPECT_EQ(facing, hits);
  EXPECT_GE(double(agree), 0.99 * double(hits));
}

}  // namespace
}  // namespace loom::render
