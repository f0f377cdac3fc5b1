// Pieces shared by the reference and the fast ZNCC engines, so both apply the same rules.
#pragma once
#include <algorithm>
#include <vector>

#include "sltwin/recon/recon.h"

namespace sltwin::recon::detail {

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
