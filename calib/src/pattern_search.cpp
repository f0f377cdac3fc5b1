#include "sltwin/calib/pattern_search.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

#include "sltwin/core/io.h"

namespace sltwin::calib {

namespace {
constexpr double kTwoPi = 6.283185307179586476925286766559;

double rms(const std::vector<double>& f) {
  double s = 0;
  for (double x : f) s += x * x;
  return std::sqrt(s / double(f.size()));
}

// Lobes of rho sampled at d_j = j * step (rho[0] = 1).
void lobes(const float* rho, int n, double step, PatternSet& s) {
  // The main lobe falls from 1 to its first minimum (or to zero, if it gets there first): a
  // shoulder that stays above zero and rises again is a side lobe.
  int j = 1;
  while (j < n && rho[j] > 0 && rho[j] <= rho[j - 1]) ++j;
  s.main_lobe_half_width_px = j * step;
  if (j >= n) {  // falls through the whole window: no unique code at all, the worst score
    s.side_lobe = rho[0];  // the main lobe's height, in the caller's units (1, or K unnormalised)
    s.side_lobe_at_px = (n - 1) * step;
    return;
  }
  float best = rho[j];
  int at = j;
  for (int k = j + 1; k < n; ++k)
    if (rho[k] > best) {
      best = rho[k];
      at = k;
    }
  s.side_lobe = best;
  s.side_lobe_at_px = at * step;
}

std::int64_t binomial(int n, int k) {
  if (k < 0 || k > n) return 0;
  std::int64_t r = 1;
  for (int i = 1; i <= k; ++i) {
    r = r * (n - k + i) / i;
    if (r > (std::int64_t(1) << 50)) return r;  // large enough to refuse
  }
  return r;
}
}  // namespace

void PatternSearchOptions::check() const {
  auto bad = [](const char* f, const std::string& m) { throw std::invalid_argument(std::string(f) + ": " + m); };
  if (frequencies < 2 || frequencies > 12) bad("frequencies", "must be in [2, 12]");
  if (phases < 3 || phases > 16) bad("phases", "must be in [3, 16] (3 or more equally spaced phases per frequency)");
  if (!(max_cycles_per_px > 0 && max_cycles_per_px < 0.5)) bad("max_cycles_per_px", "must be in (0, 0.5)");
  if (!(min_cycles_per_px > 0 && min_cycles_per_px < max_cycles_per_px))
    bad("min_cycles_per_px", "must be in (0, the projector's highest frequency)");
  if (!(grid_cycles_per_px > 0 && grid_cycles_per_px <= max_cycles_per_px - min_cycles_per_px))
    bad("grid_cycles_per_px", "must be > 0 and at most the candidate span");
  if (!(window_px > 1 && window_px < 1e5)) bad("window_px", "must be in (1, 1e5) px");
  if (!(step_px > 0 && step_px <= 1 && window_px / step_px <= 1e6)) bad("step_px", "must be in (0, 1] px with at most 1e6 samples");
  if (!(tie_tolerance >= 0 && tie_tolerance < 1)) bad("tie_tolerance", "must be in [0, 1)");
}

double code_zncc(const std::vector<double>& f, double d) {
  double s = 0;
  for (double x : f) s += std::cos(kTwoPi * x * d);
  return s / double(f.size());
}

CodeUniqueness code_uniqueness(const std::vector<double>& f, const std::vector<double>& weights, double max_px,
                               double limit, double step_px) {
  if (!weights.empty() && weights.size() != f.size()) throw std::invalid_argument("code_uniqueness: one weight per frequency");
  if (!(step_px > 0) || !(max_px >= 0) || max_px / step_px > 1e7) throw std::invalid_argument("code_uniqueness: step and range");
  CodeUniqueness u;
  double wsum = 0;
  for (std::size_t k = 0; k < f.size(); ++k) wsum += weights.empty() ? 1.0 : weights[k];
  if (f.empty() || !(wsum > 0)) return u;
  // rho at j * step from one rotating phasor per frequency, set exactly every 1024 steps so
  // that rounding does not accumulate (a pattern file may hold thousands of frequencies).
  const std::size_t K = f.size();
  std::vector<double> c(K), s(K), rc(K), rs(K), w(K);
  for (std::size_t k = 0; k < K; ++k) {
    w[k] = (weights.empty() ? 1.0 : weights[k]) / wsum;
    rc[k] = std::cos(kTwoPi * f[k] * step_px);
    rs[k] = std::sin(kTwoPi * f[k] * step_px);
  }
  auto rho = [&](long j) {
    double r = 0;
    for (std::size_t k = 0; k < K; ++k) {
      if (j % 1024 == 0) {
        c[k] = std::cos(kTwoPi * f[k] * (double(j) * step_px));
        s[k] = std::sin(kTwoPi * f[k] * (double(j) * step_px));
      } else {
        const double cn = c[k] * rc[k] - s[k] * rs[k];
        s[k] = s[k] * rc[k] + c[k] * rs[k];
        c[k] = cn;
      }
      r += w[k] * c[k];
    }
    return r;
  };
  const long n = long(std::floor(max_px / step_px));
  double prev = rho(0);
  long j = 1;
  // The main lobe, as the search's lobes() defines it.
  for (; j <= n; ++j) {
    const double r = rho(j);
    if (!(r > 0 && r <= prev)) {
      prev = r;
      break;
    }
    prev = r;
  }
  u.main_lobe_half_width_px = double(j) * step_px;
  if (j > n) return u;  // a main lobe wider than the range: nothing beyond it to confuse
  u.side_lobe = prev;
  u.side_lobe_at_px = double(j) * step_px;
  if (prev >= limit) u.unique_px = double(j) * step_px;
  for (++j; j <= n; ++j) {
    const double r = rho(j);
    // Where rho first crosses the limit, between the two samples.
    if (r >= limit && !std::isfinite(u.unique_px)) u.unique_px = (double(j - 1) + (limit - prev) / (r - prev)) * step_px;
    if (r > u.side_lobe) {
      u.side_lobe = r;
      u.side_lobe_at_px = double(j) * step_px;
    }
    prev = r;
  }
  return u;
}

PatternSet evaluate_pattern_set(std::vector<double> f, const PatternSearchOptions& o) {
  std::sort(f.begin(), f.end(), std::greater<>());
  const int n = int(std::floor(o.window_px / o.step_px)) + 1;
  std::vector<float> rho(n);
  for (int j = 0; j < n; ++j) rho[j] = float(code_zncc(f, j * o.step_px));
  PatternSet s;
  s.cycles_per_px = f;
  s.rms_cycles_per_px = rms(f);
  lobes(rho.data(), n, o.step_px, s);
  return s;
}

PatternSearchResult search_patterns(const PatternSearchOptions& o, int top_count, int threads) {
  o.check();
  // Candidates below the highest, from the lowest up on the grid.
  std::vector<double> cand;
  for (int i = 0;; ++i) {
    const double f = o.min_cycles_per_px + i * o.grid_cycles_per_px;
    if (f >= o.max_cycles_per_px - 0.5 * o.grid_cycles_per_px) break;
    cand.push_back(f);
  }
  const int nc = int(cand.size()), r = o.frequencies - 1;
  if (nc < r) throw std::invalid_argument("grid_cycles_per_px: the grid holds " + std::to_string(nc) + " candidates, fewer than the " +
                                          std::to_string(r) + " frequencies to choose");
  if (nc > 255) throw std::invalid_argument("grid_cycles_per_px: more than 255 candidates; make the grid coarser");
  const std::int64_t total = binomial(nc, r);
  if (total > o.max_sets)
    throw std::invalid_argument("grid_cycles_per_px: " + std::to_string(total) + " sets to search (at most " +
                                std::to_string(o.max_sets) + "); make the grid coarser or choose fewer frequencies");
  const int n = int(std::floor(o.window_px / o.step_px)) + 1;
  // cos tables, one row per candidate and one for the highest frequency.
  std::vector<float> table(std::size_t(nc + 1) * n);
  for (int c = 0; c <= nc; ++c) {
    const double f = c < nc ? cand[c] : o.max_cycles_per_px;
    for (int j = 0; j < n; ++j) table[std::size_t(c) * n + j] = float(std::cos(kTwoPi * f * (j * o.step_px)));
  }
  // Sets grouped by their first (lowest-index) candidate: group g starts at offset[g].
  std::vector<std::int64_t> offset(nc + 1, 0);
  for (int g = 0; g < nc; ++g) offset[g + 1] = offset[g] + binomial(nc - 1 - g, r - 1);
  std::vector<unsigned char> sets(static_cast<std::size_t>(total) * r);
  std::vector<float> side(static_cast<std::size_t>(total));
  auto run = [&] {
    tbb::parallel_for(tbb::blocked_range<int>(0, nc - r + 1, 1), [&](const tbb::blocked_range<int>& range) {
      std::vector<float> acc(n);
      std::vector<int> idx(r);
      for (int g = range.begin(); g != range.end(); ++g) {
        idx[0] = g;
        for (int i = 1; i < r; ++i) idx[i] = g + i;
        for (std::int64_t k = offset[g]; k < offset[g + 1]; ++k) {
          const float* hi = &table[std::size_t(nc) * n];
          std::copy(hi, hi + n, acc.begin());
          for (int i = 0; i < r; ++i) {
            const float* row = &table[std::size_t(idx[i]) * n];
            for (int j = 0; j < n; ++j) acc[j] += row[j];
          }
          for (int i = 0; i < r; ++i) sets[std::size_t(k) * r + i] = static_cast<unsigned char>(idx[i]);
          PatternSet s;
          lobes(acc.data(), n, o.step_px, s);
          side[std::size_t(k)] = float(s.side_lobe / double(r + 1));
          // Next combination with the same first element, lexicographically.
          int i = r - 1;
          while (i >= 1 && idx[i] == nc - r + i) --i;
          if (i < 1) break;
          ++idx[i];
          for (int m = i + 1; m < r; ++m) idx[m] = idx[m - 1] + 1;
        }
      }
    });
  };
  if (threads > 0) {
    tbb::task_arena arena(threads);
    arena.execute(run);
  } else {
    run();
  }
  auto freqs = [&](std::int64_t k) {
    std::vector<double> f{o.max_cycles_per_px};
    for (int i = r - 1; i >= 0; --i) f.push_back(cand[sets[std::size_t(k) * r + i]]);
    return f;
  };
  // Serial from here: the same answer whatever the thread count.
  float lowest = side.empty() ? 1.f : *std::min_element(side.begin(), side.end());
  std::int64_t best = -1;
  double best_rms = -1;
  for (std::int64_t k = 0; k < total; ++k)
    if (side[std::size_t(k)] <= lowest + float(o.tie_tolerance)) {
      const double q = rms(freqs(k));
      if (q > best_rms) {
        best_rms = q;
        best = k;
      }
    }
  PatternSearchResult res;
  res.evaluated = total;
  res.candidates = nc;
  if (best < 0) {  // only when there is no set at all (K = 1 is refused by check())
    res.best = evaluate_pattern_set({o.max_cycles_per_px}, o);
    return res;
  }
  res.best = evaluate_pattern_set(freqs(best), o);
  std::vector<std::int64_t> order(static_cast<std::size_t>(total));
  std::iota(order.begin(), order.end(), 0);
  const std::size_t keep = std::min<std::size_t>(std::size_t(std::max(0, top_count)), order.size());
  std::partial_sort(order.begin(), order.begin() + std::ptrdiff_t(keep), order.end(), [&](std::int64_t a, std::int64_t b) {
    return side[std::size_t(a)] != side[std::size_t(b)] ? side[std::size_t(a)] < side[std::size_t(b)] : a < b;
  });
  for (std::size_t i = 0; i < keep; ++i) res.top.push_back(evaluate_pattern_set(freqs(order[i]), o));
  return res;
}

double cycles_per_px(const ProjectorParams& p, double tilt_rad, double fx_px) { return p.frequency_cycles_per_rad(tilt_rad) / fx_px; }

std::vector<PatternStep> pattern_steps(const std::vector<double>& f, int phases, const ProjectorParams& p, double fx_px) {
  std::vector<PatternStep> out;
  for (double c : f) {
    // Rounded to 0.1 urad (the mirror holds 5 urad), never past the maximum.
    double tilt_mrad = std::round(c * fx_px * p.wavelength_m / p.separation_per_tilt_m * 1e7) * 1e-4;
    tilt_mrad = std::min(tilt_mrad, p.max_tilt_mrad);
    for (int k = 0; k < phases; ++k) out.push_back({tilt_mrad * 1e-3, kTwoPi * k / phases});
  }
  return out;
}

void write_patterns(const std::string& path, const std::vector<PatternStep>& steps, const std::string& name,
                    const std::string& description) {
  nlohmann::json frames = nlohmann::json::array();
  for (const PatternStep& s : steps) {
    const double tilt_mrad = std::round(s.tilt_rad * 1e7) * 1e-4;
    const double phase_deg = std::round(s.phase_rad * 180.0 / M_PI * 1e6) * 1e-6;
    frames.push_back({{"tilt_mrad", tilt_mrad}, {"phase_deg", phase_deg}});
  }
  write_json(path, {{"name", name}, {"description", description}, {"frames", frames}});
}

}  // namespace sltwin::calib
