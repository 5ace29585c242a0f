// Step 3 of hierarchical radiosity (paper §3, Fig. 4b; docs/design.md §6), the
// transfer: a link carries light from an emitter element to the receiver that
// holds it. For up to four disks of the emitter (its quadrants, whose
// sub-patches' own radiance is read once they exist) and 4, 16 or 64 points of
// the receiver (more the nearer the two are for the receiver's width), the
// unoccluded transfer from each emitter quadrant is the exact
// point-to-polygon form factor (renderer/radiosity/form_factor.h) by default,
// or the disk approximation A cos cos / (pi r^2 + A) on request
// (FormFactorRule), kept per (receiver side, emitter side) class and times a
// visibility fraction from jittered rays through the patch scene (so through
// textured holes by their transparency). The emitter's radiance is read in its
// exit bin toward the receiver and lands in the receiver's incident bin toward
// the emitter.
#pragma once

#include <array>
#include <cstdint>

namespace loom::render {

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
  // Per receiver quadrant ((u, v) order, as its children), the quadrant's mean
  // unoccluded transfer over the receiver's mean (area-weighted mean 1): when
  // the receiver has children, each child is pushed its own quadrant's share
  // of the light the link brings, not the receiver's mean.
  std::array<float, 4> share{1.0f, 1.0f, 1.0f, 1.0f};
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

// The oracle's variation rule (RadiositySolver::needs_refinement).
inline constexpr float kShareSpread = 0.5f;
inline constexpr double kShareSpreadPower = 0.1;
// A link whose shares spread so, at a receiver with children, moves onto them
// (RadiositySolver::varies_over_children) unless it carries under this much of
// the refinement bound, or under this share of the receiver's irradiance.
inline constexpr double kMoveDownPower = 1e-3;
inline constexpr double kMoveDownShare = 0.01;

// Links between elements whose depths sum to less than this are refined on their
// unoccluded transfer when no visibility ray gets through.
inline constexpr int kCoarseDepth = 4;

}  // namespace loom::render
