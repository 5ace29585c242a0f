// Splitting plain quads where another surface meets them (docs/design.md §6,
// "Contacts"): a wall that ends on another wall's face, or passes through
// it, divides that face into parts that see different halves of the scene.
// An element of the hierarchy that straddles the line averages a lit part
// with a dark one, and a power-based oracle does not split it: the light of
// the lit side is read too dark from everywhere, and the gathering inherits
// it. So before the solve the quad is cut along the line of every such
// contact, from side to side, making the contact an edge between initial
// patches (the classic remedy: split polygons along their intersections).
#pragma once

#include <array>
#include <vector>

#include "common/math.h"

namespace loom::render {

using Quad = std::array<Vec3, 4>;

// The tolerance and narrowest piece make_initial_patches uses, times the
// scene's bounding-box diagonal.
inline constexpr float kContactTolerance = 1e-5f;
inline constexpr float kContactMinWidth = 1e-3f;
// A quad parallel to the face (normals within kNearParallel of each other, as
// a cosine) whose corners all lie nearer to its plane than kNearFraction of
// its own width (the square root of its area) cuts it along its projected
// outline: it hides its footprint from the light on its far side, as a lamp
// hanging under a ceiling does.
inline constexpr float kNearParallel = 0.999f;
inline constexpr float kNearFraction = 0.05f;
// Cuts stop once a quad is in this many pieces.
inline constexpr size_t kMaxContactPieces = 64;

// `quad` (planar, convex, corners in order) cut along the lines where the
// surfaces `others` (quads, corners in order; triangles repeat their last
// corner) meet its plane inside it (segments on one line that overlap or
// touch count as one: a wall built of two quads): the line through a contact
// cuts the quad (or a piece of it cut before) when it crosses the piece from
// one side to the opposite side, so that both parts stay convex quads, the
// contact runs along the piece for at least `min_width` (a contact ending
// inside the piece is carried on to its sides), and neither part is thinner
// than `min_width` (world units). A quad lying parallel and near the face
// (kNearFraction) counts with its projected outline. Lines along the quad's
// own sides (a hinge) are not cuts. The pieces keep the quad's winding and plane; their areas sum
// to the quad's. At most kMaxContactPieces pieces. `tolerance` (world units)
// is how far from the plane a corner may lie and still count as on it.
std::vector<Quad> split_at_contacts(const Quad& quad, const std::vector<Quad>& others, float tolerance,
                                    float min_width);

}  // namespace loom::render
