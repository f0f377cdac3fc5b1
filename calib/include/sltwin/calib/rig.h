// The physical camera definition ("rig"): two cameras, sensor, lens, projector, pattern set
// and working range, read from a file such as calib/prototype.yaml.
//
// Frames: the device frame has its origin midway between the camera centres, x along the
// baseline toward the right camera, z forward along the bisector. The rig frame is the left
// camera's frame (DESIGN.md).
#pragma once
#include <string>

#include "sltwin/calib/camera.h"
#include "sltwin/calib/projector.h"
#include "sltwin/core/transform.h"

namespace YAML {
class Node;
}

namespace sltwin {
class YamlReader;
}

namespace sltwin::calib {

struct SensorParams {
  double pitch_um = 5.5;
  double qe = 0.30;                  // quantum efficiency at the laser wavelength
  double full_well_e = 13500;
  double read_noise_e = 13;          // RMS
  double dark_current_e_per_s = 125;
  double gain_dn_per_e = 0.30;       // system gain K
  double black_level_dn = 32;        // offset added before quantisation
  int bit_depth = 12;
  bool shot_noise = true;
  bool read_noise = true;
  double min_exposure_s = 20e-6;
  double max_exposure_s = 28e-3;
  double autoexposure_fraction = 0.9;    // target of the brightest pixels, of full scale
  double autoexposure_percentile = 99.9;
  double fixed_exposure_s = 0;           // > 0 disables auto-exposure
  // Rolling shutter: row y starts its exposure rolling_shutter_readout_s * y / height after
  // row 0. 0 is a global shutter.
  double rolling_shutter_readout_s = 0;
  // Fixed-pattern noise (EMVA 1288 release 4.0, spatial non-uniformity): per-pixel maps frozen for
  // a camera, not redrawn per frame. 0 disables them (the default keeps renders unchanged).
  double prnu_percent = 0;  // photo-response non-uniformity: sigma of the per-pixel gain, %
  double dsnu_e = 0;        // dark-signal non-uniformity: sigma of the per-pixel offset, e-

  int max_dn() const { return (1 << bit_depth) - 1; }
  void check() const;
};

// Transmission curve of the narrow band-pass filter as a function of the normalised detuning
// u = (lambda - lambda_c) / FWHM; both shapes are exactly 1/2 at |u| = 1/2, so FWHM is exact.
enum class FilterShape {
  butterworth,     // 1 / (1 + (2u)^(2m)): maximally flat m-cavity Fabry-Perot filter (Macleod)
  super_gaussian,  // exp(-ln2 (2u)^(2m)): flat-top fit often used for measured curves
};

// The 4 nm sunlight filter between lens and sensor (PHYSICS.md, "Sunlight and the 4 nm filter").
struct FilterParams {
  double centre_nm = 810.0;        // centre wavelength lambda0 at normal incidence
  double fwhm_nm = 4.0;            // full width at half maximum, exact for either shape
  // Effective index of the thin-film stack in lambda(theta) = lambda0 sqrt(1 - sin^2/n_eff^2).
  // PHYSICS.md's "-4.8 nm at 12.6 deg" gives n_eff = sin(12.6)/sqrt(1 - (1 - 4.8/810)^2) = 2.007,
  // and 4.75..4.85 nm (the rounding of 4.8) spans 1.996..2.017; DESIGN.md's 2.0 lies inside,
  // and gives -4.83 nm at 12.6 deg.
  double n_eff = 2.0;
  double peak_transmission = 0.9;  // T_peak at the centre, normal incidence
  FilterShape shape = FilterShape::butterworth;
  int order = 4;                   // m: cavities (butterworth) or exponent (super_gaussian)
  double blocking_od = 4.0;        // out-of-band floor: T >= 10^-OD (absolute)

  void check() const;  // throws std::invalid_argument naming the bad field
};

// The laser line and its coherence (PHYSICS.md, "Other details that matter").
struct LaserParams {
  // Offset of the emitted wavelength from projector.wavelength_nm (TEC set point error or drift).
  double wavelength_drift_nm = 0.0;
  // Coherence length L_c of a Lorentzian line, |gamma(dL)| = exp(-|dL| / L_c). 10 m is a
  // single-frequency TEC-stabilised diode (linewidth c / (pi L_c), about 10 MHz) (dagger).
  double coherence_length_m = 10.0;

  void check() const;  // throws std::invalid_argument naming the bad field
};

struct RigDefinition {
  std::string name, file;
  CameraIntrinsics left, right;
  Pose device_from_left = Pose::Identity();
  Pose device_from_right = Pose::Identity();
  Pose device_from_projector = Pose::Identity();
  double baseline_m = 0.1, convergence_m = 0.8;
  double f_number = 5.6;
  // Lens and band-pass filter at the laser line, on axis: the lens alone times the filter's
  // peak transmission (so it is at most filter.peak_transmission).
  double transmission = 0.9;
  // Image-side telecentric: every chief ray meets the sensor (and the filter) normally. When
  // false, the chief ray angle equals the pixel's field angle.
  bool telecentric = true;
  // Thin-lens focus: objects at this distance (m, along the optical axis) are sharp; others
  // get the defocus W20 = A^2/(8 lambda) (1/z - 1/focus) waves (A = f / F#). 0: all in focus.
  double focus_distance_m = 0;
  FilterParams filter;
  LaserParams laser;
  SensorParams sensor;
  ProjectorParams projector;
  double z_min_m = 0.45, z_max_m = 1.5;  // working range

  // OpenCV stereo extrinsics: x_right = R * x_left + T.
  Pose right_from_left() const { return device_from_right.inverse() * device_from_left; }
};

RigDefinition load_rig(const std::string& path);
// The same with `overrides` (a map shaped like the camera definition, e.g.
// {geometry: {baseline_m: 0.08}, filter: {fwhm_nm: 2}}) merged over the file's keys first; the
// merged definition is validated as a whole, so an unknown or bad override is an error naming
// `origin_file` and `origin_field`.<dotted key>.
RigDefinition load_rig(const std::string& path, const YAML::Node& overrides, const std::string& origin_file,
                       const std::string& origin_field);

// What is wrong with a camera's lens model over its own image, or "" (docs/limits.md,
// "Parameter ranges"): the radial polynomial must be monotonic from the centre out to the
// farthest image corner and scale that corner's radius by 1/4 to 4, the tangential terms may
// move it by at most 10 % of its radius, the focal lengths lie in [1, 1e7] px with an aspect
// ratio in [0.5, 2], and the principal point within one image size of the image. Beyond these
// the undistortion is not unique or the rectification degenerates. Shared by the camera
// definition and the calibration reader.
// *in_distortion tells whether the distortion coefficients (not K) are at fault.
std::string lens_model_problem(const CameraIntrinsics& c, bool* in_distortion = nullptr);
// Baselines a camera definition or a calibration may have (m).
inline constexpr double kMinBaselineM = 1e-3, kMaxBaselineM = 10;

// Apply the keys present in a YAML section; used by the rig file and by scene overrides.
void read_sensor(const YamlReader& s, SensorParams& out);
void read_projector(const YamlReader& s, ProjectorParams& out);
void read_filter(const YamlReader& s, FilterParams& out);
void read_laser(const YamlReader& s, LaserParams& out);
// The optional lens keys a scene may override: telecentric, focus_distance_m.
void read_lens_options(const YamlReader& lens, RigDefinition& rig);

}  // namespace sltwin::calib
