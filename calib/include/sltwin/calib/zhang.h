// Zhang calibration of the stereo pair from board views: corner detection, per-camera
// intrinsics, stereo extrinsics and rectification, and a generator of board poses for
// rendering a calibration set. OpenCV does the work; its types stay out of this header.
#pragma once
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "sltwin/calib/board.h"
#include "sltwin/calib/stereo.h"
#include "sltwin/core/image.h"
#include "sltwin/core/transform.h"

namespace sltwin::calib {

// Board corners found in one image: points[k] (pixels, centres at integers) is the image of
// board_corners(board)[ids[k]].
struct Detection {
  std::vector<int> ids;
  std::vector<Eigen::Vector2d> points;
};

// Finds the board and refines its corners to sub-pixel. A 16-bit image is scaled to 8 bits
// between its 0.5th and 99.5th percentiles. Checkerboard: cv::findChessboardCornersSB, all
// corners or nothing, in board_corners order; a board symmetric under a half turn (squares_x +
// squares_y even) is numbered so that corner 0 is the one nearer the image's top-left, which
// keeps the two cameras of a pair consistent. ChArUco: the corners next to detected markers.
// Returns nullopt where the board is not found.
std::optional<Detection> detect_corners(const ImageU16& image, const Board& board);
std::optional<Detection> detect_corners(const ImageU8& image, const Board& board);

// One synchronous capture of the board by both cameras.
struct ViewPair {
  std::string name;
  ImageU16 left, right;
};
// The same, once detected (or synthesised); nullopt where the board was not found.
struct DetectionPair {
  std::string name;
  std::optional<Detection> left, right;
};

struct CalibrateOptions {
  int min_views = 5;             // usable views needed by each solve
  int min_corners = 8;           // per view and camera (ChArUco views may be partial)
  double max_view_rms_px = 1.0;  // a view above this is rejected and the solve repeated once
  // After the stereo solve with fixed intrinsics, refine intrinsics and extrinsics jointly.
  bool joint_refine = true;
  // Hold k3, or p1 and p2, at zero. In a narrow field they are barely observable (k3 r^6 and
  // the tangential terms move the prototype's image corners by hundredths of a pixel) and
  // trade against the principal point, so fixing them narrows its uncertainty.
  bool zero_k3 = false;
  bool zero_tangential = false;
  RectifyOptions rectify;
  void check() const;  // throws std::invalid_argument "calibrate.<field>: ..."
};

struct CameraReport {
  double rms_px = 0;  // of the per-camera solve (cv::calibrateCamera)
  int views = 0;
  // One sigma of fx, fy, cx, cy, k1, k2, p1, p2, k3 from that solve.
  std::array<double, 9> std_dev{};
};

struct ViewReport {
  static constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  std::string name;
  // Per-view RMS reprojection error (px) in each solve; NaN where the view was not used.
  double rms_left_px = kNaN, rms_right_px = kNaN;
  double stereo_rms_left_px = kNaN, stereo_rms_right_px = kNaN;
  bool used = false;   // in the stereo solve
  std::string reason;  // why a camera or the stereo solve left it out; empty if none did
};

struct CalibrationReport {
  StereoCalibration calibration;  // with rect filled
  CameraReport left, right;
  double stereo_rms_px = 0;  // final stereo solve, both cameras
  std::vector<ViewReport> views;
  int views_used() const;
  int views_rejected() const { return int(views.size()) - views_used(); }
};

// Detects the board in every image pair, then solves as below. Every image has one size.
CalibrationReport calibrate_stereo(const std::vector<ViewPair>& views, const Board& board,
                                   const CalibrateOptions& options);
// Per camera cv::calibrateCameraExtended (pinhole, k1 k2 p1 p2 k3), then cv::stereoCalibrate
// with the intrinsics fixed (and, by option, a joint refinement), then calib::rectify.
// Throws InputError (field "views") when fewer than min_views views are usable, with reasons.
CalibrationReport calibrate_stereo(const std::vector<DetectionPair>& views, const Board& board,
                                   int width, int height, const CalibrateOptions& options);

struct PoseSetOptions {
  int count = 20;
  std::uint64_t seed = 1;
  double z_min_m = 0.6, z_max_m = 1.0;  // depth of the board centre in the left camera frame
  double max_tilt_deg = 45;             // angle between the board normal and the line of sight
  // In-plane rotation. Small, so the half-turn numbering rule of detect_corners never flips.
  double max_roll_deg = 15;
  double border_px = 4;  // the whole board, margin included, stays this far inside both images
  void check() const;    // throws std::invalid_argument "poses.<field>: ..."
};

// camera_from_board poses in the left camera frame for a calibration set: depths stratified
// over [z_min_m, z_max_m], positions spread over the image (best of several candidates),
// random tilt directions, and the whole board visible in both cameras (its outline projected
// with each camera's model). Deterministic for a seed. Throws std::invalid_argument when the
// board cannot fit both images at some depth of the range.
std::vector<Pose> calibration_poses(const StereoCalibration& cal, const Board& board,
                                    const PoseSetOptions& options);

}  // namespace sltwin::calib
