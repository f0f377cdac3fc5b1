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
  const float* L;      // L[t * RS + x], x in [0, w_pad)
  const float* Lbias;  // [w_pad]: 0 for a valid left pixel, -4 otherwise
  const float* R;      // R[t * RS + r_off + xr]
  int r_off;
  const float* Rbias;  // Rbias[r_off + xr]: 0 valid, -4 invalid or outside the image
  int w_pad;           // multiple of LANES; the caller picks RS >= r_off + w_pad + margin
  int d_min, d_max;
  float* best_s;       // [w_pad]
  int* best_d;
  float* col_s;        // col_s[r_off + xr], initialised to -2
  int* col_d;
};

// One disparity step for a block: the score of LANES left pixels against the right pixels
// x - d, with the row stride RS known at compile time so every frame's load is one
// base+displacement address (no register pressure from T strides).
template <int LANES, int NT, int RS>
inline typename Vec<LANES>::f block_score(const typename Vec<LANES>::f* Lv, const float* r) {
  typedef typename Vec<LANES>::f vf;
  vf acc[4], rv;
  for (int k = 0; k < 4; ++k) {
    __builtin_memcpy(&rv, r + k * RS, sizeof(vf));
    acc[k] = Lv[k] * rv;
  }
  for (int t = 4; t < NT; ++t) {
    __builtin_memcpy(&rv, r + t * RS, sizeof(vf));
    acc[t & 3] += Lv[t] * rv;  // four partial sums keep the FMA chains short
  }
  return (acc[0] + acc[1]) + (acc[2] + acc[3]);
}

template <int LANES>
inline void update_column(float* col_s, int* col_d, int xr, typename Vec<LANES>::f s, int d) {
  typedef typename Vec<LANES>::f vf;
  typedef typename Vec<LANES>::i vi;
  vf cs;
  vi cd;
  __builtin_memcpy(&cs, col_s + xr, sizeof(vf));
  __builtin_memcpy(&cd, col_d + xr, sizeof(vi));
  const vi cm = s > cs;
  cs = cm ? s : cs;
  cd = cm ? (cd - cd + d) : cd;
  __builtin_memcpy(col_s + xr, &cs, sizeof(vf));
  __builtin_memcpy(col_d + xr, &cd, sizeof(vi));
}

// Row and column planes of L and R have the compile-time stride RS (floats).
template <int LANES, int NT, int RS>
inline void zncc_row(const RowArgs& a) {
  typedef typename Vec<LANES>::f vf;
  typedef typename Vec<LANES>::i vi;
  // Local copies: the column stores could otherwise alias the argument struct.
  const float* const Lp = a.L;
  const float* const Rp = a.R;
  const float* const Lb = a.Lbias;
  const float* const Rb = a.Rbias;
  float* const col_s = a.col_s;
  int* const col_d = a.col_d;
  const int r_off = a.r_off;
  const int d_min = a.d_min, d_max = a.d_max, nd = d_max - d_min + 1;
  for (int x0 = 0; x0 < a.w_pad; x0 += LANES) {
    vf Lv[NT];
    for (int t = 0; t < NT; ++t) __builtin_memcpy(&Lv[t], Lp + t * RS + x0, sizeof(vf));
    vf lb;
    __builtin_memcpy(&lb, Lb + x0, sizeof(vf));
    vf bs = lb - 2.0f;  // -2 (valid) or -6 (invalid): nothing scores below -2 otherwise
    vi bd = bs > 1e9f;  // all zero
    // Disparities in strides of LANES: consecutive column updates touch disjoint memory, so
    // there are no store-to-load forwarding stalls. Two strides per step halve the
    // loop-carried max chain.
    for (int phase = 0; phase < LANES && phase < nd; ++phase) {
      int d = d_min + phase;
      for (; d + LANES <= d_max; d += 2 * LANES) {
        const int xr0 = r_off + x0 - d, xr1 = xr0 - LANES;
        vf rb0, rb1;
        __builtin_memcpy(&rb0, Rb + xr0, sizeof(vf));
        __builtin_memcpy(&rb1, Rb + xr1, sizeof(vf));
        const vf s0 = block_score<LANES, NT, RS>(Lv, Rp + xr0) + (rb0 + lb);
        const vf s1 = block_score<LANES, NT, RS>(Lv, Rp + xr1) + (rb1 + lb);
        update_column<LANES>(col_s, col_d, xr0, s0, d);
        update_column<LANES>(col_s, col_d, xr1, s1, d + LANES);
        const vi m01 = s1 > s0;
        const vf s01 = m01 ? s1 : s0;
        const vi d01 = m01 ? (bd - bd + (d + LANES)) : (bd - bd + d);
        const vi m = s01 > bs;
        bs = m ? s01 : bs;
        bd = m ? d01 : bd;
      }
      if (d <= d_max) {
        const int xr0 = r_off + x0 - d;
        vf rb0;
        __builtin_memcpy(&rb0, Rb + xr0, sizeof(vf));
        const vf s0 = block_score<LANES, NT, RS>(Lv, Rp + xr0) + (rb0 + lb);
        update_column<LANES>(col_s, col_d, xr0, s0, d);
        const vi m = s0 > bs;
        bs = m ? s0 : bs;
        bd = m ? (bd - bd + d) : bd;
      }
    }
    __builtin_memcpy(a.best_s + x0, &bs, sizeof(vf));
    __builtin_memcpy(a.best_d + x0, &bd, sizeof(vi));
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

}  // namespace sltwin::recon::kernel

// Each ISA translation unit defines these with its own suffix.
#define SLTWIN_ZNCC_DECLARE(SUFFIX)                                                        \
  namespace sltwin::recon::kernel {                                                        \
  void zncc_row_##SUFFIX(const RowArgs& a, int nt, int rs);                                \
  float fma_peak_##SUFFIX(long iters, float seed);                                         \
  int lanes_##SUFFIX();                                                                    \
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
  }

SLTWIN_ZNCC_DECLARE(avx512)
SLTWIN_ZNCC_DECLARE(avx2)
SLTWIN_ZNCC_DECLARE(portable)
