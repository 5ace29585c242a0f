// Texture-scale inter-reflection F_i (paper §4): per micro-patch i and incident
// sphere bin k, the one-bounce inter-reflected radiance leaving patch i per unit
// incident irradiance arriving from bin k's direction, computed by micro-radiosity
// on the periodic micro-patches (form factors by cosine-weighted rays with
// wrap-around, direct visibility per bin, one bounce).
//
// Definition (it makes the V-groove test exact): light arrives from direction
// w_k (pointing toward the light) with irradiance 1 on a plane perpendicular to
// w_k. Patch j's direct irradiance is E_j = V_j(w_k) |n_j . w_k| on the side
// facing the light, its direct radiosity B_j = rho_j E_j (plus tau_j E_j on the
// far side of thin sheets). F_i(k) = rho_i / pi * sum_j F_ij B_j, the radiance
// leaving i from the light it receives by exactly one inter-reflection, RGB.
#pragma once

#include <cstdint>
#include <vector>

#include "baker/periodic_tracer.h"
#include "common/progress.h"
#include "common/status.h"

namespace loom::bake {

struct InterreflectionOptions {
  int bins_per_axis = 8;
  int form_factor_rays = 256;  // cosine-weighted rays per micro-patch (per side)
  int visibility_rays = 4;     // rays per patch and bin for direct visibility
  uint64_t seed = 1;
  Progress* progress = nullptr;  // advanced once per micro-patch
};

struct Interreflection {
  std::vector<float> values;  // [patch][2 N^2 sphere bins][3]
  uint64_t rays = 0;
  double mean_std_error = 0;  // Monte Carlo standard error, mean over entries
};

Result<Interreflection> bake_interreflection(const PeriodicScene& scene, const InterreflectionOptions& options);

}  // namespace loom::bake
