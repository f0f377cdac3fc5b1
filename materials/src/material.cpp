#include "sltwin/materials/material.h"

#include <filesystem>

#include "sltwin/core/yaml.h"

namespace sltwin::materials {

std::string library_dir() { return std::string(SLTWIN_DATA_DIR) + "/materials"; }

Material load_material(const std::string& file) {
  const YamlReader r = YamlReader::load_file(file);
  Material m;
  m.name = r.get<std::string>("name");
  r.opt("description", m.description);
  const std::string model = r.get<std::string>("model");
  if (model == "lambertian") {
    Lambertian l;
    l.albedo = r.get<double>("albedo");
    if (!(l.albedo >= 0 && l.albedo <= 1)) r.fail("albedo", "must be in [0, 1]");
    m.bsdf = l;
  } else {
    r.fail("model", "unknown or not implemented BRDF model '" + model +
                        "' (implemented: lambertian)");
  }
  r.finish();
  return m;
}

Material find_material(const std::string& name, const std::vector<std::string>& dirs,
                       const std::string& file, const std::string& field, int line) {
  for (const auto& d : dirs) {
    const std::filesystem::path p = std::filesystem::path(d) / (name + ".yaml");
    if (std::filesystem::exists(p)) return load_material(p.string());
  }
  std::string where;
  for (const auto& d : dirs) where += (where.empty() ? "" : ", ") + d;
  throw_input(file, field, "material '" + name + "' not found in " + where, line);
}

}  // namespace sltwin::materials
