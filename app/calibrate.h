// `sltwin calibrate`: Zhang stereo calibration from board images (a directory of real or
// rendered pairs), optionally rendering the images first, with the report and the comparison
// against a true calibration.
#pragma once
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "sltwin/calib/rig.h"
#include "sltwin/calib/stereo.h"

namespace sltwin::app {

struct CalibrateArgs {
  std::string images;       // IMAGES_DIR with left/*.png and right/*.png of the same names
  std::string board;        // board YAML
  std::string out;          // calib.yaml; calib_report.json is written beside it
  std::string render_rig;   // camera definition to render the views from (then images go to OUT_DIR/calib_images)
  std::string truth;        // true calibration (OpenCV YAML) to compare with
  int views = 24;
  std::uint64_t seed = 1;
  std::vector<double> range;  // board-centre depths [near, far] for rendered views (m)
  double max_tilt_deg = 45;
  bool zero_k3 = false, zero_tangential = false;
  int threads = 0;
  // Render from this rig instead of the file render_rig names (the demo passes its scene's).
  const calib::RigDefinition* rig = nullptr;
};

struct CalibrateResult {
  calib::StereoCalibration calibration;
  std::optional<calib::StereoCalibration> truth;
  nlohmann::json report;
};

// Runs the whole command; throws InputError for bad input (exit 2). Writes calib.yaml and
// calib_report.json (and, with render_rig, the images), each atomically.
CalibrateResult run_calibrate(const CalibrateArgs& a);

}  // namespace sltwin::app
