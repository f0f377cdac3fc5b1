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
#if defined(__AVX512F__)
// Always-inline intrinsics only: no out-of-line symbols. GCC 12 reports its own
// _mm512_undefined_* placeholders as maybe-uninitialised (GCC bug 105593).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>
#pragma GCC diagnostic pop
#endif

#define SLTWIN_ARGS(...) __VA_ARGS__

#include "kernel_args.h"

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
// Floor division by a positive d.
inline int floor_div(int a, int d) { return a >= 0 ? a / d : -((-a + d - 1) / d); }

// Largest lane of a 4-, 8- or 16-lane vector.
inline float hmax(Vec<4>::f v) {
  const float a = v[0] > v[1] ? v[0] : v[1], b = v[2] > v[3] ? v[2] : v[3];
  return a > b ? a : b;
}
inline float hmax(Vec<8>::f v) {
  const Vec<4>::f lo = __builtin_shufflevector(v, v, 0, 1, 2, 3), hi = __builtin_shufflevector(v, v, 4, 5, 6, 7);
  return hmax(Vec<4>::f(hi > lo ? hi : lo));
}
inline float hmax(Vec<16>::f v) {
  const Vec<8>::f lo = __builtin_shufflevector(v, v, 0, 1, 2, 3, 4, 5, 6, 7),
                  hi = __builtin_shufflevector(v, v, 8, 9, 10, 11, 12, 13, 14, 15);
  return hmax(Vec<8>::f(hi > lo ? hi : lo));
}

template <int LANES, int NT, int RS, bool SEG>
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
  const int G = a.seg_px;
  // A tile start rounded down to a multiple of `to` (a power of two).
  auto align_down = [](int v, int to) { return v >= 0 ? v / to * to : -((-v + to - 1) / to) * to; };
  // Gross-error detection keeps the row maxima per segment of right pixels. Tiles then start at
  // multiples of 2 LANES (one more masked tile at most), so that with G a multiple of 2 LANES
  // each tile lies in one segment; a half block's tiles visit the segments in order, so the
  // running row maxima are those of the current segment, stored when the next one begins.
  constexpr int kAlign = SEG ? 2 * LANES : LANES;
  for (int x0 = 0; x0 < a.w_pad; x0 += LANES) {
    for (int i = 0; i < LANES; ++i) {
      const vf init = fzero - 2.0f;
      __builtin_memcpy(row_s[i], &init, sizeof(vf));
      __builtin_memcpy(row_x[i], &izero, sizeof(vi));
    }
    // Segments this block's tiles reach: from the first tile of its first half to the end of
    // the last tile of its second half.
    // Each half stores the contiguous segments [seg_first[h], seg_last[h]] for its rows.
    int k_lo = 0, seg_first[2] = {0, 0}, seg_last[2] = {-1, -1};
    if constexpr (SEG) k_lo = floor_div(align_down(x0 - a.d_max, kAlign), G);
    // Stores rows h * TL .. of the running maxima as segment k's and restarts them.
    auto flush = [&](int h, int k) {
      const vf init = fzero - 2.0f;
      for (int i = h * TL; i < h * TL + TL; ++i) {
        __builtin_memcpy(a.seg_acc + (k * LANES + i) * LANES, row_s[i], sizeof(vf));
        __builtin_memcpy(a.seg_arg + (k * LANES + i) * LANES, row_x[i], sizeof(vi));
        __builtin_memcpy(row_s[i], &init, sizeof(vf));
        __builtin_memcpy(row_x[i], &izero, sizeof(vi));
      }
    };
    for (int h = 0; h < 2; ++h) {
      const int xl = x0 + h * TL;  // first left pixel of this half block
      // Right tiles meeting the band: xr in [xl - d_max, xl + TL-1 - d_min].
      const int lo = xl - d_max, hi = xl + TL - 1 - d_min;
      int xr0 = align_down(lo, kAlign);
      int k_cur = SEG ? floor_div(xr0, G) - k_lo : 0;
      seg_first[h] = k_cur;
      for (; xr0 <= hi; xr0 += 2 * LANES) {
        if constexpr (SEG) {
          const int k = floor_div(xr0, G) - k_lo;
          if (k != k_cur) {
            flush(h, k_cur);
            k_cur = k;
          }
        }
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
      if constexpr (SEG) {
        flush(h, k_cur);
        seg_last[h] = k_cur;
      }
    }
    if constexpr (SEG) {
      // The row maxima from the segments' in tile order (the earlier wins a tie, as in the
      // running maximum), then the best match as without segments.
      for (int i = 0; i < LANES; ++i) {
        const int h = i / TL;
        vf rs;
        vi rx;
        __builtin_memcpy(&rs, a.seg_acc + (seg_first[h] * LANES + i) * LANES, sizeof(vf));
        __builtin_memcpy(&rx, a.seg_arg + (seg_first[h] * LANES + i) * LANES, sizeof(vi));
        for (int k = seg_first[h] + 1; k <= seg_last[h]; ++k) {
          vf v;
          vi vx;
          __builtin_memcpy(&v, a.seg_acc + (k * LANES + i) * LANES, sizeof(vf));
          __builtin_memcpy(&vx, a.seg_arg + (k * LANES + i) * LANES, sizeof(vi));
          keep_max(rs, rx, v, vx);
        }
        __builtin_memcpy(row_s[i], &rs, sizeof(vf));
        __builtin_memcpy(row_x[i], &rx, sizeof(vi));
      }
    }
    reduce_rows<LANES>(row_s, row_x, x0, a.best_s, a.best_d);
    if constexpr (SEG) {
      // The second peak: the best over the segments two or more away from the best match's.
      for (int i = 0; i < LANES; ++i) {
        const int x = x0 + i;
        const int kb = floor_div(x - a.best_d[x], G) - k_lo;
        vf m = fzero - 2.0f;
        for (int k = seg_first[i / TL]; k <= seg_last[i / TL]; ++k) {
          if (k >= kb - 1 && k <= kb + 1) continue;
          vf v;
          __builtin_memcpy(&v, a.seg_acc + (k * LANES + i) * LANES, sizeof(vf));
          m = v > m ? v : m;
        }
        a.second_s[x] = hmax(m);
      }
    }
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

// Sum of the lanes of a 4-, 8- or 16-lane vector by halving (a short dependency chain).
inline float hsum(Vec<4>::f v) { return (v[0] + v[2]) + (v[1] + v[3]); }
inline float hsum(Vec<8>::f v) {
  return hsum(Vec<4>::f(__builtin_shufflevector(v, v, 0, 1, 2, 3) + __builtin_shufflevector(v, v, 4, 5, 6, 7)));
}
inline float hsum(Vec<16>::f v) {
  return hsum(Vec<8>::f(__builtin_shufflevector(v, v, 0, 1, 2, 3, 4, 5, 6, 7) +
                        __builtin_shufflevector(v, v, 8, 9, 10, 11, 12, 13, 14, 15)));
}

// One rectified pixel from the planar raw frames (up to 16), scalar: the bilinear blend of its
// 2x2 taps per frame, the temporal mean (frames summed in order), centring, the sum of squares;
// saturation in any frame of any tap, or a modulation below min_ss, gives zeros and invalid.
inline void remap_normalize_pixel(const unsigned short* const* frames, int n_frames, int src_width, int s,
                                  const float (&w)[4], int max_dn, float min_ss, float* out, unsigned char* valid) {
  float v[16] = {};
  float sum = 0;
  int mx = 0;
  if (s >= 0) {
    for (int t = 0; t < n_frames; ++t) {
      const unsigned short* f = frames[t] + s;
      const int q00 = f[0], q01 = f[1], q10 = f[src_width], q11 = f[src_width + 1];
      const int m0 = q00 > q01 ? q00 : q01, m1 = q10 > q11 ? q10 : q11;
      mx = m0 > mx ? m0 : mx;
      mx = m1 > mx ? m1 : mx;
      v[t] = w[0] * float(q00) + w[1] * float(q01) + w[2] * float(q10) + w[3] * float(q11);
      sum += v[t];
    }
  }
  const float mean = sum / float(n_frames);
  float ss = 0;
  for (int t = 0; t < n_frames; ++t) {
    v[t] -= mean;
    ss += v[t] * v[t];
  }
  const bool ok = s >= 0 && mx < max_dn && ss >= min_ss && ss > 0;
  const float inv = ok ? 1.0f / __builtin_sqrtf(ss) : 0.f;
  for (int t = 0; t < 16; ++t) out[t] = t < n_frames ? v[t] * inv : 0.f;
  *valid = ok;
}

// Rectification and temporal normalisation of one rectified row straight from the planar raw
// frames (up to 16), writing the pixel-major output (16 floats per pixel) and validity.
// Groups of 16 output pixels whose taps lie in two adjacent raw rows and a 32-pixel window
// (the table's group_base >= 0; nearly all of them) run on 16-lane vectors: per frame three
// 32-pixel row loads and two two-source 16-bit permutes fetch all four taps of all 16 pixels
// (lanes 0-15 the left taps, 16-31 the right ones), then blend, mean, centring and norm run
// lane-wise and a register transpose writes the pixel-major output. Other groups, and ISAs
// without 16-bit permutes, use the scalar pixel path, which computes the same expressions.
template <int LANES>
inline void remap_normalize_row(const unsigned short* const* frames, int n_frames, int src_width, const int* index,
                                const float* w00, const float* w01, const float* w10, const float* w11,
                                const int* group_base, const unsigned short* group_perm, int n, int max_dn,
                                float min_ss, float* out, unsigned char* valid) {
  for (int k0 = 0, g = 0; k0 < n; k0 += 16, ++g) {
    const int m_lanes = n - k0 < 16 ? n - k0 : 16;
#if defined(__AVX512BW__)
    if constexpr (LANES == 16) {
      const int base = group_base[g];
      if (base >= 0) {
        typedef Vec<16>::f vf;
        typedef Vec<16>::i vi;
        typedef unsigned short u32x16 __attribute__((vector_size(64)));
        typedef unsigned short u16x16 __attribute__((vector_size(32)));
        const vf zero{};
        vf a0 = zero, a1 = zero, a2 = zero, a3 = zero;
        vi idx{};
        if (m_lanes == 16) {
          __builtin_memcpy(&a0, w00 + k0, sizeof a0);
          __builtin_memcpy(&a1, w01 + k0, sizeof a1);
          __builtin_memcpy(&a2, w10 + k0, sizeof a2);
          __builtin_memcpy(&a3, w11 + k0, sizeof a3);
          __builtin_memcpy(&idx, index + k0, sizeof idx);
        } else {
          idx -= 1;
          for (int j = 0; j < m_lanes; ++j) {
            a0[j] = w00[k0 + j];
            a1[j] = w01[k0 + j];
            a2[j] = w10[k0 + j];
            a3[j] = w11[k0 + j];
            idx[j] = index[k0 + j];
          }
        }
        u32x16 perm;
        __builtin_memcpy(&perm, group_perm + 32 * long(g), sizeof perm);
        u32x16 mx{};
        vf v[16];
        vf sum = zero;
        for (int t = 0; t < n_frames; ++t) {
          const unsigned short* f = frames[t] + base;
          // The raw row the next rectified row adds (rows are taken in order by each thread).
          __builtin_prefetch(f + 3 * src_width + 32);
          u32x16 A, B, C;
          __builtin_memcpy(&A, f, sizeof A);
          __builtin_memcpy(&B, f + src_width, sizeof B);
          __builtin_memcpy(&C, f + 2 * src_width, sizeof C);
#if defined(__clang__)
          // The same two-source permutation of the 32 16-bit lanes (index bit 5 picks the source).
          const u32x16 top = (u32x16)_mm512_permutex2var_epi16((__m512i)A, (__m512i)perm, (__m512i)B);
          const u32x16 bot = (u32x16)_mm512_permutex2var_epi16((__m512i)B, (__m512i)perm, (__m512i)C);
#else
          const u32x16 top = __builtin_shuffle(A, B, perm);  // (x0, y0) | (x0 + 1, y0)
          const u32x16 bot = __builtin_shuffle(B, C, perm);  // (x0, y0 + 1) | (x0 + 1, y0 + 1)
#endif
          mx = top > mx ? top : mx;
          mx = bot > mx ? bot : mx;
          // Zero-extend each 16-pixel half to 32 bits and convert (one instruction each way).
          const __m512i T = (__m512i)top, Bt = (__m512i)bot;
          const vf p00 = (vf)_mm512_cvtepi32_ps(_mm512_cvtepu16_epi32(_mm512_castsi512_si256(T)));
          const vf p01 = (vf)_mm512_cvtepi32_ps(_mm512_cvtepu16_epi32(_mm512_extracti64x4_epi64(T, 1)));
          const vf p10 = (vf)_mm512_cvtepi32_ps(_mm512_cvtepu16_epi32(_mm512_castsi512_si256(Bt)));
          const vf p11 = (vf)_mm512_cvtepi32_ps(_mm512_cvtepu16_epi32(_mm512_extracti64x4_epi64(Bt, 1)));
          v[t] = a0 * p00 + a1 * p01 + a2 * p10 + a3 * p11;
          sum += v[t];
        }
        const u16x16 mlo = __builtin_shufflevector(mx, mx, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        const u16x16 mhi =
            __builtin_shufflevector(mx, mx, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31);
        const vi m32 = __builtin_convertvector(mlo > mhi ? mlo : mhi, vi);
        const vf mean = sum / float(n_frames);
        vf ss = zero;
        for (int t = 0; t < n_frames; ++t) {
          v[t] -= mean;
          ss += v[t] * v[t];
        }
        const vi ok = (idx >= 0) & (m32 < max_dn) & (ss >= min_ss) & (ss > zero);
        const vf root = (vf)_mm512_sqrt_ps((__m512)ss);
        const vf inv = ok ? (zero + 1.0f) / root : zero;
        alignas(64) float block[16][16];
        for (int t = 0; t < 16; ++t) {
          const vf o = t < n_frames ? v[t] * inv : zero;
          __builtin_memcpy(block[t], &o, sizeof o);
        }
        float* dst = out + 16 * long(k0);
        if (m_lanes == 16) {
          transpose16(&block[0][0], dst, 16);
        } else {
          alignas(64) float tb[16][16];
          transpose16(&block[0][0], &tb[0][0], 16);
          __builtin_memcpy(dst, tb, sizeof(float) * 16 * m_lanes);
        }
        for (int j = 0; j < m_lanes; ++j) valid[k0 + j] = ok[j] != 0;
        continue;
      }
    }
#else
    (void)group_base;
    (void)group_perm;
#endif
    for (int j = 0; j < m_lanes; ++j) {
      const int k = k0 + j;
      const float w[4] = {w00[k], w01[k], w10[k], w11[k]};
      remap_normalize_pixel(frames, n_frames, src_width, index[k], w, max_dn, min_ss, out + 16 * long(k), valid + k);
    }
  }
}

// Dot products of one left vector with three right vectors (NT floats each), on LANES-wide
// vectors with the partial sums reduced at the end.
template <int LANES, int NT>
inline void dot3(const float* l, const float* r0, const float* r1, const float* r2, float* out) {
  typedef typename Vec<LANES>::f vf;
  constexpr int C = NT < LANES ? NT : LANES;  // chunk: NT is 8, 16 or 32; LANES 4, 8 or 16
  typedef typename Vec<C>::f vc;
  vc a0{}, a1{}, a2{};
  for (int t = 0; t < NT; t += C) {
    vc x, y0, y1, y2;
    __builtin_memcpy(&x, l + t, sizeof x);
    __builtin_memcpy(&y0, r0 + t, sizeof x);
    __builtin_memcpy(&y1, r1 + t, sizeof x);
    __builtin_memcpy(&y2, r2 + t, sizeof x);
    a0 += x * y0;
    a1 += x * y1;
    a2 += x * y2;
  }
  (void)sizeof(vf);
  out[0] = hsum(a0);
  out[1] = hsum(a1);
  out[2] = hsum(a2);
}

template <int LANES, int NT>
inline void post_row(const PostArgs& a) {
  for (int x = 0; x < a.W; ++x) {
    unsigned char st;
    if (!a.lok[x]) {
      st = kPostInvalid;
    } else {
      const float s = a.best_s[x];
      const int d = a.best_d[x];
      const int xr = x - d;
      if (!(s > -2.f)) {
        st = kPostNone;
      } else if (s < a.min_score) {
        st = kPostLow;
      } else if (a.second_s && a.second_s[x] > s - a.margin) {
        st = kPostAmbiguous;
      } else if (!(a.col_s[a.r_off + xr] > -2.f) || a.col_d[a.r_off + xr] - d > a.lr_max ||
                 d - a.col_d[a.r_off + xr] > a.lr_max) {
        st = kPostLr;
      } else if (d - 1 < a.d_min || d + 1 > a.d_max || xr - 1 < 0 || xr + 1 >= a.W || !a.rok[xr - 1] ||
                 !a.rok[xr + 1]) {
        st = kPostEdge;  // d-1 is right pixel xr+1, d+1 is xr-1
      } else {
        st = kPostOk;
        dot3<LANES, NT>(a.L + long(x) * NT, a.R + long(xr + 1) * NT, a.R + long(xr) * NT, a.R + long(xr - 1) * NT,
                        a.s3 + 3 * x);
      }
    }
    a.status[x] = st;
  }
}

// Depth on one raw row: see DepthRowArgs (kernel_args.h).
template <int LANES>
inline void depth_row(const DepthRowArgs& a) {
  const float nan = __builtin_nanf("");
  int u0 = 0;
#if defined(__AVX512F__)
  if constexpr (LANES == 16) {
    typedef Vec<16>::f vf;
    typedef Vec<16>::i vi;
    const vf zero{};
    const vi W = vi{} + a.W, H = vi{} + a.H;
    for (; u0 + 16 <= a.n; u0 += 16) {
      vi x0, y0;
      vf fx, fy, zn;
      __builtin_memcpy(&x0, a.x0 + u0, sizeof x0);
      __builtin_memcpy(&y0, a.y0 + u0, sizeof y0);
      __builtin_memcpy(&fx, a.fx + u0, sizeof fx);
      __builtin_memcpy(&fy, a.fy + u0, sizeof fy);
      __builtin_memcpy(&zn, a.znum + u0, sizeof zn);
      const vi in = x0 != a.outside;
      const vf w[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
      vf wsum = zero, dsum = zero, dlo = zero + 1e30f, dhi = zero - 1e30f;
      for (int k = 0; k < 4; ++k) {
        const vi xx = x0 + (k & 1), yy = y0 + (k >> 1);
        const vi m = in & (xx >= 0) & (xx < W) & (yy >= 0) & (yy < H);
        const vi idx = m ? yy * W + xx : vi{};
        const __mmask16 km = _mm512_test_epi32_mask((__m512i)m, (__m512i)m);
        const vf d = (vf)_mm512_mask_i32gather_ps(_mm512_set1_ps(nan), km, (__m512i)idx, a.disparity, 4);
        const vi ok = d == d;
        wsum += ok ? w[k] : zero;
        dsum += ok ? w[k] * d : zero;
        dlo = ok ? (d < dlo ? d : dlo) : dlo;
        dhi = ok ? (d > dhi ? d : dhi) : dhi;
      }
      const vf z = zn / (a.qa * (dsum / wsum) + a.qb);
      const vi good = in & (wsum >= 0.5f) & (dhi - dlo <= 1.0f) & (z > zero);
      const vf o = good ? z : zero;
      __builtin_memcpy(a.out + u0, &o, sizeof o);
    }
  }
#endif
  for (int u = u0; u < a.n; ++u) {
    if (a.x0[u] == a.outside) continue;
    const int x0 = a.x0[u], y0 = a.y0[u];
    const float fx = a.fx[u], fy = a.fy[u];
    auto tap = [&](int xx, int yy) {
      return xx >= 0 && xx < a.W && yy >= 0 && yy < a.H ? a.disparity[long(yy) * a.W + xx] : nan;
    };
    const float d[4] = {tap(x0, y0), tap(x0 + 1, y0), tap(x0, y0 + 1), tap(x0 + 1, y0 + 1)};
    const float w[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
    float wsum = 0, dsum = 0, dlo = 1e30f, dhi = -1e30f;
    for (int k = 0; k < 4; ++k) {
      const bool ok = d[k] == d[k];
      wsum += ok ? w[k] : 0.f;
      dsum += ok ? w[k] * d[k] : 0.f;
      dlo = ok ? (d[k] < dlo ? d[k] : dlo) : dlo;
      dhi = ok ? (d[k] > dhi ? d[k] : dhi) : dhi;
    }
    if (wsum < 0.5f || dhi - dlo > 1.0f) continue;
    const float z = a.znum[u] / (a.qa * (dsum / wsum) + a.qb);
    if (z > 0) a.out[u] = z;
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
  void post_row_##SUFFIX(const PostArgs& a, int nt);                                       \
  float fma_peak_##SUFFIX(long iters, float seed);                                         \
  int lanes_##SUFFIX();                                                                    \
  void remap_normalize_##SUFFIX(const unsigned short* const* frames, int n_frames, int src_width, const int* index, \
                                const float* w00, const float* w01, const float* w10, const float* w11,           \
                                const int* group_base, const unsigned short* group_perm, int n, int max_dn,        \
                                float min_ss, float* out, unsigned char* valid);             \
  void transpose16_##SUFFIX(const float* src, float* dst, long dst_stride);               \
  void depth_row_##SUFFIX(const DepthRowArgs& a);                                          \
  }

#define SLTWIN_ZNCC_DEFINE(SUFFIX, LANES)                                                  \
  namespace sltwin::recon::kernel {                                                        \
  template <int NT, bool SEG>                                                              \
  static void row_seg_##SUFFIX(const RowArgs& a, int rs) {                                 \
    if (rs == 1040) zncc_row<LANES, NT, 1040, SEG>(a);                                     \
    else if (rs == 2064) zncc_row<LANES, NT, 2064, SEG>(a);                                \
    else zncc_row<LANES, NT, 4112, SEG>(a);                                                \
  }                                                                                        \
  template <int NT>                                                                        \
  static void row_nt_##SUFFIX(const RowArgs& a, int rs) {                                  \
    if (a.seg_px > 0) row_seg_##SUFFIX<NT, true>(a, rs);                                   \
    else row_seg_##SUFFIX<NT, false>(a, rs);                                               \
  }                                                                                        \
  void zncc_row_##SUFFIX(const RowArgs& a, int nt, int rs) {                               \
    if (nt == 8) row_nt_##SUFFIX<8>(a, rs);                                                \
    else if (nt == 16) row_nt_##SUFFIX<16>(a, rs);                                         \
    else row_nt_##SUFFIX<32>(a, rs);                                                       \
  }                                                                                        \
  void post_row_##SUFFIX(const PostArgs& a, int nt) {                                      \
    if (nt == 8) post_row<LANES, 8>(a);                                                    \
    else if (nt == 16) post_row<LANES, 16>(a);                                             \
    else post_row<LANES, 32>(a);                                                           \
  }                                                                                        \
  float fma_peak_##SUFFIX(long iters, float seed) { return fma_peak_loop<LANES>(iters, seed); } \
  int lanes_##SUFFIX() { return LANES; }                                                   \
  void remap_normalize_##SUFFIX(const unsigned short* const* frames, int n_frames, int src_width, const int* index, \
                                const float* w00, const float* w01, const float* w10, const float* w11,           \
                                const int* group_base, const unsigned short* group_perm, int n, int max_dn,        \
                                float min_ss, float* out, unsigned char* valid) {            \
    remap_normalize_row<LANES>(frames, n_frames, src_width, index, w00, w01, w10, w11, group_base, group_perm, n, \
                               max_dn, min_ss, out, valid);                                \
  }                                                                                        \
  void transpose16_##SUFFIX(const float* src, float* dst, long dst_stride) {              \
    transpose16(src, dst, dst_stride);                                                     \
  }                                                                                        \
  void depth_row_##SUFFIX(const DepthRowArgs& a) { depth_row<LANES>(a); }                  \
  }

SLTWIN_ZNCC_DECLARE(avx512)
SLTWIN_ZNCC_DECLARE(avx2)
SLTWIN_ZNCC_DECLARE(portable)
