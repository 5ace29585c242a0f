// Pictures of a pack's tables (what `loom-pack show` writes), in the spirit of
// the paper's Fig. 2 (BRDF, BTDF and view-dependent transparency of the
// wickerwork) and Fig. 3 (a self-shadowing directional map):
//
//   brdf_lobe_thetaTT.png     level-0 front BRDF for light from (TT, phi) as a
//                             shaded 3D polar surface: radius = BRDF in the exit
//                             direction (bilinear between bin centres)
//   btdf_lobe_thetaTT.png     the same for the BTDF (the lobe hangs below the plane)
//   brdf_maps.png, btdf_maps.png
//                             the same tables per exit bin on equal-area disks
//   plane_of_incidence.png    BRDF (up) and BTDF (down) in the plane of incidence
//   transparency_vs_theta.png transparency against theta, front and back, phi 0 and 90
//   transparency_maps.png     transparency per incident bin, front and back disks
//   shadow_map.png            the self-shadow bits of one micro-patch (front, back)
//   micro_geometry_top.png    the micro-geometry seen from +z, 2 x 2 tiles, shaded
//   interreflection_top.png   F_i of every micro-patch for normal incidence, from +z
//   index.html                every picture with a caption
//
// Pictures need only the pack: micro-geometry pictures are skipped (and the page
// says so) for packs without micro-geometry. Every file is written atomically.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "common/status.h"
#include "formats/pack.h"

namespace loom::pack_tool {

struct ShowOptions {
  std::filesystem::path output_dir;           // created if missing
  std::vector<double> lobe_thetas_deg = {0, 30, 60};  // incident directions of the lobes
  double lobe_phi_deg = 0;
  int level = 0;  // pyramid level of the lobes, maps and transparency (cell 0,0)
};

struct ShowPicture {
  std::string file;  // name inside output_dir
  std::string title;
  std::string caption;
};

struct ShowReport {
  std::vector<ShowPicture> pictures;  // in index.html order
  std::vector<std::string> skipped;   // pictures not drawn, and why
  std::filesystem::path index_html;
};

// Draws every picture of `pack` into options.output_dir and writes index.html.
// Fails on a bad option (a theta outside [0, 90], a level the pack lacks), an
// unreadable table, or a file that cannot be written; messages name the file.
Result<ShowReport> show_pack(const PackReader& pack, const ShowOptions& options);

}  // namespace loom::pack_tool
