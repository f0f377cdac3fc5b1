// Spectral radiometry of the camera (PHYSICS.md, "Sunlight and the 4 nm filter"): the solar
// spectrum, the narrow band-pass filter with its angle shift, the average of the filter over
// the ray cone that reaches a pixel, and the laser line (drift, coherence). Pure functions,
// deterministic and thread-safe; the renderer combines them with its own radiometry.
//
// How the renderer uses them (lens.transmission = lens alone x filter peak, on axis):
//   laser: tau(pixel) = rig.transmission * laser_filter_factor(rig, cam, pixel)
//          (the factor is 1 for an ideal narrow cone at the filter centre, and <= 1)
//   sun:   E_in_band(pixel) = lens_transmission(rig)
//                             * cone_averaged_in_band_irradiance(sun, rig.filter, chief, cone)
//          which replaces "irradiance x transmission" for the sun's in-band part.
#pragma once
#include <Eigen/Core>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "sltwin/calib/camera.h"
#include "sltwin/calib/rig.h"
#include "sltwin/core/image.h"

namespace sltwin::sim {

// ---------------------------------------------------------------------------------------------
// Solar spectrum: ASTM G173-03 reference spectra (SMARTS v2.9.2), tabulated at 1 nm.

enum class SolarSpectrumKind {
  am0,     // extraterrestrial, the "extraterrestrial" column
  am1_5g,  // AM1.5 global on a 37 deg tilted surface, the "global_tilt" column
};

// "AM0" or "AM1.5G" (case-insensitive); nullopt for anything else.
std::optional<SolarSpectrumKind> solar_spectrum_from_name(std::string_view name);
const char* solar_spectrum_name(SolarSpectrumKind kind);

// A tabulated spectral irradiance E(lambda) in W/m^2/nm, linearly interpolated.
class SolarSpectrum {
 public:
  // Strictly increasing wavelengths (at least two), non-negative values of the same length.
  SolarSpectrum(SolarSpectrumKind kind, std::vector<double> wavelength_nm,
                std::vector<double> irradiance_w_m2_nm);

  SolarSpectrumKind kind() const { return kind_; }
  double min_nm() const { return wavelength_nm_.front(); }
  double max_nm() const { return wavelength_nm_.back(); }
  const std::vector<double>& wavelengths_nm() const { return wavelength_nm_; }
  const std::vector<double>& values() const { return irradiance_; }

  // W/m^2/nm at lambda; throws std::out_of_range outside [min_nm, max_nm].
  double irradiance(double wavelength_nm) const;

 private:
  SolarSpectrumKind kind_;
  std::vector<double> wavelength_nm_, irradiance_;
};

// The copy shipped with the project: <data dir>/data/astm_g173_780_840nm.csv.
std::string default_solar_spectrum_path();

// Reads a CSV with '#' comment lines, a header row naming the columns (wavelength_nm,
// extraterrestrial, global_tilt, ...) and one row per wavelength. A missing file, column or
// number, or a non-increasing wavelength, is an InputError naming file, column and line.
SolarSpectrum load_solar_spectrum(SolarSpectrumKind kind,
                                  const std::string& path = default_solar_spectrum_path());

// Integral of E over [lo_nm, hi_nm] (exact for the linear interpolant), W/m^2. The bounds
// must lie within the table.
double band_irradiance(const SolarSpectrum& sun, double lo_nm, double hi_nm);

// ---------------------------------------------------------------------------------------------
// Band-pass filter. Angles are angles of incidence on the filter, in radians.

// Centre wavelength at angle of incidence aoi: lambda0 sqrt(1 - sin^2(aoi) / n_eff^2), the
// thin-film angle shift in the effective-index approximation of a tilted Fabry-Perot stack
// (H. A. Macleod, "Thin-Film Optical Filters", 4th ed., CRC 2010, tilted narrow-band filters).
double filter_centre_nm(const calib::FilterParams& f, double aoi_rad);

// The normalised curve shape(u), u = detuning / FWHM: 1 at u = 0, exactly 1/2 at |u| = 1/2.
double filter_shape(calib::FilterShape shape, int order, double u);

// T(lambda, aoi) = max(T_peak shape((lambda - lambda_c(aoi)) / FWHM), 10^-OD): the curve keeps
// its shape and width when tilted (a good approximation for small angles) and bottoms out at
// the blocking floor.
double filter_transmission(const calib::FilterParams& f, double wavelength_nm, double aoi_rad);

// Marginal half angle of the image-side cone of an f/N lens, atan(1 / (2N)); 5.10 deg at f/5.6.
double marginal_half_angle(double f_number);

// Mean of T over the rays that reach one pixel. The rays' directions, written as points
// t = (tan of the ray angle in x, in y) on the plane z = 1, fill a disc of radius
// tan(half_cone) centred on the chief ray at (tan(chief), 0), uniformly (uniform illumination
// of the aperture disc); each ray has aoi = atan |t|. Quadrature: Gauss-Legendre in r^2 times
// the midpoint rule in azimuth, accurate to about 1e-5 for the 4 nm filter at f/5.6.
double cone_averaged_transmission(const calib::FilterParams& f, double wavelength_nm,
                                  double chief_angle_rad, double half_cone_rad);

// Chief ray angle at a pixel: 0 for an image-side telecentric lens, otherwise the field angle
// atan(|x_n|) of the undistorted normalised coordinates x_n (calib::unproject).
double chief_ray_angle(const calib::CameraIntrinsics& cam, bool telecentric,
                       const Eigen::Vector2d& pixel);

// ---------------------------------------------------------------------------------------------
// Sunlight through the filter.

// Integral of E(lambda) T(lambda, aoi) over the spectrum's range, W/m^2, for light arriving
// at one angle of incidence. Light outside the table (and the OD floor there) is not counted.
double in_band_irradiance(const SolarSpectrum& sun, const calib::FilterParams& f, double aoi_rad);

// The same through the cone that reaches a pixel: the cone average of in_band_irradiance.
double cone_averaged_in_band_irradiance(const SolarSpectrum& sun, const calib::FilterParams& f,
                                        double chief_angle_rad, double half_cone_rad);

// The lens alone: lens.transmission divided by the filter's peak transmission.
double lens_transmission(const calib::RigDefinition& rig);

// ---------------------------------------------------------------------------------------------
// The laser line.

// Emitted wavelength: projector.wavelength_nm + laser.wavelength_drift_nm.
double laser_wavelength_nm(const calib::RigDefinition& rig);

// The laser's filter factor at a pixel, normalised to the filter peak:
// cone_averaged_transmission(laser wavelength, chief ray angle, f/N cone) / T_peak.
// Multiply it into rig.transmission (which already holds T_peak).
double laser_filter_factor(const calib::RigDefinition& rig, const calib::CameraIntrinsics& cam,
                           const Eigen::Vector2d& pixel);

// laser_filter_factor for every pixel of a camera. The factor depends on the pixel only through
// the chief ray angle, so it is tabulated once over that angle (interpolation error < 1e-5).
ImageF laser_filter_factor_map(const calib::RigDefinition& rig, const calib::CameraIntrinsics& cam);

// Fringe-visibility factor of the source's temporal coherence at an optical path difference
// dL between the two arms: |gamma(dL)| = exp(-|dL| / L_c) for a Lorentzian line, with
// L_c = c tau_c, tau_c = 1 / (pi linewidth) (J. W. Goodman, "Statistical Optics", ch. 5,
// temporal coherence). Multiplies the projector's visibility V.
double coherence_visibility(const calib::LaserParams& laser, double path_difference_m);

}  // namespace sltwin::sim
