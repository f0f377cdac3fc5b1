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
  AlignedVector<float> Lbias, R, Rbias, best_s, col_s, seg_acc, second_s;
  AlignedVector<int> best_d, col_d, seg_arg;
  std::vector<unsigned char> status;
  std::vector<float> s3;
  // Raw-frame rows (match_fast_raw): the normalised left and right rows and their validity;
  // valid_lr counts valid left pixels (low 32 bits) and right pixels (high 32 bits).
  AlignedVector<float> Lrow, Rrow;
  std::vector<unsigned char> lok, rok;
  long valid_lr = 0;
};
}  // namespace

void detail::remap_normalize_row(Isa isa, const std::vector<ImageU16>& frames, const RemapLut& lut, int y,
                                 int max_dn, float min_ss, float* out, unsigned char* valid, const FrameGroups* groups) {
  auto fn = isa == Isa::Avx512 ? kernel::remap_normalize_avx512
            : isa == Isa::Avx2 ? kernel::remap_normalize_avx2
                               : kernel::remap_normalize_portable;
  const int n_frames = int(frames.size());
  if (n_frames > 16) throw std::logic_error("remap_normalize_row: at most 16 frames");
  const unsigned short* planes[16];
  for (int t = 0; t < n_frames; ++t) planes[t] = frames[t].data.data();
  const std::size_t i = std::size_t(y) * lut.width;
  const std::size_t g = std::size_t(y) * lut.groups_per_row();
  fn(planes, n_frames, lut.src_width, lut.index.data() + i, lut.w(0) + i, lut.w(1) + i, lut.w(2) + i, lut.w(3) + i,
     lut.group_base.data() + g, lut.group_perm.data() + 32 * g, lut.width, max_dn, min_ss, out, valid);
  if (groups)
    for (int x = 0; x < lut.width; ++x)
      if (valid[x] && !regroup(out + 16 * std::size_t(x), *groups)) valid[x] = 0;
}

void detail::depth_row(Isa isa, const kernel::DepthRowArgs& a) {
  auto fn = isa == Isa::Avx512 ? kernel::depth_row_avx512
            : isa == Isa::Avx2 ? kernel::depth_row_avx2
                               : kernel::depth_row_portable;
  fn(a);
}

namespace {
// One row pair as the row loop sees it: pixel-major normalised vectors (stride nt) and validity.
struct RowPair {
  const float *L = nullptr, *R = nullptr;
  const unsigned char *lok = nullptr, *rok = nullptr;
};

// Rows read in place from two normalised stacks.
struct StackRows {
  const NormalizedStack& Ls;
  const NormalizedStack& Rs;
  RowPair get(int y, RowBuffers&) const {
    const std::size_t i = std::size_t(y) * Ls.width;
    return {Ls.at(0, y), Rs.at(0, y), Ls.valid.data() + i, Rs.valid.data() + i};
  }
};

// Rows rectified and normalised on demand from the raw frames into per-thread buffers, so the
// normalised stacks never exist in memory.
struct RawRows {
  const detail::RawRowsInput& in;
  Isa isa;
  int W;
  RowPair get(int y, RowBuffers& b) const {
    if (b.Lrow.empty()) {
      // One lane block of zero padding past the row: the kernel reads whole blocks.
      b.Lrow.assign(std::size_t(W + 16) * 16, 0.f);
      b.Rrow.assign(std::size_t(W + 16) * 16, 0.f);
      b.lok.assign(W, 0);
      b.rok.assign(W, 0);
    }
    detail::remap_normalize_row(isa, *in.left, *in.lut_left, y, in.max_dn, in.min_ss, b.Lrow.data(), b.lok.data(),
                                in.groups);
    detail::remap_normalize_row(isa, *in.right, *in.lut_right, y, in.max_dn, in.min_ss, b.Rrow.data(), b.rok.data(),
                                in.groups);
    long n = 0;
    for (int x = 0; x < W; ++x) n += b.lok[x] + (long(b.rok[x]) << 32);
    b.valid_lr += n;
    return {b.Lrow.data(), b.Rrow.data(), b.lok.data(), b.rok.data()};
  }
};

template <class Source>
MatchResult match_rows(const Source& src, int W, int H, int T, int nt, int d_min, int d_max, const ReconOptions& opt,
                       Isa isa, long* valid_left, long* valid_right, const detail::RowDone* row_done) {
  if (!isa_supported(isa)) throw std::runtime_error(std::string("ISA not supported: ") + isa_name(isa));
  if (T > 32) throw std::runtime_error("the fast ZNCC engine supports at most 32 frames");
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
  // Gross-error detection: segments of right pixels (kernel_args.h); enough of them for any
  // block's reach, d_max - d_min + 5 LANES.
  const int seg = opt.ambiguity_segment_px;
  if (seg < 0 || seg % 32) throw std::logic_error("ambiguity_segment_px must be a multiple of 32");
  const int seg_count = seg > 0 ? (d_max - d_min + 5 * 16) / seg + 3 : 0;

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
    if (seg > 0) {
      b.seg_acc.assign(std::size_t(seg_count) * LN * LN, -2.f);
      b.seg_arg.assign(std::size_t(seg_count) * LN * LN, 0);
      b.second_s.assign(w_pad, -2.f);
    }
    return b;
  });
  std::vector<double> rect_ns(H, 0), search_ns(H, 0), post_ns(H, 0);
  tbb::parallel_for(0, H, [&](int y) {
    RowBuffers& b = tls.local();
    const auto tr0 = std::chrono::steady_clock::now();
    const RowPair p = src.get(y, b);
    const auto t0 = std::chrono::steady_clock::now();
    rect_ns[y] = std::chrono::duration<double, std::nano>(t0 - tr0).count();
    // Every entry the kernel reads is rewritten for each row: padding stays zero (frames t >= T,
    // x outside the image) and biased out (-4) from the first use of the buffers. Invalid
    // pixels of the normalised stack are stored as zeros.
    for (int x = 0; x < W; ++x) {
      b.Lbias[x] = p.lok[x] ? 0.f : -4.f;
      b.Rbias[r_off + x] = p.rok[x] ? 0.f : -4.f;
    }
    // Right frame planes: 16x16 register transposes where possible, a plain loop for the rest.
    int xt = 0;
    if (nt == 16)
      for (; xt + 16 <= W; xt += 16) tr(p.R + std::size_t(xt) * nt, b.R.data() + r_off + xt, rs);
    for (; xt < W; ++xt) {
      const float* rv = p.R + std::size_t(xt) * nt;
      for (int t = 0; t < T; ++t) b.R[std::size_t(t) * rs + r_off + xt] = rv[t];
    }
    std::fill(b.col_s.begin(), b.col_s.begin() + r_len, -2.f);
    kernel::RowArgs a{p.L, b.Lbias.data(), b.R.data(), r_off, b.Rbias.data(),
                      w_pad, d_min, d_max, b.best_s.data(), b.best_d.data(), b.col_s.data(), b.col_d.data()};
    if (seg > 0) {
      a.seg_px = seg;
      a.seg_count = seg_count;
      a.seg_acc = b.seg_acc.data();
      a.seg_arg = b.seg_arg.data();
      a.second_s = b.second_s.data();
    }
    fn(a, nt, rs);
    const auto t1 = std::chrono::steady_clock::now();
    search_ns[y] = std::chrono::duration<double, std::nano>(t1 - t0).count();
    // Score threshold, left-right check and the three scores around each peak, on the ISA's
    // vectors; then the counts and the subpixel fit, exactly as the reference applies them.
    kernel::PostArgs pa{p.L, p.R, p.lok, p.rok,
                        W, d_min, d_max, r_off, opt.lr_max_diff_px, float(opt.min_score),
                        b.best_s.data(), b.best_d.data(), b.col_s.data(), b.col_d.data(),
                        b.status.data(), b.s3.data()};
    if (seg > 0) {
      pa.second_s = b.second_s.data();
      pa.margin = float(opt.ambiguity_margin);
    }
    post(pa, nt);
    float* disp = m.disparity.row(y);
    float* score = m.score.row(y);
    detail::RowCounts& c = rc[y];
    for (int x = 0; x < W; ++x) {
      switch (b.status[x]) {
        case kernel::kPostInvalid: continue;
        case kernel::kPostNone: break;
        case kernel::kPostLow: ++c.low_score; break;
        case kernel::kPostAmbiguous: ++c.ambiguous; break;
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
    if (row_done && *row_done) (*row_done)(y, disp);
  });
  for (int y = 0; y < H; ++y) {
    m.rectify_cpu_ms += rect_ns[y] * 1e-6;
    m.search_cpu_ms += search_ns[y] * 1e-6;
    m.post_cpu_ms += post_ns[y] * 1e-6;
  }
  detail::add_counts(rc, m);
  long lr = 0;
  for (const RowBuffers& b : tls) lr += b.valid_lr;
  if (valid_left) *valid_left = lr & 0xffffffffL;
  if (valid_right) *valid_right = lr >> 32;
  return m;
}
}  // namespace

MatchResult match_fast(const NormalizedStack& Ls, const NormalizedStack& Rs, int d_min, int d_max,
                       const ReconOptions& opt, Isa isa) {
  return match_rows(StackRows{Ls, Rs}, Ls.width, Ls.height, Ls.frames, Ls.stride, d_min, d_max, opt, isa, nullptr,
                    nullptr, nullptr);
}

MatchResult detail::match_fast_raw(const detail::RawRowsInput& in, int d_min, int d_max, const ReconOptions& opt, Isa isa,
                           long& valid_left, long& valid_right, const RowDone& row_done) {
  const int W = in.lut_left->width, H = in.lut_left->height;
  return match_rows(RawRows{in, isa, W}, W, H, int(in.left->size()), 16, d_min, d_max, opt, isa, &valid_left,
                    &valid_right, &row_done);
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
