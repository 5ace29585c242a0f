// Point queries into a pack's tables (pack_query.h).
#include "formats/pack_query.h"

#include <cmath>
#include <cstdlib>

#include <nlohmann/json.hpp>

namespace loom {
namespace {

constexpr double kDegrees = 180.0 / kPiD;

Status check_angles(const PackReader& pack, const DirectionAngles& a, std::string_view which) {
  if (!std::isfinite(a.theta_deg) || !std::isfinite(a.phi_deg))
    return error("{}: {} direction (theta {}, phi {}) is not a pair of finite angles",
                 pack.path().string(), which, a.theta_deg, a.phi_deg);
  if (a.theta_deg < 0 || a.theta_deg > 90)
    return error("{}: {} theta {} degrees is outside [0, 90] (theta is measured from the macro "
                 "normal of the side light arrives from)",
                 pack.path().string(), which, a.theta_deg);
  return Status::ok();
}

// The front-side twin of a direction: the same bin index on either side.
Vec3 front_twin(Vec3 d) { return {d.x, d.y, std::fabs(d.z)}; }

Side other(Side s) { return s == Side::kFront ? Side::kBack : Side::kFront; }

// A float as the double with the same shortest decimal form, so that JSON shows
// 0.2 rather than 0.20000000298023224; it reads back as the same float.
double json_number(float v) { return std::strtod(fmt::format("{}", v).c_str(), nullptr); }

nlohmann::json rgb_json(const Rgb& c) {
  return nlohmann::json::array({json_number(c.r), json_number(c.g), json_number(c.b)});
}
nlohmann::json vec_json(const Vec3& v) {
  return nlohmann::json::array({json_number(v.x), json_number(v.y), json_number(v.z)});
}
nlohmann::json angles_json(const DirectionAngles& a) {
  return nlohmann::json::array({a.theta_deg, a.phi_deg});
}

}  // namespace

Vec3 direction_from_angles(const DirectionAngles& angles, Side side) {
  const double t = angles.theta_deg / kDegrees, p = angles.phi_deg / kDegrees;
  const double z = std::cos(t);
  return {static_cast<float>(std::sin(t) * std::cos(p)), static_cast<float>(std::sin(t) * std::sin(p)),
          static_cast<float>(side == Side::kFront ? z : -z)};
}

DirectionAngles angles_of(Vec3 d) {
  const double x = double(d.x), y = double(d.y), z = std::fabs(double(d.z));
  const double rho = std::hypot(x, y);
  DirectionAngles a;
  a.theta_deg = std::atan2(rho, z) * kDegrees;
  a.phi_deg = rho > 0 ? std::atan2(y, x) * kDegrees : 0.0;
  if (a.phi_deg < 0) a.phi_deg += 360.0;
  return a;
}

std::string_view side_name(Side side) { return side == Side::kFront ? "front" : "back"; }

Rgb directional_sum(const BsdfTableView& table, const HemisphereBins& bins, int cell_u, int cell_v,
                    int in_bin) {
  LOOM_CHECK_EQ(table.bins(), bins.count());
  double sum[kPackChannels] = {0, 0, 0};
  for (int o = 0; o < bins.count(); ++o) {
    const double w = bins.proj_solid_angle(o);
    for (int c = 0; c < kPackChannels; ++c) sum[c] += w * double(table(cell_u, cell_v, in_bin, o, c));
  }
  return {static_cast<float>(sum[0]), static_cast<float>(sum[1]), static_cast<float>(sum[2])};
}

Result<PackQuery> query_pack(const PackReader& pack, const PackQueryRequest& request) {
  const PackHeader& h = pack.header();
  const std::string file = pack.path().string();
  if (request.level < 0 || request.level >= h.levels)
    return error("{}: level {} is out of range: the pack has levels 0 to {}", file, request.level,
                 h.levels - 1);
  const int cells = 1 << request.level;
  if (request.cell_u < 0 || request.cell_u >= cells || request.cell_v < 0 || request.cell_v >= cells)
    return error("{}: cell ({}, {}) is out of range at level {}: cells there are 0 to {} along "
                 "each axis",
                 file, request.cell_u, request.cell_v, request.level, cells - 1);
  LOOM_RETURN_IF_ERROR(check_angles(pack, request.in, "incident"));
  if (request.out) LOOM_RETURN_IF_ERROR(check_angles(pack, *request.out, "exit"));

  auto brdf = pack.brdf(request.side, request.level);
  if (!brdf) return brdf.status();
  auto btdf = pack.btdf(request.side, request.level);
  if (!btdf) return btdf.status();
  auto transparency = pack.transparency(request.side, request.level);
  if (!transparency) return transparency.status();

  const HemisphereBins bins(h.bins_per_axis);
  PackQuery q;
  q.request = request;
  q.bins_per_axis = h.bins_per_axis;
  q.dir_in = direction_from_angles(request.in, request.side);
  // Bins are mirrored between the sides, so the index comes from the front
  // twin; this also keeps theta = 90 (z = +-6e-17) on the requested side.
  q.bin_in = bins.bin_of(front_twin(q.dir_in));
  q.bin_in_center = angles_of(bins.direction(q.bin_in, Side::kFront));
  const int u = request.cell_u, v = request.cell_v;
  if (request.out) {
    q.dir_out_reflected = direction_from_angles(*request.out, request.side);
    q.dir_out_transmitted = direction_from_angles(*request.out, other(request.side));
    const int o = bins.bin_of(front_twin(*q.dir_out_reflected));
    q.bin_out = o;
    q.bin_out_center = angles_of(bins.direction(o, Side::kFront));
    Rgb r, t;
    for (int c = 0; c < kPackChannels; ++c) {
      r[c] = (*brdf)(u, v, q.bin_in, o, c);
      t[c] = (*btdf)(u, v, q.bin_in, o, c);
    }
    q.brdf = r;
    q.btdf = t;
  }
  q.transparency = (*transparency)(u, v, q.bin_in);
  q.albedo = directional_sum(*brdf, bins, u, v, q.bin_in);
  q.transmittance = directional_sum(*btdf, bins, u, v, q.bin_in) + Rgb(q.transparency);
  return q;
}

nlohmann::json pack_query_json(const PackQuery& q, const std::string& pack_path) {
  const PackQueryRequest& r = q.request;
  nlohmann::json j;
  j["pack"] = pack_path;
  j["level"] = r.level;
  j["cell"] = nlohmann::json::array({r.cell_u, r.cell_v});
  j["side"] = side_name(r.side);
  j["bins_per_axis"] = q.bins_per_axis;
  j["theta_in_deg"] = r.in.theta_deg;
  j["phi_in_deg"] = r.in.phi_deg;
  j["dir_in"] = vec_json(q.dir_in);
  j["bin_in"] = q.bin_in;
  j["bin_in_center_deg"] = angles_json(q.bin_in_center);
  if (r.out) {
    j["theta_out_deg"] = r.out->theta_deg;
    j["phi_out_deg"] = r.out->phi_deg;
    j["dir_out_reflected"] = vec_json(*q.dir_out_reflected);
    j["dir_out_transmitted"] = vec_json(*q.dir_out_transmitted);
    j["bin_out"] = *q.bin_out;
    j["bin_out_center_deg"] = angles_json(*q.bin_out_center);
    j["brdf"] = rgb_json(*q.brdf);
    j["btdf"] = rgb_json(*q.btdf);
  } else {
    for (const char* key : {"theta_out_deg", "phi_out_deg", "dir_out_reflected",
                            "dir_out_transmitted", "bin_out", "bin_out_center_deg", "brdf", "btdf"})
      j[key] = nullptr;
  }
  j["transparency"] = rgb_json(Rgb(q.transparency));
  j["albedo"] = rgb_json(q.albedo);
  j["transmittance"] = rgb_json(q.transmittance);
  j["units"] = {{"brdf", "1/sr"}, {"btdf", "1/sr"}, {"transparency", "fraction"},
                {"albedo", "fraction"}, {"transmittance", "fraction"}, {"angles", "degrees"}};
  return j;
}

std::string describe(const PackQuery& q, const std::string& pack_path) {
  const PackQueryRequest& r = q.request;
  const auto rgb = [](const Rgb& c) { return fmt::format("{:.6g} {:.6g} {:.6g}", c.r, c.g, c.b); };
  std::string out;
  const auto line = [&out](std::string_view label, const std::string& text) {
    out += fmt::format("{:<15}{}\n", label, text);
  };
  line("pack", pack_path);
  line("where", fmt::format("level {}, cell ({}, {}), light from the {}", r.level, r.cell_u, r.cell_v,
                            side_name(r.side)));
  line("in", fmt::format("theta {} phi {} deg -> bin {} (centre theta {:.2f} phi {:.2f})",
                         r.in.theta_deg, r.in.phi_deg, q.bin_in, q.bin_in_center.theta_deg,
                         q.bin_in_center.phi_deg));
  if (r.out) {
    line("out", fmt::format("theta {} phi {} deg -> bin {} (centre theta {:.2f} phi {:.2f})",
                            r.out->theta_deg, r.out->phi_deg, *q.bin_out, q.bin_out_center->theta_deg,
                            q.bin_out_center->phi_deg));
    line("brdf", rgb(*q.brdf) + "  1/sr");
    line("btdf", rgb(*q.btdf) + "  1/sr (exit mirrored to the other side)");
  } else {
    line("out", "none given (brdf and btdf need --out)");
  }
  line("transparency", fmt::format("{:.6g}", q.transparency));
  line("albedo", rgb(q.albedo) + "  (sum over exit bins of brdf * projected solid angle)");
  line("transmittance", rgb(q.transmittance) + "  (the same for btdf, plus transparency)");
  return out;
}

}  // namespace loom
