// Plain quads cut where other surfaces meet them (renderer/radiosity/contacts.h),
// and the transfer of links whose receiver is as wide as the two are apart
// (renderer/radiosity/transfer.cpp), against analytic form factors.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "renderer/radiosity/contacts.h"
#include "renderer/radiosity/hierarchy.h"
#include "renderer/radiosity/radiosity.h"
#include "tests/unit/renderer/test_scenes.h"

namespace loom::render {
namespace {

// A side wall x = 0 (z in [0, 6.3], y in [0, 3]) facing +x, as in the Fig. 7 room.
const Quad kSide = {Vec3(0, 0, 0), Vec3(0, 3, 0), Vec3(0, 3, 6.3f), Vec3(0, 0, 6.3f)};

float total_area(const std::vector<Quad>& pieces) {
  float a = 0;
  for (const Quad& q : pieces) a += quad_area(q);
  return a;
}

Vec3 normal_of(const Quad& q) { return normalize(cross(q[1] - q[0], q[3] - q[0])); }

TEST(Contacts, AWallEndingOnAFaceCutsIt) {
  // The back wall z = 6 runs from x = 0 to 5: its edge x = 0 lies across the side wall.
  const Quad back = {Vec3(5, 0, 6), Vec3(0, 0, 6), Vec3(0, 3, 6), Vec3(5, 3, 6)};
  const std::vector<Quad> pieces = split_at_contacts(kSide, {kSide, back}, 1e-4f, 1e-2f);
  ASSERT_EQ(pieces.size(), 2u);
  EXPECT_NEAR(total_area(pieces), quad_area(kSide), 1e-4f);
  for (const Quad& q : pieces) {
    EXPECT_GT(dot(normal_of(q), normal_of(kSide)), 0.9999f) << "a piece turned over";
    for (const Vec3& v : q) EXPECT_NEAR(v.x, 0.0f, 1e-6f);
  }
  // One piece ends at z = 6, the other starts there.
  float a = quad_area(pieces[0]), b = quad_area(pieces[1]);
  if (a < b) std::swap(a, b);
  EXPECT_NEAR(a, 3 * 6.0f, 1e-3f);
  EXPECT_NEAR(b, 3 * 0.3f, 1e-3f);
}

TEST(Contacts, HingesTouchesAndCornerCutsAreNotCuts) {
  // Walls meeting the side wall along its own edges (floor, front wall): hinges.
  const Quad floor = {Vec3(0, 0, 0), Vec3(0, 0, 6.3f), Vec3(5, 0, 6.3f), Vec3(5, 0, 0)};
  const Quad front = {Vec3(0, 0, 0), Vec3(5, 0, 0), Vec3(5, 3, 0), Vec3(0, 3, 0)};
  // A plane crossing two adjacent sides (a triangle and a pentagon).
  const Quad slant = {Vec3(-1, 0, 2), Vec3(1, 0, 2), Vec3(1, 4, -2), Vec3(-1, 4, -2)};
  // A coplanar quad; a quad touching the wall at one point only.
  const Quad coplanar = {Vec3(0, 1, 1), Vec3(0, 2, 1), Vec3(0, 2, 2), Vec3(0, 1, 2)};
  const Quad point = {Vec3(0, 1, 1), Vec3(1, 1, 1), Vec3(1, 2, 2), Vec3(0.5f, 2, 2)};
  const std::vector<Quad> pieces = split_at_contacts(kSide, {floor, front, slant, coplanar, point}, 1e-4f, 1e-2f);
  EXPECT_EQ(pieces.size(), 1u);
}

// A partition ending on the wall but only half its height: its line is carried
// on across the wall. A box standing on a floor cuts out its footprint: its
// faces at z = 1 and 2 cut the floor into three bands, its faces at x = 1 and
// 2 the middle band only (they touch the others at a point), five pieces, one
// of them under the box.
TEST(Contacts, ContactsEndingInsideAFaceAreCarriedToItsSides) {
  const Quad partition = {Vec3(0, 0, 3), Vec3(2, 0, 3), Vec3(2, 1.5f, 3), Vec3(0, 1.5f, 3)};
  EXPECT_EQ(split_at_contacts(kSide, {partition}, 1e-4f, 1e-2f).size(), 2u);
  const Quad floor = {Vec3(0, 0, 0), Vec3(0, 0, 3), Vec3(3, 0, 3), Vec3(3, 0, 0)};
  const std::vector<Quad> box = {{Vec3(1, 0, 1), Vec3(2, 0, 1), Vec3(2, 1, 1), Vec3(1, 1, 1)},
                                 {Vec3(1, 0, 2), Vec3(2, 0, 2), Vec3(2, 1, 2), Vec3(1, 1, 2)},
                                 {Vec3(1, 0, 1), Vec3(1, 0, 2), Vec3(1, 1, 2), Vec3(1, 1, 1)},
                                 {Vec3(2, 0, 1), Vec3(2, 0, 2), Vec3(2, 1, 2), Vec3(2, 1, 1)}};
  const std::vector<Quad> pieces = split_at_contacts(floor, box, 1e-4f, 1e-2f);
  ASSERT_EQ(pieces.size(), 5u);
  EXPECT_NEAR(total_area(pieces), 9.0f, 1e-4f);
  int footprint = 0;
  for (const Quad& q : pieces) {
    const Vec3 c = (q[0] + q[1] + q[2] + q[3]) * 0.25f;
    if (std::fabs(c.x - 1.5f) < 1e-4f && std::fabs(c.z - 1.5f) < 1e-4f && std::fabs(quad_area(q) - 1) < 1e-4f)
      ++footprint;
  }
  EXPECT_EQ(footprint, 1);
}

TEST(Contacts, TwoQuadsThatTogetherSpanAFaceCutIt) {
  // A divider x = 1 made of two halves meeting at z = 0.5 stands on a floor
  // [0, 2] x [0, 1]: each half meets the floor along half of the line.
  const Quad floor = {Vec3(0, 0, 0), Vec3(0, 0, 1), Vec3(2, 0, 1), Vec3(2, 0, 0)};
  const Quad a = {Vec3(1, 0, 0), Vec3(1, 1, 0), Vec3(1, 1, 0.5f), Vec3(1, 0, 0.5f)};
  const Quad b = {Vec3(1, 0, 0.5f), Vec3(1, 1, 0.5f), Vec3(1, 1, 1), Vec3(1, 0, 1)};
  const std::vector<Quad> pieces = split_at_contacts(floor, {a, b}, 1e-5f, 1e-3f);
  ASSERT_EQ(pieces.size(), 2u);
  EXPECT_NEAR(quad_area(pieces[0]), 1.0f, 1e-5f);
  EXPECT_NEAR(quad_area(pieces[1]), 1.0f, 1e-5f);
}

// A lamp (1 x 1, facing down) hanging 0.01 under a 5 x 6 ceiling cuts out its
// footprint: five pieces, one the lamp's square; hanging 0.1 under it (a
// tenth of its width, beyond kNearFraction), or tilted, it does not.
TEST(Contacts, ASurfaceCloseUnderAFaceCutsOutItsFootprint) {
  const Quad ceiling = {Vec3(0, 3, 0), Vec3(5, 3, 0), Vec3(5, 3, 6), Vec3(0, 3, 6)};
  auto lamp = [](float y, float tilt) {
    return Quad{Vec3(2, y, 2.5f), Vec3(3, y + tilt, 2.5f), Vec3(3, y + tilt, 3.5f), Vec3(2, y, 3.5f)};
  };
  const std::vector<Quad> pieces = split_at_contacts(ceiling, {lamp(2.99f, 0)}, 1e-4f, 1e-2f);
  ASSERT_EQ(pieces.size(), 5u);
  EXPECT_NEAR(total_area(pieces), 30.0f, 1e-3f);
  int footprint = 0;
  for (const Quad& q : pieces) {
    const Vec3 c = (q[0] + q[1] + q[2] + q[3]) * 0.25f;
    if (std::fabs(c.x - 2.5f) < 1e-4f && std::fabs(c.z - 3) < 1e-4f && std::fabs(quad_area(q) - 1) < 1e-4f) ++footprint;
  }
  EXPECT_EQ(footprint, 1);
  EXPECT_EQ(split_at_contacts(ceiling, {lamp(2.9f, 0)}, 1e-4f, 1e-2f).size(), 1u);
  EXPECT_EQ(split_at_contacts(ceiling, {lamp(2.99f, -0.2f)}, 1e-4f, 1e-2f).size(), 1u);
}

TEST(Contacts, PiecesStopAtTheCap) {
  // 100 fins standing across a long floor.
  const Quad floor = {Vec3(0, 0, 0), Vec3(0, 0, 1), Vec3(101, 0, 1), Vec3(101, 0, 0)};
  std::vector<Quad> fins;
  for (int k = 1; k <= 100; ++k) {
    const float x = float(k);
    fins.push_back({Vec3(x, 0, 0), Vec3(x, 1, 0), Vec3(x, 1, 1), Vec3(x, 0, 1)});
  }
  const std::vector<Quad> pieces = split_at_contacts(floor, fins, 1e-4f, 1e-2f);
  EXPECT_EQ(pieces.size(), kMaxContactPieces);
  EXPECT_NEAR(total_area(pieces), quad_area(floor), 1e-3f);
}

// Two unit squares facing each other at distance 1, the upper one emitting Le,
// the lower one black: the lower one's mean irradiance is pi Le F with
// F = 0.199825 (Howell's catalogue, C-11, a = b = c = 1). At eps = 1 nothing
// refines, so this is one link's transfer: from the receiver's four quadrant
// centres it read 4.0% high; sampled by 64 points, 0.2%.
TEST(Transfer, FacingSquaresAtTheirWidthApartMatchTheAnalyticFormFactor) {
  const std::string text = R"({
    "camera": {"eye": [0.5, 0.5, -2], "look_at": [0.5, 0.5, 0], "width": 4, "height": 4},
    "materials": {"black": {"albedo": [0, 0, 0]}, "lamp": {"albedo": [0, 0, 0], "emission": [1, 1, 1]}},
    "objects": [
      {"type": "quad", "material": "black", "vertices": [[0, 0, 0], [0, 0, 1], [1, 0, 1], [1, 0, 0]]},
      {"type": "quad", "material": "lamp", "vertices": [[0, 1, 0], [1, 1, 0], [1, 1, 1], [0, 1, 1]]}
    ]})";
  const Scene scene = test::parse_or_die(text);
  RadiosityOptions o;
  o.eps = 1;
  o.visibility_rays = 8;
  const RadiositySolution sol = test::solve_or_die(scene, o);
  ASSERT_EQ(sol.patch_count(), 2u);
  double e = 0, area = 0;
  for (const RadiosityLeaf& l : sol.leaves())
    if (l.root == 0) {
      e += double(l.irradiance_front.mean()) * double(l.area);
      area += double(l.area);
    }
  const double f = e / area / kPiD;
  std::printf("facing unit squares at distance 1: F = %.5f (analytic 0.199825)\n", f);
  EXPECT_NEAR(f / 0.199825, 1.0, 0.005);
}

}  // namespace
}  // namespace loom::render
