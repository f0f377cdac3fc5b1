#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "../../recon/src/match_common.h"
#include "sltwin/calib/pattern_search.h"
#include "sltwin/calib/rig.h"
#include "sltwin/core/error.h"
#include "sltwin/core/transform.h"
#include "sltwin/recon/recon.h"
#include "sltwin/recon/zncc.h"
#include "support/match_compare.h"
#include "support/text.h"

using namespace sltwin;
using namespace sltwin::recon;

namespace {
// A synthetic normalised stack whose code at column x is a set of fringes at x + shift.
NormalizedStack synthetic(int W, int H, double shift) {
  const double f[5] = {0.04, 0.0325, 0.015, 0.0125, 0.01};
  NormalizedStack s;
  s.width = W;
  s.height = H;
  s.frames = 15;
  s.stride = 16;
  s.data.assign((std::size_t(W) * H + 16) * 16, 0.f);  // one lane block of padding, as rectify_normalize leaves
  s.valid.assign(std::size_t(W) * H, 1);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      double v[15], mean = 0, ss = 0;
      for (int i = 0; i < 15; ++i) {
        v[i] = std::cos(2 * M_PI * f[i / 3] * (x + shift + 0.01 * y) + (i % 3) * 2 * M_PI / 3);
        mean += v[i] / 15;
      }
      for (double& a : v) ss += (a - mean) * (a - mean);
      float* o = s.data.data() + (std::size_t(y) * W + x) * 16;
      for (int i = 0; i < 15; ++i) o[i] = float((v[i] - mean) / std::sqrt(ss));
    }
  return s;
}
}  // namespace

TEST_CASE("reference ZNCC recovers a known subpixel shift") {
  for (double d : {12.0, 12.3, -7.75, 40.5}) {
    INFO("shift " << d);
    const NormalizedStack L = synthetic(200, 4, 0.0);
    const NormalizedStack R = synthetic(200, 4, d);  // R(xr) = L(xr + d): disparity d
    ReconOptions opt;
    const MatchResult m = match_reference(L, R, -60, 60, opt);
    double worst = 0;
    int n = 0;
    for (int y = 0; y < 4; ++y)
      for (int x = 0; x < 200; ++x)
        if (std::isfinite(m.disparity(x, y))) {
          worst = std::max(worst, std::abs(m.disparity(x, y) - d));
          ++n;
        }
    CHECK(n > 4 * (200 - std::abs(d) - 4));
    CHECK(worst < 0.01);
  }
}

TEST_CASE("the left-right check rejects pixels with no true match") {
  NormalizedStack L = synthetic(120, 1, 0.0);
  NormalizedStack R = synthetic(120, 1, 10.0);
  // Invalidate a block of the right image: left pixels that would match there have no match.
  for (int x = 40; x < 60; ++x) R.valid[x] = 0;
  ReconOptions opt;
  const MatchResult m = match_reference(L, R, -30, 30, opt);
  for (int x = 52; x < 68; ++x) CHECK(!std::isfinite(m.disparity(x, 0)));
  CHECK(std::isfinite(m.disparity(90, 0)));
}

TEST_CASE("1D median ignores invalid neighbours and removes a spike") {
  ImageF d(7, 1, 1.0f);
  d(3, 0) = 9.0f;
  d(5, 0) = std::numeric_limits<float>::quiet_NaN();
  const ImageF m = median_1d(d, 5);
  CHECK(m(3, 0) == 1.0f);
  CHECK(!std::isfinite(m(5, 0)));
  CHECK(m(0, 0) == 1.0f);
}

TEST_CASE("5-tap median network equals the sorted median") {
  ImageF d(64, 1);
  std::uint32_t st = 12345;
  for (auto& v : d.data) {
    st = st * 1664525u + 1013904223u;
    v = float(st >> 8) / float(1 << 24);
  }
  const ImageF m = median_1d(d, 5);
  for (int x = 2; x < 62; ++x) {
    std::vector<float> w(d.data.begin() + x - 2, d.data.begin() + x + 3);
    std::sort(w.begin(), w.end());
    CHECK(m(x, 0) == w[2]);
  }
}

TEST_CASE("cosine subpixel fit recovers the phase of a sampled cosine") {
  // Scores A cos(w (k - delta)) at k = -1, 0, 1 for several arc widths and offsets: the fit is
  // exact for this shape (series and library branches alike).
  for (double w : {0.05, 0.2, 0.5, 0.9, 1.4})
    for (double delta : {-0.45, -0.2, 0.0, 0.13, 0.37}) {
      const double A = 0.93;
      const double sm = A * std::cos(w * (-1 - delta)), s0 = A * std::cos(w * -delta), sp = A * std::cos(w * (1 - delta));
      ReconOptions opt;
      CHECK(sltwin::recon::detail::subpixel_offset(Subpixel::Cosine, sm, s0, sp) == Approx(delta).margin(1e-6));
    }
}

TEST_CASE("fast engine equals the reference for 6, 15 and 24 frames on every ISA") {
  const double f[8] = {0.04, 0.0325, 0.015, 0.0125, 0.01, 0.036, 0.021, 0.0065};
  for (int N : {6, 15, 24}) {
    const int W = 300, H = 6, stride = N <= 8 ? 8 : (N + 15) / 16 * 16;
    auto make = [&](double shift) {
      NormalizedStack s;
      s.width = W;
      s.height = H;
      s.frames = N;
      s.stride = stride;
      s.data.assign((std::size_t(W) * H + 16) * stride, 0.f);
      s.valid.assign(std::size_t(W) * H, 1);
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
          std::vector<double> v(N);
          double mean = 0, ss = 0;
          for (int i = 0; i < N; ++i) {
            // A slowly varying disparity so that every subpixel phase occurs.
            v[i] = std::cos(2 * M_PI * f[i / 3] * (x + shift * (1 + 0.001 * x) + 0.3 * y) + (i % 3) * 2 * M_PI / 3);
            mean += v[i] / N;
          }
          for (double& a : v) ss += (a - mean) * (a - mean);
          float* o = s.data.data() + (std::size_t(y) * W + x) * stride;
          for (int i = 0; i < N; ++i) o[i] = float((v[i] - mean) / std::sqrt(ss));
        }
      return s;
    };
    const NormalizedStack L = make(0.0), R = make(17.3);
    ReconOptions opt;
    const MatchResult ref = match_reference(L, R, -40, 60, opt);
    REQUIRE(ref.matched > 1000);
    for (Isa isa : {Isa::Portable, Isa::Avx2, Isa::Avx512}) {
      if (!isa_supported(isa)) continue;
      INFO(N << " frames, " << isa_name(isa));
      const MatchResult fm = match_fast(L, R, -40, 60, opt, isa);
      const auto agree = test::compare_disparities(ref.disparity, fm.disparity);
      CHECK(agree.same_fraction >= 0.999);
      CHECK(agree.worst_subpixel <= 1e-3);
    }
  }
}

namespace {
// A random toed-in stereo rig: image 200..1600 px wide, field of view 10..60 deg, mild
// distortion, axes crossing at 0.2..5 m with a baseline of 2 % to 20 % of that distance.
calib::StereoCalibration random_rig(std::mt19937& gen) {
  std::uniform_real_distribution<double> U(0, 1);
  calib::StereoCalibration c;
  const int w = 200 + int(1400 * U(gen)), h = 200 + int(800 * U(gen));
  const double fov = (10 + 50 * U(gen)) * M_PI / 180;
  for (calib::CameraIntrinsics* k : {&c.left, &c.right}) {
    k->width = w;
    k->height = h;
    k->fx = k->fy = 0.5 * w / std::tan(0.5 * fov) * (1 + 0.002 * (U(gen) - 0.5));
    k->cx = 0.5 * (w - 1) + 4 * (U(gen) - 0.5);
    k->cy = 0.5 * (h - 1) + 4 * (U(gen) - 0.5);
    k->dist = {0.1 * (U(gen) - 0.5), 0.05 * (U(gen) - 0.5), 1e-4 * (U(gen) - 0.5), 1e-4 * (U(gen) - 0.5), 0};
  }
  const double conv = 0.2 * std::pow(25.0, U(gen)), B = conv * 0.02 * std::pow(10.0, U(gen));
  const double toe = std::atan2(0.5 * B, conv);
  // Device frame midway between the cameras; each camera toes in by `toe` about y.
  Pose dl = Pose::Identity(), dr = Pose::Identity();
  dl.translation() = Eigen::Vector3d(-0.5 * B, 0, 0);
  dl.linear() = Eigen::AngleAxisd(toe, Eigen::Vector3d::UnitY()).toRotationMatrix();
  dr.translation() = Eigen::Vector3d(0.5 * B, 0, 0);
  dr.linear() = Eigen::AngleAxisd(-toe, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const Pose rl = dr.inverse() * dl;
  c.R = rl.linear();
  c.T = rl.translation();
  return c;
}

}  // namespace

TEST_CASE("the window check accepts a range that fits and suggests one that fits for one that does not") {
  std::mt19937 gen(20240611);
  int refused = 0;
  for (int k = 0; k < 24; ++k) {
    const calib::StereoCalibration c = random_rig(gen);
    for (const char* engine : {"fast", "reference"}) {
      ReconOptions opt;
      opt.engine = engine;
      opt.range_field = "--range";
      const double fB = c.left.fx * c.T.norm(), conv = c.T.norm() / (2 * std::sin(0.5 * Eigen::AngleAxisd(c.R).angle()));
      // Around the crossing of the axes the disparities are small and fit; three image widths
      // (from a near end at about fB / (3 w + fB / conv)) do not.
      opt.z_min_m = conv / 1.2;
      opt.z_max_m = conv * 1.2;
      INFO("rig " << k << " (" << c.left.width << " px, baseline " << c.T.norm() << " m), " << engine << " engine, range "
                  << opt.z_min_m << " " << opt.z_max_m);
      const CheckedWindow ok = check_window(c, opt, "calib.yaml");
      CHECK(ok.d_max > ok.d_min);
      CHECK(ok.d_max - ok.d_min + 1 < c.left.width);
      opt.z_min_m = 1 / (3.0 * c.left.width / fB + 1 / conv);
      std::string message;
      try {
        check_window(c, opt, "calib.yaml");
      } catch (const InputError& e) {
        message = e.what();
        CHECK(e.field() == "--range");
      }
      REQUIRE(!message.empty());
      ++refused;
      const auto [n, f] = sltwin::test::suggested_range(message);
      CHECK(f == Approx(opt.z_max_m).epsilon(1e-5));
      CHECK(n > opt.z_min_m);
      // The suggestion is taken as printed ...
      ReconOptions fixed = opt;
      fixed.z_min_m = n;
      fixed.z_max_m = opt.z_max_m;
      const CheckedWindow w = check_window(c, fixed, "calib.yaml");
      CHECK(window_problem(w.rect.width, w.d_min, w.d_max, engine).empty());
      // ... and it is the nearest start, to its 3 significant digits: 1 % nearer does not fit.
      fixed.z_min_m = n * 0.99;
      CHECK_THROWS_AS(check_window(c, fixed, "calib.yaml"), InputError);
    }
  }
  CHECK(refused == 48);
}

TEST_CASE("the window check refuses absurd ranges and calibrations with an input error, not a crash") {
  std::mt19937 gen(7);
  const calib::StereoCalibration c = random_rig(gen);
  ReconOptions opt;
  for (double near : {1e-8, 1e-300}) {
    opt.z_min_m = near;
    CHECK_THROWS_AS(check_window(c, opt, "calib.yaml"), InputError);
    opt.engine = "reference";
    CHECK_THROWS_AS(check_window(c, opt, "calib.yaml"), InputError);
    opt.engine = "fast";
  }
  opt = ReconOptions{};
  auto field_of = [&](calib::StereoCalibration bad) {
    try {
      check_window(bad, opt, "calib.yaml");
    } catch (const InputError& e) {
      CHECK(e.file() == "calib.yaml");
      return e.field();
    }
    return std::string("accepted");
  };
  auto changed = [&](auto change) {
    calib::StereoCalibration b;  // no rectification: only the fields the check reads
    b.left = c.left;
    b.right = c.right;
    b.R = c.R;
    b.T = c.T;
    change(b);
    return b;
  };
  CHECK(field_of(changed([](auto& b) { b.T = Eigen::Vector3d(-1e6, 0, 0); })) == "T");
  // Along z: the cameras look along the baseline.
  CHECK(field_of(changed([](auto& b) { b.T = Eigen::Vector3d(0, 0, 0.1); })) == "T");
  CHECK(field_of(changed([](auto& b) { b.left.dist[0] = 1e300; })) == "D1");
  CHECK(field_of(changed([](auto& b) { b.right.dist[0] = -1e300; })) == "D2");
  opt.threads = 100000;
  CHECK_THROWS_AS(check_window(c, opt, "calib.yaml"), InputError);
  opt = ReconOptions{};
  opt.rectify.alpha = -0.5;
  CHECK_THROWS_AS(check_window(c, opt, "calib.yaml"), InputError);
}

TEST_CASE("a window the fast engine's check accepts runs on every ISA; one past it is refused") {
  // A 3000 px row: the row buffers, not the image width, bound the window.
  const int W = 3000, shift = 37;
  // A random code (unique over any window; the fringe code repeats every 400 px) and the
  // right row the left one shifted by `shift`.
  std::mt19937 gen(5);
  std::normal_distribution<float> N01;
  auto blank = [&] {
    NormalizedStack s;
    s.width = W;
    s.height = 1;
    s.frames = 15;
    s.stride = 16;
    s.data.assign((std::size_t(W) + 16) * 16, 0.f);
    s.valid.assign(std::size_t(W), 1);
    return s;
  };
  NormalizedStack L = blank(), R = blank();
  for (int x = 0; x < W + shift; ++x) {
    float v[15], mean = 0, ss = 0;
    for (float& a : v) mean += (a = N01(gen)) / 15;
    for (float& a : v) ss += (a - mean) * (a - mean);
    for (int t = 0; t < 15; ++t) {
      const float n = (v[t] - mean) / std::sqrt(ss);
      if (x < W) L.data[std::size_t(x) * 16 + t] = n;
      if (x >= shift) R.data[std::size_t(x - shift) * 16 + t] = n;
    }
  }
  // The largest d_max with d_min = 0 that the check accepts.
  int d_max = 0;
  while (window_problem(W, 0, d_max + 1, "fast").empty()) ++d_max;
  REQUIRE(d_max > 100);
  REQUIRE(d_max < W - 1);
  CHECK(!window_problem(W, 0, d_max + 1, "fast").empty());
  CHECK(window_problem(W, 0, d_max + 1, "reference").empty());
  ReconOptions opt;
  const MatchResult ref = match_reference(L, R, 0, d_max, opt);
  for (Isa isa : {Isa::Portable, Isa::Avx2, Isa::Avx512}) {
    if (!isa_supported(isa)) continue;
    INFO(isa_name(isa));
    const MatchResult m = match_fast(L, R, 0, d_max, opt, isa);
    CHECK(m.matched > W / 2);
    CHECK(test::compare_disparities(ref.disparity, m.disparity).same_fraction >= 0.999);
  }
}

TEST_CASE("a scene whose rig and working range give a window reconstruct cannot take is refused before rendering") {
  std::mt19937 gen(11);
  const calib::StereoCalibration c = random_rig(gen);
  const double fB = c.left.fx * c.T.norm();
  const double conv = c.T.norm() / (2 * std::sin(0.5 * Eigen::AngleAxisd(c.R).angle()));
  CHECK_NOTHROW(check_scene_window(c, conv / 1.2, conv * 1.2, "scene.yaml"));
  const double near = 1 / (3.0 * c.left.width / fB + 1 / conv);
  try {
    check_scene_window(c, near, conv * 1.2, "scene.yaml");
    FAIL("accepted");
  } catch (const InputError& e) {
    CHECK(e.file() == "scene.yaml");
    CHECK(e.field() == "working_range_m");
    const std::string m = e.what();
    const auto at = m.find("try working_range_m: [");
    REQUIRE(at != std::string::npos);
    const double n = std::stod(m.substr(at + 22));
    CHECK_NOTHROW(check_scene_window(c, n, conv * 1.2, "scene.yaml"));
  }
  calib::StereoCalibration along_z;
  along_z.left = c.left;
  along_z.right = c.right;
  along_z.T = Eigen::Vector3d(0, 0, 0.1);
  try {
    check_scene_window(along_z, 0.5, 1.5, "scene.yaml");
    FAIL("accepted");
  } catch (const InputError& e) {
    CHECK(e.field() == "rig.camera");
    CHECK_THAT(std::string(e.what()), Catch::Contains("(its T)"));
  }
}

TEST_CASE("the code's unique window: closed forms for one and two frequencies") {
  // One frequency: rho = cos(2 pi f d) falls to zero at 1 / (4 f) and comes back to the limit
  // at (1 - acos(limit) / (2 pi)) / f.
  const double L = calib::kUniqueSideLobe;
  for (double f : {0.01, 0.037, 0.2}) {
    INFO("f " << f);
    const calib::CodeUniqueness u = calib::code_uniqueness({f}, {}, 10 / f);
    CHECK(u.main_lobe_half_width_px == Approx(0.25 / f).margin(0.25));
    CHECK(u.unique_px == Approx((1 - std::acos(L) / (2 * M_PI)) / f).margin(0.03));  // linear between 0.25 px samples
    CHECK(u.side_lobe == Approx(1.0).margin(1e-6));  // it repeats at 1 / f
  }
  // Two frequencies with frame weights: rho at U is the limit, and below it beyond the main lobe.
  const std::vector<double> f = {0.041, 0.013}, w = {6, 3};
  auto rho = [&](double d) { return (6 * std::cos(2 * M_PI * f[0] * d) + 3 * std::cos(2 * M_PI * f[1] * d)) / 9; };
  const calib::CodeUniqueness u = calib::code_uniqueness(f, w, 2000);
  REQUIRE(std::isfinite(u.unique_px));
  CHECK(rho(u.unique_px) == Approx(L).margin(2e-3));
  for (double d = u.main_lobe_half_width_px; d < u.unique_px - 0.25; d += 0.25) CHECK(rho(d) < L);
  // Without frequencies nothing is known and nothing repeats.
  CHECK(!std::isfinite(calib::code_uniqueness({}, {}, 100).unique_px));
  CHECK(!code_window({0, 0, 0}, 1000, 500).known);
}

namespace {
calib::StereoCalibration prototype_truth(std::vector<double>* code) {
  const calib::RigDefinition rig = calib::load_rig(std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml");
  code->clear();
  for (const calib::PatternStep& s : rig.projector.patterns) code->push_back(rig.projector.frequency_cycles_per_rad(s.tilt_rad));
  return calib::calibration_from_rig(rig);
}
}  // namespace

TEST_CASE("a window longer than the code is refused with a range that fits, and accepted when allowed") {
  std::vector<double> code;
  const calib::StereoCalibration c = prototype_truth(&code);
  ReconOptions opt;
  opt.range_field = "--range";
  opt.code_cycles_per_rad = code;
  // The default working range fits the prototype's code.
  const CodeCheck ok = check_code_window(c, opt, "calib.yaml");
  REQUIRE(ok.code.known);
  CHECK(!ok.exceeded);
  CHECK(ok.window.d_max - ok.window.d_min < ok.code.unique_px);
  CHECK(ok.code.cycles_per_px.size() == 5);
  CHECK(ok.code.frames == std::vector<double>(5, 3.0));
  // A nearer start widens it past the code: refused, naming the window, the limit and a start.
  opt.z_min_m = 0.35;
  std::string m;
  try {
    check_window(c, opt, "calib.yaml");
  } catch (const InputError& e) {
    CHECK(e.field() == "--range");
    m = e.what();
  }
  REQUIRE(!m.empty());
  const CodeCheck long_one = check_code_window(c, opt, "calib.yaml");
  CHECK(long_one.exceeded);
  CHECK(long_one.problem == m.substr(m.find("the working range")));
  CHECK_THAT(m, Catch::Contains("unique window of " + std::to_string(int(std::floor(long_one.code.unique_px))) + " px"));
  CHECK_THAT(m, Catch::Contains("spanning " + std::to_string(long_one.window.d_max - long_one.window.d_min) + " px"));
  CHECK_THAT(m, Catch::Contains("--allow-ambiguous"));
  const auto [n, f] = sltwin::test::suggested_range(m);
  CHECK(f == Approx(1.5));
  ReconOptions fixed = opt;
  fixed.z_min_m = n;
  const CodeCheck fits = check_code_window(c, fixed, "calib.yaml");
  CHECK(!fits.exceeded);
  fixed.z_min_m = n * 0.99;  // the nearest start, to its 3 significant digits
  CHECK(check_code_window(c, fixed, "calib.yaml").exceeded);
  // Allowed: the same window, accepted.
  opt.allow_ambiguous = true;
  const CheckedWindow w = check_window(c, opt, "calib.yaml");
  CHECK(w.d_max - w.d_min == long_one.window.d_max - long_one.window.d_min);
  // An unknown code is not checked.
  opt.allow_ambiguous = false;
  opt.code_cycles_per_rad.clear();
  CHECK_NOTHROW(check_window(c, opt, "calib.yaml"));
  // A scene names its working range; its suggestion fits.
  try {
    check_scene_window(c, 0.35, 1.5, "scene.yaml", "working_range_m", code);
    FAIL("accepted");
  } catch (const InputError& e) {
    CHECK(e.field() == "working_range_m");
    const std::string sm = e.what();
    CHECK(sm.find("--allow-ambiguous") == std::string::npos);
    const auto at = sm.find("try working_range_m: [");
    REQUIRE(at != std::string::npos);
    CHECK_NOTHROW(check_scene_window(c, std::stod(sm.substr(at + 22)), 1.5, "scene.yaml", "working_range_m", code));
  }
  CHECK_NOTHROW(check_scene_window(c, 0.35, 1.5, "scene.yaml", "working_range_m", code, true));
}

TEST_CASE("gross-error detection rejects the matches a repeating code makes ambiguous, equally on both engines") {
  // The synthetic code repeats every 400 px; the window spans 420 px, so pixels whose alias
  // lands in the right image have two equal peaks. Noise on the frames makes some alias win in
  // both directions: gross errors of 400 px that the left-right check keeps.
  const int W = 900, H = 3;
  const double d0 = 12.0;
  NormalizedStack L = synthetic(W, H, 0.0);
  NormalizedStack R = synthetic(W, H, d0);
  std::mt19937 gen(3);
  std::normal_distribution<float> N01;
  for (NormalizedStack* s : {&L, &R})
    for (std::size_t p = 0; p < std::size_t(W) * H; ++p) {
      float* v = s->data.data() + p * 16;
      float mean = 0, ss = 0;
      for (int t = 0; t < 15; ++t) mean += (v[t] += 0.02f * N01(gen)) / 15;
      for (int t = 0; t < 15; ++t) ss += (v[t] - mean) * (v[t] - mean);
      for (int t = 0; t < 15; ++t) v[t] = (v[t] - mean) / std::sqrt(ss);
    }
  const double fr[5] = {0.04, 0.0325, 0.015, 0.0125, 0.01};
  std::vector<double> per_rad;
  for (double f : fr)
    for (int k = 0; k < 3; ++k) per_rad.push_back(f * 1000);
  const CodeWindow code = code_window(per_rad, 1000, W);
  REQUIRE(code.unique_px < 400);
  REQUIRE(code.unique_px > 300);
  const int d_min = 0, d_max = 420;
  auto gross = [&](const MatchResult& m) {
    long n = 0;
    for (float d : m.disparity.data) n += std::isfinite(d) && std::abs(d - d0) > 1;
    return n;
  };
  ReconOptions opt;
  const MatchResult plain = match_reference(L, R, d_min, d_max, opt);
  CHECK(gross(plain) > 50);
  opt.ambiguity_segment_px = code.segment_px;
  const MatchResult ref = match_reference(L, R, d_min, d_max, opt);
  CHECK(gross(ref) == 0);
  CHECK(ref.ambiguous > 1000);
  // Pixels whose alias falls outside the right image keep their match.
  CHECK(ref.matched > 500);
  for (Isa isa : {Isa::Portable, Isa::Avx2, Isa::Avx512}) {
    if (!isa_supported(isa)) continue;
    INFO(isa_name(isa));
    const MatchResult fm = match_fast(L, R, d_min, d_max, opt, isa);
    CHECK(gross(fm) == 0);
    CHECK(std::abs(fm.ambiguous - ref.ambiguous) <= ref.candidates / 1000);
    CHECK(test::compare_disparities(ref.disparity, fm.disparity).same_fraction >= 0.999);
    // The detection leaves the best matches as they were.
    const MatchResult fp = match_fast(L, R, d_min, d_max, ReconOptions{}, isa);
    CHECK(test::compare_disparities(plain.disparity, fp.disparity).same_fraction >= 0.999);
  }
}

namespace {
// Stack-normalises v in place (zero mean, unit norm), as every engine's first step does.
void stack_normalize(std::vector<float>& v) {
  double m = 0, ss = 0;
  for (float x : v) m += x;
  m /= double(v.size());
  for (float& x : v) {
    x = float(x - m);
    ss += double(x) * x;
  }
  for (float& x : v) x = float(x / std::sqrt(ss));
}
double dot(const std::vector<float>& a, const std::vector<float>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += double(a[i]) * b[i];
  return s;
}
StackMeta meta_with(const std::vector<double>& f) {
  StackMeta m;
  for (std::size_t t = 0; t < f.size(); ++t) {
    FrameInfo fi;
    fi.index = int(t);
    fi.projector.frequency_cycles_per_rad = f[t];
    m.frames.push_back(fi);
  }
  return m;
}
}  // namespace

TEST_CASE("group normalisation: frames grouped by commanded frequency, each group's gain and offset removed") {
  // Five frequencies of three phase steps, as the prototype's pattern set.
  std::vector<double> f;
  for (double c : {30.0, 25.0, 20.0, 12.0, 6.0})
    for (int p = 0; p < 3; ++p) f.push_back(c);
  const FrameGroups g = frame_groups(meta_with(f), "s/stack.json");
  REQUIRE(g.count() == 5);
  CHECK(g.size == std::vector<int>{3, 3, 3, 3, 3});
  CHECK(g.of[0] == 0);
  CHECK(g.of[14] == 4);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0, 2 * M_PI), gain(0.3, 1.7), offset(-50, 50);
  for (int trial = 0; trial < 50; ++trial) {
    // A pixel's code, and the same code with its own gain and offset per group (speckle that
    // changes between the frequencies, a drifting source).
    std::vector<float> clean(15), drifted(15);
    std::vector<double> phi(5), a(5), b(5);
    for (int k = 0; k < 5; ++k) {
      phi[k] = u(rng);
      a[k] = gain(rng);
      b[k] = offset(rng);
    }
    for (int t = 0; t < 15; ++t) {
      const int k = t / 3;
      const double c = 100 + 40 * std::cos(phi[k] + 2 * M_PI * (t % 3) / 3.0);
      clean[t] = float(c);
      drifted[t] = float(a[k] * c + b[k]);
    }
    stack_normalize(clean);
    stack_normalize(drifted);
    const double stack_zncc = dot(clean, drifted);
    REQUIRE(regroup(clean.data(), g));
    REQUIRE(regroup(drifted.data(), g));
    double norm = dot(clean, clean);
    CHECK(norm == Approx(1.0).margin(1e-5));
    // Each group has norm 1/sqrt(5) and zero mean.
    for (int k = 0; k < 5; ++k) {
      double m = 0, ss = 0;
      for (int t = 3 * k; t < 3 * k + 3; ++t) {
        m += clean[t];
        ss += double(clean[t]) * clean[t];
      }
      CHECK(std::abs(m) < 1e-6);
      CHECK(ss == Approx(0.2).margin(1e-6));
    }
    CHECK(dot(clean, drifted) == Approx(1.0).margin(1e-5));
    if (trial == 0) CHECK(stack_zncc < 0.99);
  }
  // An unmodulated group would be amplified to full weight: the pixel is invalid (zeroed).
  std::vector<float> v(15);
  for (int t = 0; t < 15; ++t) v[t] = t < 3 ? 100.f : float(100 + 40 * std::cos(2 * M_PI * (t % 3) / 3.0 + t));
  stack_normalize(v);
  CHECK_FALSE(regroup(v.data(), g));
  CHECK(std::all_of(v.begin(), v.end(), [](float x) { return x == 0.f; }));
}

TEST_CASE("group normalisation refuses a stack whose groups cannot be normalised, naming stack.json") {
  auto message = [](const std::vector<double>& f) {
    try {
      (void)frame_groups(meta_with(f), "s/stack.json");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  // Two frames of one frequency: too few phase steps.
  const std::string two = message({30, 30, 30, 20, 20});
  CHECK(two.find("s/stack.json") != std::string::npos);
  CHECK(two.find("at least 3 frames") != std::string::npos);
  CHECK(two.find("has 2") != std::string::npos);
  // A frame without its commanded frequency.
  const std::string none = message({30, 30, 30, 0, 20, 20, 20});
  CHECK(none.find("frames[3].projector.frequency_cycles_per_rad") != std::string::npos);
  ReconOptions o;
  o.normalize = "phase";
  CHECK_THROWS_AS(o.check(), InputError);
  o.normalize = "group";
  CHECK_NOTHROW(o.check());
}
