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

// The heightfield sample and its periodic tracer over the slab [0, 0.3].
Result<PeriodicTracer> heightfield_tracer(std::vector<Vec3>& positions, std::vector<uint32_t>& indices) {
  heightfield(positions, indices);
  return PeriodicTracer::build(positions, indices, 0.0f, 0.3f);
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
  auto tracer = heightfield_tracer(positions, indices);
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

// Proves the tiling ends where the quad does: the explicit form holds the
// quad's tiles and nothing past its edges, so a grazing ray that enters the
// slab near an edge and runs out past it touching nothing must leave through
// the side (and go on in the scene), as the explicit form says, not hit the
// tiles the periodic tracer would find beyond. Before, virtual ray tracing
// (and its occlusion rays) ran on through the infinite tiling: near a wire
// grid's corner with a wicker wall, the wicker's occlusion rays toward a
// panel beside it met wicker that is not there.
TEST(TileMap, VirtualRayTracingEndsAtTheQuadsEdge) {
  std::vector<Vec3> positions;
  std::vector<uint32_t> indices;
  auto tracer = heightfield_tracer(positions, indices);
  ASSERT_TRUE(tracer) << tracer.message();
  const TileMap map({Vec3(0, 0, 1), Vec3(3, 0, 1), Vec3(3, 2, 1), Vec3(0, 2, 1)}, kM, kN);
  auto device = RayDevice::create();
  ASSERT_TRUE(device) << device.message();
  RayScene explicit_form(*device);
  place_explicit(map, positions, indices, explicit_form);
  Rng rng(7);
  int rays = 0, agree = 0, sides = 0, hits = 0;
  for (int k = 0; k < 2000; ++k) {
    // From just above the slab over the last column, outward (+x) and down at 3-25 degrees.
    const int j = int(rng.uniform_below(kN));
    const Vec3 start = map.world_from_tile(kM - 1, j, Vec3(rng.uniform(), 0.1f + 0.8f * rng.uniform(), 0.31f));
    const float down = (3.0f + 22.0f * rng.uniform()) * kPi / 180.0f;
    Ray ray;
    ray.origin = start;
    ray.dir = normalize(Vec3(std::cos(down), 0.2f * (rng.uniform() - 0.5f), -std::sin(down)));
    const VirtualHit h = trace_virtual(map, kM - 1, j, *tracer, ray);
    const Hit reference = explicit_form.intersect(ray);
    ++rays;
    if (h.end == TraceEnd::kExitSide) ++sides;
    const bool virtual_hit = h.end == TraceEnd::kHit;
    if (reference.valid()) ++hits;
    if (virtual_hit != reference.valid()) continue;
    if (virtual_hit && length(h.point - (ray.origin + ray.dir * reference.t)) > 0.01f * map.tile_size()) continue;
    ++agree;
  }
  std::printf("grazing rays at the quad's edge: %d, %d agree with the explicit form, %d hit it, %d left through the "
              "side\n",
              rays, agree, hits, sides);
  EXPECT_GT(sides, rays / 10);
  EXPECT_GT(hits, rays / 10);
  EXPECT_GE(double(agree), 0.99 * double(rays));
}

// Proves a ray bounded by max_distance stops there: the hit it would make
// beyond is not reported (kExitSide at max_distance), one within is, the same
// as unbounded; visibility agrees.
TEST(PeriodicTracer, MaxDistanceEndsTheRayThroughTheSide) {
  std::vector<Vec3> positions;
  std::vector<uint32_t> indices;
  auto tracer = heightfield_tracer(positions, indices);
  ASSERT_TRUE(tracer) << tracer.message();
  const Vec3 origin(0.5f, 0.5f, 0.29f), dir = normalize(Vec3(1, 0.3f, -0.08f));
  const PeriodicHit far = tracer->trace(origin, dir);
  ASSERT_EQ(far.end, TraceEnd::kHit);
  ASSERT_GT(far.distance, 0.5f);  // several cells along
  const PeriodicHit cut = tracer->trace(origin, dir, 0.5f * far.distance);
  EXPECT_EQ(cut.end, TraceEnd::kExitSide);
  EXPECT_FLOAT_EQ(cut.distance, 0.5f * far.distance);
  const PeriodicHit beyond = tracer->trace(origin, dir, 2.0f * far.distance);
  EXPECT_EQ(beyond.end, TraceEnd::kHit);
  EXPECT_FLOAT_EQ(beyond.distance, far.distance);
  EXPECT_EQ(beyond.triangle, far.triangle);
  EXPECT_EQ(tracer->visibility(origin, dir, 0.5f * far.distance).end, TraceEnd::kExitSide);
  EXPECT_EQ(tracer->visibility(origin, dir, 2.0f * far.distance).end, TraceEnd::kHit);
  // A bound past where the ray leaves the slab's face changes nothing.
  const Vec3 up = normalize(Vec3(0.2f, 0.1f, 1));
  EXPECT_EQ(tracer->trace(Vec3(0.5f, 0.5f, 0.29f), up, 10.0f).end, TraceEnd::kExitFront);
}

// Proves the edge distance on a rectangle of 3 x 2 tiles, and that the
// unclamped map keeps points beyond the quad beyond its tiles.
TEST(TileMap, DistanceToTheEdgeAndTheUnclampedMap) {
  const TileMap map({Vec3(0, 0, 1), Vec3(3, 0, 1), Vec3(3, 2, 1), Vec3(0, 2, 1)}, kM, kN);
  EXPECT_FLOAT_EQ(map.distance_to_edge(1, 0, Vec3(0.5f, 0.5f, 0), Vec3(1, 0, 0)), 1.5f);
  EXPECT_FLOAT_EQ(map.distance_to_edge(1, 0, Vec3(0.5f, 0.5f, 0), Vec3(-1, 0, 0)), 1.5f);
  EXPECT_FLOAT_EQ(map.distance_to_edge(1, 0, Vec3(0.5f, 0.5f, 0), Vec3(0, -1, 0)), 0.5f);
  EXPECT_NEAR(map.distance_to_edge(1, 1, Vec3(0.5f, 0.5f, 0), normalize(Vec3(1, 1, 0))), std::sqrt(2.0f) * 0.5f, 1e-6f);
  EXPECT_TRUE(std::isinf(map.distance_to_edge(1, 1, Vec3(0.5f, 0.5f, 0), Vec3(0, 0, 1))));
  const Vec3 beyond = map.tile_from_world_unclamped(2, 0, Vec3(3.5f, -0.25f, 1.2f));
  EXPECT_NEAR(beyond.x, 1.5f, 1e-5f);
  EXPECT_NEAR(beyond.y, -0.25f, 1e-5f);
  EXPECT_NEAR(beyond.z, 0.2f, 1e-5f);
  const Vec3 clamped = map.tile_from_world(2, 0, Vec3(3.5f, -0.25f, 1.2f));
  EXPECT_NEAR(clamped.x, 1.0f, 1e-5f);
  EXPECT_NEAR(clamped.y, 0.0f, 1e-5f);
}

}  // namespace
}  // namespace loom::render
