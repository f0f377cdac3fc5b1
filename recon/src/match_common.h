// Pieces shared by the reference and the fast ZNCC engines, so both apply the same rules.
#pragma once
#include <algorithm>
#include <cmath>
#include <new>
#include <vector>

#include "sltwin/recon/recon.h"
#include "sltwin/recon/zncc.h"

namespace sltwin::recon::detail {

template <class T>
using AlignedVec = AlignedVector<T>;


// Rectify + normalise a run of pixels with the ISA's vector kernel (stacks of <= 16 frames).
void remap_normalize_dispatch(Isa isa, const float* raw, int src_width, const int* index,
                              const float* weight, const unsigned char* sat, int n, int frames,
                              float min_ss, float* out, unsigned char* valid);
// Raw row to time-major floats (16 per pixel) and saturation flags, with the ISA's kernel.
void time_major_row_dispatch(Isa isa, const unsigned short* const* frames, int n_frames, int width, int max_dn,
                             float* out, unsigned char* sat);

struct RowCounts {
  long candidates = 0, matched = 0, lr_rejected = 0, low_score = 0, edge = 0;
};

inline void add_counts(const std::vector<RowCounts>& rows, MatchResult& m) {
  for (const auto& r : rows) {
    m.candidates += r.candidates;
    m.matched += r.matched;
    m.lr_rejected += r.lr_rejected;
    m.low_score += r.low_score;
    m.edge += r.edge;
  }
}

// Subpixel offset from the integer peak d, in [-0.5, 0.5], from the scores at d-1, d, d+1.
//   parabola:    vertex of the parabola through the three scores;
//   equiangular: apex of two lines of equal and opposite slope (a symmetric V);
//   cosine:      phase of A cos(w (k - delta)) through the three scores, the shape of the code's
//                own autocorrelation near its peak (a sum of cosines of the projected frequencies).
inline double subpixel_offset(Subpixel method, double sm, double s0, double sp) {
  double delta = 0;
  switch (method) {
    case Subpixel::Parabola: {
      const double den = sm - 2.0 * s0 + sp;
      delta = den < 0 ? 0.5 * (sm - sp) / den : 0.0;
      break;
    }
    case Subpixel::Equiangular: {
      const double den = sp > sm ? s0 - sm : s0 - sp;
      delta = den > 0 ? 0.5 * (sp - sm) / den : 0.0;
      break;
    }
    case Subpixel::Cosine: {
      const double c = (sm + sp) / (2.0 * s0);
      if (s0 > 0 && c > -1 && c < 1) {
        const double w = std::acos(c);
        delta = std::atan2(sp - sm, 2.0 * s0 * std::sin(w)) / w;
      } else {
        const double den = sm - 2.0 * s0 + sp;
        delta = den < 0 ? 0.5 * (sm - sp) / den : 0.0;
      }
      break;
    }
  }
  return std::clamp(delta, -0.5, 0.5);
}

}  // namespace sltwin::recon::detail
