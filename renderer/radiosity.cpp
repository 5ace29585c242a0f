#include "renderer/radiosity.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <utility>

#include <sys/stat.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/task_arena.h>

#include "common/bins.h"
#include "common/interrupt.h"
#include "common/mesh.h"
#include "common/rng.h"
#include "formats/pack.h"
#include "renderer/camera.h"
#include "renderer/cluster_tree.h"
#include "renderer/explicit_scene.h"
#include "renderer/form_factor.h"
#include "renderer/quad_map.h"
#include "renderer/radiosity_internal.h"
#include "renderer/ray_offset.h"

namespace loom::render {

namespace {

using Node = RadiositySolution::Node;

float quad_area(const std::array<Vec3, 4>& q) {
  return 0.5f * (length(cross(q[1] - q[0], q[2] - q[0])) + length(cross(q[2] - q[0], q[3] - q[0])));
}




// Inverts the bilinear map of `q` at a point on (or near) it by Gauss-Newton.
Vec2 invert_bilinear(const std::array<Vec3, 4>& q, Vec3 p, Vec2 start) {
  float u = start.x, v = start.y;
  for (int it = 0; it < 8; ++it) {
    const Vec3 r = bilerp(q, u, v) - p;
    const Vec3 du = bilerp_du(q, v), dv = bilerp_dv(q, u);
    const float a = dot(du, du), b = dot(du, dv), c = dot(dv, dv);
    const float g0 = dot(du, r), g1 = dot(dv, r);
    const float det = a * c - b * b;
    if (!(std::fabs(det) > 0)) break;
    const float su = (c * g0 - b * g1) / det, sv = (a * g1 - b * g0) / det;
    u = std::clamp(u - su, 0.0f, 1.0f);
    v = std::clamp(v - sv, 0.0f, 1.0f);
    if (std::fabs(su) + std::fabs(sv) < 1e-6f) break;
  }
  return {u, v};
}

// (u, v) on initial patch `root` of a hit on one of its triangles (`second`: the
// quad's triangle (v0, v2, v3)).
Vec2 root_uv(const Node& root, const Hit& hit, bool second, Vec3 point) {
  const float b1 = std::clamp(hit.u, 0.0f, 1.0f), b2 = std::clamp(hit.v, 0.0f, 1.0f);
  if (root.triangle) {
    // Barycentrics (b1, b2) of p1, p2: P(u, v) = p0 + u (1 - v) e1 + v e2.
    return {b2 < 1 ? std::clamp(b1 / (1 - b2), 0.0f, 1.0f) : 0.0f, b2};
  }
  // Exact for parallelograms; a few Newton steps make it exact for any planar quad.
  const Vec2 guess = second ? Vec2{b1, std::min(b1 + b2, 1.0f)} : Vec2{std::min(b1 + b2, 1.0f), b2};
  return invert_bilinear(root.corners, point, guess);
}

// Links between elements whose depths sum to less than this are refined on their
// unoccluded transfer when no visibility ray gets through.
constexpr int kCoarseDepth = 4;
// Cluster links whose endpoints' tree depths sum to less than this are refined,
// not dropped, when no visibility ray gets through.
constexpr int kCoarseClusterDepth = 8;
// A cluster link is a point transfer: its endpoints must lie this many radii
// apart; nearer pairs are always refined.
constexpr float kClusterSeparation = 1.0f;

}  // namespace

// A transfer from emitter node `emitter` to the node that holds the link: the
// irradiance on receiver side a per unit exitance (pi L) leaving emitter quadrant
// q's side b, in the emitter's exit bin e_bin and the receiver's incident bin r_bin.
struct RadiosityLink {
  uint32_t emitter = 0;
  uint16_t e_bin = 0, r_bin = 0;
  float transfer[4][2][2] = {};
  // Unoccluded transfer of classes no visibility ray got through on a coarse link,
  // seen only by the oracle.
  float hidden[2][2] = {};
  bool through_holes = false;  // some visibility ray crossed a textured patch
  float total(int a, int b) const {
    return transfer[0][a][b] + transfer[1][a][b] + transfer[2][a][b] + transfer[3][a][b];
  }
  bool is_zero() const {
    for (int a = 0; a < 2; ++a)
      for (int b = 0; b < 2; ++b)
        if (total(a, b) != 0 || hidden[a][b] != 0) return false;
    return true;
  }
};

class RadiositySolver {
 public:
  using Link = RadiosityLink;

  RadiositySolver(RadiositySolution& sol, const RadiosityOptions& options)
      : sol_(sol), nodes_(sol.nodes_), rad_(sol.radiance_), options_(options) {}

  std::vector<std::vector<Link>> links;
  std::vector<Rgb> gathered;  // per node at Node::offset, like the radiances
  uint64_t visibility_rays = 0;
  uint64_t texture_crossings = 0;

  const RadiosityTexture* texture_of(const Node& n) const {
    return n.texture >= 0 ? &*sol_.textures_->list[size_t(n.texture)] : nullptr;
  }
  int bin_toward(const Node& n, Vec3 d) const {
    if (n.bins == 1) return 0;
    return texture_of(n)->bins.bin_of(to_local(n, d));
  }
  Rgb* radiance(uint32_t n, int side) { return &rad_[nodes_[n].offset + size_t(side) * nodes_[n].bins]; }
  const Rgb* radiance(uint32_t n, int side) const {
    return &rad_[nodes_[n].offset + size_t(side) * nodes_[n].bins];
  }

  static void init_geometry(Node& n, const std::array<Vec3, 4>& root_corners) {
    const float u1 = n.u0 + n.size, v1 = n.v0 + n.size;
    n.corners = {bilerp(root_corners, n.u0, n.v0), bilerp(root_corners, u1, n.v0), bilerp(root_corners, u1, v1),
                 bilerp(root_corners, n.u0, v1)};
    n.area = quad_area(n.corners);
    const float uc = n.u0 + 0.5f * n.size, vc = n.v0 + 0.5f * n.size;
    const Vec3 du = bilerp_du(root_corners, vc);
    // A triangle's cells all lie in its plane: its exact normal, not the map's
    // derivatives (which vanish at the collapsed corner).
    n.normal = n.triangle ? normalize(cross(root_corners[1] - root_corners[0], root_corners[2] - root_corners[0]))
                          : normalize(cross(du, bilerp_dv(root_corners, uc)));
    // Gram-Schmidt, so the tile frame stays orthonormal on skewed quads.
    Vec3 t = du - n.normal * dot(du, n.normal);
    if (!(length(t) > 0)) t = Frame::from_normal(n.normal).s;
    n.tangent = normalize(t);
  }

  // Appends node `n` (geometry set) with its radiance storage.
  uint32_t push_node(Node n) {
    n.offset = rad_.size();
    rad_.resize(rad_.size() + 2 * size_t(n.bins));
    nodes_.push_back(n);
    return uint32_t(nodes_.size() - 1);
  }

  bool splittable(uint32_t n) const {
    const Node& node = nodes_[n];
    if (node.depth >= options_.max_depth) return false;
    return double(node.area) * 0.25 >= options_.min_area_fraction * double(nodes_[node.root].area);
  }

  void split(uint32_t n) {
    if (nodes_[n].first_child >= 0) return;
    const std::array<Vec3, 4> root_corners = nodes_[nodes_[n].root].corners;
    const auto first = static_cast<int32_t>(nodes_.size());
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i) {
        Node c = nodes_[n];
        c.depth += 1;
        c.size *= 0.5f;
        c.u0 += float(i) * c.size;
        c.v0 += float(j) * c.size;
        c.first_child = -1;
        init_geometry(c, root_corners);
        const uint32_t id = push_node(c);
        // The parent's estimate, until the next push-pull.
        std::copy_n(&rad_[nodes_[n].offset], 2 * size_t(c.bins), &rad_[nodes_[id].offset]);
      }
    nodes_[n].first_child = first;
    links.resize(nodes_.size());
  }

  // How much of the light travelling from `from` to `to` arrives
  // (RadiositySolution::transmission), passing through nothing or through the
  // patches `skip(root)` names (a cluster's own, whose occlusion its z-buffer
  // already counts); `any_skip`: whether there may be any.
  float transmission(Vec3 from, Vec3 to, bool& crossed) const {
    return transmission(from, to, crossed, [](uint32_t) { return false; }, false);
  }
  template <typename Skip>
  float transmission(Vec3 from, Vec3 to, bool& crossed, const Skip& skip, bool any_skip) const {
    uint64_t queries = 0;
    return sol_.transmission(from, to, skip, any_skip, crossed, queries);
  }

  Vec3 centroid(const Node& n) const { return node_centroid(nodes_, n); }

  // The unoccluded transfer from the emitter's four quadrants to the receiver's
  // four quadrant centres (exact point-to-polygon form factors, or the disk
  // approximation of DESIGN §6), times the visibility fraction.
  Link make_link(uint32_t receiver, uint32_t emitter) {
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
    for (int ri = 0; ri < 4; ++ri) {
      const Quadrant rqd = quadrant_of(r, ri);
      const Vec3 x = bilerp(rq, rqd.u, rqd.v);
      if (options_.form_factors == FormFactorRule::kPolygon) {
        const int b = dot(e.normal, x - e.corners[0]) >= 0 ? 0 : 1;
        for (int ei = 0; ei < 4; ++ei) {
          link.transfer[ei][0][b] += rqd.weight * point_polygon_form_factor(x, r.normal, cells[size_t(ei)]);
          link.transfer[ei][1][b] += rqd.weight * point_polygon_form_factor(x, -r.normal, cells[size_t(ei)]);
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
      }
    }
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
      const Vec3 from = offset_ray_origin(x, a == 0 ? r.normal : -r.normal, sol_.scale_);
      const Vec3 to = offset_ray_origin(y, b == 0 ? e.normal : -e.normal, sol_.scale_);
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

  // BFA: the power the link carries onto its receiver, in W (largest channel).
  double link_power(uint32_t receiver, const Link& link) const {
    double best = 0;
    for (int c = 0; c < 3; ++c) {
      double irradiance = 0;
      for (int b = 0; b < 2; ++b) {
        const double exitance = kPiD * double(radiance(link.emitter, b)[link.e_bin][c]);
        for (int a = 0; a < 2; ++a) irradiance += double(link.total(a, b) + link.hidden[a][b]) * exitance;
      }
      best = std::max(best, irradiance);
    }
    return best * double(nodes_[receiver].area);
  }

  // Adds `link` to `receiver`, or replaces it by finer links while the oracle asks;
  // the larger element is split. Returns whether anything was refined.
  bool refine_into(uint32_t receiver, Link link, double threshold) {
    if (link.is_zero() || interrupted()) return false;
    if (threshold > 0 && link_power(receiver, link) > threshold) {
      const uint32_t emitter = link.emitter;
      const bool emitter_first = nodes_[emitter].area >= nodes_[receiver].area;
      const bool can_r = splittable(receiver), can_e = splittable(emitter);
      if (can_e && (emitter_first || !can_r)) {
        split(emitter);
        const auto first = uint32_t(nodes_[emitter].first_child);
        for (uint32_t c = 0; c < 4; ++c) refine_into(receiver, make_link(receiver, first + c), threshold);
        return true;
      }
      if (can_r) {
        split(receiver);
        const auto first = uint32_t(nodes_[receiver].first_child);
        for (uint32_t c = 0; c < 4; ++c) refine_into(first + c, make_link(first + c, emitter), threshold);
        return true;
      }
    }
    links[receiver].push_back(link);
    return false;
  }

  // Re-checks every link against the oracle with the current radiances.
  bool refine_all(double threshold) {
    bool refined = false;
    const size_t count = nodes_.size();
    for (uint32_t n = 0; n < count && !interrupted(); ++n) {
      if (links[n].empty()) continue;
      std::vector<Link> old;
      old.swap(links[n]);
      for (const Link& link : old) {
        if (threshold > 0 && link_power(n, link) > threshold && (splittable(n) || splittable(link.emitter)))
          refined |= refine_into(n, link, threshold);
        else
          links[n].push_back(link);
      }
    }
    return refined;
  }

  void gather() {
    gathered.assign(rad_.size(), Rgb());
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nodes_.size()), [&](const tbb::blocked_range<size_t>& range) {
      if (interrupted()) return;
      for (size_t n = range.begin(); n != range.end(); ++n) {
        const Node& node = nodes_[n];
        Rgb* g = &gathered[node.offset];
        for (const Link& link : links[n]) {
          const Node& e = nodes_[link.emitter];
          for (int b = 0; b < 2; ++b) {
            Rgb in[2];
            if (e.first_child >= 0) {
              for (uint32_t q = 0; q < 4; ++q) {
                const Rgb le = radiance(uint32_t(e.first_child) + q, b)[link.e_bin] * kPi;
                in[0] += le * link.transfer[q][0][b];
                in[1] += le * link.transfer[q][1][b];
              }
            } else {
              const Rgb le = radiance(link.emitter, b)[link.e_bin] * kPi;
              in[0] = le * link.total(0, b);
              in[1] = le * link.total(1, b);
            }
            g[link.r_bin] += in[0];
            g[size_t(node.bins) + link.r_bin] += in[1];
          }
        }
      }
    });
  }

  // A leaf's outgoing radiance from the irradiance h arriving per side and bin.
  void shade(uint32_t n, const Rgb* h) {
    const Node& node = nodes_[n];
    Rgb* out = &rad_[node.offset];
    if (node.texture < 0) {
      out[0] = (node.emitted_exitance + node.albedo * h[0] + node.transmittance * h[1]) * kInvPi;
      out[1] = (node.albedo * h[1] + node.transmittance * h[0]) * kInvPi;
      return;
    }
    const RadiosityTexture& tx = *texture_of(node);
    const size_t count = size_t(tx.count);
    const int level = std::min(node.depth, tx.levels - 1);
    const size_t cell = tx.cell(level, node.u0 + 0.5f * node.size, node.v0 + 0.5f * node.size);
    std::fill(out, out + 2 * count, Rgb());
    for (int s = 0; s < 2; ++s) {
      const float* brdf = tx.brdf[size_t(s)][size_t(level)] + cell * count * count * 3;
      const float* btdf = tx.btdf[size_t(s)][size_t(level)] + cell * count * count * 3;
      Rgb* same = out + size_t(s) * count;
      Rgb* other = out + size_t(1 - s) * count;
      for (size_t i = 0; i < count; ++i) {
        const Rgb e = h[size_t(s) * count + i];
        if (e.is_black()) continue;
        const float* fr = brdf + i * count * 3;
        const float* ft = btdf + i * count * 3;
        for (size_t o = 0; o < count; ++o) {
          same[o] += Rgb(e.r * fr[3 * o], e.g * fr[3 * o + 1], e.b * fr[3 * o + 2]);
          other[o] += Rgb(e.r * ft[3 * o], e.g * ft[3 * o + 1], e.b * ft[3 * o + 2]);
        }
      }
    }
  }

  std::array<Rgb, 2> exitance_of(uint32_t n) const {
    const Node& node = nodes_[n];
    if (node.bins == 1) return {radiance(n, 0)[0] * kPi, radiance(n, 1)[0] * kPi};
    const RadiosityTexture& tx = *texture_of(node);
    std::array<Rgb, 2> b{};
    for (int s = 0; s < 2; ++s) {
      const Rgb* l = radiance(n, s);
      for (int o = 0; o < tx.count; ++o) b[size_t(s)] += l[o] * tx.proj[size_t(o)];
    }
    return b;
  }

  // Pushes gathered irradiance down unchanged (per side and incident bin), pulls
  // radiance up as the area-weighted mean. `change` collects the leaves'
  // relative change of exitance.
  void push_pull(uint32_t n, const Rgb* from_above, float floor, double& change) {
    const size_t values = 2 * size_t(nodes_[n].bins);
    std::vector<Rgb> h(values);
    for (size_t k = 0; k < values; ++k) h[k] = from_above[k] + gathered[nodes_[n].offset + k];
    {
      Node& node = nodes_[n];
      node.irradiance = {};
      for (size_t k = 0; k < values; ++k) node.irradiance[k < values / 2 ? 0 : 1] += h[k];
    }
    if (nodes_[n].first_child < 0) {
      const std::array<Rgb, 2> before = nodes_[n].exitance;
      shade(n, h.data());
      const std::array<Rgb, 2> after = exitance_of(n);
      for (int s = 0; s < 2; ++s)
        for (int c = 0; c < 3; ++c) {
          const float scale = std::max({std::fabs(after[size_t(s)][c]), std::fabs(before[size_t(s)][c]), floor});
          change = std::max(change, double(std::fabs(after[size_t(s)][c] - before[size_t(s)][c]) / scale));
        }
      nodes_[n].exitance = after;
      return;
    }
    std::vector<Rgb> sum(values);
    float area = 0;
    std::array<Rgb, 2> exitance{};
    for (uint32_t q = 0; q < 4; ++q) {
      const auto child = uint32_t(nodes_[n].first_child) + q;
      push_pull(child, h.data(), floor, change);
      const float a = nodes_[child].area;
      const Rgb* l = &rad_[nodes_[child].offset];
      for (size_t k = 0; k < values; ++k) sum[k] += l[k] * a;
      exitance[0] += nodes_[child].exitance[0] * a;
      exitance[1] += nodes_[child].exitance[1] * a;
      area += a;
    }
    if (area > 0) {
      Rgb* l = &rad_[nodes_[n].offset];
      for (size_t k = 0; k < values; ++k) l[k] = sum[k] / area;
      nodes_[n].exitance = {exitance[0] / area, exitance[1] / area};
    }
  }

  double push_pull_all(float floor) {
    tbb::enumerable_thread_specific<double> changes(0.0);
    tbb::parallel_for(tbb::blocked_range<uint32_t>(0, uint32_t(sol_.patch_count_)),
                      [&](const tbb::blocked_range<uint32_t>& range) {
                        double& change = changes.local();
                        std::vector<Rgb> zero;
                        for (uint32_t p = range.begin(); p != range.end(); ++p) {
                          zero.assign(2 * size_t(nodes_[p].bins), Rgb());
                          push_pull(p, zero.data(), floor, change);
                        }
                      });
    double change = 0;
    for (double c : changes) change = std::max(change, c);
    return change;
  }

  // ---------------------------------------------------------------------------
  // Clustering (Smits et al.): links between clusters of initial patches, or a
  // cluster and a (sub)patch. An endpoint id with kClusterBit set names a cluster.

  static constexpr uint32_t kClusterBit = 0x80000000u;
  static bool is_cluster(uint32_t id) { return (id & kClusterBit) != 0; }

  struct ClusterLink {
    uint32_t receiver = 0, emitter = 0;
    uint16_t w_bin = 0;   // world sphere bin of the direction emitter -> receiver
    uint16_t e_bin = 0;   // a patch emitter's exit bin toward the receiver
    uint16_t r_bin = 0;   // a patch receiver's incident bin toward the emitter
    uint8_t e_side = 0;   // a patch emitter's side facing the receiver
    float emitter_proj = 0;  // a patch emitter: area * |cos| toward the receiver (m^2)
    Vec3 w;                  // unit direction emitter centre -> receiver centre
    float geom[2] = {0, 0};  // per receiver side: irradiance per unit intensity (1/m^2), visibility included
    float bound = 0;         // upper bound of geom: no cosines, the endpoints' nearest distance
  };

  std::unique_ptr<ClusterTree> tree;
  std::unique_ptr<ClusterVisibility> cluster_vis;
  std::vector<ClusterElement> elements;       // one per initial patch
  std::vector<std::vector<ClusterLink>> cluster_in;  // per node: cluster links it receives
  std::vector<ClusterLink> cluster_rx;                // links a cluster receives

  void build_clusters() {
    elements.resize(sol_.patch_count_);
    for (size_t p = 0; p < sol_.patch_count_; ++p) {
      const Node& n = nodes_[p];
      ClusterElement& e = elements[p];
      e.corners = n.corners;
      e.normal = n.normal;
      e.area = n.area;
      e.opacity = 1;
      if (const RadiosityTexture* tx = texture_of(n)) {
        // 1 - the level-0 transparency averaged over incident bins, front side.
        double t = 0;
        for (int b = 0; b < tx->count; ++b) t += double(tx->transparency[0][0][size_t(b)]);
        e.opacity = float(1.0 - t / double(tx->count));
      }
    }
    tree = std::make_unique<ClusterTree>(ClusterTree::build(elements, 4));
    tree_depth_of_patch.assign(sol_.patch_count_, 0);
    element_position.assign(sol_.patch_count_, 0);
    for (uint32_t k = 0; k < tree->element_order().size(); ++k) element_position[tree->element_order()[k]] = k;
    area_prefix.assign(sol_.patch_count_ + 1, 0.0);
    for (size_t k = 0; k < sol_.patch_count_; ++k)
      area_prefix[k + 1] = area_prefix[k] + double(nodes_[tree->element_order()[k]].area);
    for (uint32_t c = 0; c < tree->nodes().size(); ++c)
      if (tree->nodes()[c].is_leaf())
        for (uint32_t e : tree->elements_of(c)) tree_depth_of_patch[e] = tree->nodes()[c].depth + 1;
    cluster_vis = std::make_unique<ClusterVisibility>(*tree, elements, 4, 32);
    cluster_in.resize(nodes_.size());
  }

  Vec3 cluster_centre(uint32_t c) const {
    const ClusterNode& n = tree->nodes()[c];
    return (n.lo + n.hi) * 0.5f;
  }
  float cluster_radius(uint32_t c) const {
    const ClusterNode& n = tree->nodes()[c];
    return 0.5f * length(n.hi - n.lo);
  }
  Vec3 endpoint_centre(uint32_t id) const {
    return is_cluster(id) ? cluster_centre(id & ~kClusterBit) : centroid(nodes_[id]);
  }
  float endpoint_radius(uint32_t id) const {
    if (is_cluster(id)) return cluster_radius(id & ~kClusterBit);
    const Node& n = nodes_[id];
    const Vec3 c = centroid(n);
    float r = 0;
    for (const Vec3& p : n.corners) r = std::max(r, length(p - c));
    return r;
  }
  float endpoint_area(uint32_t id) const {
    return is_cluster(id) ? tree->nodes()[id & ~kClusterBit].area : nodes_[id].area;
  }

  // A random point of an endpoint, uniform by area (over a cluster's patches).
  Vec3 endpoint_point(uint32_t id, Rng& rng) const {
    uint32_t node = id;
    if (is_cluster(id)) {
      // A member by area: the prefix sums of the areas in element order.
      const ClusterNode& c = tree->nodes()[id & ~kClusterBit];
      const double lo = area_prefix[c.first_element], hi = area_prefix[c.first_element + c.element_count];
      const double target = lo + double(rng.uniform()) * (hi - lo);
      const auto first = area_prefix.begin() + c.first_element + 1;
      const auto last = area_prefix.begin() + c.first_element + c.element_count;
      const size_t k = size_t(std::upper_bound(first, last, target) - first);
      node = tree->element_order()[c.first_element + std::min<size_t>(k, c.element_count - 1)];
    }
    const Node& n = nodes_[node];
    const float r1 = rng.uniform(), r2 = rng.uniform();
    const Vec2 uv = uniform_uv(n, r1, r2);
    return bilerp(nodes_[n.root].corners, uv.x, uv.y);
  }

  // Whether initial patch `root` belongs to endpoint `id` (a cluster's member).
  bool member_of(uint32_t id, uint32_t root) const {
    if (!is_cluster(id)) return false;
    const ClusterNode& c = tree->nodes()[id & ~kClusterBit];
    const uint32_t p = element_position[root];
    return p >= c.first_element && p < c.first_element + c.element_count;
  }

  // Visibility between two endpoints: jittered rays between their points, passing
  // through a cluster's own patches (its z-buffer counts their occlusion).
  float endpoint_visibility(uint32_t receiver, uint32_t emitter) const {
    if (options_.visibility_rays == 0) return 1.0f;
    Rng rng(options_.seed ^ 0x9e3779b97f4a7c15ull, (uint64_t(receiver) << 32) | emitter);
    const auto skip = [&](uint32_t root) { return member_of(receiver, root) || member_of(emitter, root); };
    float sum = 0;
    bool crossed = false;
    for (int k = 0; k < options_.visibility_rays; ++k) {
      Vec3 a = endpoint_point(receiver, rng), b = endpoint_point(emitter, rng);
      const Vec3 d = b - a;
      if (!(length(d) > 1e-6f * sol_.scale_)) {
        sum += 1;
        continue;
      }
      // A patch endpoint's ray leaves from the side facing the other end.
      if (!is_cluster(receiver)) {
        const Vec3 n = nodes_[receiver].normal;
        a = offset_ray_origin(a, dot(n, d) >= 0 ? n : -n, sol_.scale_);
      }
      if (!is_cluster(emitter)) {
        const Vec3 n = nodes_[emitter].normal;
        b = offset_ray_origin(b, dot(n, d) <= 0 ? n : -n, sol_.scale_);
      }
      sum += transmission(a, b, crossed, skip, true);
    }
    return sum / float(options_.visibility_rays);
  }

  ClusterLink make_cluster_link(uint32_t receiver, uint32_t emitter) {
    ClusterLink l;
    l.receiver = receiver;
    l.emitter = emitter;
    const Vec3 ce = endpoint_centre(emitter), cr = endpoint_centre(receiver);
    Vec3 w = cr - ce;
    const float dist = length(w);
    w = dist > 0 ? w / dist : Vec3(0, 0, 1);
    l.w = w;
    l.w_bin = uint16_t(cluster_vis->bins().sphere_bin_of(w));
    // Softening as the disk formula's A / pi (a cluster's area spread over its
    // bounds counts no more than its bounding sphere's cross-section).
    const float re = endpoint_radius(emitter);
    const float soft = std::min(endpoint_area(emitter) * kInvPi, re * re);
    if (!is_cluster(emitter)) {
      const Node& e = nodes_[emitter];
      const float c = dot(e.normal, w);
      l.e_side = c >= 0 ? 0 : 1;
      l.e_bin = uint16_t(bin_toward(e, w));
      l.emitter_proj = e.area * std::fabs(c);
    }
    const float v = endpoint_visibility(receiver, emitter);
    if (!is_cluster(receiver)) {
      const Node& r = nodes_[receiver];
      l.r_bin = uint16_t(bin_toward(r, -w));
      for (int q = 0; q < 4; ++q) {
        const Quadrant qd = quadrant_of(r, q);
        const Vec3 x = bilerp(nodes_[r.root].corners, qd.u, qd.v);
        const Vec3 d = ce - x;
        const float r2 = dot(d, d);
        const float c = dot(r.normal, d) / std::sqrt(std::max(r2, 1e-30f));
        l.geom[c >= 0 ? 0 : 1] += qd.weight * std::fabs(c) / (r2 + soft) * v;
      }
    } else {
      l.geom[0] = v / (dist * dist + soft);
    }
    // The bound: the endpoints' nearest possible members, facing each other.
    const float nearest = std::max(dist - endpoint_radius(receiver) - re, 0.0f);
    l.bound = v / (nearest * nearest + soft);
    return l;
  }

  // Radiant intensity (W/sr) of a link's emitter toward its receiver: a patch's
  // radiance times its projected area; a cluster's sum over its patches of
  // radiance * area * |cos| toward the link's direction, each weighted by its
  // visibility from outside the cluster (z-buffer of the direction's bin).
  Rgb emitter_intensity(const ClusterLink& l) const {
    if (!is_cluster(l.emitter)) return radiance(l.emitter, l.e_side)[l.e_bin] * l.emitter_proj;
    const uint32_t cluster = l.emitter & ~kClusterBit;
    const auto list = tree->elements_of(cluster);
    const auto vis = cluster_vis->fractions_in_bin(cluster, l.w_bin);
    Rgb sum;
    for (size_t k = 0; k < list.size(); ++k) {
      const Node& n = nodes_[list[k]];
      const float c = dot(n.normal, l.w);
      sum += sol_.radiance_toward(list[k], c >= 0 ? 0 : 1, l.w) * (n.area * std::fabs(c) * vis[k]);
    }
    return sum;
  }

  // The oracle's power for a cluster link: an upper bound of what it may carry,
  // the cosines left out (1) at both ends and the distance the nearest members
  // could have. A point transfer's cosines and distance come from the centres;
  // the endpoints' members see each other along other directions (coplanar
  // clusters see each other edge-on, their members not) and at other distances
  // (1/r^2 varies by (d+r)^2/(d-r)^2 across a cluster), so only the bound says
  // when a cluster link is safe.
  double cluster_link_power(const ClusterLink& l) const {
    Rgb i;
    if (!is_cluster(l.emitter)) {
      const Node& e = nodes_[l.emitter];
      i = radiance(l.emitter, l.e_side)[l.e_bin] * e.area;
    } else {
      const uint32_t cluster = l.emitter & ~kClusterBit;
      const auto list = tree->elements_of(cluster);
      const auto vis = cluster_vis->fractions_in_bin(cluster, l.w_bin);
      for (size_t k = 0; k < list.size(); ++k) {
        const Node& n = nodes_[list[k]];
        const float c = dot(n.normal, l.w);
        i += sol_.radiance_toward(list[k], c >= 0 ? 0 : 1, l.w) * (n.area * std::max(vis[k], 0.0f));
      }
    }
    return double(i.max_component()) * double(l.bound) * double(endpoint_area(l.receiver));
  }

  // The children of an endpoint for refinement: a cluster's sub-clusters or, for a
  // leaf cluster, its patches; a patch's quadrants (splitting it).
  std::vector<uint32_t> children_of(uint32_t id) {
    std::vector<uint32_t> out;
    if (is_cluster(id)) {
      const ClusterNode& c = tree->nodes()[id & ~kClusterBit];
      if (c.child_count > 0)
        for (uint32_t k = 0; k < c.child_count; ++k) out.push_back((c.first_child + k) | kClusterBit);
      else
        for (uint32_t e : tree->elements_of(id & ~kClusterBit)) out.push_back(e);
      return out;
    }
    if (!splittable(id)) return out;
    split(id);
    cluster_in.resize(nodes_.size());
    for (uint32_t q = 0; q < 4; ++q) out.push_back(uint32_t(nodes_[id].first_child) + q);
    return out;
  }

  bool rx_sorted = false;

  void add_cluster_link(const ClusterLink& l) {
    if (is_cluster(l.receiver)) {
      cluster_rx.push_back(l);
      rx_sorted = false;
    } else {
      cluster_in[l.receiver].push_back(l);
    }
  }

  // Links receiver <- emitter where at least one is a cluster (or both are the
  // same cluster: its self-link, always split into its children's pairs),
  // refined by the oracle on the link's power bound.
  void refine_any(uint32_t receiver, uint32_t emitter, double threshold) {
    if (interrupted()) return;  // the solve is abandoned
    if (receiver == emitter) {
      if (!is_cluster(receiver)) return;  // a patch does not light itself
      const std::vector<uint32_t> kids = children_of(receiver);
      for (uint32_t a : kids)
        for (uint32_t b : kids) refine_any(a, b, threshold);
      return;
    }
    if (!is_cluster(receiver) && !is_cluster(emitter)) {
      refine_into(receiver, make_link(receiver, emitter), threshold);
      return;
    }
    const float rr = endpoint_radius(receiver), re = endpoint_radius(emitter);
    // Point transfers under-estimate close pairs (1/r^2 is convex), and a near
    // pair's power estimate reads each member's z-buffer visibility in the bin of
    // the centre-to-centre direction, which can hide the only emitter (a lamp
    // seen edge-on reads 0 for a pair whose members exchange 20% of a room's
    // power): pairs not kClusterSeparation radii apart are always refined.
    const bool separated =
        length(endpoint_centre(receiver) - endpoint_centre(emitter)) > kClusterSeparation * (rr + re);
    if (separated) {
      const ClusterLink l = make_cluster_link(receiver, emitter);
      if (l.geom[0] == 0 && l.geom[1] == 0) {
        // No ray got through: refine coarse pairs (they may be partly open), drop fine ones.
        if (endpoint_depth(receiver) + endpoint_depth(emitter) >= kCoarseClusterDepth) return;
      } else if (!(cluster_link_power(l) > threshold)) {
        add_cluster_link(l);
        return;
      }
    }
    // Split the larger cluster (a patch only when the other end is a patch-sized cluster).
    const bool split_emitter = is_cluster(emitter) && (!is_cluster(receiver) || re >= rr);
    if (split_emitter) {
      for (uint32_t c : children_of(emitter)) refine_any(receiver, c, threshold);
    } else if (is_cluster(receiver)) {
      for (uint32_t c : children_of(receiver)) refine_any(c, emitter, threshold);
    } else {
      for (uint32_t c : children_of(emitter)) refine_any(receiver, c, threshold);
    }
  }

  // Depth of an endpoint in the cluster tree (a patch: its cluster leaf's depth
  // plus its quadtree depth).
  int endpoint_depth(uint32_t id) const {
    if (is_cluster(id)) return tree->nodes()[id & ~kClusterBit].depth;
    return tree_depth_of_patch[nodes_[id].root] + nodes_[id].depth;
  }
  std::vector<int> tree_depth_of_patch;
  std::vector<uint32_t> element_position;  // per initial patch: its index in the tree's element order
  std::vector<double> area_prefix;         // sums of the areas in element order, from 0

  // Re-checks every cluster link against the oracle with the current radiances.
  bool refine_clusters(double threshold) {
    if (!tree) return false;
    std::vector<ClusterLink> all;
    all.swap(cluster_rx);
    for (auto& list : cluster_in) {
      all.insert(all.end(), list.begin(), list.end());
      list.clear();
    }
    bool refined = false;
    for (const ClusterLink& l : all) {
      if (interrupted()) break;
      if (cluster_link_power(l) > threshold) {
        refined = true;
        refine_any(l.receiver, l.emitter, threshold);
      } else {
        add_cluster_link(l);
      }
    }
    return refined;
  }

  size_t cluster_link_count() const {
    size_t n = cluster_rx.size();
    for (const auto& l : cluster_in) n += l.size();
    return n;
  }

  void gather_clusters() {
    // Patches receiving from clusters (or patches into clusters' alpha-links).
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nodes_.size()), [&](const tbb::blocked_range<size_t>& range) {
      for (size_t n = range.begin(); n != range.end(); ++n) {
        if (n >= cluster_in.size() || cluster_in[n].empty()) continue;
        Rgb* g = &gathered[nodes_[n].offset];
        for (const ClusterLink& l : cluster_in[n]) {
          const Rgb i = emitter_intensity(l);
          g[l.r_bin] += i * l.geom[0];
          g[size_t(nodes_[n].bins) + l.r_bin] += i * l.geom[1];
        }
      }
    });
    // Clusters receiving: the irradiance goes straight to their patches, each by
    // its own cosine and its visibility inside the cluster. Clusters of one tree
    // depth are disjoint, so each depth's links run in parallel over their clusters.
    if (cluster_rx.empty()) return;
    if (!rx_sorted) {
      std::sort(cluster_rx.begin(), cluster_rx.end(), [&](const ClusterLink& x, const ClusterLink& y) {
        const int dx = tree->nodes()[x.receiver & ~kClusterBit].depth, dy = tree->nodes()[y.receiver & ~kClusterBit].depth;
        return dx != dy ? dx < dy : x.receiver < y.receiver;
      });
      rx_sorted = true;
    }
    size_t begin = 0;
    while (begin < cluster_rx.size()) {
      const int depth = tree->nodes()[cluster_rx[begin].receiver & ~kClusterBit].depth;
      size_t end_depth = begin;
      std::vector<size_t> starts;  // first link of each receiving cluster at this depth
      while (end_depth < cluster_rx.size() && tree->nodes()[cluster_rx[end_depth].receiver & ~kClusterBit].depth == depth) {
        if (end_depth == begin || cluster_rx[end_depth].receiver != cluster_rx[end_depth - 1].receiver)
          starts.push_back(end_depth);
        ++end_depth;
      }
      starts.push_back(end_depth);
      tbb::parallel_for(size_t(0), starts.size() - 1, [&](size_t g) {
        if (interrupted()) return;
        for (size_t li = starts[g]; li < starts[g + 1]; ++li) {
          const ClusterLink& l = cluster_rx[li];
          const Rgb i = emitter_intensity(l) * l.geom[0];
          if (i.is_black()) continue;
          const uint32_t c = l.receiver & ~kClusterBit;
          const Vec3 toward = -l.w;
          const int back_bin = cluster_vis->bins().sphere_bin_of(toward);
          const auto list = tree->elements_of(c);
          const auto vis = cluster_vis->fractions_in_bin(c, back_bin);
          for (size_t k = 0; k < list.size(); ++k) {
            const Node& n = nodes_[list[k]];
            const float cs = dot(n.normal, toward);
            const int side = cs >= 0 ? 0 : 1;
            gathered[n.offset + size_t(side) * n.bins + size_t(bin_toward(n, toward))] +=
                i * (std::fabs(cs) * vis[k]);
          }
        }
      });
      begin = end_depth;
    }
  }

 private:
  RadiositySolution& sol_;
  std::vector<Node>& nodes_;
  std::vector<Rgb>& rad_;
  const RadiosityOptions& options_;
};

namespace {

using Link = RadiosityLink;

Status check_options(const RadiosityOptions& o) {
  if (!(o.eps > 0) || !std::isfinite(o.eps)) return error("radiosity: --eps must be a positive number, not {}", o.eps);
  if (o.max_depth < 0 || o.max_depth > kMaxRadiosityDepth)
    return error("radiosity: the depth limit must lie in [0, {}], not {}", kMaxRadiosityDepth, o.max_depth);
  if (!(o.min_area_fraction >= 0) || o.min_area_fraction > 1)
    return error("radiosity: the minimum area fraction must lie in [0, 1], not {}", o.min_area_fraction);
  if (o.iterations < 1) return error("radiosity: at least one iteration is needed, not {}", o.iterations);
  if (!(o.tolerance > 0)) return error("radiosity: the tolerance must be positive, not {}", o.tolerance);
  if (o.visibility_rays < 0 || o.visibility_rays > kMaxVisibilityRays)
    return error("radiosity: visibility rays must lie in [0, {}], not {}", kMaxVisibilityRays, o.visibility_rays);
  if (o.threads < 0) return error("radiosity: the thread count must not be negative, not {}", o.threads);
  return Status::ok();
}

// Opens the pack of scene texture `index` and takes raw pointers to its tables
// (the whole pack verified once, here).
Result<RadiosityTexture> open_texture(const Scene& scene, size_t index) {
  const SceneTexture& st = scene.textures[index];
  auto pack = PackReader::open(st.pack);
  if (!pack) return pack.status();
  // Every blob's checksum, the micro-geometry's too: a corrupt pack is refused
  // whatever the method reads (a few ms per 10 MB).
  LOOM_RETURN_IF_ERROR(pack->verify());
  const int n = pack->header().bins_per_axis;
  RadiosityTexture tx(std::move(pack).value(), n);
  tx.levels = tx.pack.header().levels;
  tx.count = tx.bins.count();
  for (int b = 0; b < tx.count; ++b) tx.proj.push_back(float(tx.bins.proj_solid_angle(b)));
  for (Side side : {Side::kFront, Side::kBack}) {
    const auto s = size_t(side);
    for (int l = 0; l < tx.levels; ++l) {
      auto brdf = tx.pack.brdf(side, l);
      if (!brdf) return brdf.status();
      auto btdf = tx.pack.btdf(side, l);
      if (!btdf) return btdf.status();
      auto transparency = tx.pack.transparency(side, l);
      if (!transparency) return transparency.status();
      tx.brdf[s].push_back(brdf->data().data());
      tx.btdf[s].push_back(btdf->data().data());
      tx.transparency[s].push_back(transparency->data().data());
      tx.table_bytes += (brdf->data().size() + btdf->data().size() + transparency->data().size()) * sizeof(float);
    }
  }
  return tx;
}

}  // namespace

RadiositySolution::RadiositySolution() = default;
RadiositySolution::~RadiositySolution() = default;
RadiositySolution::RadiositySolution(RadiositySolution&&) noexcept = default;
RadiositySolution& RadiositySolution::operator=(RadiositySolution&&) noexcept = default;

Rgb RadiositySolution::patch_radiance(size_t patch, int side) const {
  // Internal nodes hold the area-weighted mean of their children after push-pull.
  return nodes_[patch].exitance[size_t(side)] * kInvPi;
}

Rgb RadiositySolution::radiance_toward(uint32_t node, int side, Vec3 world_dir) const {
  const Node& n = nodes_[node];
  const Rgb* l = &radiance_[n.offset + size_t(side) * n.bins];
  if (n.bins == 1) return l[0];
  return l[textures_->list[size_t(n.texture)]->bins.bin_of(to_local(n, world_dir))];
}

std::vector<RadiosityLeaf> RadiositySolution::leaves() const {
  std::vector<RadiosityLeaf> out;
  for (const Node& n : nodes_) {
    if (n.first_child >= 0) continue;
    RadiosityLeaf l;
    l.root = n.root;
    l.u0 = n.u0;
    l.v0 = n.v0;
    l.size = n.size;
    l.corners = n.corners;
    l.area = n.area;
    l.radiance_front = n.exitance[0] * kInvPi;
    l.radiance_back = n.exitance[1] * kInvPi;
    l.irradiance_front = n.irradiance[0];
    l.irradiance_back = n.irradiance[1];
    out.push_back(l);
  }
  return out;
}

Vec2 RadiositySolution::hit_uv(const Hit& hit, const Ray& ray) const {
  return root_uv(nodes_[prim_patch_[hit.prim_id]], hit, prim_second_[hit.prim_id] != 0, ray.origin + ray.dir * hit.t);
}

float RadiositySolution::transparency_at(uint32_t patch, Vec2 uv, Vec3 toward_light) const {
  const Node& n = nodes_[patch];
  return textures_->list[size_t(n.texture)]->transparency_at(uv.x, uv.y, to_local(n, toward_light));
}

Rgb RadiositySolution::interpolated_radiance(uint32_t patch, Vec2 uv, Vec3 view_dir) const {
  const uint32_t leaf = leaf_at(patch, uv.x, uv.y);
  const Node& l = nodes_[leaf];
  const int side = dot(l.normal, view_dir) < 0 ? 0 : 1;
  // The value at a point (u, v) of the root, or beyond its sides in a textured
  // quad's neighbouring tile; elsewhere beyond a side, nothing (weight 0).
  auto value_at = [&](float u, float v, Rgb& out) {
    uint32_t root = patch;
    if (u < 0 || u > 1 || v < 0 || v > 1) {
      if (nodes_[patch].triangle || neighbours_.size() <= patch) return false;
      const int k = u < 0 ? 0 : (u > 1 ? 1 : (v < 0 ? 2 : 3));
      if ((u < 0 || u > 1) && (v < 0 || v > 1)) return false;  // diagonal: left to the others
      const int32_t nb = neighbours_[patch][size_t(k)];
      if (nb < 0) return false;
      root = uint32_t(nb);
      u = u < 0 ? u + 1 : (u > 1 ? u - 1 : u);
      v = v < 0 ? v + 1 : (v > 1 ? v - 1 : v);
    }
    out = radiance_toward(leaf_at(root, u, v), side, -view_dir);
    return true;
  };
  // Bilinear between the leaf's centre value and its neighbours' toward the point.
  const float h = l.size;
  const float cu = l.u0 + 0.5f * h, cv = l.v0 + 0.5f * h;
  const float fu = (uv.x - cu) / h, fv = (uv.y - cv) / h;  // in [-0.5, 0.5]
  const float su = fu < 0 ? -1.0f : 1.0f, sv = fv < 0 ? -1.0f : 1.0f;
  const float wu = std::fabs(fu), wv = std::fabs(fv);
  Rgb v00 = radiance_toward(leaf, side, -view_dir), v10, v01, v11;
  const bool has10 = value_at(cu + su * h, cv, v10);
  const bool has01 = value_at(cu, cv + sv * h, v01);
  const bool has11 = has10 && has01 && value_at(cu + su * h, cv + sv * h, v11);
  Rgb sum = v00 * ((1 - wu) * (1 - wv));
  float weight = (1 - wu) * (1 - wv);
  if (has10) {
    sum += v10 * (wu * (1 - wv));
    weight += wu * (1 - wv);
  }
  if (has01) {
    sum += v01 * ((1 - wu) * wv);
    weight += (1 - wu) * wv;
  }
  if (has11) {
    sum += v11 * (wu * wv);
    weight += wu * wv;
  }
  return sum / weight;
}

uint32_t RadiositySolution::leaf_at(size_t patch, float u, float v) const {
  auto n = static_cast<uint32_t>(patch);
  while (nodes_[n].first_child >= 0) {
    const Node& node = nodes_[n];
    const int i = (u - node.u0) / node.size >= 0.5f ? 1 : 0;
    const int j = (v - node.v0) / node.size >= 0.5f ? 1 : 0;
    n = uint32_t(node.first_child) + uint32_t(i + 2 * j);
  }
  return n;
}

Result<RadiositySolution> solve_radiosity(const Scene& scene, const RadiosityOptions& options, Stats& stats) {
  LOOM_RETURN_IF_ERROR(check_options(options));
  const std::string source = scene.path.empty() ? std::string("scene") : scene.path.string();
  Timer timer, phase;
  RadiositySolution sol;
  RadiositySolver solver(sol, options);

  // The packs the scene's textured quads name, each opened once: textures naming
  // the same file (by device and inode, whatever the path's spelling) share it.
  if (scene.textures.size() > kMaxRadiosityTextures)
    return error("{}: the scene defines {} textures, more than the {} radiosity and gathering handle", source,
                 scene.textures.size(), kMaxRadiosityTextures);
  sol.textures_ = std::make_shared<RadiosityTextures>();
  sol.textures_->list.resize(scene.textures.size());
  std::map<std::pair<uint64_t, uint64_t>, std::shared_ptr<const RadiosityTexture>> by_file;
  for (const SceneObject& obj : scene.objects) {
    if (obj.texture < 0 || options.explicit_form) continue;
    if (size_t(obj.texture) >= scene.textures.size())
      return error("{}: {}: the texture is out of range", source, obj.location);
    auto& slot = sol.textures_->list[size_t(obj.texture)];
    if (slot) continue;
    struct stat file = {};
    const bool known = ::stat(scene.textures[size_t(obj.texture)].pack.c_str(), &file) == 0;
    const std::pair<uint64_t, uint64_t> id{uint64_t(file.st_dev), uint64_t(file.st_ino)};
    if (known)
      if (const auto it = by_file.find(id); it != by_file.end()) {
        slot = it->second;
        continue;
      }
    auto tx = open_texture(scene, size_t(obj.texture));
    if (!tx) return error("{}: {}: {}", source, obj.location, tx.message());
    sol.textures_->mapped_bytes += tx->pack.file_size();
    sol.textures_->table_bytes += tx->table_bytes;
    ++sol.textures_->pack_files;
    slot = std::make_shared<const RadiosityTexture>(std::move(tx).value());
    if (known) by_file.emplace(id, slot);
  }

  // Limits, before any patch is made: the count, and the memory of the initial
  // patches' nodes and radiance (radiance and gathered, both sides, per bin).
  const uint64_t budget = memory_budget_bytes(kMaxRadiosityBytes);
  const uint64_t max_patches = std::min(options.max_patches, kMaxRadiosityPatches);
  uint64_t planned_patches = 0, planned_bytes = 0;
  auto plan = [&](uint64_t patches, uint64_t bins, const std::string& where) -> Status {
    planned_patches += patches;
    planned_bytes += patches * (sizeof(Node) + 4 * bins * sizeof(Rgb));
    if (planned_patches > max_patches)
      return error("{}: {}: the scene has more than {} initial patches (quads, mesh triangles and texture tiles) for "
                   "{}; {}",
                   source, where, max_patches, options.max_patches < kMaxRadiosityPatches ? "this method" : "radiosity",
                   options.patch_limit_hint);
    if (planned_bytes > budget)
      return error("{}: {}: the initial radiosity patches alone would need {:.1f} GiB, more than the {:.1f} GiB limit "
                   "(this machine's memory, at most {} GiB); lower the repeat or simplify the meshes",
                   source, where, double(planned_bytes) / double(1u << 30), double(budget) / double(1u << 30),
                   kMaxRadiosityBytes >> 30);
    return Status::ok();
  };
  if (!options.explicit_form)
    for (const SceneObject& obj : scene.objects) {
      if (obj.type == ObjectType::kMesh) continue;  // counted when loaded
      const bool textured = obj.texture >= 0 && size_t(obj.texture) < sol.textures_->list.size() &&
                            sol.textures_->list[size_t(obj.texture)];
      LOOM_RETURN_IF_ERROR(plan(textured ? uint64_t(obj.repeat_m) * uint64_t(obj.repeat_n) : 1,
                                textured ? uint64_t(sol.textures_->list[size_t(obj.texture)]->count) : 1,
                                obj.location));
    }

  // Initial patches: plain quads, mesh triangles and textured tiles, in scene order.
  auto add_patch = [&](const std::array<Vec3, 4>& corners, bool triangle, int texture, Rgb albedo, Rgb transmittance,
                       Rgb emission) {
    Node n;
    n.corners = corners;
    n.triangle = triangle;
    n.area = quad_area(n.corners);
    if (!(n.area > 0)) return;  // degenerate: no area, nothing to exchange
    n.root = static_cast<uint32_t>(sol.nodes_.size());
    n.texture = int16_t(texture);
    n.bins = texture >= 0 ? uint16_t(sol.textures_->list[size_t(texture)]->count) : 1;
    n.albedo = albedo;
    n.transmittance = transmittance;
    n.emitted_exitance = emission * kPi;
    n.exitance = {n.emitted_exitance, Rgb()};
    RadiositySolver::init_geometry(n, corners);
    const uint32_t id = solver.push_node(n);
    if (texture < 0) *solver.radiance(id, 0) = emission;
  };
  if (options.explicit_form) {
    // The explicit scene (renderer/explicit_scene.h): every triangle a patch.
    auto mesh = build_explicit_mesh(scene);
    if (!mesh) return mesh.status();
    LOOM_RETURN_IF_ERROR(plan(mesh->triangle_count(), 1, "the explicit scene"));
    for (size_t t = 0; t < mesh->triangle_count(); ++t) {
      const MeshMaterial& m = mesh->materials[mesh->face_materials[t]];
      const Vec3 p0 = mesh->positions[mesh->indices[3 * t]];
      const Vec3 p1 = mesh->positions[mesh->indices[3 * t + 1]];
      const Vec3 p2 = mesh->positions[mesh->indices[3 * t + 2]];
      add_patch({p0, p1, p2, p2}, true, -1, m.reflectance, m.transmittance, m.emission);
    }
  }
  for (const SceneObject& obj : scene.objects) {
    if (options.explicit_form) break;
    if (obj.type == ObjectType::kMesh) {
      if (obj.material >= 0 && size_t(obj.material) >= scene.materials.size())
        return error("{}: {}: the mesh's material is out of range", source, obj.location);
      auto mesh = load_mesh(obj.file);
      if (!mesh) return error("{}: {}: {}", source, obj.location, mesh.message());
      LOOM_RETURN_IF_ERROR(plan(mesh->triangle_count(), 1, obj.location));
      for (size_t t = 0; t < mesh->triangle_count(); ++t) {
        Rgb albedo, transmittance, emission;
        if (obj.material >= 0) {
          const SceneMaterial& m = scene.materials[size_t(obj.material)];
          albedo = m.albedo;
          emission = m.emission;
        } else {
          const MeshMaterial& m = mesh->materials[mesh->face_materials[t]];
          albedo = m.reflectance;
          transmittance = m.transmittance;
          emission = m.emission;
        }
        const Vec3 p0 = mesh->positions[mesh->indices[3 * t]];
        const Vec3 p1 = mesh->positions[mesh->indices[3 * t + 1]];
        const Vec3 p2 = mesh->positions[mesh->indices[3 * t + 2]];
        add_patch({p0, p1, p2, p2}, true, -1, albedo, transmittance, emission);
      }
      continue;
    }
    if (obj.texture >= 0) {
      // m x n tiles, each one period of the sample (DESIGN §2).
      const float m = float(obj.repeat_m), nn = float(obj.repeat_n);
      const auto first = uint32_t(sol.nodes_.size());
      for (int j = 0; j < obj.repeat_n; ++j)
        for (int i = 0; i < obj.repeat_m; ++i) {
          const float u0 = float(i) / m, u1 = float(i + 1) / m, v0 = float(j) / nn, v1 = float(j + 1) / nn;
          add_patch({bilerp(obj.vertices, u0, v0), bilerp(obj.vertices, u1, v0), bilerp(obj.vertices, u1, v1),
                     bilerp(obj.vertices, u0, v1)},
                    false, obj.texture, Rgb(), Rgb(), Rgb());
        }
      // Each tile's neighbours in the quad, for the preview's interpolation.
      if (sol.nodes_.size() - first == size_t(obj.repeat_m) * size_t(obj.repeat_n)) {
        sol.neighbours_.resize(sol.nodes_.size(), {-1, -1, -1, -1});
        for (int j = 0; j < obj.repeat_n; ++j)
          for (int i = 0; i < obj.repeat_m; ++i) {
            auto& nb = sol.neighbours_[first + uint32_t(j * obj.repeat_m + i)];
            if (i > 0) nb[0] = int32_t(first) + j * obj.repeat_m + i - 1;
            if (i + 1 < obj.repeat_m) nb[1] = int32_t(first) + j * obj.repeat_m + i + 1;
            if (j > 0) nb[2] = int32_t(first) + (j - 1) * obj.repeat_m + i;
            if (j + 1 < obj.repeat_n) nb[3] = int32_t(first) + (j + 1) * obj.repeat_m + i;
          }
      }
      continue;
    }
    if (obj.material < 0 || size_t(obj.material) >= scene.materials.size())
      return error("{}: {}: a plain quad needs a material for --method radiosity", source, obj.location);
    const SceneMaterial& m = scene.materials[size_t(obj.material)];
    add_patch(obj.vertices, false, -1, m.albedo, Rgb(), m.emission);
  }
  sol.patch_count_ = sol.nodes_.size();
  if (sol.patch_count_ == 0) return error("{}: the scene has no surfaces with area for radiosity", source);

  // Two triangles per quad patch, one per triangle patch, for the visibility rays
  // and the preview; prim_patch_ maps a primitive to its patch, prim_second_ marks
  // a quad's second triangle (v0, v2, v3).
  auto device = RayDevice::create();
  if (!device) return device.status();
  sol.patch_rays_ = std::make_shared<RayScene>(*device);
  {
    std::vector<Vec3> positions;
    std::vector<uint32_t> indices;
    for (size_t p = 0; p < sol.patch_count_; ++p) {
      const auto base = static_cast<uint32_t>(positions.size());
      const auto& q = sol.nodes_[p].corners;
      if (sol.nodes_[p].triangle) {
        positions.insert(positions.end(), {q[0], q[1], q[2]});
        indices.insert(indices.end(), {base, base + 1, base + 2});
        sol.prim_patch_.push_back(uint32_t(p));
        sol.prim_second_.push_back(0);
      } else {
        positions.insert(positions.end(), {q[0], q[1], q[2], q[3]});
        indices.insert(indices.end(), {base, base + 1, base + 2, base, base + 2, base + 3});
        sol.prim_patch_.insert(sol.prim_patch_.end(), {uint32_t(p), uint32_t(p)});
        sol.prim_second_.insert(sol.prim_second_.end(), {0, 1});
      }
    }
    auto id = sol.patch_rays_->add_triangles(positions, indices);
    if (!id) return id.status();
  }
  LOOM_RETURN_IF_ERROR(sol.patch_rays_->commit());
  Vec3 lo = sol.nodes_[0].corners[0], hi = lo;
  for (size_t p = 0; p < sol.patch_count_; ++p)
    for (const Vec3& c : sol.nodes_[p].corners) {
      lo = min(lo, c);
      hi = max(hi, c);
    }
  sol.scale_ = std::max(length(hi - lo), 1e-6f);
  const double setup_seconds = phase.seconds();

  double total_power = 0;
  float max_emitted = 0;
  for (const Node& n : sol.nodes_) {
    total_power += double(n.area) * double(n.emitted_exitance.max_component());
    max_emitted = std::max(max_emitted, n.emitted_exitance.max_component());
  }
  const double threshold = options.eps * total_power;
  const float floor = std::max(1e-6f * max_emitted, std::numeric_limits<float>::min());

  tbb::task_arena arena(options.threads > 0 ? options.threads : tbb::task_arena::automatic);
  solver.links.resize(sol.nodes_.size());
  double link_seconds = 0, solve_seconds = 0, cluster_seconds = 0;
  const bool clustered = options.clustering == ClusteringRule::kOn ||
                         (options.clustering == ClusteringRule::kAuto && sol.patch_count_ > kClusterAutoPatches);
  arena.execute([&] {
    // Initial links between every pair of patches that can see each other, refined
    // against the emission alone; later sweeps refine again as radiosity builds up.
    phase.reset();
    if (clustered) {
      solver.build_clusters();
      cluster_seconds = phase.seconds();
      phase.reset();
      solver.refine_any(RadiositySolver::kClusterBit, RadiositySolver::kClusterBit, threshold);
    } else {
      for (uint32_t r = 0; r < sol.patch_count_ && !interrupted(); ++r)
        for (uint32_t e = 0; e < sol.patch_count_; ++e)
          if (r != e) solver.refine_into(r, solver.make_link(r, e), threshold);
    }
    link_seconds += phase.seconds();
    for (int it = 0; it < options.iterations && !interrupted(); ++it) {
      phase.reset();
      bool refined = false;
      if (it > 0) {
        refined = solver.refine_all(threshold);
        refined = solver.refine_clusters(threshold) || refined;
      }
      link_seconds += phase.seconds();
      phase.reset();
      solver.gather();
      if (clustered) solver.gather_clusters();
      if (interrupted()) break;
      const double change = solver.push_pull_all(floor);
      solve_seconds += phase.seconds();
      sol.iterations = it + 1;
      sol.max_change = change;
      if (!refined && change < options.tolerance) break;
    }
  });
  if (interrupted()) return interrupted_status();

  sol.link_count = 0;
  sol.cluster_link_count = solver.cluster_link_count();
  sol.cluster_count = solver.tree ? solver.tree->nodes().size() : 0;
  size_t leaves = 0, from_emitters = 0, through_holes = 0;
  // Power leaving and arriving over all leaves (channel mean): equal in a closed
  // scene, so their ratio measures the transfers' missing (or extra) form factor.
  double outgoing_power = 0, incoming_power = 0;
  for (size_t n = 0; n < sol.nodes_.size(); ++n) {
    sol.link_count += solver.links[n].size();
    for (const Link& l : solver.links[n]) {
      if (sol.nodes_[l.emitter].emitted_exitance.max_component() > 0) ++from_emitters;
      if (l.through_holes) ++through_holes;
    }
    if (sol.nodes_[n].first_child >= 0) continue;
    ++leaves;
    const Node& leaf = sol.nodes_[n];
    outgoing_power += double(leaf.area) * double((leaf.exitance[0] + leaf.exitance[1]).mean());
    incoming_power += double(leaf.area) * double((leaf.irradiance[0] + leaf.irradiance[1]).mean());
  }
  uint64_t link_bytes = 0;
  for (const auto& l : solver.links) link_bytes += l.capacity() * sizeof(Link) + sizeof(std::vector<Link>);
  const uint64_t node_bytes = sol.nodes_.capacity() * sizeof(Node);
  const uint64_t radiance_bytes = sol.radiance_.capacity() * sizeof(Rgb) * 2;  // radiances and gathered

  sol.solve_seconds = timer.seconds();
  size_t textured_patches = 0;
  for (size_t p = 0; p < sol.patch_count_; ++p) textured_patches += sol.nodes_[p].texture >= 0 ? 1 : 0;
  stats.set("radiosity/patches", sol.patch_count_);
  stats.set("radiosity/textured_patches", textured_patches);
  stats.set("radiosity/sub_patches", sol.nodes_.size() - sol.patch_count_);
  stats.set("radiosity/nodes", sol.nodes_.size());
  stats.set("radiosity/leaves", leaves);
  stats.set("radiosity/links", sol.link_count);
  stats.set("radiosity/links_by_kind/from_emitters", from_emitters);
  stats.set("radiosity/links_by_kind/through_holes", through_holes);
  stats.set("radiosity/clusters", solver.tree ? solver.tree->nodes().size() : 0);
  stats.set("radiosity/links_by_kind/patch_patch", sol.link_count);
  stats.set("radiosity/links_by_kind/with_clusters", solver.cluster_link_count());
  stats.set("radiosity/iterations", sol.iterations);
  stats.set("radiosity/max_change", sol.max_change);
  stats.set("radiosity/visibility_rays", solver.visibility_rays);
  stats.set("radiosity/power/outgoing_w", outgoing_power);
  stats.set("radiosity/power/incoming_w", incoming_power);
  stats.set("memory/radiosity/nodes_bytes", node_bytes);
  stats.set("memory/radiosity/radiance_bytes", radiance_bytes);
  stats.set("memory/radiosity/links_bytes", link_bytes);
  const uint64_t cluster_bytes =
      solver.tree ? solver.tree->memory_bytes() + solver.cluster_vis->memory_bytes() +
                        solver.cluster_link_count() * sizeof(RadiositySolver::ClusterLink)
                  : 0;
  stats.set("memory/radiosity/clusters_bytes", cluster_bytes);
  stats.set("memory/radiosity/solver_bytes", node_bytes + radiance_bytes + link_bytes + cluster_bytes);
  stats.set("time/radiosity/cluster_build_s", cluster_seconds);
  stats.set("memory/packs/mapped_bytes", sol.textures_->mapped_bytes);
  stats.set("memory/packs/files", sol.textures_->pack_files);
  stats.set("memory/packs/tables_bytes", sol.textures_->table_bytes);
  stats.set("time/radiosity/setup_s", setup_seconds);
  stats.set("time/radiosity/link_s", link_seconds);
  stats.set("time/radiosity/solve_s", solve_seconds);
  stats.set("time/radiosity_s", sol.solve_seconds);
  return sol;
}

Image render_radiosity_preview(const RadiositySolution& solution, const SceneCamera& camera, int width, int height,
                               int grid) {
  Image image(width, height);
  const PinholeCamera cam(camera, width, height);
  const int cells = std::max(grid, 1);
  const auto& nodes = solution.nodes_;
  tbb::parallel_for(tbb::blocked_range<int>(0, height), [&](const tbb::blocked_range<int>& rows) {
    enable_flush_denormals();
    for (int y = rows.begin(); y != rows.end(); ++y)
      for (int x = 0; x < width; ++x) {
        Rgb sum;
        for (int s = 0; s < cells * cells; ++s) {
          const int sub_x = s % cells, sub_y = s / cells;  // sub-pixel cell
          const float px = float(x) + (float(sub_x) + 0.5f) / float(cells);
          const float py = float(y) + (float(sub_y) + 0.5f) / float(cells);
          Ray ray = cam.ray(px, py);
          const float step = 1e-5f * solution.scale_ / std::max(length(ray.dir), 1e-30f);
          float throughput = 1;
          for (int k = 0; k < kMaxTextureCrossings && throughput > 1e-4f; ++k) {
            const Hit hit = solution.patch_rays_->intersect(ray);
            if (!hit.valid()) break;
            const uint32_t patch = solution.prim_patch_[hit.prim_id];
            const Vec2 uv = solution.hit_uv(hit, ray);
            sum += solution.interpolated_radiance(patch, uv, ray.dir) * throughput;
            if (nodes[patch].texture < 0) break;
            throughput *= solution.transparency_at(patch, uv, ray.dir);
            ray.tmin = hit.t + step + 1e-6f * hit.t;
          }
        }
        image.pixels()[size_t(y) * size_t(width) + size_t(x)] = sum / float(cells * cells);
      }
  });
  return image;
}

}  // namespace loom::render
