// Final gathering, the orchestration: opening the textures' tables and
// micro-geometry, the pixel loop over the film (renderer/film.h), and the
// stats (rays by kind, leaves built, texture levels used).
#include "renderer/gather/gather.h"

#include <algorithm>
#include <cmath>
#include <map>

#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include "common/interrupt.h"
#include "formats/micro_geometry.h"
#include "renderer/camera.h"
#include "renderer/film.h"
#include "renderer/gather/gatherer.h"

namespace loom::render {

Status Gatherer::open() {
  const auto& list = sol_.patch_scene().textures().list;
  std::map<const RadiosityTexture*, std::shared_ptr<const PeriodicTracer>> tracers;
  textures_.resize(scene_.textures.size());
  for (size_t i = 0; i < list.size() && i < textures_.size(); ++i) {
    if (!list[i]) continue;
    GatherTexture& t = textures_[i];
    t.tables = &*list[i];
    t.name = scene_.textures[i].name;
    t.levels = options_.levels > 0 ? std::min(options_.levels, t.tables->levels) : t.tables->levels;
    const int bins = t.tables->count;
    max_bins_ = std::max(max_bins_, size_t(bins));
    t.bin_solid_angle = float(t.tables->bins.solid_angle());
    // The bins are equal-area images of the unit square: a uniform grid of
    // points in a bin's square is uniform in its solid angle.
    constexpr int kGrid = 16;
    for (int s = 0; s < 2 * bins; ++s) {
      Vec3 sum(0, 0, 0);
      for (int a = 0; a < kGrid; ++a)
        for (int b = 0; b < kGrid; ++b)
          sum += t.tables->bins.sphere_direction(s, (float(a) + 0.5f) / kGrid, (float(b) + 0.5f) / kGrid);
      // Scaled so that its normal part is the bin's exact projected solid angle:
      // a flat micro-surface gets back exactly the irradiance the bin holds.
      const float proj = t.tables->proj[size_t(s % bins)];
      t.bin_vector.push_back(std::fabs(sum.z) > 0 ? sum * (proj / std::fabs(sum.z)) : sum);
      // A bin's cosine-weighted irradiance over its projected solid angle is its mean radiance.
      t.inv_proj.push_back(1.0f / t.tables->proj[size_t(s % bins)]);
    }
    const PackReader& pack = *t.tables->pack;
    const PackHeader& h = pack.header();
    if (!options_.virtual_ray_tracing || h.triangle_count == 0 || !(h.z_max > h.z_min)) continue;
    auto micro = read_micro_geometry(pack);
    if (!micro) return micro.status();
    auto interreflection = pack.interreflection();
    if (!interreflection) return interreflection.status();
    // Textures naming one pack share its mapping (the solver's) and its tracer.
    std::shared_ptr<const PeriodicTracer>& shared = tracers[t.tables];
    if (!shared) {
      auto tracer = PeriodicTracer::build(micro->positions, micro->indices, h.z_min, h.z_max);
      if (!tracer) return error("{}: {}", pack.path().string(), tracer.message());
      shared = std::make_shared<const PeriodicTracer>(std::move(tracer).value());
      ++tracer_count_;
    }
    t.micro = shared;
    t.interreflection = *interreflection;
    for (uint32_t m : micro->face_materials) {
      t.reflectance.push_back(micro->materials[m].reflectance);
      t.transmittance.push_back(micro->materials[m].transmittance);
    }
  }
  // The slab tops of textured mesh triangles with micro-geometry to trace.
  {
    std::vector<Vec3> positions;
    std::vector<uint32_t> indices;
    for (uint32_t p = 0; p < uint32_t(sol_.patch_count()); ++p) {
      const TexturedTriangle* t = patches_.textured_triangle(p);
      if (!t || nodes_[p].texture < 0) continue;
      const GatherTexture& tx = textures_[size_t(nodes_[p].texture)];
      if (!tx.micro) continue;
      const Vec3 lift = t->normal * ((std::max(tx.micro->z_max(), 0.0f) + slab_pad(*tx.micro)) * t->tile_size);
      const auto base = uint32_t(positions.size());
      for (int k = 0; k < 3; ++k) positions.push_back(nodes_[p].corners[size_t(k)] + lift);
      indices.insert(indices.end(), {base, base + 1, base + 2});
      top_patch_.push_back(p);
    }
    if (!top_patch_.empty()) {
      tops_ = std::make_unique<RayScene>(patches_.rays().device());
      auto id = tops_->add_triangles(positions, indices);
      if (!id) return id.status();
      LOOM_RETURN_IF_ERROR(tops_->commit());
    }
  }
  // Per node: the spread of its children's radiance (max - min over mean of
  // both sides' exitance), 0 for a leaf.
  spread_.assign(nodes_.size(), 0.0f);
  for (size_t i = 0; i < nodes_.size(); ++i) {
    const RadiosityNode& node = nodes_[i];
    if (node.first_child < 0) continue;
    float lo = std::numeric_limits<float>::infinity(), hi = 0, mean = 0;
    for (int c = 0; c < 4; ++c) {
      const RadiosityNode& child = nodes_[size_t(node.first_child) + size_t(c)];
      const float b = child.exitance[0].mean() + child.exitance[1].mean();
      lo = std::min(lo, b);
      hi = std::max(hi, b);
      mean += 0.25f * b;
    }
    spread_[i] = mean > 0 ? (hi - lo) / mean : 0.0f;
  }
  lit_.assign(sol_.patch_count(), 0);
  for (size_t p = 0; p < sol_.patch_count(); ++p)
    lit_[p] = (nodes_[p].exitance[0].max_component() > 0 || nodes_[p].exitance[1].max_component() > 0) ? 1 : 0;
  // A leaf in the dark compares its elements against a hundredth of the scene's
  // mean irradiance rather than against nearly nothing.
  double area = 0, sum = 0;
  for (const RadiosityNode& n : nodes_)
    if (n.first_child < 0) {
      area += double(n.area);
      sum += double(n.area) * double(n.irradiance[0].mean() + n.irradiance[1].mean());
    }
  floor_irradiance_ = area > 0 ? float(1e-2 * sum / area) : 0.0f;
  floor_irradiance_ = std::max(floor_irradiance_, 1e-20f);
  cache_ = std::make_unique<std::atomic<LeafGather*>[]>(nodes_.size());
  for (size_t i = 0; i < nodes_.size(); ++i) cache_[i].store(nullptr);
  return Status();
}

float Gatherer::transmission(Vec3 from, Vec3 to, uint32_t skip_a, uint32_t skip_b, uint64_t& rays) const {
  bool crossed = false;
  return patches_.transmission(from, to, [&](uint32_t root) { return root == skip_a || root == skip_b; }, true, crossed,
                           rays);
}

Result<Image> render_gather(const Scene& scene, const RadiositySolution& solution, const GatherOptions& options,
                            Stats& stats, ViewPlan* plan) {
  const int width = options.width > 0 ? options.width : scene.camera.width;
  const int height = options.height > 0 ? options.height : scene.camera.height;
  LOOM_RETURN_IF_ERROR(
      check_image_options(options.width, options.height, width, height, options.spp, options.threads));
  if (!(options.eps_gather >= kMinEpsGather) || !(options.eps_gather <= kMaxEpsGather))
    return error("--eps-gather {} is out of range; expected {:g}..{:g}", options.eps_gather, kMinEpsGather,
                 kMaxEpsGather);
  if (options.self_shadow_rays < 1 || options.self_shadow_rays > kMaxSelfShadowRays)
    return error("--self-shadow-rays {} is out of range; expected 1..{}", options.self_shadow_rays,
                 kMaxSelfShadowRays);
  if (options.gather_rays < 1 || options.gather_rays > kMaxGatherRays)
    return error("--gather-rays {} is out of range; expected 1..{}", options.gather_rays, kMaxGatherRays);
  if (options.vertex_rays < 1 || options.vertex_rays > kMaxVertexRays)
    return error("vertex rays {} out of range; expected 1..{}", options.vertex_rays, kMaxVertexRays);
  if (options.variance_points < 0 || options.variance_points > kMaxVariancePoints)
    return error("variance points {} out of range; expected 0..{}", options.variance_points, kMaxVariancePoints);
  if (options.levels < 0 || options.levels > kPackMaxLevels)
    return error("--levels {} is out of range; expected 0 (all) ..{}", options.levels, kPackMaxLevels);
  if (solution.patch_count() > options.max_patches)
    return error("the scene has {} initial patches, more than the {} final gathering handles (each leaf gathers "
                 "from every initial patch); render it with --method radiosity or --method path",
                 solution.patch_count(), options.max_patches);

  const Timer setup;
  Gatherer gatherer(scene, solution, options);
  LOOM_RETURN_IF_ERROR(gatherer.open());
  stats.set("time/gather/setup_s", setup.seconds());

  const PinholeCamera camera(scene.camera, width, height);
  // A sub-pixel's footprint per unit distance: the pixel's angle (at the image
  // centre) over the square root of the sub-pixels per pixel.
  const float pixel_angle = 2.0f * std::tan(0.5f * scene.camera.fov_y_deg * kPi / 180.0f) / float(height);
  const float spread = pixel_angle / std::sqrt(float(options.spp));
  const int grid = std::max(1, int(std::lround(std::sqrt(double(options.spp)))));
  const bool square = grid * grid == options.spp;

  Image image(width, height);
  tbb::enumerable_thread_specific<GatherScratch> scratch_of([&] {
    GatherScratch s;
    s.incoming.assign(2 * gatherer.max_bins(), Rgb(0.0f));
    s.bin_weight.assign(2 * gatherer.max_bins(), 0.0f);
    s.use.resize(gatherer.texture_count());
    for (size_t t = 0; t < gatherer.texture_count(); ++t)
      s.use[t].level_weight.assign(size_t(std::max(gatherer.texture(t).levels, 1)), 0.0);
    return s;
  });
  const Timer timer;
  // Emitters seen directly by the camera: a pixel across an emitter's outline
  // (a lamp's edge, over a hundred times brighter than the ceiling beside it)
  // would carry the noise of its spp samples' coverage of the emitter, most of
  // a room's relative MSE at 9 spp. What the pixel corners see decides which
  // pixels are across an outline (geometry alone, not the pixel's samples,
  // so either estimate is unbiased); in those, kEdgeEmissionRays stratified
  // rays that only look for a directly seen emitter estimate its emission,
  // and the gathering samples add only what the emitter reflects.
  const size_t lattice_w = size_t(width) + 1;
  std::vector<int64_t> corner_emitter(lattice_w * (size_t(height) + 1), -1);
  tbb::parallel_for(0, height + 1, [&](int y) {
    for (int x = 0; x <= width; ++x)
      gatherer.emission_seen(camera.ray(float(x), float(y)), spread,
                             corner_emitter[size_t(y) * lattice_w + size_t(x)]);
  });
  const int edge_grid = int(std::lround(std::sqrt(double(kEdgeEmissionRays))));
  const FilmLoop loop{options.seed, options.threads, options.progress, "gathering"};
  LOOM_RETURN_IF_ERROR(render_tiles(image, loop, [&](int x, int y, Rng& rng) {
    GatherScratch& scratch = scratch_of.local();
    const int64_t* c = &corner_emitter[size_t(y) * lattice_w + size_t(x)];
    const bool outline = c[0] != c[1] || c[0] != c[lattice_w] || c[0] != c[lattice_w + 1];
    Rgb sum(0.0f);
    for (int s = 0; s < options.spp; ++s) {
      if ((s & 255) == 255 && interrupted()) break;  // a pixel of very many samples
      // Stratified on a grid when spp is a square, independent otherwise.
      float jx = rng.uniform(), jy = rng.uniform();
      if (square) {
        const int cell_x = s % grid, cell_y = s / grid;
        jx = (float(cell_x) + jx) / float(grid);
        jy = (float(cell_y) + jy) / float(grid);
      }
      const Ray ray = camera.ray(float(x) + std::min(jx, 0x1.fffffep-1f), float(y) + std::min(jy, 0x1.fffffep-1f));
      ++scratch.counters.camera;
      const Rgb value = gatherer.radiance(ray, spread, 0, rng, scratch, !outline);
      if (is_finite(value)) sum += Rgb(std::max(value.r, 0.0f), std::max(value.g, 0.0f), std::max(value.b, 0.0f));
    }
    Rgb pixel = sum / float(options.spp);
    if (outline) {
      Rgb emitted(0.0f);
      for (int s = 0; s < edge_grid * edge_grid; ++s) {
        const float jx = (float(s % edge_grid) + rng.uniform()) / float(edge_grid);
        const float jy = (float(s / edge_grid) + rng.uniform()) / float(edge_grid);
        int64_t emitter = -1;
        emitted += gatherer.emission_seen(
            camera.ray(float(x) + std::min(jx, 0x1.fffffep-1f), float(y) + std::min(jy, 0x1.fffffep-1f)), spread,
            emitter);
        ++scratch.counters.emission;
      }
      pixel += emitted / float(edge_grid * edge_grid);
    }
    return pixel;
  }));
  const double seconds = timer.seconds();

  GatherCounters total;
  std::vector<GatherTextureUse> use(gatherer.texture_count());
  for (size_t t = 0; t < use.size(); ++t) use[t].level_weight.assign(size_t(std::max(gatherer.texture(t).levels, 1)), 0.0);
  for (const GatherScratch& s : scratch_of) {
    total.camera += s.counters.camera;
    total.behind += s.counters.behind;
    total.virtual_queries += s.counters.virtual_queries;
    total.gathering += s.counters.gathering;
    total.vertex += s.counters.vertex;
    total.self_shadow += s.counters.self_shadow;
    total.emission += s.counters.emission;
    for (size_t t = 0; t < use.size(); ++t) {
      for (size_t l = 0; l < use[t].level_weight.size(); ++l) use[t].level_weight[l] += s.use[t].level_weight[l];
      use[t].virtual_weight += s.use[t].virtual_weight;
      use[t].samples += s.use[t].samples;
      use[t].finest = std::min(use[t].finest, s.use[t].finest);
    }
  }
  const uint64_t rays = total.camera + total.behind + total.virtual_queries + total.gathering + total.vertex +
                        total.self_shadow + total.emission + uint64_t(corner_emitter.size());
  stats.set("time/gather/render_s", seconds);
  stats.set("time/gather/leaf_build_thread_s", gatherer.build_seconds());
  stats.set("rays/gather/camera", total.camera);
  stats.set("rays/gather/behind", total.behind);
  stats.set("rays/gather/virtual_queries", total.virtual_queries);
  stats.set("rays/gather/gathering", total.gathering);
  stats.set("rays/gather/vertex", total.vertex);
  stats.set("rays/gather/self_shadow", total.self_shadow);
  stats.set("rays/gather/emission", total.emission + uint64_t(corner_emitter.size()));
  stats.set("rays/total", rays);
  stats.set("rays_per_second", seconds > 0 ? double(rays) / seconds : 0.0);
  stats.set("samples/per_pixel", options.spp);
  stats.set("image/width", width);
  stats.set("image/height", height);
  const uint64_t built = gatherer.leaves_built();
  stats.set("gather/leaves_built", built);
  stats.set("gather/list_elements/mean", built ? double(gatherer.list_total()) / double(built) : 0.0);
  stats.set("gather/list_elements/max", gatherer.list_max());
  stats.set("gather/elements/mean", built ? double(gatherer.elements_total()) / double(built) : 0.0);
  stats.set("gather/cells/mean", built ? double(gatherer.cells_total()) / double(built) : 0.0);
  stats.set("memory/gather/cache_bytes", gatherer.cache_bytes());
  stats.set("memory/gather/micro_tracers", gatherer.tracer_count());
  for (size_t t = 0; t < use.size(); ++t) {
    const GatherTexture& tx = gatherer.texture(t);
    if (!tx.tables || use[t].samples == 0) continue;
    const std::string key = "gather/textures/" + tx.name + "/";
    ViewPlanTexture view;
    view.name = tx.name;
    view.pack = scene.textures[t].pack.string();
    for (size_t l = 0; l < use[t].level_weight.size(); ++l) {
      view.level_weights.push_back(use[t].level_weight[l] / use[t].samples);
      stats.set(key + "level_weight/" + std::to_string(l), view.level_weights.back());
      if (use[t].level_weight[l] > 0) view.levels_used = int(l) + 1;
    }
    stats.set(key + "virtual_weight", use[t].virtual_weight / use[t].samples);
    view.finest_footprint_tiles = double(use[t].finest);
    stats.set(key + "finest_footprint_tiles", view.finest_footprint_tiles);
    // The levels a bake for this view needs: those it read, where virtual ray
    // tracing takes over below (a pack has at least one level); without
    // micro-geometry, down to the cell the finest footprint matches.
    const int finest_level = int(std::ceil(std::log2(1.0 / std::max(double(use[t].finest), 1e-12))));
    view.levels_needed =
        tx.micro ? std::max(view.levels_used, 1) : std::clamp(finest_level + 1, 1, kPackMaxLevels);
    view.virtual_ray_tracing = tx.micro != nullptr;
    stats.set(key + "levels_used", view.levels_used);
    stats.set(key + "levels_needed", view.levels_needed);
    stats.set(key + "virtual_ray_tracing", view.virtual_ray_tracing);
    if (plan) plan->textures.push_back(std::move(view));
  }
  return image;
}

}  // namespace loom::render
