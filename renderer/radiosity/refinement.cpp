// Step 4 of hierarchical radiosity (paper §3; docs/design.md §6), refinement:
// the BFA oracle. A link is refined while the power it carries onto its
// receiver (its radiance, form factor and area, largest channel) exceeds eps
// times the scene's emitted power: the larger of its two ends is split into
// its quadrants and the link replaced by links from or to the children, down
// to the depth and area limits. Every sweep re-checks every link with the
// radiances the last one left, so that links carrying reflected light are
// refined once that light exists.
#include <algorithm>

#include "common/interrupt.h"
#include "renderer/radiosity/solver.h"

namespace loom::render {

bool RadiositySolver::splittable(uint32_t n) const {
  const Node& node = nodes_[n];
  if (node.depth >= options_.max_depth) return false;
  return double(node.area) * 0.25 >= options_.min_area_fraction * double(nodes_[node.root].area);
}

void RadiositySolver::split(uint32_t n) {
  if (nodes_[n].first_child >= 0) return;
  const std::array<Vec3, 4> root_corners = nodes_[nodes_[n].root].corners;
  const auto first = static_cast<int32_t>(nodes_.size());
  for (int j = 0; j < 2; ++j)
    for (int i = 0; i < 2; ++i) {
      const uint32_t id = push_node(nodes_, rad_, child_node(nodes_[n], i, j, root_corners));
      // The parent's estimate, until the next push-pull.
      std::copy_n(&rad_[nodes_[n].offset], 2 * size_t(nodes_[id].bins), &rad_[nodes_[id].offset]);
    }
  nodes_[n].first_child = first;
  links.resize(nodes_.size());
}

// BFA: the power the link carries onto its receiver, in W (largest channel).
double RadiositySolver::link_power(uint32_t receiver, const Link& link) const {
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
bool RadiositySolver::needs_refinement(uint32_t receiver, const Link& link, double threshold) const {
  if (!(threshold > 0)) return false;
  const double power = link_power(receiver, link);
  if (power > threshold) return true;
  // A link whose transfer differs much between the receiver's quadrants pushes
  // its children light that belongs elsewhere (an emitter above one corner of
  // a large receiver): refined while it carries a noticeable part of the bound.
  const auto [lo, hi] = std::minmax_element(link.share.begin(), link.share.end());
  return *hi - *lo > kShareSpread && power > kShareSpreadPower * threshold;
}

bool RadiositySolver::refine_into(uint32_t receiver, Link link, double threshold) {
  if (link.is_zero() || interrupted()) return false;
  if (needs_refinement(receiver, link, threshold)) {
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
  if (varies_over_children(receiver, link, threshold)) {
    const auto first = uint32_t(nodes_[receiver].first_child);
    for (uint32_t c = 0; c < 4; ++c) refine_into(first + c, make_link(first + c, link.emitter), threshold);
    return true;
  }
  links[receiver].push_back(link);
  return false;
}

// A link whose transfer differs much between the receiver's quadrants, held by
// a receiver that has children anyway, moves onto them: the bilinear push-down
// through four quadrant shares cannot follow a transfer that falls to nothing
// within one quadrant (an emitter beside the receiver at a hinge, seen edge-on),
// and pushed the children beside the emitter light that belongs elsewhere. No
// element is split for it, so it costs links, not leaves; it is skipped for a
// link too weak to matter: under kMoveDownPower of the refinement bound, or
// under kMoveDownShare of the irradiance the receiver gathers in all.
bool RadiositySolver::varies_over_children(uint32_t receiver, const Link& link, double threshold) const {
  const Node& node = nodes_[receiver];
  if (node.first_child < 0) return false;
  const auto [lo, hi] = std::minmax_element(link.share.begin(), link.share.end());
  if (!(*hi - *lo > kShareSpread)) return false;
  const double power = link_power(receiver, link);
  if (!(power > kMoveDownPower * threshold)) return false;
  const double received = double(node.irradiance[0].max_component() + node.irradiance[1].max_component());
  return !(power < kMoveDownShare * received * double(node.area));
}

// Re-checks every link against the oracle with the current radiances.
bool RadiositySolver::refine_all(double threshold) {
  bool refined = false;
  const size_t count = nodes_.size();
  for (uint32_t n = 0; n < count && !interrupted(); ++n) {
    if (links[n].empty()) continue;
    std::vector<Link> old;
    old.swap(links[n]);
    for (const Link& link : old) {
      if ((needs_refinement(n, link, threshold) && (splittable(n) || splittable(link.emitter))) ||
          varies_over_children(n, link, threshold))
        refined |= refine_into(n, link, threshold);
      else
        links[n].push_back(link);
    }
  }
  return refined;
}

}  // namespace loom::render
