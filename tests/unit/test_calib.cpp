#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <filesystem>
#include <opencv2/core.hpp>
#include <random>
#include <yaml-cpp/yaml.h>

#include "sltwin/calib/camera.h"
#include "sltwin/calib/compare.h"
#include "sltwin/calib/pattern_search.h"
#include "sltwin/calib/rig.h"
#include "sltwin/calib/stereo.h"
#include "sltwin/core/error.h"

using namespace sltwin;
using namespace sltwin::calib;
namespace fs = std::filesystem;

static const std::string kProto = std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml";

TEST_CASE("project / unproject round trip with distortion to 1e-6 px") {
  const RigDefinition rig = load_rig(kProto);
  std::mt19937 gen(3);
  std::uniform_real_distribution<double> U(-0.5, rig.left.width - 0.5);
  for (const CameraIntrinsics& c : {rig.left, rig.right}) {
    REQUIRE(c.dist[0] != 0.0);  // the test must exercise distortion
    double worst = 0;
    for (int i = 0; i < 2000; ++i) {
      const Eigen::Vector2d px(U(gen), U(gen));
      const Eigen::Vector3d ray = unproject(c, px);
      const Eigen::Vector2d back = project<double>(c, Eigen::Vector3d(ray * 0.73));
      worst = std::max(worst, (back - px).norm());
    }
    CHECK(worst < 1e-6);
  }
}

TEST_CASE("prototype definition follows the paper's numbers") {
  const RigDefinition rig = load_rig(kProto);
  // f = (w/2) / tan(fov/2), pixel centres at integers.
  CHECK(rig.left.fx == Approx(250.0 / std::tan(7.5 * M_PI / 180)).epsilon(1e-9));
  CHECK(rig.right_from_left().translation().norm() == Approx(rig.baseline_m).epsilon(1e-9));
  // Axes cross at the convergence distance.
  const Eigen::Vector3d zl = rig.device_from_left.linear().col(2);
  const Eigen::Vector3d cl = rig.device_from_left.translation();
  const double t = -cl.x() / zl.x();
  CHECK((cl + t * zl).z() == Approx(rig.convergence_m).epsilon(1e-9));
  // Max tilt -> about 62 um separation and 20 fringes over the 15 deg field.
  const auto& p = rig.projector;
  CHECK(p.separation_m(p.max_tilt_mrad * 1e-3) == Approx(62e-6).epsilon(0.01));
  const double fringes = p.frequency_cycles_per_rad(p.max_tilt_mrad * 1e-3) * 2 * std::tan(7.5 * M_PI / 180);
  CHECK(fringes == Approx(20).margin(0.5));
  CHECK(p.patterns.size() == 15);
}

TEST_CASE("the default pattern code is unique over the disparity window") {
  const RigDefinition rig = load_rig(kProto);
  const auto& p = rig.projector;
  double max_tilt = 0;
  for (const auto& s : p.patterns) max_tilt = std::max(max_tilt, s.tilt_rad);
  CHECK(max_tilt == Approx(p.max_tilt_mrad * 1e-3));  // includes the projector's maximum
  // Window of projection angles that one search row spans: disparity window of the working
  // range (rectified, convergent rig) in pixels, times the angle per pixel.
  const double f = rig.left.fx, b = rig.baseline_m;
  const double n_disp = f * b * (1 / rig.z_min_m - 1 / rig.z_max_m) + 10;
  const double window = n_disp / f;
  const int N = int(p.patterns.size());
  auto code = [&](double a) {
    Eigen::VectorXd c(N);
    for (int i = 0; i < N; ++i)
      c(i) = std::cos(2 * M_PI * p.frequency_cycles_per_rad(p.patterns[i].tilt_rad) * a + p.patterns[i].phase_rad);
    c.array() -= c.mean();
    return Eigen::VectorXd(c.normalized());
  };
  const double step = 0.05 / f;  // 0.05 px
  const Eigen::VectorXd c0 = code(0.0);
  // Main lobe: until the correlation first drops below zero.
  double a = 0;
  while (code(a).dot(c0) > 0) a += step;
  const double lobe = a;
  double side = -1;
  for (; a <= window; a += step) side = std::max(side, code(a).dot(c0));
  INFO("main lobe half-width " << lobe * f << " px, side lobe " << side);
  CHECK(lobe * f < 20);
  CHECK(side < 0.5);
}

TEST_CASE("calibration file is plain OpenCV FileStorage and round-trips") {
  const RigDefinition rig = load_rig(kProto);
  StereoCalibration c = calibration_from_rig(rig);
  c.rect = rectify(c, RectifyOptions{});
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / "calib_rt.yaml";
  fs::create_directories(p.parent_path());
  write_calibration(p, c);
  cv::FileStorage raw(p.string(), cv::FileStorage::READ);
  REQUIRE(raw.isOpened());
  cv::Mat K1, T, Q;
  raw["K1"] >> K1;
  raw["T"] >> T;
  raw["Q"] >> Q;
  CHECK(K1.at<double>(0, 0) == Approx(rig.left.fx));
  CHECK(cv::norm(T) == Approx(rig.baseline_m));
  CHECK(Q.rows == 4);
  const StereoCalibration d = read_calibration(p);
  CHECK((d.R - c.R).norm() < 1e-12);
  CHECK(d.right.dist[1] == Approx(c.right.dist[1]));
  REQUIRE(d.rect.has_value());
  CHECK((d.rect->Q - c.rect->Q).norm() < 1e-9);
  // The disparity of a depth inverts Q.
  const double disp = c.rect->disparity_at_depth(0.8);
  const Eigen::Vector4d h = c.rect->Q * Eigen::Vector4d(100, 100, disp, 1);
  CHECK(h.z() / h.w() == Approx(0.8).epsilon(1e-9));
}

TEST_CASE("bad calibration files name the field") {
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / "calib_bad.yaml";
  fs::create_directories(p.parent_path());
  {
    cv::FileStorage fs(p.string(), cv::FileStorage::WRITE);
    fs << "image_size" << cv::Size(500, 500);
    fs << "K1" << cv::Mat::eye(3, 3, CV_64F);
  }
  CHECK_THROWS_WITH(read_calibration(p), Catch::Contains("D1"));
  CHECK_THROWS_AS(read_calibration(fs::path(SLTWIN_TEST_TMP) / "nope.yaml"), InputError);
}

TEST_CASE("calibration comparison: zero for the truth, depth bias follows f and baseline errors") {
  const calib::StereoCalibration t = calib::calibration_from_rig(calib::load_rig(std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml"));
  const calib::CalibrationErrors same = calib::compare_calibrations(t, t);
  CHECK(same.rotation_mrad == Approx(0).margin(1e-9));
  CHECK(same.left.projection_rms_px == Approx(0).margin(1e-9));
  for (const auto& p : same.trueness) {
    CHECK(p.points > 500);
    CHECK(p.bias_percent == Approx(0).margin(1e-7));
  }
  // Depth is f b / d: a baseline estimated 0.1 % long reads every depth 0.1 % far.
  calib::StereoCalibration longer = t;
  longer.T *= 1.001;
  const calib::CalibrationErrors e = calib::compare_calibrations(longer, t);
  CHECK(e.baseline_percent == Approx(0.1).epsilon(1e-9));
  for (const auto& p : e.trueness) CHECK(p.bias_percent == Approx(0.1).epsilon(1e-6));
  // Cross-validation of a calibration with itself, and with a copy whose left principal point
  // and rotation trade against each other: the aligned difference stays small.
  const calib::CrossValidation cv0 = calib::projection_difference(t, t, 0.8);
  CHECK(cv0.left_rms_px == Approx(0).margin(1e-9));
  CHECK(cv0.right_aligned_rms_px == Approx(0).margin(1e-6));
  calib::StereoCalibration shifted = t;
  shifted.left.cx += 3.0;
  const calib::CrossValidation cv1 = calib::projection_difference(t, shifted, 0.8);
  CHECK(cv1.left_rms_px == Approx(3.0).epsilon(0.05));
  CHECK(cv1.left_aligned_rms_px < 0.05);
}

TEST_CASE("code ZNCC closed form equals the ZNCC of the N-phase codes") {
  const std::vector<double> f = {0.04, 0.0325, 0.015, 0.0125, 0.01};
  for (int phases : {3, 4}) {
    auto code = [&](double x) {
      Eigen::VectorXd c(int(f.size()) * phases);
      for (std::size_t k = 0; k < f.size(); ++k)
        for (int p = 0; p < phases; ++p) c(int(k) * phases + p) = std::cos(2 * M_PI * f[k] * x + 2 * M_PI * p / phases + 0.7 * k);
      c.array() -= c.mean();
      return Eigen::VectorXd(c.normalized());
    };
    for (double x0 : {0.0, 37.3, 211.9})
      for (double d : {0.0, 0.4, 3.0, 17.25, 123.0, 301.5})
        CHECK(code(x0).dot(code(x0 + d)) == Approx(calib::code_zncc(f, d)).margin(1e-9));
  }
}

TEST_CASE("pattern search: the highest frequency is in, the side lobe is the lowest of all sets, any thread count") {
  calib::PatternSearchOptions o;
  o.frequencies = 3;
  o.max_cycles_per_px = 0.04;
  o.min_cycles_per_px = 0.005;
  o.grid_cycles_per_px = 0.001;
  o.window_px = 200;
  o.tie_tolerance = 0;
  const calib::PatternSearchResult a = calib::search_patterns(o, 5, 1), b = calib::search_patterns(o, 5, 2);
  REQUIRE(a.best.cycles_per_px.size() == 3);
  CHECK(a.best.cycles_per_px == b.best.cycles_per_px);
  CHECK(a.best.cycles_per_px[0] == 0.04);
  CHECK(a.candidates == 35);
  CHECK(a.evaluated == 35 * 34 / 2);
  // Brute force over every pair of candidates.
  double lowest = 2;
  for (int i = 0; i < 35; ++i)
    for (int j = i + 1; j < 35; ++j) {
      const auto s = calib::evaluate_pattern_set({0.04, 0.005 + 0.001 * i, 0.005 + 0.001 * j}, o);
      lowest = std::min(lowest, s.side_lobe);
    }
  CHECK(a.best.side_lobe == Approx(lowest).margin(1e-6));
  REQUIRE(a.top.size() == 5);
  CHECK(a.top[0].side_lobe <= a.top[4].side_lobe);
  // A set with a common period inside the window is ambiguous: its side lobe is 1 there.
  const auto naive = calib::evaluate_pattern_set({0.04, 0.035, 0.03}, o);
  CHECK(naive.side_lobe == Approx(1).margin(1e-6));
  CHECK(naive.side_lobe_at_px == Approx(200).margin(0.3));
  CHECK(a.best.side_lobe < 0.6);
  // With a tolerance the winner trades a little side lobe for a higher RMS frequency.
  o.tie_tolerance = 0.05;
  const calib::PatternSearchResult t = calib::search_patterns(o, 1, 0);
  CHECK(t.best.side_lobe <= lowest + 0.05 + 1e-6);
  CHECK(t.best.rms_cycles_per_px >= a.best.rms_cycles_per_px);
}

TEST_CASE("pattern frames from frequencies: tilts give the frequencies back and the file loads") {
  const RigDefinition rig = load_rig(kProto);
  const std::vector<double> f = {calib::cycles_per_px(rig.projector, rig.projector.max_tilt_mrad * 1e-3, rig.left.fx), 0.0205, 0.0105};
  const auto steps = calib::pattern_steps(f, 3, rig.projector, rig.left.fx);
  REQUIRE(steps.size() == 9);
  CHECK(steps[0].tilt_rad == Approx(rig.projector.max_tilt_mrad * 1e-3));
  for (std::size_t i = 0; i < steps.size(); ++i) {
    CHECK(calib::cycles_per_px(rig.projector, steps[i].tilt_rad, rig.left.fx) == Approx(f[i / 3]).epsilon(1e-4));
    CHECK(steps[i].phase_rad == Approx(2 * M_PI * double(i % 3) / 3));
  }
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / "patterns_rt.json";
  fs::create_directories(p.parent_path());
  calib::write_patterns(p.string(), steps, "t", "round trip");
  const auto back = calib::load_patterns(p.string(), rig.projector.max_tilt_mrad);
  REQUIRE(back.size() == steps.size());
  for (std::size_t i = 0; i < steps.size(); ++i) {
    CHECK(back[i].tilt_rad == Approx(steps[i].tilt_rad).margin(1e-9));
    CHECK(back[i].phase_rad == Approx(steps[i].phase_rad).margin(1e-8));
  }
}

TEST_CASE("undistortion from a neighbour's solution equals the cold start") {
  sltwin::calib::CameraIntrinsics K;
  K.width = K.height = 500;
  K.fx = K.fy = 1800;
  K.cx = K.cy = 249.5;
  K.dist = {-0.25, 0.12, 1e-3, -8e-4, -0.02};
  double worst = 0;
  for (double y = -0.5; y < 500; y += 37.3)
    for (double x = -0.5; x < 500; x += 1.0 / 3) {
      const Eigen::Vector2d px(x, y), cold = sltwin::calib::undistort_normalized(K, px);
      const Eigen::Vector2d warm = sltwin::calib::undistort_normalized(K, px, cold + Eigen::Vector2d(-1.0 / (3 * K.fx), 0));
      worst = std::max(worst, (warm - cold).norm());
      REQUIRE((sltwin::calib::distort<double>(K, warm) - Eigen::Vector2d((x - K.cx) / K.fx, (y - K.cy) / K.fy)).norm() < 1e-13);
    }
  INFO("largest difference " << worst);
  CHECK(worst < 1e-13);
}

TEST_CASE("lens model range: the prototype passes, folding, extreme and lopsided models do not") {
  const RigDefinition rig = load_rig(kProto);
  CHECK(lens_model_problem(rig.left).empty());
  CHECK(lens_model_problem(rig.right).empty());
  auto problem = [&](auto change) {
    CameraIntrinsics c = rig.left;
    change(c);
    bool in_d = false;
    const std::string p = lens_model_problem(c, &in_d);
    return std::pair{p, in_d};
  };
  // k1 = -5: r (1 - 5 r^2) peaks at 0.172 (r = 0.258), short of the corner's 0.186: the model
  // folds back inside the image, and two radii would share one pixel.
  CHECK_THAT(problem([](CameraIntrinsics& c) { c.dist = {-5, 0, 0, 0, 0}; }).first, Catch::Contains("monotonic"));
  CHECK_THAT(problem([](CameraIntrinsics& c) { c.dist = {1e300, 0, 0, 0, 0}; }).first, Catch::Contains("factor of 4"));
  CHECK_THAT(problem([](CameraIntrinsics& c) { c.dist = {-1e300, 0, 0, 0, 0}; }).first, Catch::Contains("monotonic"));
  CHECK_THAT(problem([](CameraIntrinsics& c) { c.dist = {0, 0, 0.5, 0, 0}; }).first, Catch::Contains("tangential"));
  CHECK(problem([](CameraIntrinsics& c) { c.dist = {0, 0, 0.5, 0, 0}; }).second);
  CHECK(!problem([](CameraIntrinsics& c) { c.fy = 10; }).second);
  CHECK_THAT(problem([](CameraIntrinsics& c) { c.cx = 1e6; }).first, Catch::Contains("principal point"));
  // A strong but monotonic barrel lens, as a 90 deg camera has, stays valid: k1 -0.3, k2 0.1
  // over a corner at r = 1.4.
  CHECK(problem([](CameraIntrinsics& c) {
          c.fx = c.fy = c.width / 2.0;
          c.dist = {-0.3, 0.1, 0, 0, 0};
        }).first.empty());
}

TEST_CASE("calibration values out of range name the field") {
  const RigDefinition rig = load_rig(kProto);
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / "calib_range.yaml";
  fs::create_directories(p.parent_path());
  auto field_of = [&](const StereoCalibration& c) {
    write_calibration(p, c);
    try {
      read_calibration(p);
    } catch (const InputError& e) {
      return e.field();
    }
    return std::string("accepted");
  };
  const StereoCalibration good = calibration_from_rig(rig);
  CHECK(field_of(good) == "accepted");
  for (double b : {1e-12, 1e-4, 11.0, 1e6}) {
    StereoCalibration c = good;
    c.T = c.T.normalized() * b;
    INFO("baseline " << b);
    CHECK(field_of(c) == "T");
  }
  for (double b : {1e-3, 10.0}) {
    StereoCalibration c = good;
    c.T = c.T.normalized() * b;
    CHECK(field_of(c) == "accepted");
  }
  StereoCalibration c = good;
  c.left.dist[0] = 1e300;
  CHECK(field_of(c) == "D1");
  c = good;
  c.right.dist = {-5, 0, 0, 0, 0};
  CHECK(field_of(c) == "D2");
  c = good;
  c.right.fy = 0.2 * c.right.fx;
  CHECK(field_of(c) == "K2");
}

TEST_CASE("camera definition values out of range name the key") {
  auto field_of = [](const std::string& over) {
    try {
      load_rig(kProto, YAML::Load(over), "scene.yaml", "rig.camera_overrides");
    } catch (const InputError& e) {
      return e.field();
    }
    return std::string("accepted");
  };
  CHECK(field_of("{geometry: {baseline_m: 0.15}}") == "accepted");
  CHECK(field_of("{geometry: {baseline_m: 100}}") == "rig.camera_overrides.geometry.baseline_m");
  CHECK(field_of("{geometry: {baseline_m: 1e-6}}") == "rig.camera_overrides.geometry.baseline_m");
  CHECK(field_of("{lens: {f_number: 1e6}}") == "rig.camera_overrides.lens.f_number");
  CHECK(field_of("{sensor: {pitch_um: 1e6}}") == "rig.camera_overrides.sensor.pitch_um");
  CHECK(field_of("{sensor: {fixed_exposure_s: 1e9}}") == "rig.camera_overrides.sensor.fixed_exposure_s");
  CHECK(field_of("{sensor: {fixed_exposure_s: 0.004}}") == "accepted");
  CHECK(field_of("{projector: {power_w: 1e20}}") == "rig.camera_overrides.projector.power_w");
  CHECK(field_of("{cameras: {left: {distortion: [1e300, 0, 0, 0, 0]}}}") == "rig.camera_overrides.cameras.left.distortion");
  CHECK(field_of("{working_range_m: [1e-9, 1.5]}") == "rig.camera_overrides.working_range_m");
}
