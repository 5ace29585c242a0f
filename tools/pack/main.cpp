// loom-pack: inspect and check BTF packs (formats/pack.h).
//
//   loom-pack info PACK [--json]   what the pack holds (structural checks only)
//   loom-pack verify PACK          structural checks and every blob's checksum
//
// Exit 0 on success; otherwise non-zero with the reader's one-line message on
// stderr. Each subcommand is an options struct, a CLI11 subcommand that fills it
// and a run function; new subcommands (eval, show) follow the same pattern.
#include <cstdio>
#include <functional>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "formats/pack.h"

namespace {

constexpr int kExitFailure = 1;

struct InfoOptions {
  std::string pack;
  bool json = false;
};

struct VerifyOptions {
  std::string pack;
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

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"loom-pack: inspect and check Loom BTF packs (.btfpack)."};
  app.require_subcommand(1);
  app.footer(
      "Examples:\n"
      "  loom-pack info wicker.btfpack          summary of a pack\n"
      "  loom-pack info wicker.btfpack --json   the same, as JSON\n"
      "  loom-pack verify wicker.btfpack        exit 0 only if every byte checks out");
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
