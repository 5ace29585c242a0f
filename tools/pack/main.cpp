// loom-pack: inspect and check BTF packs (formats/pack.h).
//
//   loom-pack info PACK [--json]   what the pack holds (structural checks only)
//   loom-pack verify PACK          structural checks and every blob's checksum
//   loom-pack eval PACK --in T,P [--out T,P] [--level L] [--cell U,V] [--side S] [--json]
//                                  table values for one direction pair (formats/pack_query.h)
//   loom-pack show PACK -o DIR     PNG pictures of the tables + index.html (tools/pack/show.h)
//
// Exit 0 on success; otherwise non-zero with the reader's one-line message on
// stderr. Each subcommand is an options struct, a CLI11 subcommand that fills it
// and a run function.
#include <cstdio>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "formats/pack.h"
#include "formats/pack_query.h"
#include "tools/pack/show.h"

namespace {

constexpr int kExitFailure = 1;

struct InfoOptions {
  std::string pack;
  bool json = false;
};

struct VerifyOptions {
  std::string pack;
};

struct EvalOptions {
  std::string pack;
  int level = 0;
  std::vector<int> cell = {0, 0};
  std::vector<double> in;   // theta, phi (degrees)
  std::vector<double> out;  // empty, or theta, phi
  std::string side = "front";
  bool json = false;
};

struct ShowCommandOptions {
  std::string pack;
  std::string output_dir;
  std::vector<double> thetas = {0, 30, 60};
  double phi = 0;
  int level = 0;
};

loom::Status run_info(const InfoOptions& options) {
  auto pack = loom::PackReader::open(options.pack);
  if (!pack) return pack.status();
  if (options.json) {
    std::fputs((loom::describe_json(*pack).dump(2) + "\n").c_str(), stdout);
  } else {
    std::fputs(loom::describe(*pack).c_str(), stdout);
  }
  return loom::Status::ok();
}

loom::Status run_verify(const VerifyOptions& options) {
  auto pack = loom::PackReader::open(options.pack);
  if (!pack) return pack.status();
  LOOM_RETURN_IF_ERROR(pack->verify());
  uint64_t blob_bytes = 0;
  for (const loom::PackBlobInfo& b : pack->blobs()) blob_bytes += b.size;
  std::printf("%s: OK (format version %u, %zu blobs, %llu bytes of tables checked)\n",
              options.pack.c_str(), pack->format_version(), pack->blobs().size(),
              static_cast<unsigned long long>(blob_bytes));
  return loom::Status::ok();
}

loom::Status run_eval(const EvalOptions& options) {
  auto pack = loom::PackReader::open(options.pack);
  if (!pack) return pack.status();
  loom::PackQueryRequest request;
  request.level = options.level;
  request.cell_u = options.cell[0];
  request.cell_v = options.cell[1];
  request.side = options.side == "back" ? loom::Side::kBack : loom::Side::kFront;
  request.in = {options.in[0], options.in[1]};
  if (!options.out.empty()) request.out = loom::DirectionAngles{options.out[0], options.out[1]};
  auto query = loom::query_pack(*pack, request);
  if (!query) return query.status();
  if (options.json) {
    std::fputs((loom::pack_query_json(*query, options.pack).dump(2) + "\n").c_str(), stdout);
  } else {
    std::fputs(loom::describe(*query, options.pack).c_str(), stdout);
  }
  return loom::Status::ok();
}

loom::Status run_show(const ShowCommandOptions& options) {
  auto pack = loom::PackReader::open(options.pack);
  if (!pack) return pack.status();
  loom::pack_tool::ShowOptions show;
  show.output_dir = options.output_dir;
  show.lobe_thetas_deg = options.thetas;
  show.lobe_phi_deg = options.phi;
  show.level = options.level;
  auto report = loom::pack_tool::show_pack(*pack, show);
  if (!report) return report.status();
  std::printf("%s: %zu pictures, see %s\n", options.pack.c_str(), report->pictures.size(),
              report->index_html.string().c_str());
  for (const std::string& s : report->skipped) std::printf("  not drawn: %s\n", s.c_str());
  return loom::Status::ok();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"loom-pack: inspect and check Loom BTF packs (.btfpack)."};
  app.require_subcommand(1);
  app.footer(
      "Examples:\n"
      "  loom-pack info wicker.btfpack          summary of a pack\n"
      "  loom-pack info wicker.btfpack --json   the same, as JSON\n"
      "  loom-pack verify wicker.btfpack        exit 0 only if every byte checks out\n"
      "  loom-pack eval wicker.btfpack --in 30,0 --out 30,180 --json\n"
      "                                         BRDF/BTDF for one direction pair\n"
      "  loom-pack show wicker.btfpack -o wicker_show   pictures + index.html");
  std::function<loom::Status()> run;

  InfoOptions info;
  CLI::App* info_cmd = app.add_subcommand(
      "info",
      "Print what a pack holds: bins, levels, micro-geometry, the size of every table "
      "and the bake's error summary. Runs the structural checks, not the checksums.");
  info_cmd->add_option("pack", info.pack, "The .btfpack file")->required();
  info_cmd->add_flag("--json", info.json, "Print the description as JSON");
  info_cmd->callback([&] { run = [&] { return run_info(info); }; });

  VerifyOptions verify;
  CLI::App* verify_cmd = app.add_subcommand(
      "verify",
      "Check a pack completely: structure and every blob's checksum. Exits 0 when "
      "the pack is valid, otherwise prints what is wrong and exits 1.");
  verify_cmd->add_option("pack", verify.pack, "The .btfpack file")->required();
  verify_cmd->callback([&] { run = [&] { return run_verify(verify); }; });

  EvalOptions eval;
  CLI::App* eval_cmd = app.add_subcommand(
      "eval",
      "Look up one direction pair in a pack: the hemisphere bins, the BRDF and BTDF, the "
      "transparency, and the incident bin's directional albedo and total transmittance. Angles "
      "are degrees: theta from the macro normal of the side light arrives from (for --side back, "
      "from -z), phi from the tile's +x toward +y.");
  eval_cmd->add_option("pack", eval.pack, "The .btfpack file")->required();
  eval_cmd->add_option("--in", eval.in, "Incident direction THETA,PHI (toward the light)")
      ->required()
      ->delimiter(',')
      ->expected(2);
  eval_cmd
      ->add_option("--out", eval.out,
                   "Exit direction THETA,PHI, theta from the same side's normal. The BRDF is for "
                   "this direction, the BTDF for its mirror image on the other side. Without it "
                   "brdf and btdf are null; albedo and transmittance are still given")
      ->delimiter(',')
      ->expected(2);
  eval_cmd->add_option("--level", eval.level, "Pyramid level (0 = the whole tile)")
      ->capture_default_str();
  eval_cmd->add_option("--cell", eval.cell, "Cell U,V of the level (U along x, V along y)")
      ->delimiter(',')
      ->expected(2)
      ->capture_default_str();
  eval_cmd->add_option("--side", eval.side, "Side the light arrives from")
      ->check(CLI::IsMember({"front", "back"}))
      ->capture_default_str();
  eval_cmd->add_flag("--json", eval.json, "Print one JSON object");
  eval_cmd->callback([&] { run = [&] { return run_eval(eval); }; });

  ShowCommandOptions show;
  CLI::App* show_cmd = app.add_subcommand(
      "show",
      "Draw a pack's tables into a folder: 3D BRDF and BTDF lobes and their equal-area maps for "
      "a few incident directions, the plane of incidence, transparency against theta, a "
      "self-shadow map, the micro-geometry and F_i seen from above, and an index.html with a "
      "caption for each picture.");
  show_cmd->add_option("pack", show.pack, "The .btfpack file")->required();
  show_cmd->add_option("-o,--output", show.output_dir, "Output folder (created if missing)")->required();
  show_cmd->add_option("--thetas", show.thetas, "Incident thetas of the lobes, degrees")
      ->delimiter(',')
      ->capture_default_str();
  show_cmd->add_option("--phi", show.phi, "Incident phi of the lobes, degrees")->capture_default_str();
  show_cmd->add_option("--level", show.level, "Pyramid level of the lobes and maps (cell 0,0)")
      ->capture_default_str();
  show_cmd->callback([&] { run = [&] { return run_show(show); }; });

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  const loom::Status status = run();
  if (!status) {
    std::fprintf(stderr, "%s\n", status.message().c_str());
    return kExitFailure;
  }
  return 0;
}
