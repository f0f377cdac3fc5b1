// The fused full-search ZNCC row kernel, written once with GCC vector extensions and compiled
// per instruction set (zncc_avx512.cpp, zncc_avx2.cpp, zncc_portable.cpp). This header must
// stay free of library includes: each ISA's translation unit has its own copy of every function
// it uses, so no AVX-512 code can leak into a path that runs on an older CPU.
//
// One row's full search is the band of the small matrix product L(W x T) R(W x T)^T. A block of
// LANES left pixels keeps its T frame vectors in registers; each disparity then costs T fused
// multiply-adds against shifted right vectors. The row maximum (left->right match) and the
// column maximum (right->left match, for the left-right check) are both updated in the same
// pass, so the score matrix is never written. Disparities are visited in strides of LANES so
// that consecutive column updates touch disjoint memory (no store-to-load forwarding stalls).
#pragma once

#define SLTWIN_ARGS(...) __VA_ARGS__

namespace sltwin::recon::kernel {

template <int N> struct Vec;
template <> struct Vec<4> {
  typedef float f __attribute__((vector_size(16)));
  typedef int i __attribute__((vector_size(16)));
};
template <> struct Vec<8> {
  typedef float f __attribute__((vector_size(32)));
  typedef int i __attribute__((vector_size(32)));
};
template <> struct Vec<16> {
  typedef float f __attribute__((vector_size(64)));
  typedef int i __attribute__((vector_size(64)));
};

struct RowArgs {
  const float* L;      // L[x * NT + t], pixel-major (the normalised stack's own row), x in [0, w_pad)
  const float* Lbias;  // [w_pad]: 0 for a valid left pixel, -4 otherwise
  const float* R;      // R[t * RS + r_off + xr]
  int r_off;
  const float* Rbias;  // Rbias[r_off + xr]: 0 valid, -4 invalid or outside the image
  int w_pad;           // multiple of LANES; the caller picks RS >= r_off + w_pad + margin
  int d_min, d_max;
  float* best_s;       // [w_pad]; <= -2 where nothing valid was found
  int* best_d;
  float* col_s;        // col_s[r_off + xr], initialised to -2
  int* col_d;
};

// Everything below has internal linkage: each ISA's translation unit keeps its own copy, so
// the linker can never pick an AVX-512 build of a helper for the portable path.
namespace {

inline void transpose16(const float* src, float* dst, long dst_stride);

// Elementwise running maximum with its argument: where s beats best, take s and x.
template <class VF, class VI>
inline void keep_max(VF& best, VI& arg, VF s, VI x) {
  const VI m = s > best;
  best = m ? s : best;
  arg = m ? x : arg;
}

// Per left pixel of a block: the best of its LANES per-lane maxima (first lane wins ties).
// With 16 lanes the two LANES x LANES tables are transposed in registers and reduced
// elementwise; otherwise a plain loop.
template <int LANES>
inline void reduce_rows(const float (&row_s)[LANES][LANES], const int (&row_x)[LANES][LANES], int x0,
                        float* best_s, int* best_d) {
  if constexpr (LANES == 16) {
    typedef Vec<16>::f vf;
    typedef Vec<16>::i vi;
    alignas(64) float ts[16][16];
    alignas(64) float tx[16][16];
    transpose16(&row_s[0][0], &ts[0][0], 16);
    transpose16(reinterpret_cast<const float*>(&row_x[0][0]), &tx[0][0], 16);  // bit patterns
    vf bs;
    vi bx;
    __builtin_memcpy(&bs, ts[0], sizeof(vf));
    __builtin_memcpy(&bx, tx[0], sizeof(vi));
    for (int j = 1; j < 16; ++j) {
      vf s;
      vi x;
      __builtin_memcpy(&s, ts[j], sizeof(vf));
      __builtin_memcpy(&x, tx[j], sizeof(vi));
      keep_max(bs, bx, s, x);
    }
    vi i;
    for (int k = 0; k < 16; ++k) i[k] = x0 + k;
    const vi d = i - bx;
    // Where nothing beat the initial -2, the disparity is meaningless and best_s says so.
    __builtin_memcpy(best_s + x0, &bs, sizeof(vf));
    __builtin_memcpy(best_d + x0, &d, sizeof(vi));
  } else {
    for (int i = 0; i < LANES; ++i) {
      float bs = -2.0f;
      int bx = 0;
      for (int j = 0; j < LANES; ++j)
        if (row_s[i][j] > bs) {
          bs = row_s[i][j];
          bx = row_x[i][j];
        }
      best_s[x0 + i] = bs;
      best_d[x0 + i] = x0 + i - bx;
    }
  }
}

// The row kernel as a banded matrix product. A tile is LANES left pixels x0+i by LANES right
// pixels xr0+j: acc[i] (a vector over j) += L[t][x0+i] (broadcast) * R[t][xr0..] (one aligned
// load) for every frame t. Each tile costs LANES*NT fused multiply-adds, NT aligned vector loads
// and LANES*NT scalar broadcasts; nothing is shuffled. Tiles outside the disparity band are
// skipped, and the band edges are masked.
//   - Column maxima (right->left) are the elementwise max over the LANES accumulators, merged
//     into the row's column state with one aligned load and store per tile.
//   - Row maxima (left->right) are kept per lane, elementwise, across the tiles of a block and
//     reduced across lanes once per block.
// The score matrix is never written: only LANES x LANES scores exist at a time, in registers.
template <int LANES, int NT, int RS>
inline void zncc_row(const RowArgs& a) {
  typedef typename Vec<LANES>::f vf;
  typedef typename Vec<LANES>::i vi;
  constexpr int TL = LANES / 2;  // left rows per tile; a tile is TL x (2 LANES) scores
  const float* const Lp = a.L;
  const float* const Rp = a.R;
  const float* const Lb = a.Lbias;
  const float* const Rb = a.Rbias;
  float* const col_s = a.col_s;
  int* const col_d = a.col_d;
  const int r_off = a.r_off;  // multiple of LANES, so right tiles are aligned
  const int d_min = a.d_min, d_max = a.d_max;
  vi iota;
  for (int j = 0; j < LANES; ++j) iota[j] = j;
  const vi izero = iota - iota;
  const vf fzero{};
  const vf neg = fzero - 8.0f;
  alignas(64) float row_s[LANES][LANES];
  alignas(64) int row_x[LANES][LANES];
  // Merges one score vector (right pixels xr .. xr+LANES-1, left rows x .. by row) into the
  // column state.
  auto merge_column = [&](int xr, vf cbest, vi ci_left) {
    vf cs;
    vi cd;
    __builtin_memcpy(&cs, col_s + r_off + xr, sizeof(vf));
    __builtin_memcpy(&cd, col_d + r_off + xr, sizeof(vi));
    keep_max(cs, cd, cbest, ci_left - xr - iota);
    __builtin_memcpy(col_s + r_off + xr, &cs, sizeof(vf));
    __builtin_memcpy(col_d + r_off + xr, &cd, sizeof(vi));
  };
  for (int x0 = 0; x0 < a.w_pad; x0 += LANES) {
    for (int i = 0; i < LANES; ++i) {
      const vf init = fzero - 2.0f;
      __builtin_memcpy(row_s[i], &init, sizeof(vf));
      __builtin_memcpy(row_x[i], &izero, sizeof(vi));
    }
    for (int h = 0; h < 2; ++h) {
      const int xl = x0 + h * TL;  // first left pixel of this half block
      // Right tiles meeting the band: xr in [xl - d_max, xl + TL-1 - d_min].
      const int lo = xl - d_max, hi = xl + TL - 1 - d_min;
      int xr0 = lo >= 0 ? lo / LANES * LANES : -((-lo + LANES - 1) / LANES) * LANES;
      for (; xr0 <= hi; xr0 += 2 * LANES) {
        const float* r = Rp + r_off + xr0;
        vf acc0[TL], acc1[TL];
        {
          vf r0, r1;
          __builtin_memcpy(&r0, r, sizeof(vf));
          __builtin_memcpy(&r1, r + LANES, sizeof(vf));
          for (int i = 0; i < TL; ++i) {
            const float l = Lp[(xl + i) * NT];
            acc0[i] = l * r0;
            acc1[i] = l * r1;
          }
        }
        for (int t = 1; t < NT; ++t) {
          vf r0, r1;
          __builtin_memcpy(&r0, r + t * RS, sizeof(vf));
          __builtin_memcpy(&r1, r + t * RS + LANES, sizeof(vf));
          const float* l = Lp + xl * NT + t;
          for (int i = 0; i < TL; ++i) {
            const float li = l[i * NT];
            acc0[i] += li * r0;
            acc1[i] += li * r1;
          }
        }
        vf rb0, rb1;
        __builtin_memcpy(&rb0, Rb + r_off + xr0, sizeof(vf));
        __builtin_memcpy(&rb1, Rb + r_off + xr0 + LANES, sizeof(vf));
        // Disparity of (i, j) is xl + i - xr - j; tiles inside the band need no mask.
        const bool inside = xl - xr0 - (2 * LANES - 1) >= d_min && xl + (TL - 1) - xr0 <= d_max;
        vf c0 = neg, c1 = neg;
        vi i0 = iota - iota, i1 = iota - iota;
        for (int i = 0; i < TL; ++i) {
          vf s0 = acc0[i] + (rb0 + Lb[xl + i]);
          vf s1 = acc1[i] + (rb1 + Lb[xl + i]);
          if (!inside) {
            const vi dv = (xl + i - xr0) - iota;
            s0 = (dv >= d_min && dv <= d_max) ? s0 : neg;
            const vi dv1 = dv - LANES;
            s1 = (dv1 >= d_min && dv1 <= d_max) ? s1 : neg;
          }
          // Columns: best left row per right pixel.
          keep_max(c0, i0, s0, izero + (xl + i));
          keep_max(c1, i1, s1, izero + (xl + i));
          // Rows: the better of the two right vectors, then the running best per lane.
          const vi m01 = s1 > s0;
          const vf s = m01 ? s1 : s0;
          const vi sx = m01 ? (iota + (xr0 + LANES)) : (iota + xr0);
          const int row = h * TL + i;
          vf rs;
          vi rx;
          __builtin_memcpy(&rs, row_s[row], sizeof(vf));
          __builtin_memcpy(&rx, row_x[row], sizeof(vi));
          keep_max(rs, rx, s, sx);
          __builtin_memcpy(row_s[row], &rs, sizeof(vf));
          __builtin_memcpy(row_x[row], &rx, sizeof(vi));
        }
        merge_column(xr0, c0, i0);
        merge_column(xr0 + LANES, c1, i1);
      }
    }
    reduce_rows<LANES>(row_s, row_x, x0, a.best_s, a.best_d);
  }
}

// Transposes 16 pixel vectors of 16 frames (src, pixel-major) into 16 frame planes (dst, row t
// at dst + t * dst_stride): four stages of block swaps, 64 two-source shuffles.
inline void transpose16(const float* src, float* dst, long dst_stride) {
  typedef Vec<16>::f v;
  v r[16];
  for (int i = 0; i < 16; ++i) __builtin_memcpy(&r[i], src + 16 * i, sizeof(v));
#define SLTWIN_T_STAGE(S, LO, HI)                                    \
  for (int i = 0; i < 16; ++i)                                       \
    if (!(i & S)) {                                                  \
      const v a = r[i], b = r[i + S];                                \
      r[i] = __builtin_shufflevector(a, b, LO);                      \
      r[i + S] = __builtin_shufflevector(a, b, HI);                  \
    }
  SLTWIN_T_STAGE(8, SLTWIN_ARGS(0, 1, 2, 3, 4, 5, 6, 7, 16, 17, 18, 19, 20, 21, 22, 23),
                 SLTWIN_ARGS(8, 9, 10, 11, 12, 13, 14, 15, 24, 25, 26, 27, 28, 29, 30, 31))
  SLTWIN_T_STAGE(4, SLTWIN_ARGS(0, 1, 2, 3, 16, 17, 18, 19, 8, 9, 10, 11, 24, 25, 26, 27),
                 SLTWIN_ARGS(4, 5, 6, 7, 20, 21, 22, 23, 12, 13, 14, 15, 28, 29, 30, 31))
  SLTWIN_T_STAGE(2, SLTWIN_ARGS(0, 1, 16, 17, 4, 5, 20, 21, 8, 9, 24, 25, 12, 13, 28, 29),
                 SLTWIN_ARGS(2, 3, 18, 19, 6, 7, 22, 23, 10, 11, 26, 27, 14, 15, 30, 31))
  SLTWIN_T_STAGE(1, SLTWIN_ARGS(0, 16, 2, 18, 4, 20, 6, 22, 8, 24, 10, 26, 12, 28, 14, 30),
                 SLTWIN_ARGS(1, 17, 3, 19, 5, 21, 7, 23, 9, 25, 11, 27, 13, 29, 15, 31))
#undef SLTWIN_T_STAGE
  for (int t = 0; t < 16; ++t) __builtin_memcpy(dst + t * dst_stride, &r[t], sizeof(v));
}

// Reshuffles one raw row of up to 16 frames to time-major DN (16 per pixel, zero padded):
// 16 pixels at a time, loaded as 16 frame vectors and transposed in registers.
// sat[x] is set where any frame reaches max_dn. The tail (width % 16) is done per pixel.
inline void time_major_row16(const unsigned short* const* frames, int n_frames, int width, int max_dn,
                             unsigned short* out, unsigned char* sat) {
  typedef Vec<16>::f v16;
  typedef unsigned short u16v __attribute__((vector_size(32)));
  int x = 0;
  alignas(64) float block[256];
  alignas(64) float tblock[256];
  for (; x + 16 <= width; x += 16) {
    u16v mx{};
    for (int t = 0; t < 16; ++t) {
      v16 f{};
      if (t < n_frames) {
        u16v u;
        __builtin_memcpy(&u, frames[t] + x, sizeof(u));
        mx = u > mx ? u : mx;
        f = __builtin_convertvector(u, v16);
      }
      __builtin_memcpy(block + 16 * t, &f, sizeof(f));
    }
    transpose16(block, tblock, 16);
    for (int j = 0; j < 16; ++j) {
      v16 f;
      __builtin_memcpy(&f, tblock + 16 * j, sizeof(f));
      const u16v u = __builtin_convertvector(f, u16v);
      __builtin_memcpy(out + 16 * (long)(x + j), &u, sizeof(u));
      sat[x + j] = mx[j] >= max_dn;
    }
  }
  for (; x < width; ++x) {
    bool s = false;
    for (int t = 0; t < 16; ++t) {
      const unsigned short v = t < n_frames ? frames[t][x] : 0;
      out[16 * (long)x + t] = v;
      s = s || (t < n_frames && v >= max_dn);
    }
    sat[x] = s;
  }
}

// Rectification and temporal normalisation of one run of rectified pixels, for stacks of up
// to 16 frames. raw holds the raw frames time-major (16 DN per raw pixel, zero padded); each output pixel blends its 2x2 source runs with the look-up table's
// weights, subtracts the temporal mean and divides by the norm, all on 16-lane vectors.
// Sum of the 16 lanes by halving (a short dependency chain instead of 16 serial adds).
inline float hsum16(Vec<16>::f v) {
  typedef float v8 __attribute__((vector_size(32)));
  typedef float v4 __attribute__((vector_size(16)));
  const v8 a = __builtin_shufflevector(v, v, 0, 1, 2, 3, 4, 5, 6, 7) +
               __builtin_shufflevector(v, v, 8, 9, 10, 11, 12, 13, 14, 15);
  const v4 b = __builtin_shufflevector(a, a, 0, 1, 2, 3) + __builtin_shufflevector(a, a, 4, 5, 6, 7);
  return (b[0] + b[2]) + (b[1] + b[3]);
}

inline void remap_normalize_run16(const unsigned short* raw, int src_width, const int* index, const float* weight,
                                  const unsigned char* sat, int n, int frames, float min_ss, float* out,
                                  unsigned char* valid) {
  typedef Vec<16>::f v16;
  typedef Vec<16>::i i16;
  i16 lane;
  for (int t = 0; t < 16; ++t) lane[t] = t;
  const v16 zero{};
  const v16 mask = (lane < frames) ? zero + 1.0f : zero;
  const float inv_n = 1.0f / float(frames);
  for (int k = 0; k < n; ++k) {
    valid[k] = 0;
    const int s = index[k];
    if (s < 0 || sat[s] || sat[s + 1] || sat[s + src_width] || sat[s + src_width + 1]) {
      __builtin_memcpy(out + 16 * (long)k, &zero, sizeof(v16));  // invalid pixels read as zeros
      continue;
    }
    const float* w = weight + 4 * k;
    typedef unsigned short u16v __attribute__((vector_size(32)));
    u16v q00, q01, q10, q11;
    __builtin_memcpy(&q00, raw + 16 * (long)s, sizeof(u16v));
    __builtin_memcpy(&q01, raw + 16 * (long)(s + 1), sizeof(u16v));
    __builtin_memcpy(&q10, raw + 16 * (long)(s + src_width), sizeof(u16v));
    __builtin_memcpy(&q11, raw + 16 * (long)(s + src_width + 1), sizeof(u16v));
    const v16 p00 = __builtin_convertvector(q00, v16), p01 = __builtin_convertvector(q01, v16);
    const v16 p10 = __builtin_convertvector(q10, v16), p11 = __builtin_convertvector(q11, v16);
    const v16 v = w[0] * p00 + w[1] * p01 + w[2] * p10 + w[3] * p11;
    const float sum = hsum16(v);
    const v16 c = (v - sum * inv_n) * mask;
    const float ss = hsum16(c * c);
    if (!(ss >= min_ss) || ss <= 0) {
      __builtin_memcpy(out + 16 * (long)k, &zero, sizeof(v16));
      continue;
    }
    const v16 o = c * (1.0f / __builtin_sqrtf(ss));
    __builtin_memcpy(out + 16 * (long)k, &o, sizeof(v16));
    valid[k] = 1;
  }
}

// Register-resident FMA loop for measuring the machine's peak on this ISA: 2*LANES*ACC*iters FLOP.
template <int LANES>
inline float fma_peak_loop(long iters, float seed) {
  typedef typename Vec<LANES>::f vf;
  constexpr int ACC = 12;
  vf acc[ACC];
  const vf zero{};
  vf a = zero + seed, b = zero + 0.999999f;
  for (int k = 0; k < ACC; ++k) acc[k] = a + float(k);
  for (long i = 0; i < iters; ++i)
    for (int k = 0; k < ACC; ++k) acc[k] = acc[k] * b + a;
  float s = 0;
  for (int k = 0; k < ACC; ++k)
    for (int l = 0; l < LANES; ++l) s += acc[k][l];
  return s;
}

}  // namespace

}  // namespace sltwin::recon::kernel

// Each ISA translation unit defines these with its own suffix.
#define SLTWIN_ZNCC_DECLARE(SUFFIX)                                                        \
  namespace sltwin::recon::kernel {                                                        \
  void zncc_row_##SUFFIX(const RowArgs& a, int nt, int rs);                                \
  float fma_peak_##SUFFIX(long iters, float seed);                                         \
  int lanes_##SUFFIX();                                                                    \
  void remap_normalize_##SUFFIX(const unsigned short* raw, int src_width, const int* index, const float* weight, \
                                const unsigned char* sat, int n, int frames, float min_ss, float* out, \
                                unsigned char* valid);                                     \
  void transpose16_##SUFFIX(const float* src, float* dst, long dst_stride);               \
  void time_major_row16_##SUFFIX(const unsigned short* const* frames, int n_frames, int width, int max_dn, \
                                 unsigned short* out, unsigned char* sat);                          \
  }

#define SLTWIN_ZNCC_DEFINE(SUFFIX, LANES)                                                  \
  namespace sltwin::recon::kernel {                                                        \
  template <int NT>                                                                        \
  static void row_nt_##SUFFIX(const RowArgs& a, int rs) {                                  \
    if (rs == 1040) zncc_row<LANES, NT, 1040>(a);                                          \
    else if (rs == 2064) zncc_row<LANES, NT, 2064>(a);                                     \
    else zncc_row<LANES, NT, 4112>(a);                                                     \
  }                                                                                        \
  void zncc_row_##SUFFIX(const RowArgs& a, int nt, int rs) {                               \
    if (nt == 8) row_nt_##SUFFIX<8>(a, rs);                                                \
    else if (nt == 16) row_nt_##SUFFIX<16>(a, rs);                                         \
    else row_nt_##SUFFIX<32>(a, rs);                                                       \
  }                                                                                        \
  float fma_peak_##SUFFIX(long iters, float seed) { return fma_peak_loop<LANES>(iters, seed); } \
  int lanes_##SUFFIX() { return LANES; }                                                   \
  void remap_normalize_##SUFFIX(const unsigned short* raw, int src_width, const int* index, const float* weight, \
                                const unsigned char* sat, int n, int frames, float min_ss, float* out, \
                                unsigned char* valid) {                                    \
    remap_normalize_run16(raw, src_width, index, weight, sat, n, frames, min_ss, out, valid); \
  }                                                                                        \
  void transpose16_##SUFFIX(const float* src, float* dst, long dst_stride) {              \
    transpose16(src, dst, dst_stride);                                                     \
  }                                                                                        \
  void time_major_row16_##SUFFIX(const unsigned short* const* frames, int n_frames, int width, int max_dn, \
                                 unsigned short* out, unsigned char* sat) {                         \
    time_major_row16(frames, n_frames, width, max_dn, out, sat);                           \
  }                                                                                        \
  }

SLTWIN_ZNCC_DECLARE(avx512)
SLTWIN_ZNCC_DECLARE(avx2)
SLTWIN_ZNCC_DECLARE(portable)
