// Counter-based randomness. Every random stream is derived by hashing its coordinates
// (seed, camera, frame, pixel, sample...), so results do not depend on thread count or
// scheduling (DESIGN.md, "Randomness").
#pragma once
#include <cmath>
#include <cstdint>
#include <initializer_list>

#include <Eigen/Core>

namespace sltwin {

// SplitMix64 finaliser: a bijective 64-bit mix with good avalanche.
constexpr std::uint64_t mix64(std::uint64_t z) {
  z += 0x9e3779b97f4a7c15ull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

// hash_coords({a..., c}) == hash_extend(hash_coords({a...}), c): a prefix of the coordinates
// can be hashed once and extended per element (a row's hash, then each pixel's).
constexpr std::uint64_t hash_extend(std::uint64_t h, std::uint64_t c) { return mix64(h ^ mix64(c)); }
inline std::uint64_t hash_coords(std::initializer_list<std::uint64_t> coords) {
  std::uint64_t h = 0x6a09e667f3bcc909ull;
  for (auto c : coords) h = hash_extend(h, c);
  return h;
}

// FNV-1a of a string, for object seeds derived from names.
inline std::uint64_t hash_string(const char* s) {
  std::uint64_t h = 1469598103934665603ull;
  for (; *s; ++s) h = (h ^ std::uint64_t(static_cast<unsigned char>(*s))) * 1099511628211ull;
  return h;
}

// A small sequential generator for one stream (SplitMix64 sequence).
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : state_(seed) {}
  std::uint64_t next_u64() {
    state_ += 0x9e3779b97f4a7c15ull;
    return mix64(state_ - 0x9e3779b97f4a7c15ull + 0x632be59bd9b4e019ull);
  }
  // Uniform in [0, 1), 53-bit resolution.
  double uniform() { return double(next_u64() >> 11) * 0x1.0p-53; }
  // Standard normal by Box-Muller (one value per call; simple and stream-stable).
  double normal() {
    double u1 = uniform();
    double u2 = uniform();
    if (u1 < 1e-300) u1 = 1e-300;
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }
  // Vectors of independent draws in one fixed order, the last component first, whatever the
  // compiler: C++ leaves the order of the arguments in Vector3d(rng.normal(), ...) open, and
  // the compiler this project's references were made with draws them from the right.
  Eigen::Vector2d uniform2() {
    const double y = uniform(), x = uniform();
    return {x, y};
  }
  Eigen::Vector3d uniform3() {
    const double z = uniform(), y = uniform(), x = uniform();
    return {x, y, z};
  }
  Eigen::Vector2d normal2() {
    const double y = normal(), x = normal();
    return {x, y};
  }
  Eigen::Vector3d normal3() {
    const double z = normal(), y = normal(), x = normal();
    return {x, y, z};
  }
  // Poisson variate. Inversion by multiplication for small means; for mean >= 10 the
  // transformed rejection method PTRS of Hoermann (1993), "The transformed rejection
  // method for generating Poisson random variables", Insurance: Math. & Econ. 12, 39-45.
  std::int64_t poisson(double mean);

 private:
  std::uint64_t state_;
};

inline std::int64_t Rng::poisson(double mean) {
  if (!(mean > 0)) return 0;
  if (mean < 10.0) {
    const double limit = std::exp(-mean);
    double prod = uniform();
    std::int64_t k = 0;
    while (prod > limit) {
      prod *= uniform();
      ++k;
    }
    return k;
  }
  const double slam = std::sqrt(mean);
  const double loglam = std::log(mean);
  const double b = 0.931 + 2.53 * slam;
  const double a = -0.059 + 0.02483 * b;
  const double inv_alpha = 1.1239 + 1.1328 / (b - 3.4);
  const double vr = 0.9277 - 3.6224 / (b - 2.0);
  for (;;) {
    const double u = uniform() - 0.5;
    const double v = uniform();
    const double us = 0.5 - std::fabs(u);
    const double kf = std::floor((2.0 * a / us + b) * u + mean + 0.43);
    if (us >= 0.07 && v <= vr) return std::int64_t(kf);
    if (kf < 0.0 || (us < 0.013 && v > us)) continue;
    if (std::log(v) + std::log(inv_alpha) - std::log(a / (us * us) + b) <=
        -mean + kf * loglam - std::lgamma(kf + 1.0))
      return std::int64_t(kf);
  }
}

}  // namespace sltwin
