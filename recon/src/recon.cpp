#include "sltwin/recon/recon.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <tuple>
#include <Eigen/Geometry>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>

#include "match_common.h"
#include "sltwin/calib/pattern_search.h"
#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
#include "sltwin/core/limits.h"
#include "sltwin/recon/zncc.h"

namespace sltwin::recon {

namespace {
using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

cv::Mat k_mat(const calib::CameraIntrinsics& c) {
  cv::Mat k;
  cv::eigen2cv(c.K(), k);
  return k;
}
cv::Mat d_mat(const calib::CameraIntrinsics& c) {
  return (cv::Mat_<double>(1, 5) << c.dist[0], c.dist[1], c.dist[2], c.dist[3], c.dist[4]);
}
}  // namespace

namespace {
void check_stack_size(const Stack& stack, const calib::StereoCalibration& calib) {
  if (!calib.left.width || calib.left.width != stack.meta.width || calib.left.height != stack.meta.height)
    throw_input(stack.dir.string(), "image_size",
                "stack images are " + std::to_string(stack.meta.width) + "x" + std::to_string(stack.meta.height) +
                    " but the calibration is for " + std::to_string(calib.left.width) + "x" +
                    std::to_string(calib.left.height));
}
}  // namespace

const char* subpixel_name(Subpixel s) {
  switch (s) {
    case Subpixel::Equiangular: return "equiangular";
    case Subpixel::Cosine: return "cosine";
    default: return "parabola";
  }
}

Subpixel parse_subpixel(const std::string& name) {
  if (name == "parabola") return Subpixel::Parabola;
  if (name == "equiangular") return Subpixel::Equiangular;
  if (name == "cosine") return Subpixel::Cosine;
  throw_input("<options>", "subpixel", "unknown method '" + name + "' (parabola, equiangular, cosine)");
}

void ReconOptions::check() const {
  // Ranges: docs/limits.md, "Parameter ranges".
  auto bad = [](const char* f, const std::string& m) { throw_input("<options>", f, m); };
  if (!(z_min_m > 0 && z_max_m > z_min_m && z_max_m <= kMaxRangeM))
    throw_input(range_file, range_field, "expected 0 < near < far <= 1e6 m");
  if (disparity_margin_px < 0 || disparity_margin_px > 1000) bad("disparity_margin_px", "must be in [0, 1000] px");
  if (!(min_modulation_dn >= 0 && min_modulation_dn <= 65535)) bad("min_modulation_dn", "must be in [0, 65535] DN");
  if (!(min_score > -1 && min_score < 1)) bad("min_score", "must be in (-1, 1)");
  if (lr_max_diff_px < 0 || lr_max_diff_px > 16384) bad("lr_max_diff_px", "must be in [0, 16384] px");
  if (median_taps < 1 || median_taps > 63 || median_taps % 2 == 0) bad("median_taps", "must be odd, 1 to 63");
  // cv::stereoRectify: alpha in [0, 1] scales between the valid pixels and all of them; a
  // negative alpha selects OpenCV's own default scaling, which -1 stands for.
  if (!(rectify.alpha == -1 || (rectify.alpha >= 0 && rectify.alpha <= 1)))
    bad("rectify_alpha", "must be -1 (OpenCV's default scaling) or in [0, 1]");
  if (!(rectify.size_scale >= 0.25 && rectify.size_scale <= 4)) bad("rectify_size_scale", "must be in [0.25, 4]");
  if (threads < 0 || threads > kMaxThreads)
    bad("threads", "must be in [0, " + std::to_string(kMaxThreads) + "] (0: all hardware threads)");
  if (engine != "fast" && engine != "reference") bad("engine", "must be 'fast' or 'reference'");
  if (engine == "fast") parse_isa(isa);
  for (double f : code_cycles_per_rad)
    if (!(f >= 0 && f <= 1e7)) bad("code_cycles_per_rad", "frequencies must be in [0, 1e7] cycles/rad");
  if (!(ambiguity_margin > 0 && ambiguity_margin <= 1)) bad("ambiguity_margin", "must be in (0, 1] (a ZNCC difference)");
  if (normalize != "stack" && normalize != "group") bad("normalize", "must be 'stack' or 'group'");
  if (ambiguity_segment_px != 0 && (ambiguity_segment_px < 32 || ambiguity_segment_px > 4096 || ambiguity_segment_px % 32))
    bad("ambiguity_segment_px", "must be 0 (off) or a multiple of 32 in [32, 4096] px");
}

std::vector<double> frame_frequencies(const StackMeta& meta) {
  std::vector<double> f;
  for (const FrameInfo& fr : meta.frames) f.push_back(fr.projector.frequency_cycles_per_rad);
  return f;
}

CodeWindow code_window(const std::vector<double>& frame_cycles_per_rad, double f_rect_px, double max_px) {
  CodeWindow w;
  // Distinct frequencies (to 1e-9 relative: one tilt gives one frequency) with their frames.
  std::vector<double> f, n;
  for (double x : frame_cycles_per_rad) {
    if (!(x > 0) || !std::isfinite(x)) continue;
    std::size_t k = 0;
    while (k < f.size() && std::abs(f[k] - x) > 1e-9 * x) ++k;
    if (k == f.size()) {
      f.push_back(x);
      n.push_back(0);
    }
    n[k] += 1;
  }
  if (f.empty() || !(f_rect_px > 0)) return w;
  std::vector<std::size_t> order(f.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return f[a] > f[b]; });
  for (std::size_t i : order) {
    w.cycles_per_px.push_back(f[i] / f_rect_px);
    w.frames.push_back(n[i]);
  }
  w.known = true;
  const calib::CodeUniqueness u = calib::code_uniqueness(w.cycles_per_px, w.frames, std::max(0.0, max_px));
  w.unique_px = u.unique_px;
  w.main_lobe_half_width_px = u.main_lobe_half_width_px;
  // The detection's segments: the best match's and its two neighbours exclude offsets below
  // one segment and include every offset from two, so a segment must cover the main lobe, and
  // two may reach 0.8 U (a slanted surface or the field's edge shortens the code's offsets a
  // little). Wider segments are fewer to keep.
  const double lobe = 32 * std::ceil((u.main_lobe_half_width_px + 1) / 32);
  const double wide = std::isfinite(u.unique_px) ? 32 * std::floor(0.4 * u.unique_px / 32) : lobe;
  w.segment_px = int(std::min(4096.0, std::max({32.0, lobe, wide})));
  return w;
}

DisparitySpan disparity_span(const calib::StereoCalibration& c, const calib::Rectification& r, double z_near,
                             double z_far) {
  DisparitySpan s;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  const double W = c.left.width - 1, H = c.left.height - 1;
  for (const Eigen::Vector2d& px : std::initializer_list<Eigen::Vector2d>{Eigen::Vector2d(0, 0), Eigen::Vector2d(W, 0), Eigen::Vector2d(0, H),
                                   Eigen::Vector2d(W, H), Eigen::Vector2d(W / 2, H / 2),
                                   Eigen::Vector2d(0, H / 2), Eigen::Vector2d(W, H / 2)}) {
    const Eigen::Vector3d ray = calib::unproject(c.left, px);
    for (double z : {z_near, z_far}) {
      const Eigen::Vector3d X = r.R1 * (ray * z);  // rectified frame
      const Eigen::Vector3d pl = r.P1 * X.homogeneous();
      const Eigen::Vector3d pr = r.P2 * X.homogeneous();
      if (!(pl.z() > 0 && pr.z() > 0)) return s;  // behind a rectified camera
      const double d = pl.x() / pl.z() - pr.x() / pr.z();
      if (!std::isfinite(d)) return s;
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
  }
  s.lo = lo;
  s.hi = hi;
  s.ok = true;
  return s;
}

namespace {
std::string fmt_num(double v, const char* f = "%.6g") {
  char b[48];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

// [floor(lo) - margin, ceil(hi) + margin], in double: nothing is converted to int before it is
// known to fit.
std::pair<double, double> margined(const DisparitySpan& s, int margin) {
  return {std::floor(s.lo) - margin, std::ceil(s.hi) + margin};
}

bool fits(const calib::StereoCalibration& c, const calib::Rectification& r, const ReconOptions& opt, double z_near,
          double z_far, double max_span_px) {
  const DisparitySpan s = disparity_span(c, r, z_near, z_far);
  if (!s.ok) return false;
  const auto [a, b] = margined(s, opt.disparity_margin_px);
  return window_problem(r.width, a, b, opt.engine).empty() && b - a <= max_span_px;
}

[[noreturn]] void fail_calibration(const std::string& file, const char* field, const std::string& m) {
  throw_input(file, field, m + " (docs/limits.md, \"Parameter ranges\")");
}

// Rounded up to 3 significant digits (a nearer start than the solution would not fit).
double round_up3(double z) {
  const double e = std::pow(10.0, std::floor(std::log10(z)) - 2);
  return std::ceil(z / e - 1e-9) * e;
}
}  // namespace

std::string window_problem(int width, double d_min, double d_max, const std::string& engine) {
  const double lim = width - 1;
  std::string p;
  if (!(d_min >= -lim && d_max <= lim))
    p = "the " + engine + " engine takes disparities within +-" + fmt_num(lim) + " px (the rectified width " +
        std::to_string(width) + " px minus 1: a larger disparity matches nothing)";
  if (engine == "fast") {
    // zncc_fast.cpp's row layout at the widest lane count (16), so that a window accepted on
    // one CPU is accepted on every CPU.
    constexpr double LN = 16;
    const double r_off = std::floor((std::max(0.0, d_max) + 2 * LN) / LN) * LN;
    const double w_pad = std::ceil(width / LN) * LN;
    const double r_len = r_off + w_pad + std::max(0.0, -d_min) + 3 * LN;
    if (!(r_len <= kFastMaxRowPx))
      p += std::string(p.empty() ? "the fast engine" : "; its") + " row buffers hold at most " +
           std::to_string(kFastMaxRowPx) + " px of padded row plus window (here " + fmt_num(r_len) + " px)";
  }
  return p;
}

std::optional<std::pair<double, double>> fitting_range(const calib::StereoCalibration& c,
                                                       const calib::Rectification& r, const ReconOptions& opt,
                                                       double max_span_px) {
  const double far = opt.z_max_m;
  if (!fits(c, r, opt, far, far, max_span_px)) return std::nullopt;
  if (fits(c, r, opt, opt.z_min_m, far, max_span_px)) return std::pair{opt.z_min_m, far};
  // The window only narrows as the near end recedes (each ray's disparity is a + b / z):
  // bisect for the nearest start that fits, in log distance.
  double bad = opt.z_min_m, good = far;
  for (int i = 0; i < 200 && good - bad > 1e-12 * good; ++i) {
    const double mid = std::sqrt(bad * good);
    (fits(c, r, opt, mid, far, max_span_px) ? good : bad) = mid;
  }
  const double near = round_up3(good);
  if (!(near < far) || !fits(c, r, opt, near, far, max_span_px)) return std::nullopt;
  return std::pair{near, far};
}

namespace {
// check_window without the code's window: the rectification and a window the engine takes.
CheckedWindow engine_window(const calib::StereoCalibration& c, const ReconOptions& opt, const std::string& calib_file) {
  opt.check();
  const auto cal_fail = [&calib_file](const char* field, const std::string& m) { fail_calibration(calib_file, field, m); };
  const int out_w = int(std::lround(c.left.width * opt.rectify.size_scale));
  const int out_h = int(std::lround(c.left.height * opt.rectify.size_scale));
  if (const std::string p = limits::image_size_problem(out_w, out_h); !p.empty())
    throw_input("<options>", "rectify_size_scale", "the rectified image would be " + std::to_string(out_w) + "x" +
                                                       std::to_string(out_h) + " px: " + p);
  for (const auto& [cam, K, D] : {std::tuple{&c.left, "K1", "D1"}, std::tuple{&c.right, "K2", "D2"}}) {
    bool in_d = false;
    if (const std::string p = calib::lens_model_problem(*cam, &in_d); !p.empty()) cal_fail(in_d ? D : K, p);
  }
  const double B = c.T.norm();
  if (!(B >= calib::kMinBaselineM && B <= calib::kMaxBaselineM))
    cal_fail("T", "the baseline |T| = " + fmt_num(B) + " m is outside [0.001, 10] m");
  // stereoRectify rotates each camera by half of R first, then the baseline onto x. A baseline
  // far from x (toward z, the cameras looking along it) leaves the epipoles in the image: the
  // search along rectified rows degenerates.
  {
    const Eigen::AngleAxisd aa(c.R);
    const Eigen::Vector3d t = Eigen::AngleAxisd(-0.5 * aa.angle(), aa.axis()) * c.T;
    const double deg = std::acos(std::min(1.0, std::abs(t.x()) / t.norm())) * 180 / M_PI;
    if (!(deg <= 45))
      cal_fail("T", "the baseline T = [" + fmt_num(c.T.x()) + ", " + fmt_num(c.T.y()) + ", " + fmt_num(c.T.z()) +
                        "] m points " + fmt_num(deg, "%.1f") +
                        " deg away from the cameras' x axis: a horizontal stereo rig needs it within 45 deg "
                        "(along z the rectification degenerates)");
  }
  CheckedWindow w;
  try {
    w.rect = calib::rectify(c, opt.rectify);
  } catch (const cv::Exception& e) {
    cal_fail("R", std::string("cv::stereoRectify refuses this calibration: ") + e.what());
  }
  const calib::Rectification& r = w.rect;
  const bool finite = r.R1.allFinite() && r.R2.allFinite() && r.P1.allFinite() && r.P2.allFinite() && r.Q.allFinite();
  if (!finite || !(r.P1(0, 0) > 0) || !(r.Q(3, 2) != 0))
    cal_fail("R", "the rectification of this calibration is degenerate (non-finite or zero focal length or baseline)");
  // Every raw corner of both images must land in front of its rectified camera.
  for (int cam = 0; cam < 2; ++cam) {
    const calib::CameraIntrinsics& k = cam == 0 ? c.left : c.right;
    const Eigen::Matrix3d& Rr = cam == 0 ? r.R1 : r.R2;
    for (double u : {0.0, k.width - 1.0})
      for (double v : {0.0, k.height - 1.0}) {
        const Eigen::Vector3d q = Rr * calib::unproject(k, Eigen::Vector2d(u, v));
        if (!(q.allFinite() && q.z() > 0.05 * q.norm()))
          cal_fail("R", std::string("the ") + (cam == 0 ? "left" : "right") +
                            " image corner (" + fmt_num(u) + ", " + fmt_num(v) +
                            ") turns within 3 deg of the rectified image plane or behind it: the cameras' relative "
                            "rotation is too large for a rectified search");
      }
  }
  const std::string range = fmt_num(opt.z_min_m) + " to " + fmt_num(opt.z_max_m) + " m";
  const DisparitySpan span = disparity_span(c, r, opt.z_min_m, opt.z_max_m);
  if (!span.ok) cal_fail("R", "the working range " + range + " leaves the rectified cameras' field (a ray behind them)");
  const auto [a, b] = margined(span, opt.disparity_margin_px);
  const std::string problem = window_problem(r.width, a, b, opt.engine);
  if (problem.empty()) {
    w.d_min = int(a);
    w.d_max = int(b);
    return w;
  }
  const std::string needs = "the working range " + range + " needs disparities " + fmt_num(a) + " to " + fmt_num(b) +
                            " px (" + fmt_num(b - a + 1) + " values, margin included) with this calibration (baseline " +
                            fmt_num(B) + " m, f " + fmt_num(r.fx(), "%.1f") + " px); " + problem;
  auto suggest = [&](double n, double f) {
    return opt.range_field.rfind("--", 0) == 0 ? opt.range_field + " " + fmt_num(n) + " " + fmt_num(f)
                                                : opt.range_field + ": [" + fmt_num(n) + ", " + fmt_num(f) + "]";
  };
  if (const auto fit = fitting_range(c, r, opt))
    throw_input(opt.range_file, opt.range_field,
                needs + ". The nearest start that fits is " + fmt_num(fit->first) + " m: try " +
                    suggest(fit->first, fit->second));
  // The far end alone does not fit: a range farther out may.
  for (double far : {10 * opt.z_max_m, 100 * opt.z_max_m, 1e3 * opt.z_max_m, kMaxRangeM}) {
    if (far > kMaxRangeM) continue;
    ReconOptions o = opt;
    o.z_max_m = far;
    if (const auto fit = fitting_range(c, r, o))
      throw_input(opt.range_file, opt.range_field,
                  needs + ". No start fits with the far end " + fmt_num(opt.z_max_m) +
                      " m; a range beyond it does: try " + suggest(fit->first, fit->second));
  }
  if (opt.engine == "fast" && !window_problem(r.width, 0, 0, "fast").empty())
    throw_input("<options>", "engine",
                "the rectified rows are " + std::to_string(r.width) + " px: " + window_problem(r.width, 0, 0, "fast") +
                    "; use --engine reference");
  fail_calibration(calib_file, "T",
                   needs + ". No working range up to 1e6 m fits: the baseline or the cameras' offsets are not those "
                           "of a stereo camera this size");
}

std::string freq_list(const std::vector<double>& f) {
  std::string t;
  for (std::size_t i = 0; i < f.size() && i < 8; ++i) {
    if (i) t += ' ';
    t += fmt_num(f[i], "%.4g");
  }
  if (f.size() > 8) t += " ... (" + std::to_string(f.size()) + " in all)";
  return t;
}

// Why the window [a, b] is too long for the code, with the range that fits (the far end kept)
// and the other ways out.
std::string code_problem(const calib::StereoCalibration& c, const calib::Rectification& r, const ReconOptions& opt,
                         double a, double b, const CodeWindow& code) {
  const bool cli = opt.range_field.rfind("--", 0) == 0;
  std::string m = "the working range " + fmt_num(opt.z_min_m) + " to " + fmt_num(opt.z_max_m) + " m needs disparities " +
                  fmt_num(a) + " to " + fmt_num(b) + " px with this calibration (baseline " + fmt_num(c.T.norm()) +
                  " m, f " + fmt_num(r.fx(), "%.1f") + " px): a window spanning " + fmt_num(b - a) +
                  " px, longer than the pattern code's unique window of " + fmt_num(std::floor(code.unique_px)) +
                  " px (beyond it the code's ZNCC side lobes reach " + fmt_num(calib::kUniqueSideLobe) +
                  ", and far pixels lock onto them: gross errors; frequencies " + freq_list(code.cycles_per_px) +
                  " cycles/px; docs/limits.md, \"The pattern code's unique window\")";
  std::vector<std::string> ways;
  if (const auto fit = fitting_range(c, r, opt, code.unique_px))
    ways.push_back("the nearest start that fits is " + fmt_num(fit->first) + " m: try " +
                   (cli ? opt.range_field + " " + fmt_num(fit->first) + " " + fmt_num(fit->second)
                        : opt.range_field + ": [" + fmt_num(fit->first) + ", " + fmt_num(fit->second) + "]"));
  ways.push_back("project a code unique over " + fmt_num(b - a) +
                 " px (sltwin study patterns finds one for a scene's rig and working range; name its patterns.json as "
                 "projector.patterns)");
  if (cli) ways.push_back("or give --allow-ambiguous to reconstruct anyway with gross-error detection");
  ways[0][0] = char(std::toupper(static_cast<unsigned char>(ways[0][0])));
  m += ". ";
  for (std::size_t i = 0; i < ways.size(); ++i) {
    if (i) m += "; ";
    m += ways[i];
  }
  return m;
}
}  // namespace

CodeCheck check_code_window(const calib::StereoCalibration& c, const ReconOptions& opt, const std::string& calib_file) {
  CodeCheck k;
  k.window = engine_window(c, opt, calib_file);
  k.code = code_window(opt.code_cycles_per_rad, k.window.rect.fx(), k.window.rect.width);
  k.exceeded = k.code.known && k.window.d_max - k.window.d_min > k.code.unique_px;
  if (k.exceeded) k.problem = code_problem(c, k.window.rect, opt, k.window.d_min, k.window.d_max, k.code);
  return k;
}

CheckedWindow check_window(const calib::StereoCalibration& c, const ReconOptions& opt, const std::string& calib_file) {
  CodeCheck k = check_code_window(c, opt, calib_file);
  if (k.exceeded && !opt.allow_ambiguous) throw_input(opt.range_file, opt.range_field, k.problem);
  return std::move(k.window);
}

CodeCheck check_scene_window(const calib::StereoCalibration& truth, double z_min_m, double z_max_m,
                        const std::string& scene_file, const std::string& range_field,
                        const std::vector<double>& code_cycles_per_rad, bool allow_ambiguous) {
  ReconOptions opt;
  opt.z_min_m = z_min_m;
  opt.z_max_m = z_max_m;
  opt.range_file = scene_file;
  opt.range_field = range_field;
  opt.code_cycles_per_rad = code_cycles_per_rad;
  opt.allow_ambiguous = allow_ambiguous;
  try {
    CodeCheck k = check_code_window(truth, opt, scene_file);
    if (k.exceeded && !allow_ambiguous) throw_input(scene_file, range_field, k.problem);
    return k;
  } catch (const InputError& e) {
    if (e.field() == range_field) throw;
    // The message without its "file: field 'X': " prefix.
    std::string m = e.what();
    if (const auto at = m.find("field '" + e.field() + "': "); at != std::string::npos) m = m.substr(at + e.field().size() + 10);
    throw_input(scene_file, "rig.camera",
                "the rig's calibration gives a stereo pair that sltwin reconstruct cannot take (its " + e.field() +
                    "): " + m);
  }
}

std::pair<int, int> disparity_window(const calib::StereoCalibration& c, const calib::Rectification& r,
                                     const ReconOptions& opt) {
  const DisparitySpan span = disparity_span(c, r, opt.z_min_m, opt.z_max_m);
  if (!span.ok) throw_input(opt.calib_file, "R", "the working range leaves the rectified cameras' field");
  const auto [a, b] = margined(span, opt.disparity_margin_px);
  const std::string problem = window_problem(r.width, a, b, "reference");
  if (!problem.empty())
    throw_input(opt.range_file, opt.range_field, "the disparity window " + fmt_num(a) + " to " + fmt_num(b) + " px: " + problem);
  return {int(a), int(b)};
}

RemapLut make_remap_lut(const calib::CameraIntrinsics& K, const Eigen::Matrix3d& R,
                        const Eigen::Matrix<double, 3, 4>& P, int out_w, int out_h) {
  cv::Mat Rm, Pm, mx, my;
  cv::eigen2cv(R, Rm);
  cv::eigen2cv(P, Pm);
  cv::initUndistortRectifyMap(k_mat(K), d_mat(K), Rm, Pm, cv::Size(out_w, out_h), CV_32FC1, mx, my);
  RemapLut lut;
  lut.width = out_w;
  lut.height = out_h;
  lut.src_width = K.width;
  lut.src_height = K.height;
  lut.index.assign(std::size_t(out_w) * out_h, -1);
  const std::size_t n = std::size_t(out_w) * out_h;
  lut.weight.assign(n * 4, 0.f);
  for (int y = 0; y < out_h; ++y)
    for (int x = 0; x < out_w; ++x) {
      const double sx = mx.at<float>(y, x), sy = my.at<float>(y, x);
      const int x0 = int(std::floor(sx)), y0 = int(std::floor(sy));
      if (x0 < 0 || y0 < 0 || x0 + 1 >= K.width || y0 + 1 >= K.height) continue;
      const float fx = float(sx - x0), fy = float(sy - y0);
      const std::size_t i = std::size_t(y) * out_w + x;
      lut.index[i] = y0 * K.width + x0;
      float* w = &lut.weight[i];
      w[0] = (1 - fx) * (1 - fy);
      w[n] = fx * (1 - fy);
      w[2 * n] = (1 - fx) * fy;
      w[3 * n] = fx * fy;
    }
  // Vector groups: 16 pixels whose taps fit a window of 32 raw pixels over rows y and y + 1
  // (the permutes pick from [row y | row y+1] for the top taps and [row y+1 | row y+2] for the
  // bottom ones), and whose three-row window stays inside the raw frame.
  const int gpr = lut.groups_per_row();
  lut.group_base.assign(std::size_t(gpr) * out_h, -1);
  lut.group_perm.assign(std::size_t(gpr) * out_h * 32, 0);
  const long raw_len = long(K.width) * K.height;
  for (int y = 0; y < out_h; ++y)
    for (int g = 0; g < gpr; ++g) {
      int xmin = 1 << 30, ymin = 1 << 30, xmax = -1, ymax = -1;
      for (int j = 0; j < 16 && 16 * g + j < out_w; ++j) {
        const int s = lut.index[std::size_t(y) * out_w + 16 * g + j];
        if (s < 0) continue;
        xmin = std::min(xmin, s % K.width), xmax = std::max(xmax, s % K.width);
        ymin = std::min(ymin, s / K.width), ymax = std::max(ymax, s / K.width);
      }
      if (xmax < 0) continue;  // no valid pixel: the scalar path writes the zeros
      const long base = long(ymin) * K.width + xmin;
      if (ymax - ymin > 1 || xmax + 1 - xmin > 31 || base + 2L * K.width + 32 > raw_len) continue;
      const std::size_t gi = std::size_t(y) * gpr + g;
      lut.group_base[gi] = int(base);
      unsigned short* perm = &lut.group_perm[gi * 32];
      for (int j = 0; j < 16 && 16 * g + j < out_w; ++j) {
        const int s = lut.index[std::size_t(y) * out_w + 16 * g + j];
        if (s < 0) continue;
        const int lane = (s / K.width - ymin) * 32 + (s % K.width - xmin);
        perm[j] = (unsigned short)lane;
        perm[16 + j] = (unsigned short)(lane + 1);
      }
    }
  return lut;
}

NormalizedStack rectify_normalize(const std::vector<ImageU16>& frames, int max_dn,
                                  const calib::CameraIntrinsics& K, const Eigen::Matrix3d& R,
                                  const Eigen::Matrix<double, 3, 4>& P, int out_w, int out_h,
                                  double min_modulation_dn) {
  return rectify_normalize(frames, max_dn, make_remap_lut(K, R, P, out_w, out_h), min_modulation_dn);
}

NormalizedStack rectify_normalize(const std::vector<ImageU16>& frames, int max_dn, const RemapLut& lut,
                                  double min_modulation_dn, bool simd, const std::string& isa, const FrameGroups* groups) {
  NormalizedStack ns;
  rectify_normalize_into(frames, max_dn, lut, min_modulation_dn, simd, isa, ns, groups);
  return ns;
}

FrameGroups frame_groups(const StackMeta& meta, const std::string& file) {
  FrameGroups g;
  for (std::size_t t = 0; t < meta.frames.size(); ++t) {
    const double f = meta.frames[t].projector.frequency_cycles_per_rad;
    if (!(f > 0) || !std::isfinite(f))
      throw_input(file, "frames[" + std::to_string(t) + "].projector.frequency_cycles_per_rad",
                  "--normalize group needs every frame's commanded fringe frequency, and this frame records none");
    std::size_t k = 0;
    while (k < g.cycles_per_rad.size() && std::abs(g.cycles_per_rad[k] - f) > 1e-9 * f) ++k;
    if (k == g.cycles_per_rad.size()) {
      g.cycles_per_rad.push_back(f);
      g.size.push_back(0);
    }
    g.of.push_back(int(k));
    ++g.size[k];
  }
  for (int k = 0; k < g.count(); ++k)
    if (g.size[std::size_t(k)] < 3)
      throw_input(file, "frames",
                  "--normalize group needs at least 3 frames per commanded fringe frequency (phase steps), and " +
                      fmt_num(g.cycles_per_rad[std::size_t(k)], "%.6g") + " cycles/rad has " +
                      std::to_string(g.size[std::size_t(k)]) + "; use --normalize stack");
  return g;
}

bool regroup(float* v, const FrameGroups& g) {
  const int G = g.count(), N = int(g.of.size());
  float mean[32] = {}, ss[32] = {};
  for (int t = 0; t < N; ++t) mean[g.of[t]] += v[t];
  for (int k = 0; k < G; ++k) mean[k] /= float(g.size[k]);
  for (int t = 0; t < N; ++t) {
    v[t] -= mean[g.of[t]];
    ss[g.of[t]] += v[t] * v[t];
  }
  // The vector had unit norm: a group's share of it is ss[k] (its frames' share, size / N).
  float scale[32];
  bool ok = true;
  for (int k = 0; k < G; ++k) {
    ok = ok && ss[k] >= float(kMinGroupShare) * float(g.size[k]) / float(N) && ss[k] > 0;
    scale[k] = ok ? 1.0f / std::sqrt(ss[k] * float(G)) : 0.f;
  }
  for (int t = 0; t < N; ++t) v[t] = ok ? v[t] * scale[g.of[t]] : 0.f;
  return ok;
}

void rectify_normalize_into(const std::vector<ImageU16>& frames, int max_dn, const RemapLut& lut,
                            double min_modulation_dn, bool simd, const std::string& isa_name, NormalizedStack& ns,
                            const FrameGroups* groups) {
  if (groups && (groups->of.size() != frames.size() || groups->count() > 32))
    throw std::logic_error("rectify_normalize: frame groups do not match the frames");
  const int N = int(frames.size());
  const int sw = lut.src_width, sh = lut.src_height;
  ns.width = lut.width;
  ns.height = lut.height;
  ns.frames = N;
  ns.stride = N <= 8 ? 8 : ((N + 15) / 16) * 16;
  const bool vec = simd && ns.stride == 16;
  const std::size_t n_px = std::size_t(ns.width) * ns.height;
  // One block of padding pixels past the end: the fast kernel reads whole lane blocks. The
  // vector path writes every pixel (zeros where invalid); the plain loop needs zeros first.
  if (vec) {
    ns.data.resize((n_px + 16) * ns.stride);
    std::fill(ns.data.begin() + n_px * ns.stride, ns.data.end(), 0.f);
    ns.valid.resize(n_px);
  } else {
    ns.data.assign((n_px + 16) * ns.stride, 0.f);
    ns.valid.assign(n_px, 0);
  }
  const float min_ss = float(min_modulation_dn * min_modulation_dn * N);
  if (vec) {
    const Isa isa = parse_isa(isa_name);
    tbb::parallel_for(0, ns.height, [&](int y) {
      const std::size_t i = std::size_t(y) * ns.width;
      detail::remap_normalize_row(isa, frames, lut, y, max_dn, min_ss, ns.data.data() + i * ns.stride,
                                  ns.valid.data() + i, groups);
    });
    return;
  }
  // The plain loop: the raw frames reshuffled to time-major floats, with a saturation flag per
  // raw pixel (saturation in any frame invalidates the pixel).
  const int ts = ns.stride;
  AlignedVector<float> raw;
  std::vector<unsigned char> sat(std::size_t(sw) * sh, 0);
  raw.assign(std::size_t(sw) * sh * ts, 0.f);
  tbb::parallel_for(0, sh, [&](int y) {
    for (int t = 0; t < N; ++t) {
      const unsigned short* src = frames[t].row(y);
      for (int x = 0; x < sw; ++x) {
        const std::size_t i = std::size_t(y) * sw + x;
        raw[i * ts + t] = float(src[x]);
        if (src[x] >= max_dn) sat[i] = 1;
      }
    }
  });
  tbb::parallel_for(0, ns.height, [&](int y) {
    std::vector<float> v(ts);
    for (int x = 0; x < ns.width; ++x) {
      const std::size_t i = std::size_t(y) * ns.width + x;
      const int s = lut.index[i];
      if (s < 0 || sat[s] || sat[s + 1] || sat[s + sw] || sat[s + sw + 1]) continue;
      const float w[4] = {lut.w(0)[i], lut.w(1)[i], lut.w(2)[i], lut.w(3)[i]};
      const float* p00 = &raw[std::size_t(s) * ts];
      const float* p01 = p00 + ts;
      const float* p10 = p00 + std::size_t(sw) * ts;
      const float* p11 = p10 + ts;
      float mean = 0;
      for (int t = 0; t < ts; ++t) {
        v[t] = w[0] * p00[t] + w[1] * p01[t] + w[2] * p10[t] + w[3] * p11[t];
        mean += v[t];
      }
      mean /= float(N);
      float ss = 0;
      for (int t = 0; t < N; ++t) {
        v[t] -= mean;
        ss += v[t] * v[t];
      }
      // Modulation: temporal standard deviation sqrt(ss / N) below the threshold is invalid.
      if (!(ss >= min_ss) || ss <= 0) continue;
      const float inv = 1.0f / std::sqrt(ss);
      float* out = ns.data.data() + i * ts;
      for (int t = 0; t < N; ++t) out[t] = v[t] * inv;
      ns.valid[i] = groups ? regroup(out, *groups) : 1;
    }
  });
}

ReconPlan make_plan(const calib::StereoCalibration& calib, const ReconOptions& opt) {
  // The window is checked against the engine before anything is allocated for it.
  CheckedWindow w = check_window(calib, opt, opt.calib_file);
  ReconPlan p;
  p.calib = calib;
  p.rect = std::move(w.rect);
  p.d_min = w.d_min;
  p.d_max = w.d_max;
  const int W = p.rect.width, H = p.rect.height;
  tbb::parallel_invoke([&] { p.lut_left = make_remap_lut(calib.left, p.rect.R1, p.rect.P1, W, H); },
                       [&] { p.lut_right = make_remap_lut(calib.right, p.rect.R2, p.rect.P2, W, H); });
  const int rw = calib.left.width, rh = calib.left.height;
  const std::size_t n = std::size_t(rw) * rh;
  p.raw_x0.assign(n, ReconPlan::kOutside);
  p.raw_y0.assign(n, 0);
  p.raw_fx.assign(n, 0.f);
  p.raw_fy.assign(n, 0.f);
  p.raw_znum.assign(n, 0.f);
  const Eigen::Matrix3d H1 = p.rect.P1.leftCols<3>() * p.rect.R1;
  const Eigen::Matrix4d& Q = p.rect.Q;
  const Eigen::Matrix3d R1t = p.rect.R1.transpose();
  tbb::parallel_for(0, rh, [&](int v) {
    for (int u = 0; u < rw; ++u) {
      const Eigen::Vector3d q = H1 * calib::unproject(calib.left, Eigen::Vector2d(u, v));
      const double xr = q.x() / q.z(), yr = q.y() / q.z();
      const int x0 = int(std::floor(xr)), y0 = int(std::floor(yr));
      const std::size_t i = std::size_t(v) * rw + u;
      // Keep pixels whose 2x2 support touches the rectified image (partial support is fine:
      // the interpolation renormalises over valid neighbours).
      if (x0 < -1 || y0 < -1 || x0 >= W || y0 >= H) continue;
      p.raw_x0[i] = x0;
      p.raw_y0[i] = y0;
      p.raw_fx[i] = float(xr - x0);
      p.raw_fy[i] = float(yr - y0);
      p.raw_znum[i] = float(R1t(2, 0) * (xr + Q(0, 3)) + R1t(2, 1) * (yr + Q(1, 3)) + R1t(2, 2) * Q(2, 3));
    }
  });
  return p;
}

namespace {
inline float dot(const float* a, const float* b, int n) {
  float s = 0;
  for (int i = 0; i < n; ++i) s += a[i] * b[i];
  return s;
}

// Best integer disparity of one pixel of `A` against row y of `B`, searching x_b = x + sign*d.
struct Best {
  int d = 0;
  float s = -2.f;
  float sm = kNaN, sp = kNaN;  // scores at d-1 and d+1 (NaN if unavailable)
};

Best search(const NormalizedStack& A, const NormalizedStack& B, int x, int y, int d_min, int d_max,
            int sign) {
  Best b;
  const float* a = A.at(x, y);
  for (int d = d_min; d <= d_max; ++d) {
    const int xb = x + sign * d;
    if (xb < 0 || xb >= B.width || !B.ok(xb, y)) continue;
    const float s = dot(a, B.at(xb, y), A.stride);
    if (s > b.s) {
      b.s = s;
      b.d = d;
    }
  }
  if (b.s <= -2.f) return b;
  for (int k : {-1, 1}) {
    const int d = b.d + k;
    const int xb = x + sign * d;
    if (d < d_min || d > d_max || xb < 0 || xb >= B.width || !B.ok(xb, y)) continue;
    (k < 0 ? b.sm : b.sp) = dot(a, B.at(xb, y), A.stride);
  }
  return b;
}
}  // namespace

namespace {
int floor_div(int a, int d) { return a >= 0 ? a / d : -((-a + d - 1) / d); }

// The second peak of left pixel x (best match b): the best score over the right pixels two or
// more segments of `seg` px from the best match's (the fast kernel's definition, kernel_args.h).
float second_peak(const NormalizedStack& L, const NormalizedStack& R, int x, int y, int d_min, int d_max, int seg,
                  const Best& b) {
  const int kb = floor_div(x - b.d, seg);
  float s2 = -2.f;
  const float* a = L.at(x, y);
  for (int d = d_min; d <= d_max; ++d) {
    const int xr = x - d;
    if (xr < 0 || xr >= R.width || !R.ok(xr, y)) continue;
    const int k = floor_div(xr, seg);
    if (k >= kb - 1 && k <= kb + 1) continue;
    s2 = std::max(s2, dot(a, R.at(xr, y), L.stride));
  }
  return s2;
}
}  // namespace

MatchResult match_reference(const NormalizedStack& L, const NormalizedStack& R, int d_min, int d_max,
                            const ReconOptions& opt) {
  const int W = L.width, H = L.height;
  MatchResult m;
  m.disparity = ImageF(W, H, kNaN);
  m.score = ImageF(W, H, kNaN);
  std::vector<detail::RowCounts> rc(H);
  const int seg = opt.ambiguity_segment_px;
  tbb::parallel_for(0, H, [&](int y) {
    // Right-to-left integer matches for the whole row first.
    std::vector<int> dr(W, std::numeric_limits<int>::min());
    for (int xr = 0; xr < W; ++xr)
      if (R.ok(xr, y)) {
        const Best b = search(R, L, xr, y, d_min, d_max, +1);
        if (b.s > -2.f) dr[xr] = b.d;
      }
    for (int x = 0; x < W; ++x) {
      if (!L.ok(x, y)) continue;
      ++rc[y].candidates;
      const Best b = search(L, R, x, y, d_min, d_max, -1);
      if (b.s <= -2.f) continue;
      if (b.s < opt.min_score) {
        ++rc[y].low_score;
        continue;
      }
      if (seg > 0 && second_peak(L, R, x, y, d_min, d_max, seg, b) > b.s - float(opt.ambiguity_margin)) {
        ++rc[y].ambiguous;
        continue;
      }
      const int xr = x - b.d;
      if (dr[xr] == std::numeric_limits<int>::min() || std::abs(dr[xr] - b.d) > opt.lr_max_diff_px) {
        ++rc[y].lr_rejected;
        continue;
      }
      // A peak on the window edge, or next to an unusable neighbour, cannot be refined.
      if (!std::isfinite(b.sm) || !std::isfinite(b.sp)) {
        ++rc[y].edge;
        continue;
      }
      // Parabola through the three scores around the integer peak.
      m.disparity(x, y) = float(b.d + detail::subpixel_offset(opt.subpixel, b.sm, b.s, b.sp));
      m.score(x, y) = b.s;
      ++rc[y].matched;
    }
  });
  detail::add_counts(rc, m);
  return m;
}

namespace {
inline float median3(float x, float y, float z) { return std::max(std::min(x, y), std::min(std::max(x, y), z)); }
// Median of five: the median of e and the middle two of the pair extremes.
inline float median5(float a, float b, float c, float d, float e) {
  return median3(e, std::max(std::min(a, b), std::min(c, d)), std::min(std::max(a, b), std::max(c, d)));
}
}  // namespace

void median_1d_row(const float* r, float* out, int width, int taps) {
  if (taps <= 1) {
    std::copy(r, r + width, out);
    return;
  }
  const int h = taps / 2;
  float win[64];
  for (int x = 0; x < width; ++x) {
    out[x] = kNaN;
    if (!std::isfinite(r[x])) continue;
    // Five taps, all valid: a branch-free network (the common case).
    if (taps == 5 && x >= 2 && x + 2 < width && std::isfinite(r[x - 2]) && std::isfinite(r[x - 1]) &&
        std::isfinite(r[x + 1]) && std::isfinite(r[x + 2])) {
      out[x] = median5(r[x - 2], r[x - 1], r[x + 1], r[x + 2], r[x]);
      continue;
    }
    int n = 0;
    for (int k = -h; k <= h; ++k) {
      const int xx = x + k;
      if (xx >= 0 && xx < width && std::isfinite(r[xx])) win[n++] = r[xx];
    }
    const int mid = n / 2;
    std::nth_element(win, win + mid, win + n);
    float v = win[mid];
    if (n % 2 == 0) {
      const float lo = *std::max_element(win, win + mid);
      v = 0.5f * (v + lo);
    }
    out[x] = v;
  }
}

ImageF median_1d(const ImageF& d, int taps) {
  if (taps > 63) throw std::invalid_argument("median_1d: at most 63 taps");
  if (taps <= 1) return d;
  ImageF out(d.width, d.height, kNaN);
  tbb::parallel_for(0, d.height, [&](int y) { median_1d_row(d.row(y), out.row(y), d.width, taps); });
  return out;
}

ReconResult reconstruct(const Stack& stack, const calib::StereoCalibration& calib, const ReconOptions& opt) {
  opt.check();  // threads among them, before an arena is made
  check_stack_size(stack, calib);
  tbb::task_arena arena(opt.threads > 0 ? opt.threads : tbb::task_arena::automatic);
  ReconPlan plan;
  arena.execute([&] { plan = make_plan(calib, opt); });
  return reconstruct(stack, plan, opt);
}

ReconResult reconstruct(const Stack& stack, const ReconPlan& plan, const ReconOptions& opt, ReconWorkspace* ws) {
  opt.check();
  const auto t0 = Clock::now();
  const calib::StereoCalibration& calib = plan.calib;
  check_stack_size(stack, calib);
  // The code the Stack was captured with (else the options'), against the plan's window.
  std::vector<double> frame_f = frame_frequencies(stack.meta);
  if (std::none_of(frame_f.begin(), frame_f.end(), [](double f) { return f > 0; })) frame_f = opt.code_cycles_per_rad;
  const CodeWindow code = code_window(frame_f, plan.rect.fx(), plan.rect.width);
  const bool exceeded = code.known && plan.d_max - plan.d_min > code.unique_px;
  if (exceeded && !opt.allow_ambiguous)
    throw_input(opt.range_file, opt.range_field, code_problem(calib, plan.rect, opt, plan.d_min, plan.d_max, code));
  ReconOptions eopt = opt;  // what the engines see
  if (eopt.ambiguity_segment_px == 0 && opt.allow_ambiguous && (exceeded || !code.known))
    eopt.ambiguity_segment_px = code.segment_px;
  std::optional<FrameGroups> group_norm;
  if (opt.normalize == "group") group_norm = frame_groups(stack.meta, opt.stack_file);
  const FrameGroups* groups = group_norm ? &*group_norm : nullptr;
  tbb::task_arena arena(opt.threads > 0 ? opt.threads : tbb::task_arena::automatic);
  ReconResult res;
  arena.execute([&] {
    auto t = Clock::now();
    res.rect = plan.rect;
    const int dmin = plan.d_min, dmax = plan.d_max;
    res.d_min = dmin;
    res.d_max = dmax;
    const int W = res.rect.width, H = res.rect.height;
    const int max_dn = (1 << stack.meta.bit_depth) - 1;
    // Buffers persist in the workspace from one stack to the next: fresh pages cost a fault each.
    ReconWorkspace local;
    ReconWorkspace& work = ws ? *ws : local;
    const int N = stack.frame_count();
    const float min_ss = float(opt.min_modulation_dn * opt.min_modulation_dn * N);
    // Per finished disparity row: the 1D median, then the points. With Q = [1 0 0 -cx;
    // 0 1 0 -cy; 0 0 0 f; 0 0 a b], a rectified pixel (x, y, d) is the point (x - cx, y - cy, f)
    // / (a d + b); R1^T takes it to the left-camera frame. Per row that is p = (A x + B_y) /
    // (a d + b) with A the first column of R1^T: three multiply-adds, one reciprocal and three
    // multiplies per pixel, in float (relative error ~1e-7, 0.1 um at 1 m).
    const Eigen::Matrix4d& Q = res.rect.Q;
    const Eigen::Matrix3d R1t = res.rect.R1.transpose();
    const float qa = float(Q(3, 2)), qb = float(Q(3, 3));
    const Eigen::Vector3f A = R1t.col(0).cast<float>();
    res.disparity = ImageF(W, H, kNaN);
    res.X = ImageF(W, H, kNaN);
    res.Y = ImageF(W, H, kNaN);
    res.Z = ImageF(W, H, kNaN);
    std::vector<long> row_points(H, 0);
    std::vector<double> median_ns(H, 0), points_ns(H, 0);
    auto finish_row = [&](int y, const float* raw_row) {
      const auto f0 = Clock::now();
      median_1d_row(raw_row, res.disparity.row(y), W, opt.median_taps);
      const auto f1 = Clock::now();
      const Eigen::Vector3f B = (R1t * Eigen::Vector3d(Q(0, 3), y + Q(1, 3), Q(2, 3))).cast<float>();  // x = 0
      const float* drow = res.disparity.row(y);
      float *xo = res.X.row(y), *yo = res.Y.row(y), *zo = res.Z.row(y);
      long n = 0;
      for (int x = 0; x < W; ++x) {
        const float d = drow[x];
        const float w = qa * d + qb;
        if (!(w != 0.f)) continue;  // NaN disparity or the plane at infinity
        const float inv = 1.0f / w;
        const float pz = (A.z() * float(x) + B.z()) * inv;
        if (!(pz > 0.f)) continue;
        xo[x] = (A.x() * float(x) + B.x()) * inv;
        yo[x] = (A.y() * float(x) + B.y()) * inv;
        zo[x] = pz;
        ++n;
      }
      row_points[y] = n;
      median_ns[y] = std::chrono::duration<double, std::nano>(f1 - f0).count();
      points_ns[y] = std::chrono::duration<double, std::nano>(Clock::now() - f1).count();
    };
    auto cpu_ms = [](const std::vector<double>& ns) {
      double s = 0;
      for (double v : ns) s += v;
      return s * 1e-6;
    };
    MatchResult m;
    long valid_left = 0, valid_right = 0;
    if (opt.engine == "fast" && opt.fuse && N >= 9 && N <= 16) {
      // Fused: each row task rectifies, normalises, searches, filters and reprojects its own row.
      const Isa isa = parse_isa(opt.isa);
      const detail::RawRowsInput in{&stack.left, &stack.right, &plan.lut_left, &plan.lut_right, max_dn, min_ss, groups};
      m = detail::match_fast_raw(in, dmin, dmax, eopt, isa, valid_left, valid_right, finish_row);
      res.engine = std::string("fast-") + isa_name(isa) + "-fused";
      res.timings_ms["fused_rows"] = ms_since(t);
      res.timings_ms["rectify_normalize_cpu"] = m.rectify_cpu_ms;
      res.timings_ms["zncc_search_cpu"] = m.search_cpu_ms;
      res.timings_ms["subpixel_lr_cpu"] = m.post_cpu_ms;
      res.timings_ms["median_cpu"] = cpu_ms(median_ns);
      res.timings_ms["points_cpu"] = cpu_ms(points_ns);
    } else {
      NormalizedStack& L = work.left;
      NormalizedStack& R = work.right;
      tbb::parallel_invoke(
          [&] { rectify_normalize_into(stack.left, max_dn, plan.lut_left, opt.min_modulation_dn, true, opt.isa, L, groups); },
          [&] { rectify_normalize_into(stack.right, max_dn, plan.lut_right, opt.min_modulation_dn, true, opt.isa, R, groups); });
      res.timings_ms["rectify_normalize"] = ms_since(t);
      valid_left = std::count(L.valid.begin(), L.valid.end(), 1);
      valid_right = std::count(R.valid.begin(), R.valid.end(), 1);
      t = Clock::now();
      if (opt.engine == "reference") {
        m = match_reference(L, R, dmin, dmax, eopt);
        res.engine = "reference-scalar";
      } else {
        const Isa isa = parse_isa(opt.isa);
        m = match_fast(L, R, dmin, dmax, eopt, isa);
        res.engine = std::string("fast-") + isa_name(isa);
        res.timings_ms["zncc_search_cpu"] = m.search_cpu_ms;
        res.timings_ms["subpixel_lr_cpu"] = m.post_cpu_ms;
      }
      res.timings_ms["zncc_subpixel_lr"] = ms_since(t);
      t = Clock::now();
      tbb::parallel_for(0, H, [&](int y) { finish_row(y, m.disparity.row(y)); });
      res.timings_ms["median_points"] = ms_since(t);
    }
    res.disparity_raw = std::move(m.disparity);
    res.score = std::move(m.score);
    long points = 0;
    for (long n : row_points) points += n;

    t = Clock::now();
    // Depth on the raw left grid: map each raw pixel into the rectified image (precomputed),
    // interpolate the disparity bilinearly over valid neighbours (no interpolation across jumps
    // of more than 1 px), and triangulate there.
    const int rw = calib.left.width, rh = calib.left.height;
    res.depth = ImageF(rw, rh, 0.f);
    const float fa = qa, fb = qb;
    const Isa depth_isa = opt.engine == "fast" ? parse_isa(opt.isa) : Isa::Portable;
    tbb::parallel_for(0, rh, [&](int v) {
      const std::size_t i = std::size_t(v) * rw;
      detail::depth_row(depth_isa, {plan.raw_x0.data() + i, plan.raw_y0.data() + i, plan.raw_fx.data() + i,
                                    plan.raw_fy.data() + i, plan.raw_znum.data() + i, rw, res.disparity.data.data(), W,
                                    H, ReconPlan::kOutside, fa, fb, res.depth.row(v)});
    });
    res.timings_ms["depth_map"] = ms_since(t);
    long median_valid = 0;
    for (float d : res.disparity.data) median_valid += std::isfinite(d);
    res.counts = {{"rectified_pixels", long(W) * H},
                  {"valid_left", valid_left},
                  {"valid_right", valid_right},
                  {"candidates", m.candidates},
                  {"low_score", m.low_score},
                  {"ambiguous", m.ambiguous},
                  {"lr_rejected", m.lr_rejected},
                  {"peak_on_edge", m.edge},
                  {"matched", m.matched},
                  {"after_median", median_valid},
                  {"points", points},
                  {"n_disp", dmax - dmin + 1}};
  });
  res.code = code;
  res.code_exceeded = exceeded;
  if (group_norm) res.groups = *group_norm;
  res.ambiguity_segment_px = eopt.ambiguity_segment_px;
  res.timings_ms["total"] = ms_since(t0);
  return res;
}

std::string ambiguity_note(const ReconResult& r) {
  if (r.ambiguity_segment_px <= 0) return "";
  const long cand = r.counts.value("candidates", 0L), amb = r.counts.value("ambiguous", 0L);
  char b[400];
  std::snprintf(b, sizeof b,
                "the disparity window spans %d px, %s (--allow-ambiguous): %ld of %ld valid pixels (%.2f %%) rejected as "
                "ambiguous, their second ZNCC peak within the margin of the first",
                r.d_max - r.d_min,
                r.code.known ? ("longer than the pattern code's unique window of " + fmt_num(std::floor(r.code.unique_px)) + " px").c_str()
                             : "and the stack records no fringe frequencies to check it against",
                amb, cand, cand ? 100.0 * double(amb) / double(cand) : 0.0);
  return b;
}

void valid_points(const ReconResult& r, std::vector<Eigen::Vector3d>& points, std::vector<float>& scores) {
  points.clear();
  scores.clear();
  for (std::size_t i = 0; i < r.Z.size(); ++i)
    if (std::isfinite(r.Z.data[i])) {
      points.emplace_back(r.X.data[i], r.Y.data[i], r.Z.data[i]);
      scores.push_back(r.score.data[i]);
    }
}

void write_recon(const std::filesystem::path& dir, const ReconResult& r, const calib::StereoCalibration& calib,
                 const ReconOptions& opt, const nlohmann::json& provenance) {
  OutputDir out(dir, output_kinds::recon());
  write_recon_files(out.tmp(), r, calib, opt, provenance);
  out.commit();
}

void write_recon_files(const std::filesystem::path& out, const ReconResult& r,
                       const calib::StereoCalibration& calib, const ReconOptions& opt,
                       const nlohmann::json& provenance) {
  const int W = r.rect.width, H = r.rect.height;
  std::vector<PlyVertex> v(std::size_t(W) * H);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const std::size_t i = std::size_t(y) * W + x;
      const bool ok = std::isfinite(r.Z(x, y));
      v[i] = {r.X(x, y), r.Y(x, y), r.Z(x, y), ok ? r.score(x, y) : 0.f, (unsigned char)(ok ? 1 : 0)};
    }
  write_ply_organized(out / "cloud.ply", W, H, v);
  write_exr(out / "depth.exr", r.depth, "Z");
  write_exr(out / "disparity.exr", r.disparity, "D");
  write_exr(out / "disparity_raw.exr", r.disparity_raw, "D");
  write_exr(out / "score.exr", r.score, "S");
  calib::StereoCalibration c = calib;
  c.rect = r.rect;
  calib::write_calibration(out / "rectification.yaml", c);
  nlohmann::json j;
  j["format"] = "sltwin-recon";
  j["format_version"] = 1;
  j["provenance"] = provenance;
  j["rectification"] = {{"method", "cv::stereoRectify"},
                        {"alpha", r.rect.alpha},
                        {"zero_disparity", r.rect.zero_disparity},
                        {"size", {W, H}},
                        {"f_px", r.rect.fx()},
                        {"baseline_m", calib.baseline_m()},
                        {"file", "rectification.yaml"}};
  j["disparity_window"] = {{"min_px", r.d_min}, {"max_px", r.d_max}, {"n_disp", r.d_max - r.d_min + 1}};
  {
    // The projected code's unique window against the search window (docs/limits.md).
    nlohmann::json cw = {{"known", r.code.known}, {"window_span_px", r.d_max - r.d_min}};
    if (r.code.known) {
      cw["cycles_per_px"] = r.code.cycles_per_px;
      cw["frames_per_frequency"] = r.code.frames;
      cw["side_lobe_limit"] = calib::kUniqueSideLobe;
      cw["unique_px"] = std::isfinite(r.code.unique_px) ? nlohmann::json(r.code.unique_px) : nlohmann::json(nullptr);
      // The highest side lobe the search window reaches.
      const calib::CodeUniqueness in = calib::code_uniqueness(r.code.cycles_per_px, r.code.frames, r.d_max - r.d_min);
      cw["side_lobe_in_window"] = in.side_lobe;
      cw["side_lobe_in_window_at_px"] = in.side_lobe_at_px;
      cw["main_lobe_half_width_px"] = r.code.main_lobe_half_width_px;
      cw["exceeded"] = r.code_exceeded;
    }
    cw["allow_ambiguous"] = opt.allow_ambiguous;
    nlohmann::json g = {{"enabled", r.ambiguity_segment_px > 0}};
    if (r.ambiguity_segment_px > 0) {
      const long cand = r.counts.value("candidates", 0L), amb = r.counts.value("ambiguous", 0L);
      g["margin"] = opt.ambiguity_margin;
      g["segment_px"] = r.ambiguity_segment_px;
      g["rejected"] = amb;
      g["rejected_fraction"] = cand ? double(amb) / double(cand) : 0.0;
      g["rule"] = "a match is rejected when its second peak (the best score over right pixels two or more segments "
                  "of segment_px from the best match's) exceeds the best score minus margin; the fraction is of the "
                  "valid left pixels searched (counts.candidates)";
    }
    cw["gross_error_detection"] = g;
    j["code_window"] = cw;
  }
  {
    nlohmann::json nj = {{"mode", opt.normalize}};
    if (opt.normalize == "group") {
      nj["groups"] = r.groups.count();
      nj["frames_per_group"] = r.groups.size;
      nj["group_of_frame"] = r.groups.of;
      nj["cycles_per_rad"] = r.groups.cycles_per_rad;
      nj["min_group_share"] = kMinGroupShare;
      nj["rule"] = "frames sharing a commanded fringe frequency form a group; each group of a pixel's vector is centred "
                   "and scaled to norm 1/sqrt(groups), so a pixel's ZNCC is the mean of its groups' ZNCCs";
    } else {
      nj["rule"] = "one temporal mean and norm per pixel over all frames";
    }
    j["normalization"] = nj;
  }
  j["options"] = {{"range_m", {opt.z_min_m, opt.z_max_m}},
                  {"normalize", opt.normalize},
                  {"disparity_margin_px", opt.disparity_margin_px},
                  {"min_modulation_dn", opt.min_modulation_dn},
                  {"min_score", opt.min_score},
                  {"lr_max_diff_px", opt.lr_max_diff_px},
                  {"median_taps", opt.median_taps},
                  {"subpixel", subpixel_name(opt.subpixel)},
                  {"engine", r.engine}};
  j["counts"] = r.counts;
  j["outputs"] = {{"cloud.ply", "organized, rectified grid, left-camera frame (m), valid flag"},
                  {"timings.json", "wall-clock and CPU times of the stages (the one output that differs from run to run)"},
                  {"depth.exr", "z in the left-camera frame (m) on the raw left grid, 0 = invalid"},
                  {"disparity.exr", "rectified grid, after LR check and median (px), NaN = invalid"},
                  {"disparity_raw.exr", "rectified grid, subpixel before the median (px)"},
                  {"score.exr", "rectified grid, ZNCC of the best match"}};
  write_json(out / "recon.json", j);
  write_json(out / "timings.json", {{"timings_ms", r.timings_ms}});
}

}  // namespace sltwin::recon
