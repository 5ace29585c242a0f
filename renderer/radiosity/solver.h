// The radiosity solver's state while it links and solves, shared by the files
// of its steps (nobody outside renderer/radiosity/ includes this):
//   transfer.cpp    make_link: form factors and visibility of one link
//   refinement.cpp  the BFA oracle: split, refine_into, refine_all
//   solve.cpp       gathering over the links, shading, push-pull
//   clusters.cpp    the cluster tree's alpha-links and their gathering
// radiosity.cpp runs the steps in order and hands the result to a
// RadiositySolution.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "common/math.h"
#include "common/rng.h"
#include "renderer/radiosity/cluster_tree.h"
#include "renderer/radiosity/hierarchy.h"
#include "renderer/radiosity/patch_scene.h"
#include "renderer/radiosity/radiosity.h"
#include "renderer/radiosity/transfer.h"

namespace loom::render {

class RadiositySolver {
 public:
  using Node = RadiosityNode;
  using Link = RadiosityLink;

  RadiositySolver(InitialPatches patches, const PatchScene& scene, const RadiosityOptions& options)
      : nodes_(std::move(patches.nodes)),
        rad_(std::move(patches.radiance)),
        patch_count_(nodes_.size()),
        scene_(scene),
        options_(options) {}

  std::vector<Node>& nodes() { return nodes_; }
  std::vector<Rgb>& radiances() { return rad_; }
  size_t patch_count() const { return patch_count_; }

  std::vector<std::vector<Link>> links;
  std::vector<Rgb> gathered;  // per node at Node::offset, like the radiances
  // Per node with children and links: what each child quadrant's share of the
  // links adds to `gathered` (4 x 2 x bins values at deviation_offset, -1: none).
  std::vector<Rgb> deviation;
  std::vector<int64_t> deviation_offset;
  uint64_t visibility_rays = 0;

  const RadiosityTexture* texture_of(const Node& n) const {
    return n.texture >= 0 ? &*scene_.textures().list[size_t(n.texture)] : nullptr;
  }
  int bin_toward(const Node& n, Vec3 d) const {
    if (n.bins == 1) return 0;
    return texture_of(n)->bins.bin_of(to_local(n, d));
  }
  Rgb* radiance(uint32_t n, int side) { return &rad_[nodes_[n].offset + size_t(side) * nodes_[n].bins]; }
  const Rgb* radiance(uint32_t n, int side) const {
    return &rad_[nodes_[n].offset + size_t(side) * nodes_[n].bins];
  }
  Rgb radiance_toward(uint32_t n, int side, Vec3 world_dir) const {
    return node_radiance_toward(nodes_[n], radiance(n, side), scene_.textures(), world_dir);
  }
  Vec3 centroid(const Node& n) const { return node_centroid(nodes_, n); }

  // How much of the light travelling from `from` to `to` arrives
  // (PatchScene::transmission), passing through nothing or through the
  // patches `skip(root)` names (a cluster's own, whose occlusion its z-buffer
  // already counts); `any_skip`: whether there may be any.
  float transmission(Vec3 from, Vec3 to, bool& crossed) const {
    return transmission(from, to, crossed, [](uint32_t) { return false; }, false);
  }
  template <typename Skip>
  float transmission(Vec3 from, Vec3 to, bool& crossed, const Skip& skip, bool any_skip) const {
    uint64_t queries = 0;
    return scene_.transmission(from, to, skip, any_skip, crossed, queries);
  }

  // transfer.cpp
  // The unoccluded transfer from the emitter's four quadrants to points of the
  // receiver (4, 16 or 64 by distance), times the visibility fraction, and the
  // link's shares per receiver quadrant.
  Link make_link(uint32_t receiver, uint32_t emitter);

  // refinement.cpp
  bool splittable(uint32_t n) const;
  void split(uint32_t n);
  // BFA: the power the link carries onto its receiver, in W (largest channel).
  double link_power(uint32_t receiver, const Link& link) const;
  // The oracle: the link's power exceeds `threshold`, or its shares across the
  // receiver's quadrants spread by more than kShareSpread while it carries more
  // than kShareSpreadPower of the threshold.
  bool needs_refinement(uint32_t receiver, const Link& link, double threshold) const;
  // Adds `link` to `receiver`, or replaces it by finer links while the oracle asks;
  // the larger element is split. Returns whether anything was refined.
  bool refine_into(uint32_t receiver, Link link, double threshold);
  // Whether `link` moves onto its receiver's existing children (its shares
  // spread by more than kShareSpread and it carries light that matters).
  bool varies_over_children(uint32_t receiver, const Link& link, double threshold) const;
  // Re-checks every link against the oracle with the current radiances.
  bool refine_all(double threshold);

  // solve.cpp
  // Gathers over every link into `gathered` (one Jacobi sweep).
  void gather();
  // A leaf's outgoing radiance from the irradiance h arriving per side and bin.
  void shade(uint32_t n, const Rgb* h);
  std::array<Rgb, 2> exitance_of(uint32_t n) const;
  // Pushes gathered irradiance down as a bilinear field (per side and incident
  // bin; through the quadrant shares of the node's links), pulls radiance up as
  // the area-weighted mean. `from_above` is the field the ancestors pushed, at
  // the node's four corners (4 x 2 x bins values, corner j * 2 + i at u = i,
  // v = j). `change` collects the leaves' relative change of exitance.
  void push_pull(uint32_t n, const Rgb* from_above, float floor, double& change);
  double push_pull_all(float floor);

  // clusters.cpp: links between clusters of initial patches, or a cluster and a
  // (sub)patch. An endpoint id with kClusterBit set names a cluster.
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

  void build_clusters();
  // Links receiver <- emitter where at least one is a cluster (or both are the
  // same cluster: its self-link, always split into its children's pairs),
  // refined by the oracle on the link's power bound.
  void refine_any(uint32_t receiver, uint32_t emitter, double threshold);
  // Re-checks every cluster link against the oracle with the current radiances.
  bool refine_clusters(double threshold);
  size_t cluster_link_count() const;
  void gather_clusters();

 private:
  Vec3 cluster_centre(uint32_t c) const;
  float cluster_radius(uint32_t c) const;
  Vec3 endpoint_centre(uint32_t id) const;
  float endpoint_radius(uint32_t id) const;
  float endpoint_area(uint32_t id) const;
  // A random point of an endpoint, uniform by area (over a cluster's patches).
  Vec3 endpoint_point(uint32_t id, Rng& rng) const;
  // Whether initial patch `root` belongs to endpoint `id` (a cluster's member).
  bool member_of(uint32_t id, uint32_t root) const;
  // Visibility between two endpoints: jittered rays between their points, passing
  // through a cluster's own patches (its z-buffer counts their occlusion).
  float endpoint_visibility(uint32_t receiver, uint32_t emitter) const;
  ClusterLink make_cluster_link(uint32_t receiver, uint32_t emitter);
  // Radiant intensity (W/sr) of a link's emitter toward its receiver.
  Rgb emitter_intensity(const ClusterLink& l) const;
  // The oracle's power for a cluster link: an upper bound of what it may carry.
  double cluster_link_power(const ClusterLink& l) const;
  // The children of an endpoint for refinement: a cluster's sub-clusters or, for a
  // leaf cluster, its patches; a patch's quadrants (splitting it).
  std::vector<uint32_t> children_of(uint32_t id);
  void add_cluster_link(const ClusterLink& l);
  // Depth of an endpoint in the cluster tree (a patch: its cluster leaf's depth
  // plus its quadtree depth).
  int endpoint_depth(uint32_t id) const;

  std::vector<ClusterElement> elements_;              // one per initial patch
  std::vector<std::vector<ClusterLink>> cluster_in_;  // per node: cluster links it receives
  std::vector<ClusterLink> cluster_rx_;               // links a cluster receives
  bool rx_sorted_ = false;
  std::vector<int> tree_depth_of_patch_;
  std::vector<uint32_t> element_position_;  // per initial patch: its index in the tree's element order
  std::vector<double> area_prefix_;         // sums of the areas in element order, from 0

  std::vector<Node> nodes_;
  std::vector<Rgb> rad_;
  size_t patch_count_ = 0;
  const PatchScene& scene_;
  const RadiosityOptions& options_;
};

}  // namespace loom::render
