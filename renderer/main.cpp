// loom-render: renders a scene file to an EXR (and optionally a PNG preview).
#include <bit>
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/image.h"
#include "common/interrupt.h"
#include "common/stats.h"
#include "formats/mesh_io.h"
#include "formats/pack.h"
#include "formats/scene.h"
#include "formats/view_plan.h"
#include "renderer/explicit_scene.h"
#include "renderer/gather/gather.h"
#include "renderer/path_tracer.h"
#include "renderer/radiosity/radiosity.h"
#include "renderer/render_scene.h"

namespace {

struct Options {
  std::string scene;
  std::string output;
  std::string method = "gather";
  std::string preview;
  std::string stats;
  std::string plan;  // the view plan (gather only)
  std::string export_explicit;
  int spp = 0;  // 0: the method's default (path 16, gather 9)
  double eps_gather = 0.1;
  int gather_rays = 1;
  int self_shadow_rays = 2;
  int levels = 0;
  bool no_self_shadow = false;
  bool no_interreflection = false;
  bool no_virtual = false;
  double eps = 1e-3;
  int iterations = 100;
  uint64_t seed = 1;
  int threads = 0;
  int width = 0, height = 0;
  float exposure = 0.0f;
  bool half = false;
  bool explicit_form = false;
  std::string clustering = "auto";
  bool quiet = false;
};

// The outputs asked for, in the order they are written; after a stop (SIGINT,
// SIGTERM) main says which are in place.
std::vector<std::string> g_written, g_pending;

int fail(const std::string& message) {
  if (loom::interrupted()) {
    std::fprintf(stderr, "loom-render: %s\n", loom::interrupted_message(g_written, g_pending).c_str());
    return loom::interrupted_exit_code();
  }
  std::fprintf(stderr, "loom-render: %s\n", message.c_str());
  return 1;
}

// Writes output `name` unless a stop came first.
template <typename Write>
loom::Status write_output(const std::string& name, Write&& write) {
  if (loom::interrupted()) return loom::interrupted_status();
  LOOM_RETURN_IF_ERROR(write());
  g_written.push_back(name);
  std::erase(g_pending, name);
  return loom::Status::ok();
}

int run(const Options& opt) {
  using namespace loom;
  Stats stats;
  const Timer total;
  Timer phase;
  if (!opt.plan.empty() && opt.method != "gather")
    return fail(fmt::format("--plan records what a gathering render reads; it needs --method gather, not --method {}",
                            opt.method));
  // -o writes OpenEXR whatever the name: a name that says otherwise (x.png)
  // would get EXR bytes under it.
  if (!opt.output.empty()) {
    std::string ext = std::filesystem::path(opt.output).extension().string();
    for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
    if (ext != ".exr")
      return fail(fmt::format("-o {}: the output is an OpenEXR image; name it .exr (--preview FILE.png writes a PNG)",
                              opt.output));
  }
  for (const std::string* name : {&opt.export_explicit, &opt.output, &opt.preview, &opt.stats, &opt.plan})
    if (!name->empty()) g_pending.push_back(*name);
  auto scene = load_scene(opt.scene);
  if (!scene) return fail(scene.message());
  stats.set("time/load_s", phase.seconds());

  if (!opt.export_explicit.empty()) {
    auto mesh = render::build_explicit_mesh(*scene);
    if (!mesh) return fail(mesh.message());
    if (Status s = write_output(opt.export_explicit, [&] { return write_obj(opt.export_explicit, *mesh); }); !s)
      return fail(s.message());
    std::printf("loom-render: wrote the explicit scene (%zu triangles, %zu materials) to %s\n", mesh->triangle_count(),
                mesh->materials.size(), opt.export_explicit.c_str());
    if (opt.output.empty()) return 0;
  }
  if (opt.output.empty()) return fail("nothing to do: give -o OUT.exr (or --export-explicit OUT.obj)");

  Result<Image> image = Image();
  ViewPlan plan;  // what a gathering view read, for --plan
  if (opt.method == "radiosity" || opt.method == "gather") {
    if (opt.method == "gather" && opt.explicit_form)
      return fail("--method gather renders textured scenes; use --method radiosity --explicit or --method path for "
                  "the explicit one");
    render::RadiosityOptions ro;
    ro.eps = opt.eps;
    ro.iterations = opt.iterations;
    ro.seed = opt.seed;
    ro.threads = opt.threads;
    ro.explicit_form = opt.explicit_form;
    if (opt.method == "gather") {
      // Refused before the solve, not after it (render_gather checks it too).
      ro.max_patches = render::GatherOptions().max_patches;
      ro.patch_limit_hint = "final gathering starts every leaf from every initial patch; render it with --method "
                            "radiosity or --method path";
    }
    ro.clustering = opt.clustering == "on"    ? render::ClusteringRule::kOn
                    : opt.clustering == "off" ? render::ClusteringRule::kOff
                                              : render::ClusteringRule::kAuto;
    auto solution = render::solve_radiosity(*scene, ro, stats);
    if (!solution) return fail(solution.message());
    std::printf("loom-render: radiosity%s: %zu patches, %zu clusters, %zu links (%zu with clusters), %d iterations "
                "(last change %.2g), %.2f s\n",
                opt.explicit_form ? " (explicit scene)" : "", solution->patch_count(), solution->cluster_count,
                solution->link_count + solution->cluster_link_count, solution->cluster_link_count,
                solution->iterations, solution->max_change, solution->solve_seconds);
    phase.reset();
    if (opt.method == "radiosity") {
      const int width = opt.width > 0 ? opt.width : scene->camera.width;
      const int height = opt.height > 0 ? opt.height : scene->camera.height;
      image = render::render_radiosity_preview(*solution, scene->camera, width, height, 4, opt.threads);
      stats.set("time/preview_s", phase.seconds());
    } else {
      render::GatherOptions go;
      go.spp = opt.spp > 0 ? opt.spp : 9;
      go.eps_gather = opt.eps_gather;
      go.gather_rays = opt.gather_rays;
      go.self_shadow_rays = opt.self_shadow_rays;
      go.levels = opt.levels;
      go.self_shadow = !opt.no_self_shadow;
      go.interreflection = !opt.no_interreflection;
      go.virtual_ray_tracing = !opt.no_virtual;
      go.seed = opt.seed;
      go.threads = opt.threads;
      go.width = opt.width;
      go.height = opt.height;
      go.progress = !opt.quiet;
      plan.scene = opt.scene;
      image = render::render_gather(*scene, *solution, go, stats, &plan);
      if (!image) return fail(fmt::format("{}: {}", opt.scene, image.message()));
    }
  } else {
    phase.reset();
    auto geometry = render::RenderScene::build(*scene);
    if (!geometry) return fail(geometry.message());
    stats.set("time/build_s", phase.seconds());
    stats.set("scene/triangles", geometry->triangles().size());
    render::PathTracerOptions pt;
    pt.spp = opt.spp > 0 ? opt.spp : 16;
    pt.seed = opt.seed;
    pt.threads = opt.threads;
    pt.width = opt.width;
    pt.height = opt.height;
    pt.progress = !opt.quiet;
    image = render::render_path(*geometry, scene->camera, pt, stats);
    if (!image) return fail(fmt::format("{}: {}", opt.scene, image.message()));
  }

  phase.reset();
  if (Status s = write_output(opt.output, [&] {
        return write_exr(opt.output, *image, opt.half ? ExrPixelType::kHalf : ExrPixelType::kFloat);
      });
      !s)
    return fail(s.message());
  if (!opt.preview.empty())
    if (Status s = write_output(opt.preview, [&] { return write_png(opt.preview, *image, opt.exposure); }); !s)
      return fail(s.message());
  stats.set("time/write_s", phase.seconds());
  stats.set("time/total_s", total.seconds());
  stats.set("method", opt.method);
  stats.set("seed", opt.seed);
  stats.set("threads", opt.threads);
  stats.set("memory/peak_rss_bytes", peak_resident_bytes());
  stats.set("output", opt.output);
  {
    double sum[3] = {0, 0, 0};
    for (const loom::Rgb& c : image->pixels())
      for (int k = 0; k < 3; ++k) sum[k] += double(c[k]);
    const double n = double(image->pixels().size());
    stats.set("image/mean", {sum[0] / n, sum[1] / n, sum[2] / n});
  }
  if (!opt.stats.empty())
    if (Status s = write_output(opt.stats, [&] { return stats.write(opt.stats); }); !s) return fail(s.message());
  if (!opt.plan.empty())
    if (Status s = write_output(opt.plan, [&] { return write_view_plan(opt.plan, plan); }); !s)
      return fail(s.message());

  std::printf("loom-render: wrote %s%s%s\n", opt.output.c_str(), opt.preview.empty() ? "" : " and ",
              opt.preview.c_str());
  if (opt.method == "radiosity") {
    std::printf("loom-render: %dx%d direct view of the radiosity solution, %.2f s total\n", image->width(),
                image->height(), total.seconds());
    return 0;
  }
  const auto& j = stats.json();
  const double rays = j["rays"]["total"].get<double>();
  const double render_s =
      opt.method == "path" ? j["time"]["render_s"].get<double>() : j["time"]["gather"]["render_s"].get<double>();
  std::printf("loom-render: %s %dx%d, %d spp, %.2f s render (%.2f s total), %.1f M rays, %.2f M rays/s, "
              "peak %.0f MiB\n",
              opt.method.c_str(), image->width(), image->height(), j["samples"]["per_pixel"].get<int>(), render_s,
              total.seconds(), rays * 1e-6, render_s > 0 ? rays * 1e-6 / render_s : 0.0,
              double(peak_resident_bytes()) / (1024.0 * 1024.0));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  namespace lr = loom::render;
  CLI::App app{fmt::format(
      "loom-render: renders a Loom scene (JSON) to a linear-radiance OpenEXR image.\n"
      "Example: loom-render assets/scenes/cornell_box.json -o cornell.exr --spp 64 --preview cornell.png\n"
      "Limits (docs/limits.md): image sides 1..{}, width x height x spp at most 2^{} samples; radiosity\n"
      "at most {} initial patches (gather: {}), path at most 2^{} triangles in the explicit form;\n"
      "the memory of either within the machine's (at most {} GiB), estimated and refused up front.",
      loom::kMaxImageSide, std::countr_zero(lr::kMaxImageSamples), lr::kMaxRadiosityPatches,
      lr::GatherOptions{}.max_patches, std::countr_zero(lr::kMaxExplicitTriangles), loom::kMaxMemoryBytes >> 30)};
  app.add_option("scene", opt.scene, "Scene file (JSON; see docs/scene-format.md; its limits: docs/limits.md)")->required();
  app.add_option("-o,--output", opt.output, "Output EXR (linear radiance, written atomically)");
  app.add_option("--export-explicit", opt.export_explicit,
                 "Write the explicit scene (textured quads replaced by their tiled micro-geometry) as OBJ+MTL");
  app.add_option("--method", opt.method,
                 fmt::format("Rendering method: gather (default: radiosity, then ray-traced final gathering with virtual ray tracing "
                 "below the pyramid; for scenes of at most {} initial patches: quads, mesh triangles, texture tiles), "
                 "path (the unbiased reference path tracer; textured quads are drawn in their "
                 "explicit form) or radiosity (directional hierarchical radiosity with clustering, written as a direct "
                 "view of the solution)", lr::GatherOptions{}.max_patches))
      ->check(CLI::IsMember({"gather", "path", "radiosity"}));
  app.add_option("--eps", opt.eps,
                 "Radiosity: BFA refinement bound, relative to the scene's emitted power (e.g. 1e-3 .. 1e-5)")
      ->check(CLI::Range(lr::kMinRadiosityEps, lr::kMaxRadiosityEps));
  app.add_option("--iterations", opt.iterations,
                 fmt::format("Radiosity: most gathering sweeps (1..{})", lr::kMaxRadiosityIterations))
      ->check(CLI::Range(1, lr::kMaxRadiosityIterations));
  app.add_option("--spp", opt.spp,
                 fmt::format("Samples (sub-pixel rays) per pixel, 1..{}, and width x height x spp at most 2^{} "
                             "(default: 9 for gather, 16 for path)",
                             lr::kMaxSpp, std::countr_zero(lr::kMaxImageSamples)))
      ->check(CLI::Range(1, lr::kMaxSpp));
  app.add_option("--eps-gather", opt.eps_gather,
                 "Gather: an element whose irradiance varies across a leaf by more than this fraction of the leaf's "
                 "irradiance is traced stochastically (its gathering list) instead of interpolated (" +
                     fmt::format("{:g}..{:g})", lr::kMinEpsGather, lr::kMaxEpsGather))
      ->check(CLI::Range(lr::kMinEpsGather, lr::kMaxEpsGather));
  app.add_option("--gather-rays", opt.gather_rays,
                 fmt::format("Gather: rays per gathering-list element and shading point (1..{})", lr::kMaxGatherRays))
      ->check(CLI::Range(1, lr::kMaxGatherRays));
  app.add_option("--levels", opt.levels,
                 fmt::format("Gather: use only the top LEVELS levels of every pack's pyramid (0 = all, at most {}), "
                             "virtual ray tracing below",
                             loom::kPackMaxLevels))
      ->check(CLI::Range(0, loom::kPackMaxLevels));
  app.add_option("--self-shadow-rays", opt.self_shadow_rays,
                 fmt::format("Gather: occlusion rays per virtually ray traced hit for the light interpolated "
                             "from its leaf (1..{}, default 2; light from the gathering list, emitters included, "
                             "gets one per ray)",
                             lr::kMaxSelfShadowRays))
      ->check(CLI::Range(1, lr::kMaxSelfShadowRays));
  app.add_flag("--no-self-shadow", opt.no_self_shadow, "Gather: no self-shadowing in virtual ray tracing");
  app.add_flag("--no-interreflection", opt.no_interreflection,
               "Gather: no texture-scale inter-reflection (F_i) in virtual ray tracing");
  app.add_flag("--no-virtual", opt.no_virtual, "Gather: no virtual ray tracing (the bottom level below the pyramid)");
  app.add_option("--seed", opt.seed, "Random seed; the same seed gives the same image on any thread count");
  app.add_option("--threads", opt.threads, fmt::format("Worker threads (0 = all cores, at most {})", loom::kMaxThreads))
      ->check(CLI::Range(0, loom::kMaxThreads));
  app.add_option("--width", opt.width, fmt::format("Override the camera's image width (1..{})", loom::kMaxImageSide))
      ->check(CLI::Range(1, loom::kMaxImageSide));
  app.add_option("--height", opt.height, fmt::format("Override the camera's image height (1..{})", loom::kMaxImageSide))
      ->check(CLI::Range(1, loom::kMaxImageSide));
  app.add_option("--preview", opt.preview, "Also write an 8-bit sRGB PNG preview");
  app.add_option("--exposure", opt.exposure, "Preview exposure in stops (PNG only)");
  app.add_flag("--half", opt.half, "Write half-float EXR channels instead of float");
  app.add_flag("--explicit", opt.explicit_form,
               "Radiosity: solve the explicit scene (textured quads replaced by their tiled micro-geometry, every "
               "triangle a patch), the paper's baseline");
  app.add_option("--clustering", opt.clustering,
                 fmt::format("Radiosity: start from a cluster hierarchy (on), from every pair of patches (off), or "
                             "cluster above {} patches (auto)",
                             lr::kClusterAutoPatches))
      ->check(CLI::IsMember({"auto", "on", "off"}));
  app.add_option("--stats", opt.stats, "Write measurements (times, rays, memory) as JSON");
  app.add_option("--plan", opt.plan,
                 "Gather: write the view plan (docs/view-plan.md): per texture the view shaded, the pyramid levels it "
                 "needs, for loom-bake SAMPLE --for-scene PLAN --texture NAME")
      ->type_name("PLAN.json");
  app.add_flag("-q,--quiet", opt.quiet, "No progress bar");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  loom::install_interrupt_handlers();
  const int code = run(opt);
  return code == 0 && loom::interrupted() ? fail("") : code;
}
