#include "sltwin/calib/projector.h"

#include <cmath>
#include <stdexcept>

#include "sltwin/core/error.h"
#include "sltwin/core/limits.h"
#include "sltwin/core/io.h"

namespace sltwin::calib {

void ProjectorParams::check() const {
  auto bad = [](const char* f, const char* m) {
    throw std::invalid_argument(std::string("projector.") + f + ": " + m);
  };
  if (!(wavelength_m > 100e-9 && wavelength_m < 20e-6)) bad("wavelength_nm", "out of range");
  if (!(power_w > 0)) bad("power_w", "must be positive");
  if (!(efficiency > 0 && efficiency <= 1)) bad("efficiency", "must be in (0, 1]");
  if (!(beam_half_angle_deg > 0 && beam_half_angle_deg < 60)) bad("beam_half_angle_deg", "must be in (0, 60)");
  if (!(visibility >= 0 && visibility <= 1)) bad("visibility", "must be in [0, 1]");
  if (!(separation_per_tilt_m > 0)) bad("separation_per_tilt_mm", "must be positive");
  if (patterns.size() < 3) bad("patterns", "at least 3 frames are needed");
  if (!(tilt_jitter_urad >= 0 && tilt_jitter_urad <= 1000)) bad("tilt_jitter_urad", "must be in [0, 1000]");
  if (!(piston_jitter_nm >= 0 && piston_jitter_nm <= 1000)) bad("piston_jitter_nm", "must be in [0, 1000]");
  if (!(std::abs(tilt_drift_urad_per_s) <= 1e4)) bad("tilt_drift_urad_per_s", "must be within +-1e4");
  if (!(std::abs(piston_drift_nm_per_s) <= 1e5)) bad("piston_drift_nm_per_s", "must be within +-1e5");
}

FringeSources fringe_sources(const ProjectorParams& p, double tilt_rad, double piston_m) {
  FringeSources s;
  const double half = 0.5 * p.separation_m(tilt_rad);
  s.p1 = Eigen::Vector3d(-half, 0, 0);
  s.p2 = Eigen::Vector3d(half, 0, 0);
  s.phase0 = p.phase_for_piston(piston_m);
  s.k = p.k();
  s.visibility = p.visibility;
  return s;
}

double fringe_factor(const FringeSources& s, const Eigen::Vector3d& x) {
  return 1.0 + s.visibility * std::cos(fringe_phase(s, x));
}

double envelope_intensity(const ProjectorParams& p, const Eigen::Vector3d& d) {
  const double w = p.beam_half_angle_deg * M_PI / 180.0;
  const double theta = std::atan2(std::hypot(d.x(), d.y()), d.z());
  const double i0 = p.efficiency * p.power_w / (0.5 * M_PI * w * w);
  return i0 * std::exp(-2.0 * theta * theta / (w * w));
}

double mean_irradiance(const ProjectorParams& p, const Eigen::Vector3d& x, const Eigen::Vector3d& n) {
  const double r2 = x.squaredNorm();
  const Eigen::Vector3d to_src = -x / std::sqrt(r2);
  const double cos_i = n.dot(to_src);
  if (cos_i <= 0) return 0.0;
  return envelope_intensity(p, x) * cos_i / r2;
}

std::vector<PatternStep> load_patterns(const std::string& path, double max_tilt_mrad) {
  const auto j = read_json(path);
  if (!j.contains("frames") || !j["frames"].is_array())
    throw_input(path, "frames", "required list is missing");
  limits::check_frame_count(path, "frames", std::int64_t(j["frames"].size()));
  std::vector<PatternStep> out;
  for (std::size_t i = 0; i < j["frames"].size(); ++i) {
    const auto& f = j["frames"][i];
    const std::string p = "frames[" + std::to_string(i) + "]";
    if (!f.is_object() || !f.contains("tilt_mrad") || !f["tilt_mrad"].is_number())
      throw_input(path, p + ".tilt_mrad", "required number is missing");
    if (!f.contains("phase_deg") || !f["phase_deg"].is_number())
      throw_input(path, p + ".phase_deg", "required number is missing");
    for (auto it = f.begin(); it != f.end(); ++it)
      if (it.key() != "tilt_mrad" && it.key() != "phase_deg")
        throw_input(path, p + "." + it.key(), "unknown key");
    const double tilt = f["tilt_mrad"].get<double>();
    if (!(tilt > 0 && tilt <= max_tilt_mrad + 1e-9))
      throw_input(path, p + ".tilt_mrad",
                  "must be in (0, " + std::to_string(max_tilt_mrad) + "] mrad");
    out.push_back({tilt * 1e-3, f["phase_deg"].get<double>() * M_PI / 180.0});
  }
  if (out.size() < 3) throw_input(path, "frames", "at least 3 frames are needed");
  return out;
}

}  // namespace sltwin::calib
