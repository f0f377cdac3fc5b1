// Materials: the material library files (materials/*.yaml) and their loading. The BRDF models
// themselves (pure functions, a closed std::variant) are in brdf.h.
#pragma once
#include <string>
#include <vector>

#include "sltwin/materials/brdf.h"

namespace sltwin::materials {

struct Material {
  std::string name;
  std::string description;
  Bsdf bsdf;
};

// Loads one material file. `model:` picks the BRDF (lambertian, oren_nayar, conductor,
// glossy_paint, mli, solar_panel, mirror); its parameters are keys of the same file, range
// checked; a bad or unknown key throws InputError naming the field.
Material load_material(const std::string& file);
// Finds <name>.yaml in the directories, in order. Throws InputError naming `field` in `file`.
Material find_material(const std::string& name, const std::vector<std::string>& dirs,
                       const std::string& file, const std::string& field, int line);
// The library shipped with sltwin (materials/ in the source tree).
std::string library_dir();

}  // namespace sltwin::materials
