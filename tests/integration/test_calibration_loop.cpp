// Calibration through the hardware path: boards rendered by the simulator, detected and solved
// by the code that real images go through, compared with the rendered rig.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>

#include "sltwin/calib/camera.h"
#include "sltwin/scenes/scene.h"

#include "sltwin/calib/compare.h"
#include "sltwin/calib/zhang.h"
#include "sltwin/sim/calib_targets.h"

using namespace sltwin;

namespace {
const std::string kProto = std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml";
const std::string kChecker = std::string(SLTWIN_DATA_DIR) + "/calib/boards/checker_9x7_10mm.yaml";
}  // namespace

TEST_CASE("pixel centres: a centred square target images at the projected pixel within 0.01 px") {
  // A 20 mm white square facing the left camera, centred on a point off its axis. Its
  // occupancy (signal over that of a plane filling the view, which takes out the illumination)
  // has its centroid at the projection of the square's centre: the renderer's pixel
  // convention against the camera model's (pixel centres at integers; a half-pixel slip would
  // show as 0.5 px), and OpenCV's projectPoints agrees with that model (test_calib).
  const std::string rig_file = kProto;
  // The left camera's toe-in about y, so the square faces it.
  const Eigen::Matrix3d Rl = calib::load_rig(kProto).device_from_left.linear();
  const double toe = std::atan2(Rl(0, 2), Rl(2, 2));
  // Turned 17 deg in its own plane so that the sub-pixel phase of each edge runs along it (an
  // edge aligned with the pixel grid moves the centroid by half its sampling error).
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(toe, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(17 * M_PI / 180, Eigen::Vector3d::UnitZ())).toRotationMatrix();
  const Eigen::Vector3d zyx = R.eulerAngles(2, 1, 0) * (180 / M_PI);
  auto scene = [&](const std::string& name, double size) {
    const std::filesystem::path p = std::filesystem::path(SLTWIN_TEST_TMP) / "calib_loop" / (name + ".yaml");
    std::filesystem::create_directories(p.parent_path());
    std::ofstream(p) << "seed: 2\nrig:\n  camera: " << rig_file << "\n"
                     << "sensor: {shot_noise: false, read_noise: false, fixed_exposure_s: 0.002}\n"
                     // The pixel convention is geometric: without the lens PSF, whose Airy tails the
                     // whole-image ratio centroid weights by 1 / the (non-uniform) reference.
                     << "projector: {visibility: 0}\nrender: {supersampling: 5, lens_psf: false}\n"
                     << "objects:\n  - {name: t, type: plane, size: [" << size << ", " << size
                     << "], material: white_plastic, pose: {position: [-0.031, 0.017, 0.6], rotation_deg: [" << zyx.z() << ", "
                     << zyx.y() << ", " << zyx.x() << "]}}\n";
    return scenes::load_scene(p.string());
  };
  const scenes::Scene sq = scene("square", 0.02), ref = scene("square_ref", 1.0);
  sim::RenderOptions ro;
  ro.progress = false;
  ro.keep_signal = true;
  ro.frames = {0};
  const sim::RenderResult a = sim::render(sq, ro), b = sim::render(ref, ro);
  double m0 = 0, mx = 0, my = 0;
  for (int y = 0; y < a.meta.height; ++y)
    for (int x = 0; x < a.meta.width; ++x) {
      const double r = b.signal[0][0](x, y) > 0 ? a.signal[0][0](x, y) / b.signal[0][0](x, y) : 0.0;
      m0 += r;
      mx += r * x;
      my += r * y;
    }
  const Eigen::Vector3d centre = sq.world_from_left().inverse() * Eigen::Vector3d(-0.031, 0.017, 0.6);
  const Eigen::Vector2d p = calib::project<double>(sq.rig.left, centre);
  INFO("centroid (" << mx / m0 << ", " << my / m0 << "), projected (" << p.x() << ", " << p.y() << ")");
  CHECK(m0 > 500);  // the square covers about 63 x 63 px
  CHECK(std::abs(mx / m0 - p.x()) < 0.01);
  CHECK(std::abs(my / m0 - p.y()) < 0.01);
}

TEST_CASE("rendered board corners are detected without bias") {
  // Noise-free renders of a board at three poses: the mean signed offset between detected and
  // projected corners. Single corners scatter by a few hundredths of a pixel; the mean stays
  // within 0.02 px (measured 0.003-0.013: the flood light's gradient over a corner).
  calib::RigDefinition rig = calib::load_rig(kProto);
  rig.sensor.shot_noise = false;
  rig.sensor.read_noise = false;
  const auto board = std::make_shared<calib::Board>(calib::load_board(kChecker));
  const calib::StereoCalibration truth = calib::calibration_from_rig(rig);
  calib::PoseSetOptions po;
  po.count = 3;
  po.seed = 5;
  po.max_tilt_deg = 30;
  const std::vector<Pose> poses = calib::calibration_poses(truth, *board, po);
  sim::RenderOptions ro;
  ro.progress = false;
  const sim::CalibrationCapture cap = sim::render_calibration_views(rig, board, poses, 1, ro);
  const auto corners = calib::board_corners(*board);
  Pose right_from_left = Pose::Identity();
  right_from_left.linear() = truth.R;
  right_from_left.translation() = truth.T;
  Eigen::Vector2d sum[2] = {Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
  int n[2] = {0, 0};
  for (std::size_t v = 0; v < poses.size(); ++v)
    for (int c = 0; c < 2; ++c) {
      const auto det = calib::detect_corners(c ? cap.views[v].right : cap.views[v].left, *board);
      REQUIRE(det);
      const Pose cam_from_board = c ? right_from_left * poses[v] : poses[v];
      for (std::size_t k = 0; k < det->ids.size(); ++k) {
        const Eigen::Vector3d X = cam_from_board * corners[det->ids[k]];
        const Eigen::Vector2d p = calib::project<double>(c ? truth.right : truth.left, X);
        sum[c] += det->points[k] - p;
        ++n[c];
      }
    }
  for (int c = 0; c < 2; ++c) {
    const Eigen::Vector2d mean = sum[c] / n[c];
    INFO("camera " << c << ": " << n[c] << " corners, mean offset " << mean.transpose() << " px");
    CHECK(n[c] == 3 * 48);
    CHECK(std::abs(mean.x()) < 0.02);
    CHECK(std::abs(mean.y()) < 0.02);
  }
}

TEST_CASE("rendered calibration set: Zhang calibration recovers the rig, trueness within 0.2 %", "[physics]") {
  // The prototype with its noise on: 24 views at 0.6-1.0 m, tilts to 45 deg, flood light.
  const calib::RigDefinition rig = calib::load_rig(kProto);
  const auto board = std::make_shared<calib::Board>(calib::load_board(kChecker));
  const calib::StereoCalibration truth = calib::calibration_from_rig(rig);
  calib::PoseSetOptions po;
  po.count = 24;
  po.seed = 1;
  sim::RenderOptions ro;
  ro.progress = false;
  const sim::CalibrationCapture cap = sim::render_calibration_views(rig, board, calib::calibration_poses(truth, *board, po), 1, ro);
  const calib::CalibrationReport rep = calib::calibrate_stereo(cap.views, *board, calib::CalibrateOptions{});
  const calib::CalibrationErrors e = calib::compare_calibrations(rep.calibration, truth);
  INFO("RMS " << rep.left.rms_px << " / " << rep.right.rms_px << " / " << rep.stereo_rms_px << " px; fx "
              << e.left.fx_percent << " / " << e.right.fx_percent << " %; baseline " << e.baseline_percent
              << " %; rotation " << e.rotation_mrad << " mrad (yaw " << e.rotation_vector_mrad.y()
              << "); effective yaw " << e.effective_yaw_mrad << " mrad, pitch " << e.effective_pitch_mrad
              << " mrad, depth scale " << e.depth_scale_percent << " %");
  CHECK(rep.views_used() == 24);
  // The targets. Seeds 1-4 of this set (24 views each) give fx +0.001 / -0.007,
  // +0.033 / +0.022, +0.011 / +0.026 and +0.016 / +0.006 %, effective yaw -0.017, -0.015,
  // +0.002 and -0.010 mrad.
  CHECK(rep.stereo_rms_px <= 0.1);
  CHECK(std::abs(e.left.fx_percent) <= 0.05);
  CHECK(std::abs(e.right.fx_percent) <= 0.05);
  CHECK(std::abs(e.baseline_percent) <= 0.05);
  CHECK(std::abs(e.effective_yaw_mrad) <= 0.05);
  CHECK(std::abs(e.effective_pitch_mrad) <= 0.05);
  for (const auto& p : e.trueness) {
    INFO("z " << p.z_m << " m: bias " << p.bias_percent << " %, spread " << p.spread_percent << " %");
    CHECK(p.points > 500);
    CHECK(std::abs(p.bias_percent) <= 0.2);
  }
  // The relative rotation alone is not pinned to 0.05 mrad: in a 15 deg field a shift of a
  // principal point images like a rotation of that camera (sigma of cx is several px per
  // camera here), so the solve trades yaw against cx, and only their sum, the effective yaw
  // held above, reaches depth. Seeds 1-4 give 0.075, 0.024, 1.16 and 0.23 mrad of yaw. What
  // is held is the size, so a regression shows.
  CHECK(e.rotation_mrad < 2.0);
}
