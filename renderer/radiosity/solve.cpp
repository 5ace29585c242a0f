// Step 5 of hierarchical radiosity (paper §3; docs/design.md §6), solving:
// Jacobi sweeps. Each sweep gathers, for every node, the irradiance its links
// bring per side and incident bin (from the emitter's quadrant sub-patches
// where they exist, in the emitter's exit bin toward the receiver); then
// push-pull in radiance terms: irradiance a node gathered is pushed down to its
// children unchanged (per side and bin), each leaf shades it into outgoing
// radiance (Lambertian albedo and transmittance for a plain patch, the BRDF and
// BTDF of its pyramid level and cell for a textured one), and radiance is
// pulled up as the area-weighted mean of the children.
#include <algorithm>
#include <cmath>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include "common/interrupt.h"
#include "renderer/radiosity/solver.h"

namespace loom::render {

void RadiositySolver::gather() {
  gathered.assign(rad_.size(), Rgb());
  // Room for the quadrant deviations of every node with children and links.
  deviation_offset.assign(nodes_.size(), -1);
  size_t deviation_size = 0;
  for (size_t n = 0; n < nodes_.size(); ++n)
    if (nodes_[n].first_child >= 0 && !links[n].empty()) {
      deviation_offset[n] = int64_t(deviation_size);
      deviation_size += 4 * 2 * size_t(nodes_[n].bins);
    }
  deviation.assign(deviation_size, Rgb());
  tbb::parallel_for(tbb::blocked_range<size_t>(0, nodes_.size()), [&](const tbb::blocked_range<size_t>& range) {
    if (interrupted()) return;
    for (size_t n = range.begin(); n != range.end(); ++n) {
      const Node& node = nodes_[n];
      Rgb* g = &gathered[node.offset];
      Rgb* dev = deviation_offset[n] >= 0 ? &deviation[size_t(deviation_offset[n])] : nullptr;
      const size_t values = 2 * size_t(node.bins);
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
          if (dev)
            for (size_t q = 0; q < 4; ++q) {
              const float d = link.share[q] - 1.0f;
              dev[q * values + link.r_bin] += in[0] * d;
              dev[q * values + size_t(node.bins) + link.r_bin] += in[1] * d;
            }
        }
      }
    }
  });
}

// A leaf's outgoing radiance from the irradiance h arriving per side and bin.
void RadiositySolver::shade(uint32_t n, const Rgb* h) {
  const Node& node = nodes_[n];
  Rgb* out = &rad_[node.offset];
  if (node.texture < 0) {
    out[0] = (node.emitted_exitance + node.albedo * h[0] + node.transmittance * h[1]) * kInvPi;
    out[1] = (node.albedo * h[1] + node.transmittance * h[0]) * kInvPi;
    return;
  }
  const RadiosityTexture& tx = *texture_of(node);
  const size_t count = size_t(tx.count);
  // The pack cells the leaf covers, with their shares of its area: on a tile
  // of a quad, its own cell of level = depth; on a mesh triangle, whose cells
  // do not follow the pack's, the level whose cells are as large as the
  // leaf's texture-space extent, and the cells under its four quadrants
  // (each cell once, with the sum of its quadrants' shares).
  int level = std::min(node.depth, tx.levels - 1);
  std::array<size_t, 4> cells{};
  std::array<float, 4> share{};
  int used = 0;
  if (const TexturedTriangle* t = scene_.textured_triangle(node.root)) {
    const float extent = std::sqrt(node.area) / t->tile_size;
    level = std::clamp(int(std::floor(std::log2(1.0f / std::max(extent, 1e-6f)))), 0, tx.levels - 1);
    for (int q = 0; q < 4; ++q) {
      const Quadrant qd = quadrant_of(node, q);
      const Vec2 c = wrap_to_tile(texture_point(*t, {qd.u, qd.v}));
      const size_t cell = tx.cell(level, c.x, c.y);
      int k = 0;
      while (k < used && cells[size_t(k)] != cell) ++k;
      if (k == used) cells[size_t(used++)] = cell;
      share[size_t(k)] += qd.weight;
    }
  } else {
    cells[0] = tx.cell(level, node.u0 + 0.5f * node.size, node.v0 + 0.5f * node.size);
    share[0] = 1;
    used = 1;
  }
  std::fill(out, out + 2 * count, Rgb());
  for (int k = 0; k < used; ++k)
    for (int s = 0; s < 2; ++s) {
      const size_t cell = cells[size_t(k)];
      const float w = share[size_t(k)];
      const float* brdf = tx.brdf[size_t(s)][size_t(level)] + cell * count * count * 3;
      const float* btdf = tx.btdf[size_t(s)][size_t(level)] + cell * count * count * 3;
      Rgb* same = out + size_t(s) * count;
      Rgb* other = out + size_t(1 - s) * count;
      for (size_t i = 0; i < count; ++i) {
        const Rgb e = h[size_t(s) * count + i] * w;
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

std::array<Rgb, 2> RadiositySolver::exitance_of(uint32_t n) const {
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

namespace {

// The bilinear through four quadrant means (at u, v = 1/4 and 3/4) has, at the
// corner (0 or 1) on one axis, the weights 1.5 (its own quadrant) and -0.5.
constexpr float kCornerWeight[2][2] = {{1.5f, -0.5f}, {-0.5f, 1.5f}};

// The bilinear field with corner values c (index j * 2 + i at u = i, v = j), at (u, v).
inline Rgb bilinear(const Rgb* const c[4], size_t k, float u, float v) {
  return c[0][k] * ((1 - u) * (1 - v)) + c[1][k] * (u * (1 - v)) + c[2][k] * ((1 - u) * v) + c[3][k] * (u * v);
}

inline Rgb non_negative(const Rgb& x) { return Rgb(std::max(x.r, 0.0f), std::max(x.g, 0.0f), std::max(x.b, 0.0f)); }

}  // namespace

// Pushes gathered irradiance down as a bilinear field over each node (per side
// and incident bin; the corner values of the bilinear through the quadrant
// shares of a node's links, plus what its ancestors pushed, restricted to the
// node), so a leaf far below the node that holds a link gets the light at its
// own place, not its ancestor's quadrant mean. A leaf shades the field's mean
// (clamped at 0 where the extrapolation to a corner went below) into outgoing
// radiance; radiance is pulled up as the area-weighted mean of the children.
// `change` collects the leaves' relative change of exitance.
void RadiositySolver::push_pull(uint32_t n, const Rgb* from_above, float floor, double& change) {
  const size_t values = 2 * size_t(nodes_[n].bins);
  // The node's field: four corners of `values` each.
  std::vector<Rgb> field(4 * values);
  const Rgb* own = &gathered[nodes_[n].offset];
  const Rgb* dev = deviation_offset[n] >= 0 ? &deviation[size_t(deviation_offset[n])] : nullptr;
  for (size_t c = 0; c < 4; ++c)
    for (size_t k = 0; k < values; ++k) {
      Rgb x = from_above[c * values + k] + own[k];
      if (dev)
        for (size_t q = 0; q < 4; ++q) x += dev[q * values + k] * (kCornerWeight[c & 1][q & 1] * kCornerWeight[c >> 1][q >> 1]);
      field[c * values + k] = x;
    }
  std::vector<Rgb> h(values);
  for (size_t k = 0; k < values; ++k)
    h[k] = (field[k] + field[values + k] + field[2 * values + k] + field[3 * values + k]) * 0.25f;
  {
    Node& node = nodes_[n];
    node.irradiance = {};
    for (size_t k = 0; k < values; ++k) node.irradiance[k < values / 2 ? 0 : 1] += non_negative(h[k]);
  }
  if (nodes_[n].first_child < 0) {
    for (Rgb& x : h) x = non_negative(x);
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
  const Rgb* const corner[4] = {&field[0], &field[values], &field[2 * values], &field[3 * values]};
  std::vector<Rgb> sum(values);
  std::vector<Rgb> below(4 * values);
  float area = 0;
  std::array<Rgb, 2> exitance{};
  for (uint32_t q = 0; q < 4; ++q) {
    const auto child = uint32_t(nodes_[n].first_child) + q;
    // The child's corners on the node's field: u, v in {0, 1/2, 1}.
    for (size_t c = 0; c < 4; ++c) {
      const float u = 0.5f * float((q & 1) + (c & 1)), v = 0.5f * float((q >> 1) + (c >> 1));
      for (size_t k = 0; k < values; ++k) below[c * values + k] = bilinear(corner, k, u, v);
    }
    push_pull(child, below.data(), floor, change);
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

double RadiositySolver::push_pull_all(float floor) {
  tbb::enumerable_thread_specific<double> changes(0.0);
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, uint32_t(patch_count_)),
                    [&](const tbb::blocked_range<uint32_t>& range) {
                      double& change = changes.local();
                      std::vector<Rgb> zero;
                      for (uint32_t p = range.begin(); p != range.end(); ++p) {
                        zero.assign(4 * 2 * size_t(nodes_[p].bins), Rgb());
                        push_pull(p, zero.data(), floor, change);
                      }
                    });
  double change = 0;
  for (double c : changes) change = std::max(change, c);
  return change;
}

}  // namespace loom::render
