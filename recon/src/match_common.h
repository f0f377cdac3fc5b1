// Pieces shared by the reference and the fast ZNCC engines, so both apply the same rules.
#pragma once
#include <algorithm>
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

// Vertex of the parabola through the scores at d-1, d, d+1, as an offset from d in [-0.5, 0.5].
inline double parabola_offset(double sm, double s0, double sp) {
  const double den = sm - 2.0 * s0 + sp;
  const double delta = den < 0 ? 0.5 * (sm - sp) / den : 0.0;
  return std::clamp(delta, -0.5, 0.5);
}

}  // namespace sltwin::recon::detail
