#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <thread>
#include <vector>

#include "match_common.h"
#include "sltwin/core/error.h"
#include "sltwin/recon/zncc.h"
#include "zncc_kernel.h"

namespace sltwin::recon {

const char* isa_name(Isa isa) {
  switch (isa) {
    case Isa::Avx512: return "avx512";
    case Isa::Avx2: return "avx2";
    default: return "portable";
  }
}

bool isa_supported(Isa isa) {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
  if (isa == Isa::Avx512)
    return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
           __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("fma");
  if (isa == Isa::Avx2) return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  if (isa != Isa::Portable) return false;
#endif
  return true;
}

Isa best_isa() {
  if (isa_supported(Isa::Avx512)) return Isa::Avx512;
  if (isa_supported(Isa::Avx2)) return Isa::Avx2;
  return Isa::Portable;
}

Isa parse_isa(const std::string& name) {
  Isa isa;
  if (name == "auto") return best_isa();
  if (name == "avx512") isa = Isa::Avx512;
  else if (name == "avx2") isa = Isa::Avx2;
  else if (name == "portable") isa = Isa::Portable;
  else throw_input("<options>", "isa", "unknown ISA '" + name + "' (auto, avx512, avx2, portable)");
  if (!isa_supported(isa)) throw_input("<options>", "isa", std::string("this CPU does not support ") + name);
  return isa;
}

namespace {
using RowFn = void (*)(const kernel::RowArgs&, int, int);
RowFn row_fn(Isa isa) {
  switch (isa) {
    case Isa::Avx512: return kernel::zncc_row_avx512;
    case Isa::Avx2: return kernel::zncc_row_avx2;
    default: return kernel::zncc_row_portable;
  }
}
int lanes(Isa isa) {
  switch (isa) {
    case Isa::Avx512: return kernel::lanes_avx512();
    case Isa::Avx2: return kernel::lanes_avx2();
    default: return kernel::lanes_portable();
  }
}
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Per-thread planar buffers for one row.
struct RowBuffers {
  AlignedVector<float> Lbias, R, Rbias, best_s, col_s;
  AlignedVector<int> best_d, col_d;
  std::vector<unsigned char> status;
  std::vector<float> s3;
};
}  // namespace

void detail::remap_normalize_dispatch(Isa isa, const unsigned short* const* frames, int n_frames, int src_width,
                                      const int* index, const float* w00, const float* w01, const float* w10,
                                      const float* w11, const int* group_base, const unsigned short* group_perm,
                                      int n, int max_dn, float min_ss, float* out, unsigned char* valid) {
  auto fn = isa == Isa::Avx512 ? kernel::remap_normalize_avx512
            : isa == Isa::Avx2 ? kernel::remap_normalize_avx2
                               : kernel::remap_normalize_portable;
  fn(frames, n_frames, src_width, index, w00, w01, w10, w11, group_base, group_perm, n, max_dn, min_ss, out, valid);
}

MatchResult match_fast(const NormalizedStack& Ls, const NormalizedStack& Rs, int d_min, int d_max,
                       const ReconOptions& opt, Isa isa) {
  if (!isa_supported(isa)) throw std::runtime_error(std::string("ISA not supported: ") + isa_name(isa));
  const int W = Ls.width, H = Ls.height, T = Ls.frames;
  if (T > 32) throw std::runtime_error("the fast ZNCC engine supports at most 32 frames");
  const int nt = Ls.stride;  // 8, 16 or 32: the kernel reads the left rows in place
  if (nt != 8 && nt != 16 && nt != 32) throw std::logic_error("normalised stack stride must be 8, 16 or 32");
  const int LN = lanes(isa);
  const RowFn fn = row_fn(isa);
  auto post = isa == Isa::Avx512 ? kernel::post_row_avx512
              : isa == Isa::Avx2 ? kernel::post_row_avx2
                                 : kernel::post_row_portable;
  auto tr = isa == Isa::Avx512 ? kernel::transpose16_avx512
            : isa == Isa::Avx2 ? kernel::transpose16_avx2
                               : kernel::transpose16_portable;
  const int w_pad = (W + LN - 1) / LN * LN;
  // Right rows are padded so that x - d stays inside for every x < w_pad and d in the window;
  // all planes share one compile-time stride.
  const int r_off = (std::max(0, d_max) + 2 * LN) / LN * LN;
  const int r_len = r_off + w_pad + std::max(0, -d_min) + 3 * LN;
  // Strides are a power of two plus one cache line: a plain power of two would put all frame
  // planes in the same L1 set (4 KiB aliasing) and thrash it.
  const int rs = r_len <= 1040 ? 1040 : r_len <= 2064 ? 2064 : r_len <= 4112 ? 4112 : 0;
  if (!rs) throw std::runtime_error("the fast ZNCC engine supports rows plus disparity window up to 4096 px");

  MatchResult m;
  m.disparity = ImageF(W, H, kNaN);
  m.score = ImageF(W, H, kNaN);
  std::vector<detail::RowCounts> rc(H);
  tbb::enumerable_thread_specific<RowBuffers> tls([&] {
    RowBuffers b;
    b.Lbias.assign(rs, -4.f);
    b.R.assign(std::size_t(nt) * rs, 0.f);
    b.Rbias.assign(rs, -4.f);
    b.best_s.assign(w_pad, 0.f);
    b.best_d.assign(w_pad, 0);
    b.col_s.assign(rs, -2.f);
    b.col_d.assign(rs, 0);
    b.status.assign(W, 0);
    b.s3.assign(3 * std::size_t(W), 0.f);
    return b;
  });
  std::vector<double> search_ns(H, 0), post_ns(H, 0);
  tbb::parallel_for(0, H, [&](int y) {
    RowBuffers& b = tls.local();
    const auto t0 = std::chrono::steady_clock::now();
    // Every entry the kernel reads is rewritten for each row: padding stays zero (frames t >= T,
    // x outside the image) and biased out (-4) from the first use of the buffers. Invalid
    // pixels of the normalised stack are stored as zeros.
    for (int x = 0; x < W; ++x) {
      b.Lbias[x] = Ls.ok(x, y) ? 0.f : -4.f;
      b.Rbias[r_off + x] = Rs.ok(x, y) ? 0.f : -4.f;
    }
    // Right frame planes: 16x16 register transposes where possible, a plain loop for the rest.
    int xt = 0;
    if (nt == 16)
      for (; xt + 16 <= W; xt += 16) tr(Rs.at(xt, y), b.R.data() + r_off + xt, rs);
    for (; xt < W; ++xt) {
      const float* rv = Rs.at(xt, y);
      for (int t = 0; t < T; ++t) b.R[std::size_t(t) * rs + r_off + xt] = rv[t];
    }
    std::fill(b.col_s.begin(), b.col_s.begin() + r_len, -2.f);
    kernel::RowArgs a{Ls.at(0, y), b.Lbias.data(), b.R.data(), r_off, b.Rbias.data(),
                      w_pad, d_min, d_max, b.best_s.data(), b.best_d.data(), b.col_s.data(), b.col_d.data()};
    fn(a, nt, rs);
    const auto t1 = std::chrono::steady_clock::now();
    search_ns[y] = std::chrono::duration<double, std::nano>(t1 - t0).count();
    // Score threshold, left-right check and the three scores around each peak, on the ISA's
    // vectors; then the counts and the subpixel fit, exactly as the reference applies them.
    const std::size_t row0 = std::size_t(y) * W;
    kernel::PostArgs pa{Ls.at(0, y), Rs.at(0, y), Ls.valid.data() + row0, Rs.valid.data() + row0,
                        W, d_min, d_max, r_off, opt.lr_max_diff_px, float(opt.min_score),
                        b.best_s.data(), b.best_d.data(), b.col_s.data(), b.col_d.data(),
                        b.status.data(), b.s3.data()};
    post(pa, nt);
    float* disp = m.disparity.row(y);
    float* score = m.score.row(y);
    detail::RowCounts& c = rc[y];
    for (int x = 0; x < W; ++x) {
      switch (b.status[x]) {
        case kernel::kPostInvalid: continue;
        case kernel::kPostNone: break;
        case kernel::kPostLow: ++c.low_score; break;
        case kernel::kPostLr: ++c.lr_rejected; break;
        case kernel::kPostEdge: ++c.edge; break;
        default: {
          const float* s3 = b.s3.data() + 3 * x;
          disp[x] = float(b.best_d[x] + detail::subpixel_offset(opt.subpixel, s3[0], s3[1], s3[2]));
          score[x] = s3[1];
          ++c.matched;
        }
      }
      ++c.candidates;
    }
    post_ns[y] = std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t1).count();
  });
  for (int y = 0; y < H; ++y) {
    m.search_cpu_ms += search_ns[y] * 1e-6;
    m.post_cpu_ms += post_ns[y] * 1e-6;
  }
  detail::add_counts(rc, m);
  return m;
}

double measure_peak_gflops(Isa isa, int threads, double seconds) {
  float (*fn)(long, float) = isa == Isa::Avx512 ? kernel::fma_peak_avx512
                             : isa == Isa::Avx2 ? kernel::fma_peak_avx2
                                                : kernel::fma_peak_portable;
  const int LN = lanes(isa);
  constexpr int kAcc = 12;
  // Calibrate the iteration count on one thread, then run all threads at once.
  long iters = 1 << 16;
  for (;;) {
    const auto t0 = std::chrono::steady_clock::now();
    volatile float sink = fn(iters, 1.0f);
    (void)sink;
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (dt > 0.05) {
      iters = long(double(iters) * seconds / dt);
      break;
    }
    iters *= 4;
  }
  std::vector<std::thread> pool;
  std::atomic<float> sink{0};
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < threads; ++i)
    pool.emplace_back([&, i] { sink = sink + fn(iters, 1.0f + i); });
  for (auto& t : pool) t.join();
  const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return 2.0 * LN * kAcc * double(iters) * threads / dt * 1e-9;
}

}  // namespace sltwin::recon
