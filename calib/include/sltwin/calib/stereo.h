// Stereo calibration in OpenCV FileStorage YAML (K1, D1, K2, D2, R, T, image_size and,
// once rectified, R1, R2, P1, P2, Q), and stereo rectification.
#pragma once
#include <Eigen/Core>
#include <filesystem>
#include <optional>
#include <string>

#include "sltwin/calib/camera.h"
#include "sltwin/calib/rig.h"
#include "sltwin/core/output.h"

namespace sltwin::calib {

struct Rectification {
  int width = 0, height = 0;  // rectified image size
  Eigen::Matrix3d R1, R2;     // rect_from_left, rect_from_right rotations
  Eigen::Matrix<double, 3, 4> P1, P2;
  Eigen::Matrix4d Q;
  double alpha = -1;
  bool zero_disparity = false;
  double fx() const { return P1(0, 0); }
  // Rectified disparity (x_left - x_right) of a point at depth z in the rectified frame.
  double disparity_at_depth(double z) const;
};

struct StereoCalibration {
  CameraIntrinsics left, right;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  // right_from_left rotation
  Eigen::Vector3d T = Eigen::Vector3d::Zero();      // right_from_left translation (m)
  std::optional<Rectification> rect;

  double baseline_m() const { return T.norm(); }
};

StereoCalibration calibration_from_rig(const RigDefinition& rig);
// Written atomically; `comment` becomes a "# ..." line at the top, and with a kind an existing
// file is replaced only if that kind recognises it (core/output.h).
void write_calibration(const std::filesystem::path& path, const StereoCalibration& c, const std::string& comment = "",
                       const OutputKind* kind = nullptr);
// Reads and validates; errors name the file, the node and its line.
StereoCalibration read_calibration(const std::filesystem::path& path);

struct RectifyOptions {
  // OpenCV stereoRectify free-scaling: 0 crops to valid pixels, 1 keeps all source pixels.
  double alpha = 1.0;
  // CALIB_ZERO_DISPARITY off: each rectified principal point stays near its own image
  // centre, so toed-in cameras keep their content framed and the disparity window of the
  // working range may contain negative values.
  bool zero_disparity = false;
  double size_scale = 1.0;  // rectified size relative to the raw size
};

Rectification rectify(const StereoCalibration& c, const RectifyOptions& opt);

}  // namespace sltwin::calib
