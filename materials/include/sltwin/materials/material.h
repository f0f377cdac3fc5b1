// Materials: BRDFs as pure functions, plus the material library files (materials/*.yaml).
// The set of models is closed, so it is a std::variant (no virtual calls in the hot path).
#pragma once
#include <Eigen/Core>
#include <string>
#include <variant>
#include <vector>

namespace sltwin::materials {

struct Lambertian {
  double albedo = 0.5;  // hemispherical reflectance at the laser wavelength
};

using Bsdf = std::variant<Lambertian>;

struct Material {
  std::string name;
  std::string description;
  Bsdf bsdf;
};

// BRDF value f(wi, wo) in 1/sr; wi, wo point away from the surface, n is the unit normal.
inline double eval_brdf(const Lambertian& m, const Eigen::Vector3d& wi, const Eigen::Vector3d& wo,
                        const Eigen::Vector3d& n) {
  return (wi.dot(n) > 0 && wo.dot(n) > 0) ? m.albedo / 3.14159265358979323846 : 0.0;
}
inline double eval_brdf(const Bsdf& b, const Eigen::Vector3d& wi, const Eigen::Vector3d& wo,
                        const Eigen::Vector3d& n) {
  return std::visit([&](const auto& m) { return eval_brdf(m, wi, wo, n); }, b);
}

// Loads one material file; the model name must be one that is implemented.
Material load_material(const std::string& file);
// Finds <name>.yaml in the directories, in order. Throws InputError naming `field` in `file`.
Material find_material(const std::string& name, const std::vector<std::string>& dirs,
                       const std::string& file, const std::string& field, int line);
// The library shipped with sltwin (materials/ in the source tree).
std::string library_dir();

}  // namespace sltwin::materials
