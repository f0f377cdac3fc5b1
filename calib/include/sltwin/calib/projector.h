// The interferometric fringe projector: two mutually coherent virtual point sources
// (PHYSICS.md, "Projector"). Pure functions, testable without a renderer.
#pragma once
#include <Eigen/Core>
#include <string>
#include <vector>

namespace sltwin::calib {

// One commanded pattern: MEMS tilt sets the source separation, piston sets the phase.
struct PatternStep {
  double tilt_rad = 0;
  double phase_rad = 0;
};

struct ProjectorParams {
  double wavelength_m = 810e-9;
  double power_w = 0.8;        // laser optical power
  double efficiency = 0.5;     // fraction sent to the scene (the Michelson return port loses half)
  double beam_half_angle_deg = 10.0;  // 1/e^2 half-angle of the Gaussian envelope
  double visibility = 1.0;     // fringe visibility V <= 1 (arm power balance)
  // Source separation per radian of mirror tilt: s = separation_per_tilt_m * tilt.
  // 10.33 mm gives s = 62 um at the 6 mrad maximum (about 20 fringes over 15 deg).
  double separation_per_tilt_m = 0.010333;
  double max_tilt_mrad = 6.0;
  std::string patterns_file;  // resolved path of the pattern file
  std::vector<PatternStep> patterns;
  // MEMS mirror errors: per-frame Gaussian jitter of tilt and piston about the commanded state,
  // and a slow linear drift of both (per second of the nominal 10 ms frame clock).
  double tilt_jitter_urad = 0;
  double piston_jitter_nm = 0;
  double tilt_drift_urad_per_s = 0;
  double piston_drift_nm_per_s = 0;

  double k() const { return 2.0 * 3.14159265358979323846 / wavelength_m; }
  double separation_m(double tilt_rad) const { return separation_per_tilt_m * tilt_rad; }
  // Fringe frequency in cycles per radian of projection angle, s/lambda.
  double frequency_cycles_per_rad(double tilt_rad) const {
    return separation_m(tilt_rad) / wavelength_m;
  }
  // Mirror piston that produces a phase offset (a reflection doubles the path).
  double piston_for_phase(double phase_rad) const {
    return phase_rad * wavelength_m / (4.0 * 3.14159265358979323846);
  }
  double phase_for_piston(double piston_m) const {
    return piston_m * 4.0 * 3.14159265358979323846 / wavelength_m;
  }
  void check() const;  // throws std::invalid_argument naming the bad field
};

// The two virtual sources of one frame, in the projector frame (z along the projection axis,
// separation along x, which is the stereo baseline so fringes vary along epipolar lines).
struct FringeSources {
  Eigen::Vector3d p1, p2;
  double phase0 = 0;
  double k = 0;
  double visibility = 1;
};

FringeSources fringe_sources(const ProjectorParams& p, double tilt_rad, double piston_m);

// Exact two-source phase k(|x-p1| - |x-p2|) + phase0 at a point x (projector frame).
inline double fringe_phase(const FringeSources& s, const Eigen::Vector3d& x) {
  return s.k * ((x - s.p1).norm() - (x - s.p2).norm()) + s.phase0;
}

// Fringe term 1 + V cos(phase): the fraction of the mean irradiance at x.
double fringe_factor(const FringeSources& s, const Eigen::Vector3d& x);

// Radiant intensity (W/sr) of the Gaussian envelope toward direction d (projector frame,
// need not be unit). Paraxially normalised: integral over the sphere = efficiency * power.
double envelope_intensity(const ProjectorParams& p, const Eigen::Vector3d& d);

// Mean irradiance (W/m^2) on a surface at x with unit normal n, without the fringe term:
// I(d) cos(theta_i) / r^2. Zero when the surface faces away.
double mean_irradiance(const ProjectorParams& p, const Eigen::Vector3d& x, const Eigen::Vector3d& n);

// Reads a pattern file (JSON: {"frames": [{"tilt_mrad": .., "phase_deg": ..}, ...]}).
std::vector<PatternStep> load_patterns(const std::string& path, double max_tilt_mrad);

}  // namespace sltwin::calib
