#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "../../recon/src/match_common.h"
#include "sltwin/recon/recon.h"
#include "sltwin/recon/zncc.h"
#include "support/match_compare.h"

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
