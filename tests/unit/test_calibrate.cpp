#include <catch2/catch.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <tuple>

#include "sltwin/calib/board.h"
#include "sltwin/calib/rig.h"
#include "sltwin/calib/stereo.h"
#include "sltwin/calib/zhang.h"
#include "sltwin/core/error.h"
#include "sltwin/core/rng.h"

using namespace sltwin;
using namespace sltwin::calib;
namespace fs = std::filesystem;

static const std::string kData = SLTWIN_DATA_DIR;
static const std::string kProto = kData + "/calib/prototype.yaml";
static const std::string kChecker = kData + "/calib/boards/checker_9x7_10mm.yaml";
static const std::string kCharuco = kData + "/calib/boards/charuco_11x8_10mm.yaml";

namespace {

// A "true" stereo pair near the prototype: the spread a unit-to-unit calibration must resolve.
StereoCalibration random_truth(Rng& rng) {
  const StereoCalibration proto = calibration_from_rig(load_rig(kProto));
  auto u = [&] { return 2 * rng.uniform() - 1; };  // uniform in [-1, 1]
  StereoCalibration t = proto;
  for (CameraIntrinsics* c : {&t.left, &t.right}) {
    c->fx *= 1 + 0.02 * u();
    c->fy = c->fx * (1 + 0.002 * u());
    c->cx += 5 * u();
    c->cy += 5 * u();
    c->dist[0] += 0.03 * u();
    c->dist[1] += 0.1 * u();
    c->dist[2] += 3e-4 * u();
    c->dist[3] += 3e-4 * u();
  }
  const Eigen::Vector3d axis(u(), u(), u());
  t.R = Eigen::AngleAxisd(3e-3 * u(), axis.normalized()).toRotationMatrix() * proto.R;
  t.T =
      proto.T.normalized() * (proto.T.norm() + 0.005 * u()) + Eigen::Vector3d(u(), u(), u()) * 1e-3;
  return t;
}

Detection project_board(const CameraIntrinsics& c, const Pose& cam_from_board,
                        const std::vector<Eigen::Vector3d>& corners, double sigma_px, Rng& rng) {
  Detection d;
  for (std::size_t k = 0; k < corners.size(); ++k) {
    const Eigen::Vector2d px = project<double>(c, Eigen::Vector3d(cam_from_board * corners[k]));
    d.ids.push_back(int(k));
    d.points.push_back(px + sigma_px * rng.normal2());
  }
  return d;
}

double rotation_angle(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle();
}

// Pinhole raster of the board: box-filtered over each pixel by supersampling, then a slight
// Gaussian blur (lens), written as 12-bit-like DN so the detector's 16-bit path is exercised.
ImageU16 render_board(const Board& b, const CameraIntrinsics& c, const Pose& cam_from_board) {
  constexpr int kSuper = 8;
  constexpr double kBlurSigmaPx = 0.6;
  const Eigen::Matrix3d k_inv = c.K().inverse();
  const Eigen::Matrix3d R = cam_from_board.linear();
  const Eigen::Vector3d t = cam_from_board.translation(), n = R.col(2);
  ImageF sharp(c.width, c.height);
  for (int y = 0; y < c.height; ++y)
    for (int x = 0; x < c.width; ++x) {
      double sum = 0;
      for (int sy = 0; sy < kSuper; ++sy)
        for (int sx = 0; sx < kSuper; ++sx) {
          const Eigen::Vector3d d = k_inv * Eigen::Vector3d(x - 0.5 + (sx + 0.5) / kSuper,
                                                            y - 0.5 + (sy + 0.5) / kSuper, 1);
          const Eigen::Vector3d on_board = R.transpose() * (d * (n.dot(t) / n.dot(d)) - t);
          sum += board_albedo(b, on_board.head<2>());
        }
      sharp(x, y) = float(sum / (kSuper * kSuper));
    }
  const int r = 3;
  std::vector<double> g(2 * r + 1);
  double gs = 0;
  for (int i = -r; i <= r; ++i)
    gs += g[i + r] = std::exp(-0.5 * i * i / (kBlurSigmaPx * kBlurSigmaPx));
  for (double& v : g) v /= gs;
  auto at = [&](const ImageF& im, int x, int y) {
    return im(std::clamp(x, 0, im.width - 1), std::clamp(y, 0, im.height - 1));
  };
  ImageF tmp(c.width, c.height);
  for (int y = 0; y < c.height; ++y)
    for (int x = 0; x < c.width; ++x) {
      double s = 0;
      for (int i = -r; i <= r; ++i) s += g[i + r] * at(sharp, x + i, y);
      tmp(x, y) = float(s);
    }
  ImageU16 out(c.width, c.height);
  for (int y = 0; y < c.height; ++y)
    for (int x = 0; x < c.width; ++x) {
      double s = 0;
      for (int i = -r; i <= r; ++i) s += g[i + r] * at(tmp, x, y + i);
      out(x, y) = static_cast<unsigned short>(std::lround(32 + 4000 * s));
    }
  return out;
}

// Board centre at depth z on the left camera's axis, tilted about an oblique in-plane axis.
Pose tilted_pose(const Board& b, double z, double tilt_deg, double roll_deg) {
  const Eigen::Vector2d centre = board_origin_m(b) + 0.5 * board_size_m(b);
  Pose p = Pose::Identity();
  p.linear() = (Eigen::AngleAxisd(tilt_deg * M_PI / 180, Eigen::Vector3d(1, 2, 0).normalized()) *
                Eigen::AngleAxisd(roll_deg * M_PI / 180, Eigen::Vector3d::UnitZ()))
                   .toRotationMatrix();
  p.translation() =
      Eigen::Vector3d(0, 0, z) - p.linear() * Eigen::Vector3d(centre.x(), centre.y(), 0);
  return p;
}

fs::path write_board_file(const std::string& name, const std::string& text) {
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / name;
  fs::create_directories(p.parent_path());
  std::ofstream(p) << text;
  return p;
}

}  // namespace

TEST_CASE("board files load, and bad ones name the field") {
  const Board c = load_board(kChecker);
  CHECK(c.type == Board::checkerboard);
  CHECK(board_corners(c).size() == std::size_t(c.corners_x() * c.corners_y()));
  const Board a = load_board(kCharuco);
  CHECK(a.type == Board::charuco);

  auto field_of = [](const std::string& text) {
    try {
      load_board(write_board_file("board_bad.yaml", text).string());
    } catch (const InputError& e) {
      CHECK(e.file().find("board_bad.yaml") != std::string::npos);
      return e.field();
    }
    return std::string("<no error>");
  };
  const std::string base =
      "type: charuco\nsquares_x: 11\nsquares_y: 8\nsquare_m: 0.010\n"
      "margin_m: 0.003\n";
  CHECK(field_of(base + "marker_m: 0.0065\ndictionary: DICT_4X4_50\n") == "<no error>");
  CHECK(field_of(base + "marker_m: 0.0105\ndictionary: DICT_4X4_50\n") == "marker_m");
  CHECK(field_of(base + "marker_m: 0.0065\ndictionary: DICT_9X9_1\n") == "dictionary");
  CHECK(field_of(base + "dictionary: DICT_4X4_50\n") == "marker_m");  // missing
  CHECK(field_of(base + "marker_m: 0.0065\ndictionary: DICT_4X4_50\ncolour: red\n") == "colour");
  CHECK(field_of("type: checkerboard\nsquares_x: 2\nsquares_y: 7\nsquare_m: 0.01\nmargin_m: 0\n") ==
        "squares_x");
  CHECK(field_of("type: checkerboard\nsquares_x: 9\nsquares_y: 7\nsquare_m: -1\nmargin_m: 0\n") ==
        "square_m");
  CHECK(field_of("type: checkerboard\nsquares_x: 9\nsquares_y: 7\nsquare_m: 0.01\nmargin_m: 0\n"
                 "marker_m: 0.005\n") == "marker_m");
  CHECK(field_of("type: hexagons\nsquares_x: 9\n") == "type");
}

TEST_CASE("calibration poses keep the whole board in both cameras, deterministically") {
  const StereoCalibration cal = calibration_from_rig(load_rig(kProto));
  const Board b = load_board(kChecker);
  PoseSetOptions opt;
  opt.count = 20;
  opt.seed = 7;
  const std::vector<Pose> poses = calibration_poses(cal, b, opt);
  REQUIRE(poses.size() == 20);
  const std::vector<Pose> again = calibration_poses(cal, b, opt);
  for (std::size_t i = 0; i < poses.size(); ++i) CHECK(poses[i].isApprox(again[i], 0));
  Pose right_from_left = Pose::Identity();
  right_from_left.linear() = cal.R;
  right_from_left.translation() = cal.T;
  const Eigen::Vector2d o = board_origin_m(b), s = board_size_m(b);
  double max_tilt = 0, z_lo = 1e9, z_hi = 0;
  for (const Pose& p : poses) {
    for (const auto& [cam, pose] :
         {std::pair{cal.left, p}, std::pair{cal.right, right_from_left * p}})
      for (const Eigen::Vector2d& corner :
           {o, Eigen::Vector2d(o + s), Eigen::Vector2d(o.x() + s.x(), o.y()),
            Eigen::Vector2d(o.x(), o.y() + s.y())}) {
        const Eigen::Vector2d px = project<double>(
            cam, Eigen::Vector3d(pose * Eigen::Vector3d(corner.x(), corner.y(), 0)));
        CHECK(px.x() >= 0);
        CHECK(px.y() >= 0);
        CHECK(px.x() <= cam.width - 1);
        CHECK(px.y() <= cam.height - 1);
      }
    const Eigen::Vector3d c = p * Eigen::Vector3d(o.x() + 0.5 * s.x(), o.y() + 0.5 * s.y(), 0);
    max_tilt = std::max(max_tilt, std::acos(p.linear().col(2).dot(c.normalized())) * 180 / M_PI);
    z_lo = std::min(z_lo, c.z());
    z_hi = std::max(z_hi, c.z());
  }
  CHECK(max_tilt > 30);  // tilted views make the focal length observable
  CHECK(max_tilt <= opt.max_tilt_deg + 1e-9);
  CHECK(z_lo < opt.z_min_m + 0.05);
  CHECK(z_hi > opt.z_max_m - 0.05);
  opt.z_min_m = 0.2;  // the board cannot fit both images this close
  CHECK_THROWS_AS(calibration_poses(cal, b, opt), std::invalid_argument);
}

namespace {

// Synthetic calibration set: a random true rig, the generated poses, and each camera's exact
// projection of the board corners plus Gaussian noise (sigma per image coordinate).
struct ClosedLoop {
  Board board;
  StereoCalibration truth;
  std::vector<DetectionPair> views;
  int width = 0, height = 0;
};

ClosedLoop closed_loop(double noise_px) {
  Rng rng(20240611);
  ClosedLoop c;
  c.board = load_board(kChecker);
  c.truth = random_truth(rng);
  c.width = c.truth.left.width;
  c.height = c.truth.left.height;
  PoseSetOptions po;
  po.count = 20;
  po.seed = 3;
  const std::vector<Pose> poses = calibration_poses(c.truth, c.board, po);
  Pose right_from_left = Pose::Identity();
  right_from_left.linear() = c.truth.R;
  right_from_left.translation() = c.truth.T;
  const std::vector<Eigen::Vector3d> corners = board_corners(c.board);
  for (std::size_t i = 0; i < poses.size(); ++i)
    c.views.push_back(
        {std::string("v").append(std::to_string(i)),
         project_board(c.truth.left, poses[i], corners, noise_px, rng),
         project_board(c.truth.right, right_from_left * poses[i], corners, noise_px, rng)});
  return c;
}

std::string errors(const CalibrationReport& rep, const StereoCalibration& t) {
  const StereoCalibration& e = rep.calibration;
  std::ostringstream s;
  s << "fx " << e.left.fx / t.left.fx - 1 << " " << e.right.fx / t.right.fx - 1 << ", cx "
    << e.left.cx - t.left.cx << " " << e.right.cx - t.right.cx << " px, cy "
    << e.left.cy - t.left.cy << " " << e.right.cy - t.right.cy << " px, baseline "
    << e.baseline_m() / t.baseline_m() - 1 << ", T direction "
    << (e.T.normalized() - t.T.normalized()).norm() << ", rotation " << rotation_angle(e.R, t.R)
    << " rad, rms " << rep.left.rms_px << " " << rep.right.rms_px << " " << rep.stereo_rms_px
    << " px, sd fx " << rep.left.std_dev[0] << " cx " << rep.left.std_dev[2] << " cy "
    << rep.left.std_dev[3] << " px";
  return s.str();
}

}  // namespace

TEST_CASE("Zhang stereo calibration recovers a perturbed rig exactly from exact corners") {
  // Without noise every parameter is determined, so any convention slip (corner order, frames,
  // the direction of R and T, the distortion coefficients' order) shows far above these.
  const ClosedLoop c = closed_loop(0.0);
  for (const bool joint : {false, true}) {
    CalibrateOptions opt;
    opt.joint_refine = joint;
    const CalibrationReport rep = calibrate_stereo(c.views, c.board, c.width, c.height, opt);
    INFO("joint " << joint << ": " << errors(rep, c.truth));
    const StereoCalibration& e = rep.calibration;
    for (const auto& [est, tru] :
         {std::pair{e.left, c.truth.left}, std::pair{e.right, c.truth.right}}) {
      CHECK(std::abs(est.fx / tru.fx - 1) < 1e-5);
      CHECK(std::abs(est.fy / tru.fy - 1) < 1e-5);
      CHECK(std::abs(est.cx - tru.cx) < 0.02);
      CHECK(std::abs(est.cy - tru.cy) < 0.02);
      for (int i = 0; i < 4; ++i) CHECK(std::abs(est.dist[i] - tru.dist[i]) < 1e-3);
    }
    CHECK(std::abs(e.baseline_m() / c.truth.baseline_m() - 1) < 1e-5);
    CHECK((e.T - c.truth.T).norm() < 1e-5 * c.truth.baseline_m());
    CHECK(rotation_angle(e.R, c.truth.R) < 1e-5);
    CHECK(rep.stereo_rms_px < 1e-3);
    CHECK(rep.views_used() == int(c.views.size()));
  }
}

TEST_CASE("with 0.1 px noise the RMS is the noise and the errors stay within the reported sigmas") {
  // The prototype's 15 deg field makes Zhang's problem ill-conditioned: a principal point shift
  // d mimics a rotation d/f of every board pose, and the tangential terms mimic a tilt of the
  // board, so 20 views at 0.1 px pin cx, cy only to several pixels and f to about 0.5 % per
  // camera (the joint stereo solve does better). The test holds each error to 4 of the sigmas
  // calibrateCameraExtended reports, which checks that the solver is unbiased and that its
  // uncertainty is honest; the exact-corner test above checks the tight tolerances.
  constexpr double kNoisePx = 0.1;
  const ClosedLoop c = closed_loop(kNoisePx);
  const double corners = double(board_corners(c.board).size()), views = double(c.views.size());
  // OpenCV's RMS is over point distances, so it expects sqrt(2) sigma, less the share the fit
  // absorbs: 9 intrinsics and 6 pose parameters per view for one camera; twice the intrinsics,
  // the 6 extrinsics and 6 per view over both cameras for the joint stereo solve.
  const double n = 2 * corners * views;  // coordinates per camera
  const double rms_camera = kNoisePx * std::sqrt(2 * (1 - (9 + 6 * views) / n));
  const double rms_stereo = kNoisePx * std::sqrt(2 * (1 - (18 + 6 + 6 * views) / (2 * n)));
  double sd_cx_full = 0;
  for (const auto& [joint, fixed] :
       {std::pair{false, false}, std::pair{true, false}, std::pair{true, true}}) {
    CalibrateOptions opt;
    opt.joint_refine = joint;
    opt.zero_k3 = opt.zero_tangential = fixed;
    const CalibrationReport rep = calibrate_stereo(c.views, c.board, c.width, c.height, opt);
    INFO("joint " << joint << ", k3 and p fixed " << fixed << ": " << errors(rep, c.truth));
    const StereoCalibration& e = rep.calibration;
    for (const auto& [est, tru, cam] : {std::tuple{e.left, c.truth.left, rep.left},
                                        std::tuple{e.right, c.truth.right, rep.right}}) {
      CHECK(std::abs(est.fx - tru.fx) < 4 * cam.std_dev[0]);
      CHECK(std::abs(est.fy - tru.fy) < 4 * cam.std_dev[1]);
      CHECK(std::abs(est.cx - tru.cx) < 4 * cam.std_dev[2]);
      CHECK(std::abs(est.cy - tru.cy) < 4 * cam.std_dev[3]);
      CHECK(cam.rms_px == Approx(rms_camera).epsilon(0.2));  // RMS within 20 %
    }
    // With the intrinsics held, their errors no longer hide in per-camera poses and show.
    if (joint)
      CHECK(rep.stereo_rms_px == Approx(rms_stereo).epsilon(0.2));
    else
      CHECK(rep.stereo_rms_px > rms_stereo);
    // Bounds on the extrinsics, which OpenCV gives no sigmas for, after the joint solve (the
    // default; with the intrinsics held they are several times worse): about 3 times the
    // largest errors over 10 random rigs and pose sets. The rotation trades against cx, cy.
    if (joint) {
      CHECK(std::abs(e.baseline_m() / c.truth.baseline_m() - 1) < 3e-3);
      CHECK((e.T.normalized() - c.truth.T.normalized()).norm() < 0.05);
      CHECK(rotation_angle(e.R, c.truth.R) < 0.02);
    }
    REQUIRE(e.rect.has_value());
    if (!fixed)
      sd_cx_full = rep.left.std_dev[2];
    else
      CHECK(rep.left.std_dev[2] < 0.7 * sd_cx_full);  // the weak terms were what blurred cx
  }
}

TEST_CASE("unusable views are rejected with their reasons") {
  const ClosedLoop c = closed_loop(0.1);
  std::vector<DetectionPair> views = c.views;
  views[2].right.reset();
  Rng rng(9);
  for (Eigen::Vector2d& p : views[5].left->points)
    p += 3.0 * rng.normal2();
  const CalibrationReport rep =
      calibrate_stereo(views, c.board, c.width, c.height, CalibrateOptions{});
  CHECK(rep.views_used() == int(views.size()) - 2);
  CHECK(rep.views_rejected() == 2);
  CHECK_FALSE(rep.views[2].used);
  CHECK(rep.views[2].reason == "right: board not found");
  CHECK(std::isnan(rep.views[2].rms_right_px));
  CHECK_FALSE(rep.views[5].used);
  CHECK(rep.views[5].reason.find("left: per-view RMS") != std::string::npos);
  CHECK(rep.left.views == int(views.size()) - 1);
  CHECK(rep.right.views == int(views.size()) - 1);
  CHECK(rep.views[0].used);
  CHECK(rep.views[0].stereo_rms_left_px < 0.3);
  // The calibration file carries the rectification.
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / "calibrate_out.yaml";
  fs::create_directories(p.parent_path());
  write_calibration(p, rep.calibration);
  CHECK(read_calibration(p).rect.has_value());

  // From images: a size mismatch, and views where nothing is found, are input errors.
  const ImageU16 blank(c.width, c.height, 100);
  CHECK_THROWS_WITH(calibrate_stereo({{"a", blank, blank}, {"b", blank, ImageU16(10, 10)}}, c.board,
                                     CalibrateOptions{}),
                    Catch::Contains("'views[1]'"));
  CHECK_THROWS_WITH(calibrate_stereo(std::vector<ViewPair>(6, {"flat", blank, blank}), c.board,
                                     CalibrateOptions{}),
                    Catch::Contains("0 of 6") && Catch::Contains("left: board not found"));

  const std::vector<DetectionPair> few(c.views.begin(), c.views.begin() + 4);
  CHECK_THROWS_AS(calibrate_stereo(few, c.board, c.width, c.height, CalibrateOptions{}),
                  InputError);
  CHECK_THROWS_WITH(calibrate_stereo(few, c.board, c.width, c.height, CalibrateOptions{}),
                    Catch::Contains("'views'") && Catch::Contains("at least 5"));
}

TEST_CASE("detected corners lie within 0.1 px of the true projection") {
  CameraIntrinsics cam = load_rig(kProto).left;
  cam.dist = {0, 0, 0, 0, 0};  // the raster is a pinhole projection
  // Oblique views inside each board's range (see its file), rolled as a hand-held board is.
  // The checkerboard's second view is one where findChessboardCornersSB's own estimate is off
  // by 0.6 px next to the board's edge.
  struct View {
    std::string file;
    double z_m, tilt_deg, roll_deg;
  };
  for (const View& v : {View{kChecker, 0.6, 25, 8}, View{kChecker, 0.8, 40, -12},
                        View{kCharuco, 0.6, 25, 8}, View{kCharuco, 0.65, 35, -12}}) {
    INFO(v.file << " at " << v.z_m << " m, tilt " << v.tilt_deg << " deg");
    const Board b = load_board(v.file);
    const std::vector<Eigen::Vector3d> corners = board_corners(b);
    const Pose pose = tilted_pose(b, v.z_m, v.tilt_deg, v.roll_deg);
    const std::optional<Detection> d = detect_corners(render_board(b, cam, pose), b);
    REQUIRE(d.has_value());
    // A checkerboard is found whole; ChArUco corners need two decoded neighbouring markers.
    if (b.type == Board::checkerboard)
      CHECK(d->ids.size() == corners.size());
    else
      CHECK(d->ids.size() >= std::size_t(0.9 * corners.size()));
    double worst = 0;
    for (std::size_t k = 0; k < d->ids.size(); ++k) {
      const Eigen::Vector2d truth =
          project<double>(cam, Eigen::Vector3d(pose * corners[d->ids[k]]));
      worst = std::max(worst, (d->points[k] - truth).norm());
    }
    INFO("worst corner error " << worst << " px over " << d->ids.size() << " corners");
    CHECK(worst < 0.1);
  }
}
