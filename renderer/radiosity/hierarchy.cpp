#include "renderer/radiosity/hierarchy.h"

namespace loom::render {

float quad_area(const std::array<Vec3, 4>& q) {
  return 0.5f * (length(cross(q[1] - q[0], q[2] - q[0])) + length(cross(q[2] - q[0], q[3] - q[0])));
}

void init_node_geometry(RadiosityNode& n, const std::array<Vec3, 4>& root_corners) {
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
  // A textured mesh triangle's tile frame is its texture's u axis, set on the
  // root (make_initial_patches) and kept by its sub-patches, which share its plane.
  if (n.triangle && n.texture >= 0 && length(n.tangent) > 0) return;
  // Gram-Schmidt, so the tile frame stays orthonormal on skewed quads.
  Vec3 t = du - n.normal * dot(du, n.normal);
  if (!(length(t) > 0)) t = Frame::from_normal(n.normal).s;
  n.tangent = normalize(t);
}

RadiosityNode child_node(const RadiosityNode& parent, int i, int j, const std::array<Vec3, 4>& root_corners) {
  RadiosityNode c = parent;
  c.depth += 1;
  c.size *= 0.5f;
  c.u0 += float(i) * c.size;
  c.v0 += float(j) * c.size;
  c.first_child = -1;
  init_node_geometry(c, root_corners);
  return c;
}

uint32_t leaf_at(const std::vector<RadiosityNode>& nodes, size_t patch, float u, float v) {
  auto n = static_cast<uint32_t>(patch);
  while (nodes[n].first_child >= 0) {
    const RadiosityNode& node = nodes[n];
    const int i = (u - node.u0) / node.size >= 0.5f ? 1 : 0;
    const int j = (v - node.v0) / node.size >= 0.5f ? 1 : 0;
    n = uint32_t(node.first_child) + uint32_t(i + 2 * j);
  }
  return n;
}

}  // namespace loom::render
