// Agreement of two disparity maps, as the engine-equality tests state it.
#pragma once
#include <algorithm>
#include <cmath>

#include "sltwin/core/image.h"

namespace sltwin::test {

struct MatchAgreement {
  double same_fraction = 0;  // of pixels valid in either map: valid in both and within 0.5 px
  double worst_subpixel = 0; // largest difference among those (px)
};

inline MatchAgreement compare_disparities(const ImageF& a, const ImageF& b) {
  long either = 0, same = 0;
  double worst = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const float x = a.data[i], y = b.data[i];
    if (!std::isfinite(x) && !std::isfinite(y)) continue;
    ++either;
    if (std::isfinite(x) && std::isfinite(y) && std::abs(x - y) < 0.5) {
      ++same;
      worst = std::max(worst, double(std::abs(x - y)));
    }
  }
  return {either ? double(same) / double(either) : 1.0, worst};
}

}  // namespace sltwin::test
