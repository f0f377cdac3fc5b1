#pragma once
// Sine and cosine of optical phases (k times a path: up to about 10^9 rad) without a libm call
// or a branch, so that loops over many of them vectorize. The phase is reduced to the nearest
// multiple of pi/2 in double (absolute error about ulp(phase), 2e-9 rad at 10^7 rad) and both
// Taylor series are summed (the sine's to r^15, the cosine's to r^14) on |r| <= pi/4, where
// their truncation error is below 2e-15. Every coefficient is a constant multiplier (a division
// would cost a divide instruction per call: the compiler may not replace x / c by x * (1 / c)).

#include <cmath>

#ifdef __FAST_MATH__
#error "sincos_phase rounds by adding and subtracting 1.5 * 2^52, which -ffast-math folds away"
#endif

namespace sltwin {

struct SinCos {
  double s, c;
};

// Always inlined: a call would keep the callers' loops from vectorizing.
[[gnu::always_inline]] inline SinCos sincos_phase(double phase) {
  constexpr double kTwoOverPi = 0.636619772367581343075535;
  constexpr double kPiOverTwo = 1.570796326794896619231322;
  // Adding 1.5 * 2^52 rounds to an integer, held in the low mantissa bits (|t| < 2^51).
  constexpr double kRound = 6755399441055744.0;
  const double t = phase * kTwoOverPi;
  const double j = (t + kRound) - kRound;
  const double q = j - 4.0 * ((0.25 * j + kRound) - kRound);  // j mod 4, as -2..2
  const double r = (t - j) * kPiOverTwo;
  const double r2 = r * r;
  const double sr =
      r * (1.0 + r2 * (-1.0 / 6 + r2 * (1.0 / 120 + r2 * (-1.0 / 5040 + r2 * (1.0 / 362880 + r2 * (-1.0 / 39916800 +
                                                                                              r2 * (1.0 / 6227020800.0 - r2 * (1.0 / 1307674368000.0))))))));
  const double cr =
      1.0 + r2 * (-0.5 + r2 * (1.0 / 24 + r2 * (-1.0 / 720 + r2 * (1.0 / 40320 + r2 * (-1.0 / 3628800 +
                                                                                      r2 * (1.0 / 479001600.0 - r2 * (1.0 / 87178291200.0)))))));
  // sin(r + q pi/2), cos(r + q pi/2) for q = 0..3: (s, c), (c, -s), (-s, -c), (-c, s); here
  // q = 3 is -1 and q = 2 is 2 or -2. Bitwise | keeps the selects free of branches.
  const bool swap = std::fabs(q) == 1.0, neg_s = (q < -0.5) | (q > 1.5), neg_c = (q > 0.5) | (q < -1.5);
  const double s = swap ? cr : sr, c = swap ? sr : cr;
  return {neg_s ? -s : s, neg_c ? -c : c};
}

}  // namespace sltwin
