#include "sltwin/recon/recon.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>

#include "match_common.h"
#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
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

void ReconOptions::check() const {
  auto bad = [](const char* f, const char* m) { throw_input("<options>", f, m); };
  if (!(z_min_m > 0 && z_max_m > z_min_m)) bad("range", "expected 0 < near < far");
  if (disparity_margin_px < 0) bad("disparity_margin_px", "must be >= 0");
  if (!(min_modulation_dn >= 0)) bad("min_modulation_dn", "must be >= 0");
  if (!(min_score > -1 && min_score < 1)) bad("min_score", "must be in (-1, 1)");
  if (lr_max_diff_px < 0) bad("lr_max_diff_px", "must be >= 0");
  if (median_taps < 1 || median_taps % 2 == 0) bad("median_taps", "must be odd and >= 1");
  if (!(rectify.alpha >= -1 && rectify.alpha <= 1)) bad("rectify_alpha", "must be -1 or in [0, 1]");
  if (engine != "fast" && engine != "reference") bad("engine", "must be 'fast' or 'reference'");
  if (engine == "fast") parse_isa(isa);
}

std::pair<int, int> disparity_window(const calib::StereoCalibration& c, const calib::Rectification& r,
                                     const ReconOptions& opt) {
  double lo = 1e30, hi = -1e30;
  const double W = c.left.width - 1, H = c.left.height - 1;
  for (const Eigen::Vector2d& px : std::initializer_list<Eigen::Vector2d>{Eigen::Vector2d(0, 0), Eigen::Vector2d(W, 0), Eigen::Vector2d(0, H),
                                   Eigen::Vector2d(W, H), Eigen::Vector2d(W / 2, H / 2),
                                   Eigen::Vector2d(0, H / 2), Eigen::Vector2d(W, H / 2)}) {
    const Eigen::Vector3d ray = calib::unproject(c.left, px);
    for (double z : {opt.z_min_m, opt.z_max_m}) {
      const Eigen::Vector3d X = r.R1 * (ray * z);  // rectified frame
      const Eigen::Vector3d pl = r.P1 * X.homogeneous();
      const Eigen::Vector3d pr = r.P2 * X.homogeneous();
      const double d = pl.x() / pl.z() - pr.x() / pr.z();
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
  }
  return {int(std::floor(lo)) - opt.disparity_margin_px, int(std::ceil(hi)) + opt.disparity_margin_px};
}

NormalizedStack rectify_normalize(const std::vector<ImageU16>& frames, int max_dn,
                                  const calib::CameraIntrinsics& K, const Eigen::Matrix3d& R,
                                  const Eigen::Matrix<double, 3, 4>& P, int out_w, int out_h,
                                  double min_modulation_dn) {
  cv::Mat Rm, Pm, map1, map2;
  cv::eigen2cv(R, Rm);
  cv::eigen2cv(P, Pm);
  cv::initUndistortRectifyMap(k_mat(K), d_mat(K), Rm, Pm, cv::Size(out_w, out_h), CV_32FC1, map1, map2);
  const int N = int(frames.size());
  NormalizedStack ns;
  ns.width = out_w;
  ns.height = out_h;
  ns.frames = N;
  ns.stride = ((N + 15) / 16) * 16;
  ns.data.assign(std::size_t(out_w) * out_h * ns.stride, 0.f);
  ns.valid.assign(std::size_t(out_w) * out_h, 1);
  // Saturation anywhere in the stack invalidates the pixel (and its interpolation support).
  cv::Mat sat(K.height, K.width, CV_32F, cv::Scalar(0));
  for (const auto& f : frames)
    for (int y = 0; y < f.height; ++y)
      for (int x = 0; x < f.width; ++x)
        if (f(x, y) >= max_dn) sat.at<float>(y, x) = 1.f;
  cv::Mat sat_r;
  cv::remap(sat, sat_r, map1, map2, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(1));
  std::vector<cv::Mat> rect(N);
  for (int t = 0; t < N; ++t) {
    cv::Mat src(frames[t].height, frames[t].width, CV_16UC1, const_cast<unsigned short*>(frames[t].data.data()));
    cv::Mat srcf;
    src.convertTo(srcf, CV_32F);
    cv::remap(srcf, rect[t], map1, map2, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(kNaN));
  }
  for (int y = 0; y < out_h; ++y)
    for (int x = 0; x < out_w; ++x) {
      const std::size_t i = std::size_t(y) * out_w + x;
      float* v = ns.data.data() + i * ns.stride;
      double mean = 0;
      bool finite = sat_r.at<float>(y, x) == 0.f;
      for (int t = 0; t < N && finite; ++t) {
        v[t] = rect[t].at<float>(y, x);
        finite = std::isfinite(v[t]);
        mean += v[t];
      }
      if (!finite) {
        ns.valid[i] = 0;
        std::fill(v, v + ns.stride, 0.f);
        continue;
      }
      mean /= N;
      double ss = 0;
      for (int t = 0; t < N; ++t) ss += (v[t] - mean) * (v[t] - mean);
      const double stddev = std::sqrt(ss / N);
      if (!(stddev >= min_modulation_dn) || ss <= 0) {
        ns.valid[i] = 0;
        std::fill(v, v + ns.stride, 0.f);
        continue;
      }
      const double inv = 1.0 / std::sqrt(ss);
      for (int t = 0; t < N; ++t) v[t] = float((v[t] - mean) * inv);
    }
  return ns;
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

MatchResult match_reference(const NormalizedStack& L, const NormalizedStack& R, int d_min, int d_max,
                            const ReconOptions& opt) {
  const int W = L.width, H = L.height;
  MatchResult m;
  m.disparity = ImageF(W, H, kNaN);
  m.score = ImageF(W, H, kNaN);
  m.lr_ok = ImageU8(W, H, 0);
  std::vector<detail::RowCounts> rc(H);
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
      m.disparity(x, y) = float(b.d + detail::parabola_offset(b.sm, b.s, b.sp));
      m.score(x, y) = b.s;
      m.lr_ok(x, y) = 1;
      ++rc[y].matched;
    }
  });
  detail::add_counts(rc, m);
  return m;
}

ImageF median_1d(const ImageF& d, int taps) {
  if (taps <= 1) return d;
  ImageF out(d.width, d.height, kNaN);
  const int h = taps / 2;
  tbb::parallel_for(0, d.height, [&](int y) {
    std::vector<float> win;
    win.reserve(taps);
    for (int x = 0; x < d.width; ++x) {
      if (!std::isfinite(d(x, y))) continue;
      win.clear();
      for (int k = -h; k <= h; ++k) {
        const int xx = x + k;
        if (xx >= 0 && xx < d.width && std::isfinite(d(xx, y))) win.push_back(d(xx, y));
      }
      const std::size_t mid = win.size() / 2;
      std::nth_element(win.begin(), win.begin() + mid, win.end());
      float v = win[mid];
      if (win.size() % 2 == 0) {
        const float lo = *std::max_element(win.begin(), win.begin() + mid);
        v = 0.5f * (v + lo);
      }
      out(x, y) = v;
    }
  });
  return out;
}

ReconResult reconstruct(const Stack& stack, const calib::StereoCalibration& calib, const ReconOptions& opt) {
  opt.check();
  const auto t0 = Clock::now();
  if (!calib.left.width || calib.left.width != stack.meta.width || calib.left.height != stack.meta.height)
    throw_input(stack.dir.string(), "image_size",
                "stack images are " + std::to_string(stack.meta.width) + "x" + std::to_string(stack.meta.height) +
                    " but the calibration is for " + std::to_string(calib.left.width) + "x" +
                    std::to_string(calib.left.height));
  tbb::task_arena arena(opt.threads > 0 ? opt.threads : tbb::task_arena::automatic);
  ReconResult res;
  arena.execute([&] {
    auto t = Clock::now();
    res.rect = calib::rectify(calib, opt.rectify);
    const auto [dmin, dmax] = disparity_window(calib, res.rect, opt);
    res.d_min = dmin;
    res.d_max = dmax;
    const int W = res.rect.width, H = res.rect.height;
    const int max_dn = (1 << stack.meta.bit_depth) - 1;
    NormalizedStack L, R;
    tbb::parallel_invoke(
        [&] { L = rectify_normalize(stack.left, max_dn, calib.left, res.rect.R1, res.rect.P1, W, H, opt.min_modulation_dn); },
        [&] { R = rectify_normalize(stack.right, max_dn, calib.right, res.rect.R2, res.rect.P2, W, H, opt.min_modulation_dn); });
    res.timings_ms["rectify_normalize"] = ms_since(t);

    t = Clock::now();
    MatchResult m;
    if (opt.engine == "reference") {
      m = match_reference(L, R, dmin, dmax, opt);
      res.engine = "reference-scalar";
    } else {
      const Isa isa = parse_isa(opt.isa);
      m = match_fast(L, R, dmin, dmax, opt, isa);
      res.engine = std::string("fast-") + isa_name(isa);
    }
    res.timings_ms["zncc_subpixel_lr"] = ms_since(t);
    res.disparity_raw = m.disparity;
    res.score = m.score;

    t = Clock::now();
    res.disparity = median_1d(m.disparity, opt.median_taps);
    res.timings_ms["median"] = ms_since(t);

    t = Clock::now();
    const Eigen::Matrix4d Q = res.rect.Q;
    const Eigen::Matrix3d R1t = res.rect.R1.transpose();
    res.X = ImageF(W, H, kNaN);
    res.Y = ImageF(W, H, kNaN);
    res.Z = ImageF(W, H, kNaN);
    long points = 0;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const float d = res.disparity(x, y);
        if (!std::isfinite(d)) continue;
        const Eigen::Vector4d h = Q * Eigen::Vector4d(x, y, d, 1.0);
        if (!(h.w() != 0)) continue;
        const Eigen::Vector3d p = R1t * (h.head<3>() / h.w());
        if (!(p.z() > 0)) continue;
        res.X(x, y) = float(p.x());
        res.Y(x, y) = float(p.y());
        res.Z(x, y) = float(p.z());
        ++points;
      }
    // Depth on the raw left grid: map each raw pixel into the rectified image, interpolate
    // the disparity bilinearly over valid neighbours (no interpolation across jumps of more
    // than 1 px), and triangulate there.
    const int rw = calib.left.width, rh = calib.left.height;
    res.depth = ImageF(rw, rh, 0.f);
    const Eigen::Matrix3d H1 = res.rect.P1.leftCols<3>() * res.rect.R1;
    tbb::parallel_for(0, rh, [&](int v) {
      for (int u = 0; u < rw; ++u) {
        const Eigen::Vector3d q = H1 * calib::unproject(calib.left, Eigen::Vector2d(u, v));
        const double xr = q.x() / q.z(), yr = q.y() / q.z();
        const int x0 = int(std::floor(xr)), y0 = int(std::floor(yr));
        const double fx = xr - x0, fy = yr - y0;
        double wsum = 0, dsum = 0, dlo = 1e30, dhi = -1e30;
        for (int j = 0; j < 2; ++j)
          for (int i = 0; i < 2; ++i) {
            const int xx = x0 + i, yy = y0 + j;
            if (xx < 0 || yy < 0 || xx >= W || yy >= H) continue;
            const float d = res.disparity(xx, yy);
            if (!std::isfinite(d)) continue;
            const double w = (i ? fx : 1 - fx) * (j ? fy : 1 - fy);
            wsum += w;
            dsum += w * d;
            dlo = std::min(dlo, double(d));
            dhi = std::max(dhi, double(d));
          }
        if (wsum < 0.5 || dhi - dlo > 1.0) continue;
        const Eigen::Vector4d h = Q * Eigen::Vector4d(xr, yr, dsum / wsum, 1.0);
        const Eigen::Vector3d p = R1t * (h.head<3>() / h.w());
        if (p.z() > 0) res.depth(u, v) = float(p.z());
      }
    });
    res.timings_ms["reproject"] = ms_since(t);
    long median_valid = 0;
    for (float d : res.disparity.data) median_valid += std::isfinite(d);
    res.counts = {{"rectified_pixels", long(W) * H},
                  {"valid_left", std::count(L.valid.begin(), L.valid.end(), 1)},
                  {"valid_right", std::count(R.valid.begin(), R.valid.end(), 1)},
                  {"candidates", m.candidates},
                  {"low_score", m.low_score},
                  {"lr_rejected", m.lr_rejected},
                  {"peak_on_edge", m.edge},
                  {"matched", m.matched},
                  {"after_median", median_valid},
                  {"points", points},
                  {"n_disp", dmax - dmin + 1}};
  });
  res.timings_ms["total"] = ms_since(t0);
  return res;
}

void write_recon(const std::filesystem::path& dir, const ReconResult& r, const calib::StereoCalibration& calib,
                 const ReconOptions& opt, const nlohmann::json& provenance) {
  OutputDir out(dir);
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
  j["options"] = {{"range_m", {opt.z_min_m, opt.z_max_m}},
                  {"disparity_margin_px", opt.disparity_margin_px},
                  {"min_modulation_dn", opt.min_modulation_dn},
                  {"min_score", opt.min_score},
                  {"lr_max_diff_px", opt.lr_max_diff_px},
                  {"median_taps", opt.median_taps},
                  {"subpixel", "parabola"},
                  {"engine", r.engine}};
  j["counts"] = r.counts;
  j["timings_ms"] = r.timings_ms;
  j["outputs"] = {{"cloud.ply", "organized, rectified grid, left-camera frame (m), valid flag"},
                  {"depth.exr", "z in the left-camera frame (m) on the raw left grid, 0 = invalid"},
                  {"disparity.exr", "rectified grid, after LR check and median (px), NaN = invalid"},
                  {"disparity_raw.exr", "rectified grid, subpixel before the median (px)"},
                  {"score.exr", "rectified grid, ZNCC of the best match"}};
  write_json(out / "recon.json", j);
}

}  // namespace sltwin::recon
