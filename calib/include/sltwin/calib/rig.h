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

  int max_dn() const { return (1 << bit_depth) - 1; }
  void check() const;
};

struct RigDefinition {
  std::string name, file;
  CameraIntrinsics left, right;
  Pose device_from_left = Pose::Identity();
  Pose device_from_right = Pose::Identity();
  Pose device_from_projector = Pose::Identity();
  double baseline_m = 0.1, convergence_m = 0.8;
  double f_number = 5.6;
  double transmission = 0.9;  // lens and band-pass filter at the laser line
  SensorParams sensor;
  ProjectorParams projector;
  double z_min_m = 0.45, z_max_m = 1.5;  // working range

  // OpenCV stereo extrinsics: x_right = R * x_left + T.
  Pose right_from_left() const { return device_from_right.inverse() * device_from_left; }
};

RigDefinition load_rig(const std::string& path);

// Apply the keys present in a YAML section; used by the rig file and by scene overrides.
void read_sensor(const YamlReader& s, SensorParams& out);
void read_projector(const YamlReader& s, ProjectorParams& out);

}  // namespace sltwin::calib
