#include "sltwin/sim/theory.h"

#include <cmath>
#include <vector>

#include "sltwin/core/error.h"

namespace sltwin::sim {

namespace {
// Runs of consecutive patterns with the same tilt: one frequency and its phase steps.
std::vector<std::pair<int, int>> frequency_runs(const std::vector<calib::PatternStep>& pats) {
  std::vector<std::pair<int, int>> runs;
  for (int i = 0; i < int(pats.size());) {
    int j = i + 1;
    while (j < int(pats.size()) && pats[std::size_t(j)].tilt_rad == pats[std::size_t(i)].tilt_rad) ++j;
    runs.push_back({i, j});
    i = j;
  }
  return runs;
}
}  // namespace

double code_disparity_variance_px2(const scenes::Scene& scene, const RenderResult& r, int x0, int x1, int y0, int y1,
                                   int step, double extra_e2) {
  if (r.signal[0].empty() || r.signal[1].empty())
    throw std::invalid_argument("code_disparity_variance_px2: render without keep_signal");
  const auto& pats = scene.rig.projector.patterns;
  const int N = int(pats.size());
  const double t_exp = r.meta.exposure_s;
  const auto runs = frequency_runs(pats);
  // Per camera, the variance at (x, y), or NaN where the code carries no information.
  auto variance = [&](int c, int x, int y) {
    double A = 0;
    for (int t = 0; t < N; ++t) A += r.signal[c][std::size_t(t)](x, y) * t_exp;
    A /= N;
    double info = 0;  // sum_i n_i B_i^2 f_i^2
    for (const auto& run : runs) {
      const int b = run.first, e = run.second, n = e - b;
      if (n < 3) continue;  // fewer than 3 steps do not fix amplitude and phase
      auto phase = [&](int xx, double& B) {
        double re = 0, im = 0;
        for (int k = b; k < e; ++k) {
          const double s = r.signal[c][std::size_t(k)](xx, y) * t_exp, ph = pats[std::size_t(k)].phase_rad;
          re += s * std::cos(ph);
          im -= s * std::sin(ph);
        }
        B = 2.0 / n * std::hypot(re, im);
        return std::atan2(im, re);
      };
      double B0 = 0, B1 = 0;
      const double p0 = phase(x, B0), p1 = phase(x + 1, B1);
      double dp = p1 - p0;
      while (dp > M_PI) dp -= 2 * M_PI;
      while (dp < -M_PI) dp += 2 * M_PI;
      const double f = dp / (2 * M_PI);
      info += n * B0 * B0 * f * f;
    }
    const double shot = scene.rig.sensor.shot_noise ? A : 0.0;
    return info > 0 ? (shot + extra_e2) / (2 * M_PI * M_PI * info) : std::nan("");
  };
  const int w = r.meta.width, h = r.meta.height;
  double sum = 0;
  long count = 0;
  for (int y = std::max(0, y0); y < std::min(h, y1); y += step)
    for (int x = std::max(0, x0); x < std::min(w - 1, x1); x += step) {
      if (r.truth[0].depth(x, y) <= 0 || r.truth[1].depth(x, y) <= 0) continue;
      const double v = variance(0, x, y) + variance(1, x, y);
      if (!std::isfinite(v)) continue;
      sum += v;
      ++count;
    }
  return count > 0 ? sum / double(count) : std::nan("");
}

double sensor_extra_variance_e2(const scenes::Scene& scene, const RenderResult& r) {
  const calib::SensorParams& s = scene.rig.sensor;
  const double read = s.read_noise ? s.read_noise_e * s.read_noise_e : 0;
  const double dark = s.shot_noise ? s.dark_current_e_per_s * r.meta.exposure_s : 0;
  const double quant = 1.0 / (12 * s.gain_dn_per_e * s.gain_dn_per_e);
  return read + dark + quant;
}

}  // namespace sltwin::sim
