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
  const float* L;      // L[t * l_stride + x], x in [0, w_pad)
  int l_stride;
  const float* Lbias;  // [w_pad]: 0 for a valid left pixel, -4 otherwise
  const float* R;      // R[t * r_stride + r_off + xr]
  int r_stride;
  int r_off;
  const float* Rbias;  // Rbias[r_off + xr]: 0 valid, -4 invalid or outside the image
  int w_pad;           // multiple of LANES
  int d_min, d_max;
  float* best_s;       // [w_pad]
  int* best_d;
  float* col_s;        // col_s[r_off + xr], initialised to -2
  int* col_d;
};

template <int LANES, int NT>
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
  const int l_stride = a.l_stride, r_stride = a.r_stride, r_off = a.r_off;
  const int d_min = a.d_min, d_max = a.d_max, nd = d_max - d_min + 1;
  for (int x0 = 0; x0 < a.w_pad; x0 += LANES) {
    vf Lv[NT];
    for (int t = 0; t < NT; ++t) __builtin_memcpy(&Lv[t], Lp + t * l_stride + x0, sizeof(vf));
    vf lb;
    __builtin_memcpy(&lb, Lb + x0, sizeof(vf));
    vf bs = lb - 2.0f;  // -2 (valid) or -6 (invalid): nothing scores below -2 otherwise
    vi bd = bs > 1e9f;  // all zero
    for (int phase = 0; phase < LANES && phase < nd; ++phase)
      for (int d = d_min + phase; d <= d_max; d += LANES) {
        const int xr = r_off + x0 - d;
        const float* r = Rp + xr;
        // Four partial sums keep the FMA dependency chains short.
        vf acc[4], rv;
        for (int k = 0; k < 4; ++k) {
          __builtin_memcpy(&rv, r + k * r_stride, sizeof(vf));
          acc[k] = Lv[k] * rv;
        }
        for (int t = 4; t < NT; ++t) {
          __builtin_memcpy(&rv, r + t * r_stride, sizeof(vf));
          acc[t & 3] += Lv[t] * rv;
        }
        vf rb;
        __builtin_memcpy(&rb, Rb + xr, sizeof(vf));
        const vf s = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + (rb + lb);
        const vi m = s > bs;
        bs = m ? s : bs;
        bd = m ? (bd - bd + d) : bd;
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
  void zncc_row_##SUFFIX(const RowArgs& a, int nt);                                        \
  float fma_peak_##SUFFIX(long iters, float seed);                                         \
  int lanes_##SUFFIX();                                                                    \
  }

#define SLTWIN_ZNCC_DEFINE(SUFFIX, LANES)                                                  \
  namespace sltwin::recon::kernel {                                                        \
  void zncc_row_##SUFFIX(const RowArgs& a, int nt) {                                       \
    if (nt == 8) zncc_row<LANES, 8>(a);                                                    \
    else if (nt == 16) zncc_row<LANES, 16>(a);                                             \
    else zncc_row<LANES, 32>(a);                                                           \
  }                                                                                        \
  float fma_peak_##SUFFIX(long iters, float seed) { return fma_peak_loop<LANES>(iters, seed); } \
  int lanes_##SUFFIX() { return LANES; }                                                   \
  }

SLTWIN_ZNCC_DECLARE(avx512)
SLTWIN_ZNCC_DECLARE(avx2)
SLTWIN_ZNCC_DECLARE(portable)
