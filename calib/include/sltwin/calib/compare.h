// An estimated stereo calibration against the true one (a rendered rig's, or a reference
// calibration): what each parameter error is, and the depth bias it causes.
#pragma once
#include <vector>

#include <nlohmann/json.hpp>

#include "sltwin/calib/stereo.h"

namespace sltwin::calib {

struct CameraErrors {
  double fx_percent = 0, fy_percent = 0;  // (est - true) / true
  double cx_px = 0, cy_px = 0;            // est - true
  // Rays through a 21 x 21 grid of true pixels, projected by the estimated camera: RMS and max
  // distance to where they started (all intrinsics), and the same with only the distortion
  // coefficients estimated (true K).
  double projection_rms_px = 0, projection_max_px = 0;
  double distortion_rms_px = 0, distortion_max_px = 0;
};

struct PlaneTrueness {
  double z_m = 0;
  int points = 0;             // grid points seen by both true cameras
  double bias_percent = 0;    // mean (z_est - z) / z
  double spread_percent = 0;  // RMS of (z_est - z) / z about the mean (flatness)
};

struct CalibrationErrors {
  CameraErrors left, right;
  double baseline_percent = 0;
  double rotation_mrad = 0;  // angle of R_est R_true^T
  // Rotation vector of R_est R_true^T in the left frame (mrad): x pitch, y yaw, z roll.
  Eigen::Vector3d rotation_vector_mrad = Eigen::Vector3d::Zero();
  double translation_direction_mrad = 0;  // angle between T_est and T_true
  // The relative orientation as stereo depth sees it. In a 15 deg field a principal-point
  // shift of d px images like a camera rotation of d/f, so yaw and cx trade in the solve and
  // neither is pinned alone; depth sees their sum, a parallax error that is the same angle at
  // every depth. The trueness planes are fitted as bias(z) = scale - z * yaw / b: yaw is that
  // angle (mrad; 0.1 mrad costs 0.13 % at 1.3 m), scale the depth-independent part from f and
  // b. Pitch: the mean vertical miss of the two estimated rays over the planes' points, over
  // the depth (the epipolar misalignment, mrad). Yaw and scale need at least two planes.
  double effective_yaw_mrad = 0, effective_pitch_mrad = 0, depth_scale_percent = 0;
  std::vector<PlaneTrueness> trueness;
};

// Depth trueness: a grid of points on each fronto-parallel plane z (left camera frame) is
// imaged by the true rig and triangulated (midpoint of the two rays) with the estimated one.
CalibrationErrors compare_calibrations(const StereoCalibration& estimated, const StereoCalibration& truth,
                                       const std::vector<double>& plane_depths_m = {0.45, 0.6, 0.9, 1.3});
nlohmann::json to_json(const CalibrationErrors& e);

// Projection difference between two calibrations of the same rig over the image (the
// cross-validation of two solves from disjoint view sets): rays through a 21 x 21 pixel grid
// of `a` at depth z_m, projected by `b`, with `b`'s stereo frame aligned to `a`'s through the
// left camera; RMS and max in px per camera. The "aligned" values first rotate each of b's
// cameras onto a's (the rotation that best maps a's rays onto b's, as mrcal fits it), which
// takes out the principal-point/rotation trade-off and leaves the intrinsics' disagreement.
struct CrossValidation {
  double left_rms_px = 0, left_max_px = 0, right_rms_px = 0, right_max_px = 0;
  double left_aligned_rms_px = 0, right_aligned_rms_px = 0;
};
CrossValidation projection_difference(const StereoCalibration& a, const StereoCalibration& b, double z_m);

}  // namespace sltwin::calib
