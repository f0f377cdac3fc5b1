#include "sltwin/materials/material.h"
#include "sltwin/core/input_file.h"
#include "sltwin/core/io.h"

#include <filesystem>
#include <sstream>

#include "sltwin/core/yaml.h"

namespace sltwin::materials {

std::string library_dir() { return std::string(SLTWIN_DATA_DIR) + "/materials"; }

namespace {

std::string fmt(double x) {
  std::ostringstream s;
  s << x;
  return s.str();
}

// Reads a required number and checks lo <= x <= hi (NaN fails too).
double in_range(const YamlReader& r, const std::string& key, double lo, double hi,
                const std::string& hint = "") {
  const double x = r.get<double>(key);
  if (!(x >= lo && x <= hi))
    r.fail(key, "must be in [" + fmt(lo) + ", " + fmt(hi) + "], got " + fmt(x) + hint);
  return x;
}
// The same for an optional key; `x` keeps its default when the key is absent.
void opt_in_range(const YamlReader& r, const std::string& key, double& x, double lo, double hi) {
  if (r.has(key)) x = in_range(r, key, lo, hi);
}

// GGX roughness: alpha = 0 is a perfect mirror (a delta lobe), which is model: mirror.
constexpr double kAlphaMin = 1e-4, kAlphaMax = 1.0;
const char* const kAlphaHint = " (for a perfectly smooth surface use model: mirror)";

Lambertian read_lambertian(const YamlReader& r) { return {in_range(r, "albedo", 0, 1)}; }

OrenNayar read_oren_nayar(const YamlReader& r) {
  OrenNayar m;
  m.albedo = in_range(r, "albedo", 0, 1);
  m.sigma_deg = in_range(r, "sigma_deg", 0, 60);
  return m;
}

Conductor read_conductor(const YamlReader& r) {
  Conductor m;
  if (r.has("alpha")) {
    if (r.has("alpha_x") || r.has("alpha_y"))
      r.fail("alpha", "give either alpha (isotropic) or alpha_x and alpha_y, not both");
    m.alpha_x = m.alpha_y = in_range(r, "alpha", kAlphaMin, kAlphaMax, kAlphaHint);
  } else {
    m.alpha_x = in_range(r, "alpha_x", kAlphaMin, kAlphaMax, kAlphaHint);
    m.alpha_y = in_range(r, "alpha_y", kAlphaMin, kAlphaMax, kAlphaHint);
  }
  m.ior_n = in_range(r, "ior_n", 1e-3, 20);
  m.ior_k = in_range(r, "ior_k", 0, 50);
  m.diffuse_albedo = 0;
  opt_in_range(r, "diffuse_albedo", m.diffuse_albedo, 0, 1);
  return m;
}

GlossyPaint read_glossy_paint(const YamlReader& r) {
  GlossyPaint m;
  m.albedo = in_range(r, "albedo", 0, 1);
  m.coat_ior = in_range(r, "coat_ior", 1, 3);
  m.coat_alpha = in_range(r, "coat_alpha", kAlphaMin, kAlphaMax, kAlphaHint);
  return m;
}

Mli read_mli(const YamlReader& r) {
  Mli m;
  m.film_ior = in_range(r, "film_ior", 1, 3);
  m.metal_ior_n = in_range(r, "metal_ior_n", 1e-3, 20);
  m.metal_ior_k = in_range(r, "metal_ior_k", 0, 50);
  m.metal_alpha = in_range(r, "metal_alpha", kAlphaMin, kAlphaMax, kAlphaHint);
  m.wrinkles.slope_rms_deg = in_range(r, "wrinkle_slope_deg", 0, 45);
  m.wrinkles.correlation_length_m = in_range(r, "wrinkle_correlation_length_m", 1e-5, 10);
  return m;
}

SolarPanel read_solar_panel(const YamlReader& r) {
  SolarPanel m;
  m.glass_reflectance = in_range(r, "glass_reflectance", 0, 0.2);
  m.cell_albedo = in_range(r, "cell_albedo", 0, 1);
  m.grid.pitch_m = in_range(r, "grid_pitch_m", 1e-6, 1);
  m.grid.width_m = in_range(r, "grid_width_m", 0, m.grid.pitch_m, " (at most grid_pitch_m)");
  m.grid.albedo = in_range(r, "grid_albedo", 0, 1);
  m.grid_cover = m.grid.width_m / m.grid.pitch_m;
  return m;
}

Mirror read_mirror(const YamlReader& r) {
  Mirror m;
  m.glass_ior = in_range(r, "glass_ior", 1, 3);
  m.back_reflectance = in_range(r, "back_reflectance", 0, 1);
  return m;
}

}  // namespace

Material load_material(const std::string& file) {
  const YamlReader r = YamlReader::load_file(file);
  Material m;
  m.name = r.get<std::string>("name");
  r.opt("description", m.description);
  const std::string model = r.get<std::string>("model");
  if (model == "lambertian")
    m.bsdf = read_lambertian(r);
  else if (model == "oren_nayar")
    m.bsdf = read_oren_nayar(r);
  else if (model == "conductor")
    m.bsdf = read_conductor(r);
  else if (model == "glossy_paint")
    m.bsdf = read_glossy_paint(r);
  else if (model == "mli")
    m.bsdf = read_mli(r);
  else if (model == "solar_panel")
    m.bsdf = read_solar_panel(r);
  else if (model == "mirror")
    m.bsdf = read_mirror(r);
  else
    r.fail("model", "unknown BRDF model '" + model +
                        "' (known: lambertian, oren_nayar, conductor, glossy_paint, mli, "
                        "solar_panel, mirror)");
  r.finish();
  return m;
}

Material find_material(const std::string& name, const std::vector<std::string>& dirs,
                       const std::string& file, const std::string& field, int line) {
  for (const auto& d : dirs) {
    const std::filesystem::path p = std::filesystem::path(d) / (name + ".yaml");
    if (!path_exists(p)) continue;
    if (const std::string problem = input_file_problem(p, FileKind::yaml); !problem.empty())
      throw_input(file, field, "material '" + name + "': '" + p.string() + "' " + problem, line);
    return load_material(p.string());
  }
  std::string where;
  for (const auto& d : dirs) where += (where.empty() ? "" : ", ") + d;
  throw_input(file, field, "material '" + name + "' not found in " + where, line);
}

}  // namespace sltwin::materials
