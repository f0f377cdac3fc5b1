// Radiometry and the sensor signal chain (PHYSICS.md, "Sensor: EMVA 1288").
#pragma once
#include <cmath>
#include <cstdint>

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

// The fixed pattern of one pixel (EMVA 1288 release 4.0, spatial non-uniformity: PRNU1288 and
// DSNU1288). PRNU is a per-pixel gain on the photo-signal (not on the dark current), DSNU a
// per-pixel dark offset in e-, added after the full-well clip. The default is the ideal pixel.
struct PixelFpn {
  double gain = 1.0;
  double offset_e = 0.0;
};

// The fixed pattern of pixel (x, y) of one camera: gain 1 + sigma_PRNU N(0,1) (clamped at 0)
// and offset sigma_DSNU N(0,1), drawn from a stream hashed from (camera, y, x) only. It is
// the same in every frame, capture and scene; camera_id tells units apart (the camera index,
// or hash_string(serial)). Zero PRNU and DSNU give exactly PixelFpn{} without hashing.
inline PixelFpn pixel_fpn(const calib::SensorParams& s, std::uint64_t camera_id, int x, int y) {
  if (s.prnu_percent == 0 && s.dsnu_e == 0) return {};
  constexpr std::uint64_t kFpnStream = 0x46504e31323838ull;  // "FPN1288": its own domain
  Rng rng(hash_coords({kFpnStream, camera_id, std::uint64_t(y), std::uint64_t(x)}));
  const double g = 1.0 + 0.01 * s.prnu_percent * rng.normal();
  const double o = s.dsnu_e * rng.normal();
  return {g > 0 ? g : 0.0, o};
}

// One exposure of one pixel: photo-electrons from the mean signal rate (times the PRNU gain)
// and dark current, Poisson shot noise, full-well clipping, the DSNU offset, Gaussian read
// noise, gain, black level, and the ADC (rounding and clipping to the code range).
// With the default fpn the result is bit-identical to the chain without fixed pattern.
inline unsigned short expose_pixel(const calib::SensorParams& s, double signal_e_per_s,
                                   double exposure_s, Rng& rng, const PixelFpn& fpn = {}) {
  const double mean_e = (fpn.gain * signal_e_per_s + s.dark_current_e_per_s) * exposure_s;
  double e = s.shot_noise ? double(rng.poisson(mean_e)) : mean_e;
  if (e > s.full_well_e) e = s.full_well_e;
  e += fpn.offset_e;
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
