// Step 3, the transfer of one link (renderer/radiosity/transfer.h).
#include <cmath>
#include <vector>

#include "renderer/radiosity/form_factor.h"
#include "renderer/radiosity/solver.h"
#include "renderer/ray_offset.h"

namespace loom::render {
namespace {

// Receiver points for the transfer: the node's quadrant centres (depth 0), or
// theirs recursively (4^(depth+1) points), each with its share of the area.
// Each point also names the node's quadrant it lies in (`top`, or its own
// quadrant at the first level).
struct ReceiverPoint {
  Quadrant at;
  int quadrant = 0;
};
void receiver_points(RadiosityNode n, int depth, float weight, int top, std::vector<ReceiverPoint>& out) {
  for (int q = 0; q < 4; ++q) {
    const Quadrant qd = quadrant_of(n, q);
    const int quadrant = top < 0 ? q : top;
    if (depth == 0) {
      out.push_back({{qd.u, qd.v, weight * qd.weight}, quadrant});
      continue;
    }
    RadiosityNode sub = n;
    sub.size = 0.5f * n.size;
    sub.u0 = n.u0 + float(q & 1) * sub.size;
    sub.v0 = n.v0 + float(q >> 1) * sub.size;
    receiver_points(sub, depth - 1, weight * qd.weight, quadrant, out);
  }
}

// How finely a receiver is sampled: the point-to-polygon form factor peaks
// where the receiver is nearest the emitter, so its mean over the receiver is
// not its mean over four points once the receiver is about as wide as the two
// are apart (two unit squares facing at distance 1: +4.0% from four points,
// +1.0% from 16, +0.2% from 64; sharing an edge at 90 degrees: -1.0%, -0.2%,
// -0.06%).
int receiver_depth(const RadiosityNode& r, Vec3 receiver_centre, Vec3 emitter_centre) {
  const float distance = length(emitter_centre - receiver_centre);
  const float width = std::sqrt(r.area);
  if (!(distance > 0) || width >= distance) return 2;
  return width >= 0.35f * distance ? 1 : 0;
}

}  // namespace

// The unoccluded transfer from the emitter's four quadrants to the receiver's
// points (exact point-to-polygon form factors at 4, 16 or 64 points, or the
// disk approximation of docs/design.md §6 at the quadrant centres), times the
// visibility fraction; the shares from what lands on each receiver quadrant.
RadiositySolver::Link RadiositySolver::make_link(uint32_t receiver, uint32_t emitter) {
  const Node& r = nodes_[receiver];
  const Node& e = nodes_[emitter];
  Link link;
  link.emitter = emitter;
  const std::array<Vec3, 4>& rq = nodes_[r.root].corners;
  const std::array<Vec3, 4>& eq = nodes_[e.root].corners;
  std::array<std::array<Vec3, 4>, 4> cells;  // the emitter's quadrants, as polygons
  if (options_.form_factors == FormFactorRule::kPolygon)
    for (int ei = 0; ei < 4; ++ei) {
      const float h = 0.5f * e.size;
      const float u0 = e.u0 + float(ei & 1) * h, v0 = e.v0 + float(ei >> 1) * h;
      cells[size_t(ei)] = {bilerp(eq, u0, v0), bilerp(eq, u0 + h, v0), bilerp(eq, u0 + h, v0 + h),
                           bilerp(eq, u0, v0 + h)};
    }
  std::vector<ReceiverPoint> points;
  const int depth =
      options_.form_factors == FormFactorRule::kPolygon ? receiver_depth(r, centroid(r), centroid(e)) : 0;
  receiver_points(r, depth, 1.0f, -1, points);
  // The unoccluded transfer landing on each receiver quadrant (summed over
  // classes), for the link's shares.
  std::array<float, 4> landing{}, quadrant_weight{};
  for (int q = 0; q < 4; ++q) quadrant_weight[size_t(q)] = quadrant_of(r, q).weight;
  for (const ReceiverPoint& point : points) {
    const Quadrant& rqd = point.at;
    const Vec3 x = bilerp(rq, rqd.u, rqd.v);
    float& land = landing[size_t(point.quadrant)];
    if (options_.form_factors == FormFactorRule::kPolygon) {
      const int b = dot(e.normal, x - e.corners[0]) >= 0 ? 0 : 1;
      for (int ei = 0; ei < 4; ++ei) {
        const float front = rqd.weight * point_polygon_form_factor(x, r.normal, cells[size_t(ei)]);
        const float back = rqd.weight * point_polygon_form_factor(x, -r.normal, cells[size_t(ei)]);
        link.transfer[ei][0][b] += front;
        link.transfer[ei][1][b] += back;
        land += front + back;
      }
      continue;
    }
    for (int ei = 0; ei < 4; ++ei) {
      const Quadrant eqd = quadrant_of(e, ei);
      const float disk_area = eqd.weight * e.area;
      const Vec3 y = bilerp(eq, eqd.u, eqd.v);
      const Vec3 d = y - x;
      const float r2 = dot(d, d);
      if (!(r2 > 0)) continue;
      const float inv_r = 1.0f / std::sqrt(r2);
      const float cos_r = dot(r.normal, d) * inv_r;
      const float cos_e = -dot(e.normal, d) * inv_r;
      if (cos_r == 0 || cos_e == 0) continue;
      const float value = disk_area * std::fabs(cos_r) * std::fabs(cos_e) / (kPi * r2 + disk_area);
      link.transfer[ei][cos_r > 0 ? 0 : 1][cos_e > 0 ? 0 : 1] += rqd.weight * value;
      land += rqd.weight * value;
    }
  }
  // Shares: each quadrant's mean transfer over the node's mean (their
  // area-weighted mean is 1).
  const float total = landing[0] + landing[1] + landing[2] + landing[3];
  if (total > 0)
    for (int q = 0; q < 4; ++q)
      link.share[size_t(q)] = quadrant_weight[size_t(q)] > 0 ? landing[size_t(q)] / (quadrant_weight[size_t(q)] * total) : 1.0f;
  if (link.is_zero()) return link;
  const Vec3 dc = centroid(e) - centroid(r);
  link.r_bin = uint16_t(bin_toward(r, dc));
  link.e_bin = uint16_t(bin_toward(e, -dc));
  if (options_.visibility_rays == 0) return link;
  // Visibility per (receiver side, emitter side) class: what the front of a
  // receiver sees of an emitter can be open while its back is walled in.
  Rng rng(options_.seed, (uint64_t(receiver) << 32) | emitter);
  float visible[2][2] = {{0, 0}, {0, 0}};
  int cast[2][2] = {{0, 0}, {0, 0}};
  for (int k = 0; k < options_.visibility_rays; ++k) {
    const float r1 = rng.uniform(), r2 = rng.uniform();
    const Vec2 xu = uniform_uv(r, r1, r2);
    const float r3 = rng.uniform(), r4 = rng.uniform();
    const Vec2 yu = uniform_uv(e, r3, r4);
    const Vec3 x = bilerp(rq, xu.x, xu.y);
    const Vec3 y = bilerp(eq, yu.x, yu.y);
    const Vec3 d = y - x;
    const int a = dot(r.normal, d) >= 0 ? 0 : 1;
    const int b = dot(e.normal, d) <= 0 ? 0 : 1;
    const Vec3 from = offset_ray_origin(x, a == 0 ? r.normal : -r.normal, scene_.scale());
    const Vec3 to = offset_ray_origin(y, b == 0 ? e.normal : -e.normal, scene_.scale());
    ++cast[a][b];
    visible[a][b] += transmission(from, to, link.through_holes);
  }
  visibility_rays += uint64_t(options_.visibility_rays);
  const float total_visible = visible[0][0] + visible[0][1] + visible[1][0] + visible[1][1];
  const float overall = total_visible / float(options_.visibility_rays);
  // A coarse link that no ray got through may still be partly open: keep its
  // unoccluded transfer for the oracle so that it is refined, not dropped.
  const bool coarse = r.depth + e.depth < kCoarseDepth;
  for (int a = 0; a < 2; ++a)
    for (int b = 0; b < 2; ++b) {
      const float v = cast[a][b] > 0 ? visible[a][b] / float(cast[a][b]) : overall;
      if (coarse && v == 0) link.hidden[a][b] = link.total(a, b);
      for (int q = 0; q < 4; ++q) link.transfer[q][a][b] *= v;
    }
  return link;
}

}  // namespace loom::render
