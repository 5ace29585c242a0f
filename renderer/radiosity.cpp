#include "renderer/radiosity.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "common/mesh.h"
#include "common/rng.h"
#include "renderer/camera.h"
#include "renderer/quad_map.h"
#include "renderer/ray_offset.h"

namespace loom::render {

namespace {

using Node = RadiositySolution::Node;


float quad_area(const std::array<Vec3, 4>& q) {
  return 0.5f * (length(cross(q[1] - q[0], q[2] - q[0])) + length(cross(q[2] - q[0], q[3] - q[0])));
}

// A mesh triangle (p0, p1, p2) is the degenerate bilinear patch (p0, p1, p2, p2):
// P(u, v) = p0 + u (1 - v) e1 + v e2, which covers the triangle once, with area
// density |e1 x e2| (1 - v). Its quadtree cells are trapezoids (triangles in the
// row at v = 1), planar and convex, so quad_area of their corners is exact.
// Fraction of a triangle patch's area in the band [va, vb] (of the whole v range).
float triangle_band_fraction(float va, float vb) {
  const float a = 1 - va, b = 1 - vb;
  return a * a - b * b;
}

// Where, and with what share of the node's area, a node's quadrant q ((u, v)
// order as the children) sits: quadrant centres and 1/4 each on a quad root; on a
// triangle root the area centroid of the trapezoid in v, and its true area share.
struct Quadrant {
  float u, v, weight;
};
Quadrant quadrant_of(const Node& n, int q) {
  const float h = 0.5f * n.size;
  const float u = n.u0 + (float(q & 1) + 0.5f) * h;
  if (!n.triangle) return {u, n.v0 + (float(q >> 1) + 0.5f) * h, 0.25f};
  const float va = n.v0 + float(q >> 1) * h, vb = va + h;
  const float a = 1 - va, b = 1 - vb;
  const float band = a * a - b * b;  // > 0 for h > 0
  const float v = 1 - (2.0f / 3.0f) * (a * a * a - b * b * b) / band;
  const float whole = triangle_band_fraction(n.v0, n.v0 + n.size);
  return {u, std::clamp(v, va, vb), 0.5f * band / whole};
}

// A uniform point (by area) of node `n` in its root's (u, v), from two uniforms.
Vec2 uniform_uv(const Node& n, float r1, float r2) {
  const float u = n.u0 + r1 * n.size;
  if (!n.triangle) return {u, n.v0 + r2 * n.size};
  const float a = 1 - n.v0, b = 1 - (n.v0 + n.size);
  const float w = std::sqrt(b * b + r2 * (a * a - b * b));
  return {u, std::clamp(1 - w, n.v0, n.v0 + n.size)};
}

// A transfer from emitter node `emitter` to the node that holds the link:
// irradiance on receiver side a per unit exitance leaving the emitter's side b.
struct Link {
  uint32_t emitter = 0;
  float transfer[2][2] = {{0, 0}, {0, 0}};
  // Unoccluded transfer of classes no shadow ray got through on a coarse link,
  // seen only by the oracle.
  float hidden[2][2] = {{0, 0}, {0, 0}};
  bool is_zero() const {
    for (int a = 0; a < 2; ++a)
      for (int b = 0; b < 2; ++b)
        if (transfer[a][b] != 0 || hidden[a][b] != 0) return false;
    return true;
  }
};

// Links between elements whose depths sum to less than this are refined on their
// unoccluded transfer when no shadow ray gets through.
constexpr int kCoarseDepth = 4;

class Solver {
 public:
  Solver(const RayScene& rays, float scale, const RadiosityOptions& options, std::vector<Node>& nodes)
      : rays_(rays), scale_(scale), options_(options), nodes_(nodes) {}

  std::vector<std::vector<Link>> links;
  uint64_t shadow_rays = 0;

  Node child_node(const Node& parent, const std::array<Vec3, 4>& root_corners, int i, int j) const {
    Node c;
    c.root = parent.root;
    c.depth = parent.depth + 1;
    c.size = parent.size * 0.5f;
    c.u0 = parent.u0 + float(i) * c.size;
    c.v0 = parent.v0 + float(j) * c.size;
    init_geometry(c, root_corners);
    c.triangle = parent.triangle;
    c.albedo = parent.albedo;
    c.emitted_exitance = parent.emitted_exitance;
    c.exitance = parent.exitance;  // the parent's estimate, until the first push-pull
    return c;
  }

  static void init_geometry(Node& n, const std::array<Vec3, 4>& root_corners) {
    const float u1 = n.u0 + n.size, v1 = n.v0 + n.size;
    n.corners = {bilerp(root_corners, n.u0, n.v0), bilerp(root_corners, u1, n.v0), bilerp(root_corners, u1, v1),
                 bilerp(root_corners, n.u0, v1)};
    n.area = quad_area(n.corners);
    const float uc = n.u0 + 0.5f * n.size, vc = n.v0 + 0.5f * n.size;
    const Vec3 nn = cross(bilerp_du(root_corners, vc), bilerp_dv(root_corners, uc));
    n.normal = normalize(nn);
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
        Node c = child_node(nodes_[n], root_corners, i, j);
        nodes_.push_back(c);
      }
    nodes_[n].first_child = first;
    links.resize(nodes_.size());
  }

  // The disk approximation of DESIGN §6 between the receiver's four quadrant
  // centres and the emitter's four quadrant disks, times the visibility fraction.
  Link make_link(uint32_t receiver, uint32_t emitter) {
    const Node& r = nodes_[receiver];
    const Node& e = nodes_[emitter];
    Link link;
    link.emitter = emitter;
    const std::array<Vec3, 4>& rq = nodes_[r.root].corners;
    const std::array<Vec3, 4>& eq = nodes_[e.root].corners;
    for (int ri = 0; ri < 4; ++ri) {
      const Quadrant rqd = quadrant_of(r, ri);
      const Vec3 x = bilerp(rq, rqd.u, rqd.v);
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
        link.transfer[cos_r > 0 ? 0 : 1][cos_e > 0 ? 0 : 1] += rqd.weight * value;
      }
    }
    if (link.is_zero() || options_.visibility_rays == 0) return link;
    // Visibility per (receiver side, emitter side) class: what the front of a
    // receiver sees of an emitter can be open while its back is walled in.
    Rng rng(options_.seed, (uint64_t(receiver) << 32) | emitter);
    int visible[2][2] = {{0, 0}, {0, 0}}, cast[2][2] = {{0, 0}, {0, 0}};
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
      Ray ray;
      ray.origin = offset_ray_origin(x, a == 0 ? r.normal : -r.normal, scale_);
      const Vec3 target = offset_ray_origin(y, b == 0 ? e.normal : -e.normal, scale_);
      ray.dir = target - ray.origin;
      ray.tmin = 0;
      ray.tmax = 1.0f;
      ++cast[a][b];
      if (!rays_.occluded(ray)) ++visible[a][b];
    }
    shadow_rays += uint64_t(options_.visibility_rays);
    const int total_visible = visible[0][0] + visible[0][1] + visible[1][0] + visible[1][1];
    const float overall = float(total_visible) / float(options_.visibility_rays);
    // A coarse link that no ray got through may still be partly open: keep its
    // unoccluded transfer for the oracle so that it is refined, not dropped.
    const bool coarse = r.depth + e.depth < kCoarseDepth;
    for (int a = 0; a < 2; ++a)
      for (int b = 0; b < 2; ++b) {
        const float v = cast[a][b] > 0 ? float(visible[a][b]) / float(cast[a][b]) : overall;
        if (coarse && v == 0) link.hidden[a][b] = link.transfer[a][b];
        link.transfer[a][b] *= v;
      }
    return link;
  }

  // BFA: the power the link carries onto its receiver, in W (largest channel).
  double link_power(uint32_t receiver, const Link& link) const {
    const Node& e = nodes_[link.emitter];
    double best = 0;
    for (int c = 0; c < 3; ++c) {
      double irradiance = 0;
      for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b)
          irradiance += double(link.transfer[a][b] + link.hidden[a][b]) * double(e.exitance[size_t(b)][c]);
      best = std::max(best, irradiance);
    }
    return best * double(nodes_[receiver].area);
  }

  // Adds `link` to `receiver`, or replaces it by finer links while the oracle asks;
  // the larger element is split. Returns whether anything was refined.
  bool refine_into(uint32_t receiver, Link link, double threshold) {
    if (link.is_zero()) return false;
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

  // Re-checks every link against the oracle with the current radiosities.
  bool refine_all(double threshold) {
    bool refined = false;
    const size_t count = nodes_.size();
    for (uint32_t n = 0; n < count; ++n) {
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
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nodes_.size()), [&](const tbb::blocked_range<size_t>& range) {
      for (size_t n = range.begin(); n != range.end(); ++n) {
        std::array<Rgb, 2> h{};
        for (const Link& link : links[n]) {
          const Node& e = nodes_[link.emitter];
          for (int a = 0; a < 2; ++a)
            h[size_t(a)] += e.exitance[0] * link.transfer[a][0] + e.exitance[1] * link.transfer[a][1];
        }
        nodes_[n].gathered = h;
      }
    });
  }

  // Push gathered irradiance down unchanged, pull exitance up as the area-weighted
  // mean. Returns the node's new exitance; `change` collects the leaves' relative change.
  std::array<Rgb, 2> push_pull(uint32_t n, const std::array<Rgb, 2>& from_above, float floor, double& change) {
    Node& node = nodes_[n];
    const std::array<Rgb, 2> h{from_above[0] + node.gathered[0], from_above[1] + node.gathered[1]};
    node.irradiance = h;
    std::array<Rgb, 2> b{};
    if (node.first_child < 0) {
      b[0] = node.emitted_exitance + node.albedo * h[0];
      b[1] = node.albedo * h[1];
      for (int s = 0; s < 2; ++s)
        for (int c = 0; c < 3; ++c) {
          const float scale = std::max({std::fabs(b[size_t(s)][c]), std::fabs(node.exitance[size_t(s)][c]), floor});
          change = std::max(change, double(std::fabs(b[size_t(s)][c] - node.exitance[size_t(s)][c]) / scale));
        }
    } else {
      float area = 0;
      for (uint32_t c = 0; c < 4; ++c) {
        const auto child = uint32_t(node.first_child) + c;
        const std::array<Rgb, 2> bc = push_pull(child, h, floor, change);
        const float a = nodes_[child].area;
        b[0] += bc[0] * a;
        b[1] += bc[1] * a;
        area += a;
      }
      if (area > 0) {
        b[0] = b[0] / area;
        b[1] = b[1] / area;
      }
    }
    nodes_[n].exitance = b;
    return b;
  }

 private:
  const RayScene& rays_;
  float scale_ = 1;
  const RadiosityOptions& options_;
  std::vector<Node>& nodes_;
};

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

}  // namespace

Rgb RadiositySolution::patch_radiance(size_t patch, int side) const {
  // Internal nodes hold the area-weighted mean of their children after push-pull.
  return nodes_[patch].exitance[size_t(side)] * kInvPi;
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
  Timer timer;
  RadiositySolution sol;

  // Initial patches: the plain quads and every mesh triangle, in scene order.
  auto add_patch = [&](const std::array<Vec3, 4>& corners, bool triangle, Rgb albedo, Rgb emission) {
    Node n;
    n.corners = corners;
    n.triangle = triangle;
    n.area = quad_area(n.corners);
    if (!(n.area > 0)) return;  // degenerate: no area, nothing to exchange
    n.root = static_cast<uint32_t>(sol.nodes_.size());
    n.albedo = albedo;
    n.emitted_exitance = emission * kPi;
    n.exitance = {n.emitted_exitance, Rgb()};
    Solver::init_geometry(n, corners);
    sol.nodes_.push_back(n);
  };
  for (const SceneObject& obj : scene.objects) {
    if (obj.type == ObjectType::kMesh) {
      if (obj.material >= 0 && size_t(obj.material) >= scene.materials.size())
        return error("{}: {}: the mesh's material is out of range", source, obj.location);
      auto mesh = load_mesh(obj.file);
      if (!mesh) return error("{}: {}: {}", source, obj.location, mesh.message());
      for (size_t t = 0; t < mesh->triangle_count(); ++t) {
        Rgb albedo, emission;
        if (obj.material >= 0) {
          const SceneMaterial& m = scene.materials[size_t(obj.material)];
          albedo = m.albedo;
          emission = m.emission;
        } else {
          const MeshMaterial& m = mesh->materials[mesh->face_materials[t]];
          if (m.transmittance.max_component() > 0)
            return error("{}: {}: material '{}' of {} transmits light, which --method radiosity does not support yet",
                         source, obj.location, m.name, obj.file.string());
          albedo = m.reflectance;
          emission = m.emission;
        }
        const Vec3 p0 = mesh->positions[mesh->indices[3 * t]];
        const Vec3 p1 = mesh->positions[mesh->indices[3 * t + 1]];
        const Vec3 p2 = mesh->positions[mesh->indices[3 * t + 2]];
        add_patch({p0, p1, p2, p2}, true, albedo, emission);
      }
      continue;
    }
    if (obj.texture >= 0)
      return error("{}: {}: textured quads are not yet supported by --method radiosity", source, obj.location);
    if (obj.material < 0 || size_t(obj.material) >= scene.materials.size())
      return error("{}: {}: a plain quad needs a material for --method radiosity", source, obj.location);
    const SceneMaterial& m = scene.materials[size_t(obj.material)];
    add_patch(obj.vertices, false, m.albedo, m.emission);
  }
  sol.patch_count_ = sol.nodes_.size();
  if (sol.patch_count_ == 0) return error("{}: the scene has no surfaces with area for radiosity", source);

  double total_power = 0;
  float max_emitted = 0;
  for (const Node& n : sol.nodes_) {
    total_power += double(n.area) * double(n.emitted_exitance.max_component());
    max_emitted = std::max(max_emitted, n.emitted_exitance.max_component());
  }
  const double threshold = options.eps * total_power;
  const float floor = std::max(1e-6f * max_emitted, std::numeric_limits<float>::min());

  // Two triangles per quad patch, one per triangle patch, for the visibility rays
  // and the preview; prim_patch_ maps a primitive to its patch.
  auto device = RayDevice::create();
  if (!device) return device.status();
  sol.patch_rays_ = std::make_shared<RayScene>(*device);
  std::vector<Vec3> positions;
  std::vector<uint32_t> indices;
  for (size_t p = 0; p < sol.patch_count_; ++p) {
    const auto base = static_cast<uint32_t>(positions.size());
    const auto& q = sol.nodes_[p].corners;
    if (sol.nodes_[p].triangle) {
      positions.insert(positions.end(), {q[0], q[1], q[2]});
      indices.insert(indices.end(), {base, base + 1, base + 2});
      sol.prim_patch_.push_back(uint32_t(p));
    } else {
      positions.insert(positions.end(), {q[0], q[1], q[2], q[3]});
      indices.insert(indices.end(), {base, base + 1, base + 2, base, base + 2, base + 3});
      sol.prim_patch_.insert(sol.prim_patch_.end(), {uint32_t(p), uint32_t(p)});
    }
  }
  auto id = sol.patch_rays_->add_triangles(positions, indices);
  if (!id) return id.status();
  LOOM_RETURN_IF_ERROR(sol.patch_rays_->commit());
  Vec3 lo = sol.nodes_[0].corners[0], hi = lo;
  for (size_t p = 0; p < sol.patch_count_; ++p)
    for (const Vec3& c : sol.nodes_[p].corners) {
      lo = min(lo, c);
      hi = max(hi, c);
    }
  const float scale = std::max(length(hi - lo), 1e-6f);

  tbb::task_arena arena(options.threads > 0 ? options.threads : tbb::task_arena::automatic);
  Solver solver(*sol.patch_rays_, scale, options, sol.nodes_);
  solver.links.resize(sol.nodes_.size());
  arena.execute([&] {
    // Initial links between every pair of patches that can see each other, refined
    // against the emission alone; later sweeps refine again as radiosity builds up.
    for (uint32_t r = 0; r < sol.patch_count_; ++r)
      for (uint32_t e = 0; e < sol.patch_count_; ++e)
        if (r != e) solver.refine_into(r, solver.make_link(r, e), threshold);
    for (int it = 0; it < options.iterations; ++it) {
      const bool refined = it > 0 && solver.refine_all(threshold);
      solver.gather();
      double change = 0;
      for (uint32_t p = 0; p < sol.patch_count_; ++p) solver.push_pull(p, {Rgb(), Rgb()}, floor, change);
      sol.iterations = it + 1;
      sol.max_change = change;
      if (!refined && change < options.tolerance) break;
    }
  });

  sol.link_count = 0;
  size_t leaves = 0;
  for (size_t n = 0; n < sol.nodes_.size(); ++n) {
    sol.link_count += solver.links[n].size();
    if (sol.nodes_[n].first_child < 0) ++leaves;
  }


  sol.solve_seconds = timer.seconds();
  stats.set("radiosity/patches", sol.patch_count_);
  stats.set("radiosity/nodes", sol.nodes_.size());
  stats.set("radiosity/leaves", leaves);
  stats.set("radiosity/links", sol.link_count);
  stats.set("radiosity/iterations", sol.iterations);
  stats.set("radiosity/max_change", sol.max_change);
  stats.set("radiosity/shadow_rays", solver.shadow_rays);
  stats.set("time/radiosity_s", sol.solve_seconds);
  return sol;
}

namespace {

// Inverts the bilinear map of `q` at a point on (or near) it by Gauss-Newton.
Vec2 invert_bilinear(const std::array<Vec3, 4>& q, Vec3 p) {
  float u = 0.5f, v = 0.5f;
  for (int it = 0; it < 10; ++it) {
    const Vec3 r = bilerp(q, u, v) - p;
    const Vec3 du = bilerp_du(q, v), dv = bilerp_dv(q, u);
    const float a = dot(du, du), b = dot(du, dv), c = dot(dv, dv);
    const float g0 = dot(du, r), g1 = dot(dv, r);
    const float det = a * c - b * b;
    if (!(std::fabs(det) > 0)) break;
    u -= (c * g0 - b * g1) / det;
    v -= (a * g1 - b * g0) / det;
    u = std::clamp(u, 0.0f, 1.0f);
    v = std::clamp(v, 0.0f, 1.0f);
  }
  return {u, v};
}

}  // namespace

Image render_radiosity_preview(const RadiositySolution& solution, const SceneCamera& camera, int width, int height,
                               int grid) {
  Image image(width, height);
  const PinholeCamera cam(camera, width, height);
  const int cells = std::max(grid, 1);
  tbb::parallel_for(tbb::blocked_range<int>(0, height), [&](const tbb::blocked_range<int>& rows) {
    enable_flush_denormals();
    for (int y = rows.begin(); y != rows.end(); ++y)
      for (int x = 0; x < width; ++x) {
        Rgb sum;
        for (int s = 0; s < cells * cells; ++s) {
          const float px = float(x) + (float(s % cells) + 0.5f) / float(cells);
          const float py = float(y) + (float(s / cells) + 0.5f) / float(cells);
          const Ray ray = cam.ray(px, py);
          const Hit hit = solution.patch_rays_->intersect(ray);
          if (!hit.valid()) continue;
          const uint32_t patch = solution.prim_patch_[hit.prim_id];
          Vec2 uv;
          if (solution.nodes_[patch].triangle) {
            // Barycentrics (b1, t) of p1, p2: P(u, v) = p0 + u (1 - v) e1 + v e2.
            const float t = std::clamp(hit.v, 0.0f, 1.0f);
            const float b1 = std::clamp(hit.u, 0.0f, 1.0f);
            uv = {t < 1 ? std::clamp(b1 / (1 - t), 0.0f, 1.0f) : 0.0f, t};
          } else {
            const Vec3 p = ray.origin + ray.dir * hit.t;
            uv = invert_bilinear(solution.nodes_[patch].corners, p);
          }
          const auto& leaf = solution.nodes_[solution.leaf_at(patch, uv.x, uv.y)];
          const int side = dot(leaf.normal, ray.dir) < 0 ? 0 : 1;
          sum += leaf.exitance[size_t(side)] * kInvPi;
        }
        image.pixels()[size_t(y) * size_t(width) + size_t(x)] = sum / float(cells * cells);
      }
  });
  return image;
}

}  // namespace loom::render
