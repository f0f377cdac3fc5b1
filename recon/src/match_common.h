// Pieces shared by the reference and the fast ZNCC engines, so both apply the same rules.
#pragma once
#include <algorithm>
#include <cmath>
#include <functional>
#include <new>
#include <vector>

#include "sltwin/recon/recon.h"
#include "sltwin/recon/zncc.h"
#include "kernel_args.h"

namespace sltwin::recon::detail {



// Rectifies and normalises rectified row y of one camera (9 to 16 frames) straight from the
// planar frames with the ISA's kernel: width * 16 floats and width validity flags.
void remap_normalize_row(Isa isa, const std::vector<ImageU16>& frames, const RemapLut& lut, int y, int max_dn,
                         float min_ss, float* out, unsigned char* valid, const FrameGroups* groups = nullptr);

// Depth on one raw row (see kernel::depth_row), with the ISA's kernel.
void depth_row(Isa isa, const kernel::DepthRowArgs& a);

// The fast engine fused with rectification: each row task rectifies and normalises its own
// left and right rows into per-thread buffers (the normalised stacks never exist in memory),
// then searches them. 9 to 16 frames. Also returns the valid pixel counts of both cameras.
struct RawRowsInput {
  const std::vector<ImageU16>* left;
  const std::vector<ImageU16>* right;
  const RemapLut* lut_left;
  const RemapLut* lut_right;
  int max_dn;
  float min_ss;
  const FrameGroups* groups = nullptr;  // --normalize group
};
// row_done(y, disparity_row) runs in the row's task once its subpixel disparities are final.
using RowDone = std::function<void(int, const float*)>;
MatchResult match_fast_raw(const RawRowsInput& in, int d_min, int d_max, const ReconOptions& opt, Isa isa,
                           long& valid_left, long& valid_right, const RowDone& row_done);

struct RowCounts {
  long candidates = 0, matched = 0, lr_rejected = 0, low_score = 0, edge = 0, ambiguous = 0;
};

inline void add_counts(const std::vector<RowCounts>& rows, MatchResult& m) {
  for (const auto& r : rows) {
    m.candidates += r.candidates;
    m.matched += r.matched;
    m.lr_rejected += r.lr_rejected;
    m.low_score += r.low_score;
    m.edge += r.edge;
    m.ambiguous += r.ambiguous;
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
      // Runs once per matched pixel, so the usual case (a narrow arc: w < 0.6 rad, |ratio| < 0.3)
      // uses short series instead of acos/atan2: acos(c) = 2 asin(sqrt((1 - c) / 2)) and atan(r),
      // each to better than 1e-7; other cases use the library functions.
      const double c = (sm + sp) / (2.0 * s0);
      if (s0 > 0 && c > -1 && c < 1) {
        const double u2 = 0.5 * (1.0 - c);
        double w;
        if (u2 < 0.09) {
          const double u = std::sqrt(u2);
          w = 2.0 * u * (1.0 + u2 * (1.0 / 6 + u2 * (3.0 / 40 + u2 * (15.0 / 336 + u2 * (105.0 / 3456)))));
        } else {
          w = std::acos(c);
        }
        const double r = (sp - sm) / (2.0 * s0 * std::sqrt(1.0 - c * c));
        const double r2 = r * r;
        const double at = std::abs(r) < 0.3
                              ? r * (1.0 - r2 * (1.0 / 3 - r2 * (1.0 / 5 - r2 * (1.0 / 7 - r2 * (1.0 / 9)))))
                              : std::atan(r);
        delta = at / w;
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
