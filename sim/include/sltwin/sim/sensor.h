// Radiometry and the sensor signal chain (PHYSICS.md, "Sensor: EMVA 1288").
#pragma once
#include "sltwin/calib/rig.h"
#include "sltwin/core/rng.h"

namespace sltwin::sim {

constexpr double kPlanck = 6.62607015e-34;
constexpr double kLightSpeed = 299792458.0;

// Electrons per second collected by one pixel per unit scene radiance (W/m^2/sr), on axis:
// E_sensor = pi L tau / (4 F#^2), photons = E A_pix lambda / (h c), electrons = QE photons.
// Multiply by cos^4 of the field angle for the natural vignetting.
inline double electrons_per_radiance(const calib::SensorParams& s, double f_number,
                                     double transmission, double wavelength_m) {
  const double a_pix = (s.pitch_um * 1e-6) * (s.pitch_um * 1e-6);
  const double photon_j = kPlanck * kLightSpeed / wavelength_m;
  return s.qe * 3.14159265358979323846 * transmission / (4.0 * f_number * f_number) * a_pix /
         photon_j;
}

// One exposure of one pixel: photo-electrons from the mean signal rate and dark current,
// Poisson shot noise, full-well clipping, Gaussian read noise, gain, black level, and the
// ADC (rounding and clipping to the code range).
inline unsigned short expose_pixel(const calib::SensorParams& s, double signal_e_per_s,
                                   double exposure_s, Rng& rng) {
  const double mean_e = (signal_e_per_s + s.dark_current_e_per_s) * exposure_s;
  double e = s.shot_noise ? double(rng.poisson(mean_e)) : mean_e;
  if (e > s.full_well_e) e = s.full_well_e;
  if (s.read_noise) e += s.read_noise_e * rng.normal();
  double dn = std::nearbyint(s.black_level_dn + s.gain_dn_per_e * e);
  if (dn < 0) dn = 0;
  if (dn > s.max_dn()) dn = s.max_dn();
  return static_cast<unsigned short>(dn);
}

// The single exposure for the whole stack: the given percentile of the noise-free signal
// rate reaches `fraction` of full scale (PHYSICS.md, "Auto-exposure").
inline double auto_exposure(const calib::SensorParams& s, double percentile_rate_e_per_s) {
  if (s.fixed_exposure_s > 0) return s.fixed_exposure_s;
  const double target_e =
      (s.autoexposure_fraction * s.max_dn() - s.black_level_dn) / s.gain_dn_per_e;
  const double rate = percentile_rate_e_per_s + s.dark_current_e_per_s;
  double t = rate > 0 ? target_e / rate : s.max_exposure_s;
  if (t < s.min_exposure_s) t = s.min_exposure_s;
  if (t > s.max_exposure_s) t = s.max_exposure_s;
  return t;
}

}  // namespace sltwin::sim
