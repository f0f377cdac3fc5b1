// Physics checks of the BRDF library against closed forms (PHYSICS.md, "Materials"):
// Fresnel at normal incidence, reciprocity, the white furnace, sampling against the pdf (chi^2),
// delta lobes, the MLI wrinkle field, solar-cell grid lines, and the material files.
// Set SLTWIN_TEST_VERBOSE=1 to print the measured numbers.
#include <Eigen/Geometry>
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>
#include <vector>

#include "sltwin/core/error.h"
#include "sltwin/core/rng.h"
#include "sltwin/materials/material.h"

using namespace sltwin;
using namespace sltwin::materials;
using Eigen::Vector2d;
using Eigen::Vector3d;
namespace fs = std::filesystem;

namespace {

constexpr double kPi = std::numbers::pi;

bool verbose() { return std::getenv("SLTWIN_TEST_VERBOSE") != nullptr; }

struct Case {
  std::string name;
  Bsdf bsdf;
  bool wide = false;  // lobes wide enough for a cosine-sampled albedo estimate to converge
};

bool has_glossy_part(const Bsdf& b) { return !std::holds_alternative<Mirror>(b); }

// Every material file of the library, and stress variants: "white" ones (albedo 1, a perfect
// conductor) make the white furnace strict; rough and anisotropic ones give the chi^2 bins
// lobes they resolve.
std::vector<Case> all_cases() {
  std::vector<Case> cases;
  for (const auto& e : fs::directory_iterator(library_dir()))
    if (e.path().extension() == ".yaml") {
      const Material m = load_material(e.path().string());
      cases.push_back({m.name, m.bsdf, std::holds_alternative<Lambertian>(m.bsdf)});
    }
  std::sort(cases.begin(), cases.end(),
            [](const Case& a, const Case& b) { return a.name < b.name; });
  const double n_perfect = 1.0, k_perfect = 1e4;  // R = 1 - 4e-8 at normal incidence
  cases.push_back({"white lambertian", Lambertian{1.0}, true});
  cases.push_back({"white oren_nayar 10deg", OrenNayar{1.0, 10}, true});
  cases.push_back({"white oren_nayar 40deg", OrenNayar{1.0, 40}, true});
  cases.push_back({"white ggx 0.2x0.5", Conductor{0.2, 0.5, n_perfect, k_perfect, 0}, true});
  cases.push_back(
      {"white ggx 0.05 + diffuse 0.3", Conductor{0.05, 0.05, n_perfect, k_perfect, 0.3}});
  cases.push_back({"rough aluminium 0.6x0.3 + diffuse", Conductor{0.6, 0.3, 2.7, 8.2, 0.15}, true});
  cases.push_back({"white glossy paint 0.1", GlossyPaint{1.0, 1.5, 0.1}});
  cases.push_back({"white glossy paint 0.5", GlossyPaint{1.0, 1.5, 0.5}, true});
  cases.push_back({"rough mli 0.3", Mli{1.7, 2.7, 8.2, 0.3, {}}, true});
  cases.push_back({"white mli 0.1", Mli{1.7, n_perfect, k_perfect, 0.1, {}}});
  cases.push_back(
      {"white solar panel", SolarPanel{0.04, 1.0, GridLines{0.5e-3, 20e-6, 1.0}, 0.5}, true});
  cases.push_back({"bare mirror", Mirror{1.0, 1.0}});
  return cases;
}

// A tilted shading frame, so that the world/local transforms are exercised.
Frame test_frame() {
  return make_frame(Vector3d(0.2, -0.3, 0.93).normalized(), Vector3d(1.0, 0.4, 0.0));
}

Vector3d local_dir(double cos_theta, double phi) {
  const double s = std::sqrt(std::max(0.0, 1.0 - cos_theta * cos_theta));
  return {s * std::cos(phi), s * std::sin(phi), cos_theta};
}
// Uniform on the upper hemisphere of the frame, cos theta >= zmin.
Vector3d random_dir(const Frame& f, Rng& rng, double zmin = 1e-3) {
  const Eigen::Vector2d u = rng.uniform2();
  return f.to_world(local_dir(zmin + (1.0 - zmin) * u.x(), 2 * kPi * u.y()));
}

// Directional albedo, split into the delta lobes' reflectance and the integral of f cos over wi;
// the latter is estimated with sample()'s directions but eval() and pdf() (not sample()'s
// weight), so that an error in eval shows. Stratified over (u1, u2).
struct Albedo {
  double delta = 0, glossy = 0;
  double total() const { return delta + glossy; }
};
Albedo furnace(const Bsdf& b, const Frame& f, const Vector3d& wo, int n_sqrt, std::uint64_t seed) {
  Albedo a;
  DeltaLobe lobes[2];
  for (int i = 0, n = delta_lobes(b, f, wo, lobes); i < n; ++i) a.delta += lobes[i].reflectance;
  Rng rng(seed);
  double sum = 0;
  for (int i = 0; i < n_sqrt; ++i)
    for (int j = 0; j < n_sqrt; ++j) {
      const Eigen::Vector3d u = rng.uniform3();
      const BsdfSample s = sample(b, f, wo, (i + u.x()) / n_sqrt, (j + u.y()) / n_sqrt, u.z());
      if (s.delta || !(s.pdf > 0)) continue;
      sum += eval(b, f, s.wi, wo) * s.wi.dot(f.n) / pdf(b, f, s.wi, wo);
    }
  a.glossy = sum / (double(n_sqrt) * n_sqrt);
  return a;
}
// The integral of f cos by stratified cosine-weighted sampling alone (independent of sample()).
double furnace_cosine(const Bsdf& b, const Frame& f, const Vector3d& wo, int n_sqrt) {
  double sum = 0;
  for (int i = 0; i < n_sqrt; ++i)
    for (int j = 0; j < n_sqrt; ++j) {
      const double u1 = (i + 0.5) / n_sqrt, u2 = (j + 0.5) / n_sqrt;
      const double r = std::sqrt(u1);
      const Vector3d wi = f.to_world(
          Vector3d(r * std::cos(2 * kPi * u2), r * std::sin(2 * kPi * u2), std::sqrt(1 - u1)));
      sum += kPi * eval(b, f, wi, wo);
    }
  return sum / (double(n_sqrt) * n_sqrt);
}

// Adaptive Simpson cubature on a rectangle: 3x3 rule against the 5x5 composite, split in four
// until they agree to tol (Richardson-corrected).
template <class F>
double cubature(const F& f, double x0, double x1, double y0, double y1, double tol, int depth) {
  double v[5][5];
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j) v[i][j] = f(x0 + i * (x1 - x0) / 4, y0 + j * (y1 - y0) / 4);
  const double w3[3] = {1, 4, 1}, w5[5] = {1, 4, 2, 4, 1};
  double coarse = 0, fine = 0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) coarse += w3[i] * w3[j] * v[2 * i][2 * j];
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j) fine += w5[i] * w5[j] * v[i][j];
  const double area = (x1 - x0) * (y1 - y0);
  coarse *= area / 36;
  fine *= area / 144;
  if (depth == 0 || std::abs(fine - coarse) <= 15 * tol) return fine + (fine - coarse) / 15;
  const double xm = 0.5 * (x0 + x1), ym = 0.5 * (y0 + y1);
  return cubature(f, x0, xm, y0, ym, tol / 2, depth - 1) +
         cubature(f, xm, x1, y0, ym, tol / 2, depth - 1) +
         cubature(f, x0, xm, ym, y1, tol / 2, depth - 1) +
         cubature(f, xm, x1, ym, y1, tol / 2, depth - 1);
}
// The same over [x0,x1]x[y0,y1] first cut into nx x ny cells (so narrow peaks are not missed).
template <class F>
double integrate(const F& f, double x0, double x1, double y0, double y1, int nx, int ny,
                 double tol) {
  double s = 0;
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      s += cubature(f, x0 + (x1 - x0) * i / nx, x0 + (x1 - x0) * (i + 1) / nx,
                    y0 + (y1 - y0) * j / ny, y0 + (y1 - y0) * (j + 1) / ny, tol, 10);
  return s;
}

// Regularised upper incomplete gamma Q(a, x): power series of P for x < a + 1, else the
// continued fraction of Q evaluated by the modified Lentz method.
double gamma_q(double a, double x) {
  if (x <= 0) return 1.0;
  const double log_prefactor = a * std::log(x) - x - std::lgamma(a);
  if (x < a + 1) {
    double term = 1.0 / a, sum = term;
    for (int n = 1; n < 10000 && std::abs(term) > 1e-16 * std::abs(sum); ++n) {
      term *= x / (a + n);
      sum += term;
    }
    return std::max(0.0, 1.0 - sum * std::exp(log_prefactor));
  }
  const double tiny = 1e-300;
  double b = x + 1 - a, c = 1 / tiny, d = 1 / b, h = d;
  for (int i = 1; i < 10000; ++i) {
    const double an = -i * (i - a);
    b += 2;
    d = an * d + b;
    if (std::abs(d) < tiny) d = tiny;
    c = b + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1 / d;
    const double del = d * c;
    h *= del;
    if (std::abs(del - 1) < 1e-16) break;
  }
  return std::exp(log_prefactor) * h;
}

struct Chi2 {
  double chi2 = 0, p = 0;
  int dof = 0, cells = 0;
};

// Pearson chi^2 of sample()'s output over 10 x 20 (cos theta, phi) bins of the frame's
// hemisphere, plus a delta cell and a failure cell, against N times the integral of pdf() over
// each bin (the delta cell: sample()'s lobe probability; the failure cell: the rest). Cells
// expecting fewer than 5 are pooled.
Chi2 chi2_test(const Bsdf& b, const Frame& f, const Vector3d& wo, int n, std::uint64_t seed) {
  constexpr int kTheta = 10, kPhi = 20, kBins = kTheta * kPhi;
  std::vector<double> obs(kBins + 2, 0.0), expected(kBins + 2, 0.0);
  Rng rng(seed);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d u = rng.uniform3();
    const BsdfSample s = sample(b, f, wo, u.x(), u.y(), u.z());
    if (s.delta) {
      obs[kBins] += 1;
    } else if (!(s.pdf > 0)) {
      obs[kBins + 1] += 1;
    } else {
      const Vector3d l = f.to_local(s.wi);
      const int it = std::min(int(std::clamp(l.z(), 0.0, 1.0) * kTheta), kTheta - 1);
      double phi = std::atan2(l.y(), l.x());
      if (phi < 0) phi += 2 * kPi;
      const int ip = std::min(int(phi / (2 * kPi) * kPhi), kPhi - 1);
      obs[it * kPhi + ip] += 1;
    }
  }
  const auto density = [&](double ct, double phi) {
    return pdf(b, f, f.to_world(local_dir(ct, phi)), wo);
  };
  double sum = 0;
  for (int it = 0; it < kTheta; ++it)
    for (int ip = 0; ip < kPhi; ++ip) {
      const double p = integrate(density, double(it) / kTheta, double(it + 1) / kTheta,
                                 2 * kPi * ip / kPhi, 2 * kPi * (ip + 1) / kPhi, 4, 4, 1e-8);
      expected[it * kPhi + ip] = n * p;
      sum += p;
    }
  const BsdfSample first = sample(b, f, wo, 0.5, 0.5, 0.0);  // u3 = 0 picks a delta lobe if any
  const double p_delta = first.delta ? first.pdf : 0.0;
  expected[kBins] = n * p_delta;
  expected[kBins + 1] = n * std::max(0.0, 1.0 - p_delta - sum);

  Chi2 r;
  double pooled_obs = 0, pooled_exp = 0;
  for (std::size_t i = 0; i < obs.size(); ++i) {
    if (expected[i] < 5) {
      pooled_obs += obs[i];
      pooled_exp += expected[i];
    } else {
      r.chi2 += (obs[i] - expected[i]) * (obs[i] - expected[i]) / expected[i];
      ++r.cells;
    }
  }
  if (pooled_exp > 0) {
    r.chi2 += (pooled_obs - pooled_exp) * (pooled_obs - pooled_exp) / pooled_exp;
    ++r.cells;
  } else if (pooled_obs > 0) {
    r.chi2 = 1e30;  // samples where the pdf says none can be
  }
  r.dof = r.cells - 1;
  r.p = r.dof > 0 ? gamma_q(0.5 * r.dof, 0.5 * r.chi2) : 1.0;
  return r;
}

fs::path write_tmp(const std::string& name, const std::string& text) {
  const fs::path dir = fs::path(SLTWIN_TEST_TMP) / "materials";
  fs::create_directories(dir);
  const fs::path p = dir / name;
  std::ofstream(p) << text;
  return p;
}

}  // namespace

TEST_CASE("Fresnel reflectance matches the closed forms") {
  // Normal incidence, conductor: ((n-1)^2 + k^2) / ((n+1)^2 + k^2), to 1e-12.
  for (const auto& [n, k] :
       {std::pair{2.7, 8.2}, {0.15, 5.1}, {1.5, 0.0}, {1.2, 2.0}, {0.05, 0.5}}) {
    CAPTURE(n, k);
    CHECK(std::abs(fresnel_conductor(1.0, n, k) -
                   (((n - 1) * (n - 1) + k * k) / ((n + 1) * (n + 1) + k * k))) < 1e-12);
    CHECK(std::abs(fresnel_conductor(0.0, n, k) - 1.0) < 1e-12);  // grazing
  }
  // Oblique conductor: the real-arithmetic form (a^2 + b^2 = |eta^2 - sin^2|, a = Re sqrt(...)).
  for (double c : {0.9, 0.6, 0.3, 0.05}) {
    const double n = 2.7, k = 8.2, s2 = 1 - c * c, s = std::sqrt(s2), tn = s / c;
    const double t0 = n * n - k * k - s2, a2b2 = std::sqrt(t0 * t0 + 4 * n * n * k * k);
    const double a = std::sqrt(0.5 * (a2b2 + t0));
    const double rs = (a2b2 - 2 * a * c + c * c) / (a2b2 + 2 * a * c + c * c);
    const double rp =
        rs * (a2b2 - 2 * a * s * tn + s2 * tn * tn) / (a2b2 + 2 * a * s * tn + s2 * tn * tn);
    CAPTURE(c);
    CHECK(std::abs(fresnel_conductor(c, n, k) - 0.5 * (rs + rp)) < 1e-12);
    // k = 0 is a dielectric.
    CHECK(std::abs(fresnel_conductor(c, 1.5, 0.0) - fresnel_dielectric(c, 1.5)) < 1e-12);
  }
  // Dielectric: ((n-1)/(n+1))^2 at normal incidence; s-polarised only at Brewster's angle,
  // R = ((n^2-1)/(n^2+1))^2 / 2; total internal reflection; the same interface from both sides.
  for (double n : {1.33, 1.453, 1.5, 1.7}) {
    CAPTURE(n);
    CHECK(std::abs(fresnel_dielectric(1.0, n) - std::pow((n - 1) / (n + 1), 2)) < 1e-12);
    const double cos_brewster = 1 / std::sqrt(1 + n * n);
    CHECK(std::abs(fresnel_dielectric(cos_brewster, n) -
                   0.5 * std::pow((n * n - 1) / (n * n + 1), 2)) < 1e-12);
    CHECK(fresnel_dielectric(0.1, 1 / n) == 1.0);
    CHECK(fresnel_dielectric(-0.1, n) == 1.0);
    const double cos_t = std::sqrt(1 - (1 - 0.8 * 0.8) / (n * n));
    CHECK(std::abs(fresnel_dielectric(0.8, n) - fresnel_dielectric(cos_t, 1 / n)) < 1e-12);
    CHECK(std::abs(fresnel_dielectric(0.0, n) - 1.0) < 1e-12);
  }
  // The library's numbers: aluminium R(0) = 0.86 (PHYSICS.md), the MLI film front about 7 %.
  const auto al =
      std::get<Conductor>(load_material(library_dir() + "/brushed_aluminium.yaml").bsdf);
  const double r_al = fresnel_conductor(1.0, al.ior_n, al.ior_k);
  CHECK(std::abs(r_al - 0.86) < 0.01);
  const auto mli = std::get<Mli>(load_material(library_dir() + "/mli.yaml").bsdf);
  const double r_film = fresnel_dielectric(1.0, mli.film_ior);
  CHECK(std::abs(r_film - 0.07) < 0.01);
  if (verbose())
    std::printf(
        "Fresnel: aluminium R(0) = %.6f, MLI film R(0) = %.6f, Al under film R(0) = %.6f\n", r_al,
        r_film,
        fresnel_conductor(1.0, mli.metal_ior_n / mli.film_ior, mli.metal_ior_k / mli.film_ior));
}

TEST_CASE("Shading frames are orthonormal and right-handed") {
  Rng rng(11);
  for (int i = 0; i < 1000; ++i) {
    Vector3d n = rng.normal3();
    n.normalize();
    if (i == 0) n = Vector3d(0, 0, -1);
    if (i == 1) n = Vector3d(0, 0, 1);
    const Vector3d hint = rng.normal3();
    for (const Frame& f : {make_frame(n), make_frame(n, hint)}) {
      CHECK(std::abs(f.t.norm() - 1) < 1e-12);
      CHECK(std::abs(f.b.norm() - 1) < 1e-12);
      CHECK(std::abs(f.t.dot(f.b)) < 1e-12);
      CHECK(std::abs(f.t.dot(f.n)) < 1e-12);
      CHECK((f.t.cross(f.b) - f.n).norm() < 1e-12);
      CHECK((f.to_world(f.to_local(hint)) - hint).norm() < 1e-12 * hint.norm());
    }
    // The tangent follows the hint's direction projected on the tangent plane.
    const Frame f = make_frame(n, hint);
    CHECK(f.t.dot(hint - n * n.dot(hint)) > 0);
    CHECK((f.t.cross(hint - n * n.dot(hint))).norm() < 1e-9 * hint.norm());
  }
  CHECK((make_frame(Vector3d::UnitZ(), Vector3d::UnitZ()).n - Vector3d::UnitZ()).norm() < 1e-15);
}

TEST_CASE("GGX is normalised and Smith masking matches the projected area") {
  // Walter et al. 2007: the integral of D(m) (m.n) dm is 1; Heitz 2014: the visible
  // projected area, the integral of G1(wo, m) max(0, wo.m) D(m) dm, is wo.n.
  for (const auto& alpha : {std::pair{0.1, 0.1}, {0.2, 0.5}, {0.5, 0.05}, {0.8, 0.8}}) {
    const double ax = alpha.first, ay = alpha.second;
    CAPTURE(ax, ay);
    const double area =
        integrate([&](double ct, double phi) { return ggx_d(local_dir(ct, phi), ax, ay) * ct; }, 0,
                  1, 0, 2 * kPi, 16, 32, 1e-9);
    CHECK(std::abs(area - 1) < 1e-4);
    for (const auto& [ct_o, phi_o] : {std::pair{0.9, 0.3}, {0.5, 1.1}, {0.15, 2.5}}) {
      CAPTURE(ct_o, phi_o);
      const Vector3d wo = local_dir(ct_o, phi_o);
      const double g1 = 1 / (1 + ggx_lambda(wo, ax, ay));
      const double projected = integrate(
          [&](double ct, double phi) {
            const Vector3d m = local_dir(ct, phi);
            return g1 * std::max(0.0, wo.dot(m)) * ggx_d(m, ax, ay);
          },
          0, 1, 0, 2 * kPi, 16, 32, 1e-9);
      CHECK(std::abs(projected - ct_o) < 1e-4);
    }
  }
}

TEST_CASE("Closed-form BRDF values") {
  const Vector3d z = Vector3d::UnitZ();
  const Frame f = make_frame(z);
  // Lambertian and Oren-Nayar at sigma 0: rho / pi.
  CHECK(std::abs(eval(Lambertian{0.7}, f, z, z) - 0.7 / kPi) < 1e-15);
  CHECK(std::abs(eval(OrenNayar{0.7, 0}, f, local_dir(0.3, 1), local_dir(0.8, 2)) - 0.7 / kPi) <
        1e-15);
  // Oren-Nayar retro-reflection at 60 deg: rho/pi (A + B sin 60 tan 60), sigma 30 deg (uncapped).
  {
    const double s2 = std::pow(30 * kPi / 180, 2), a = 1 - 0.5 * s2 / (s2 + 0.33),
                 b = 0.45 * s2 / (s2 + 0.09);
    const Vector3d w = local_dir(0.5, 0.4);
    const double th = kPi / 3;
    CHECK(std::abs(eval(OrenNayar{0.6, 30}, f, w, w) -
                   0.6 / kPi * (a + b * std::sin(th) * std::tan(th))) < 1e-12);
    // Opposite azimuths: only A.
    CHECK(std::abs(eval(OrenNayar{0.6, 30}, f, local_dir(0.5, 0.4), local_dir(0.5, 0.4 + kPi)) -
                   0.6 / kPi * a) < 1e-12);
  }
  // GGX conductor at normal incidence and view: F(0) (1 - rho_d) / (4 pi ax ay) + rho_d / pi.
  const Conductor c{0.09, 0.13, 2.7, 8.2, 0.15};
  CHECK(std::abs(eval(c, f, z, z) -
                 (fresnel_conductor(1, 2.7, 8.2) * 0.85 / (4 * kPi * 0.09 * 0.13) + 0.15 / kPi)) <
        1e-12);
  // Paint at normal: F(0) / (4 pi alpha^2) + (1 - F(0))^2 rho / pi.
  const double f0 = fresnel_dielectric(1, 1.5);
  CHECK(std::abs(eval(GlossyPaint{0.8, 1.5, 0.1}, f, z, z) -
                 (f0 / (4 * kPi * 0.01) + (1 - f0) * (1 - f0) * 0.8 / kPi)) < 1e-12);
  // MLI at normal: T(0)^2 R_metal(0) / (4 pi alpha^2 n_film^2) (the film's solid-angle
  // compression).
  const Mli m{1.7, 2.7, 8.2, 0.03, {}};
  const double t0 = 1 - fresnel_dielectric(1, 1.7);
  CHECK(std::abs(eval(m, f, z, z) - t0 * t0 * fresnel_conductor(1, 2.7 / 1.7, 8.2 / 1.7) /
                                        (4 * kPi * 0.03 * 0.03 * 1.7 * 1.7)) < 1e-9);
  // Solar panel: (1 - R)^2 ((1 - c) rho_cell + c rho_grid) / pi.
  const SolarPanel sp{0.02, 0.05, GridLines{0.5e-3, 20e-6, 0.8}, 0.04};
  CHECK(std::abs(eval(sp, f, z, z) - 0.98 * 0.98 * (0.96 * 0.05 + 0.04 * 0.8) / kPi) < 1e-12);
  // No reflection from or to below the surface; a mirror has no non-delta part.
  CHECK(eval(c, f, z, -z) == 0.0);
  CHECK(eval(Lambertian{0.5}, f, -z, z) == 0.0);
  CHECK(pdf(c, f, -z, z) == 0.0);
  CHECK(sample(c, f, -z, 0.3, 0.3, 0.3).weight == 0.0);
  CHECK(eval(Mirror{}, f, z, z) == 0.0);
  // The original interface delegates to a frame built from n alone.
  Rng rng(5);
  const Frame tilted = test_frame();
  for (const Case& k : all_cases())
    for (int i = 0; i < 20; ++i) {
      const Vector3d wi = random_dir(tilted, rng), wo = random_dir(tilted, rng);
      CHECK(eval_brdf(k.bsdf, wi, wo, tilted.n) == eval(k.bsdf, make_frame(tilted.n), wi, wo));
    }
  CHECK(eval_brdf(Lambertian{0.3}, z, z, z) == eval_brdf(Bsdf(Lambertian{0.3}), z, z, z));
}

TEST_CASE("Every non-delta BRDF is reciprocal") {
  const Frame f = test_frame();
  for (const Case& c : all_cases()) {
    if (!has_glossy_part(c.bsdf)) continue;
    Rng rng(hash_string(c.name.c_str()));
    double max_rel = 0, max_f = 0;
    for (int i = 0; i < 20000; ++i) {
      const Vector3d wi = random_dir(f, rng), wo = random_dir(f, rng);
      const double a = eval(c.bsdf, f, wi, wo), b = eval(c.bsdf, f, wo, wi);
      max_f = std::max(max_f, a);
      if (a > 0 || b > 0) max_rel = std::max(max_rel, std::abs(a - b) / std::max(a, b));
    }
    // Near-mirror pairs, where the glossy lobes are evaluated at their peaks.
    for (int i = 0; i < 2000; ++i) {
      const Vector3d wo = random_dir(f, rng);
      const Vector3d wi =
          (2 * wo.dot(f.n) * f.n - wo + 0.02 * rng.normal3())
              .normalized();
      const double a = eval(c.bsdf, f, wi, wo), b = eval(c.bsdf, f, wo, wi);
      if (a > 0 || b > 0) max_rel = std::max(max_rel, std::abs(a - b) / std::max(a, b));
    }
    INFO(c.name << ": max relative asymmetry " << max_rel);
    CHECK(max_rel < 1e-9);
    CHECK(max_f > 0);
    if (verbose())
      std::printf("reciprocity %-34s max |f(wi,wo)-f(wo,wi)|/f = %.2e\n", c.name.c_str(), max_rel);
  }
}

TEST_CASE("White furnace: directional albedo is at most 1") {
  // Tolerance: the estimator's weights are below ~1.2 and 65536 stratified samples give a
  // standard error below 1e-3, so 1.005 is 5 sigma.
  const Frame f = test_frame();
  for (const Case& c : all_cases()) {
    double max_e = 0, min_e = 1e9;
    for (double ct : {1.0, 0.8, 0.5, 0.2, 0.05})
      for (double phi : {0.3, 1.9}) {
        const Vector3d wo = f.to_world(local_dir(ct, phi));
        const Albedo a = furnace(
            c.bsdf, f, wo, 256, hash_coords({7, std::uint64_t(ct * 100), std::uint64_t(phi * 10)}));
        const double e = a.total();
        INFO(c.name << " cos_o " << ct << " phi_o " << phi << ": albedo " << e);
        CHECK(e <= 1.005);
        max_e = std::max(max_e, e);
        min_e = std::min(min_e, e);
        if (c.wide) {  // an estimate that does not use sample() or pdf() agrees
          const double e_cos = furnace_cosine(c.bsdf, f, wo, 400);
          INFO("cosine-sampled estimate " << e_cos);
          CHECK(std::abs(a.glossy - e_cos) < 0.01 * a.glossy + 0.002);
        }
        if (ct == 1.0) CHECK(std::abs(albedo_estimate(c.bsdf, f, wo, 256) - e) < 0.01 * e + 0.002);
      }
    INFO(c.name);
    CHECK(min_e > 0.02);  // not trivially zero
    if (verbose())
      std::printf("furnace %-38s albedo in [%.4f, %.4f]\n", c.name.c_str(), min_e, max_e);
  }
  // Closed forms at normal incidence: Lambertian rho; a perfect GGX conductor of alpha 1, where
  // D = 1/pi and 1 + Lambda = (1 + 1/cos) / 2, keeps the integral of mu / (1 + mu), 1 - ln 2
  // (half its facets reflect below the horizon: single scattering); white paint with a smooth
  // coat keeps F + (1 - F)(1 - F_avg), F_avg = 0.0918 the cosine-weighted Fresnel mean of n 1.5.
  const Vector3d n = f.n;
  CHECK(std::abs(furnace(Lambertian{1.0}, f, n, 64, 1).total() - 1.0) < 1e-12);
  CHECK(std::abs(furnace(Lambertian{0.05}, f, n, 64, 1).total() - 0.05) < 1e-12);
  CHECK(std::abs(furnace(Conductor{1, 1, 1, 1e4, 0}, f, n, 256, 2).total() - (1 - std::log(2.0))) <
        0.002);
  CHECK(std::abs(furnace(GlossyPaint{1.0, 1.5, 0.02}, f, n, 256, 3).total() -
                 (0.04 + 0.96 * (1 - 0.0918))) < 0.005);
}

TEST_CASE("Sampling matches the pdf (chi-square)") {
  // The p-value function first: Q(1, x) = exp(-x), Q(1/2, x) = erfc(sqrt x), Q(3, x) closed form.
  CHECK(std::abs(gamma_q(1, 3) - std::exp(-3.0)) < 1e-12);
  CHECK(std::abs(gamma_q(0.5, 0.3) - std::erfc(std::sqrt(0.3))) < 1e-12);
  CHECK(std::abs(gamma_q(3, 2.5) - std::exp(-2.5) * (1 + 2.5 + 2.5 * 2.5 / 2)) < 1e-12);
  CHECK(std::abs(gamma_q(50, 70) - 0.0051405) < 1e-6);  // chi^2 = 140 at 100 degrees of freedom
  const Frame f = test_frame();
  const int n = 200000;
  const double threshold = 1e-4;
  for (const Case& c : all_cases()) {
    if (!has_glossy_part(c.bsdf)) continue;
    for (const auto& [ct, phi] : {std::pair{1.0, 0.0}, {0.85, 0.7}, {0.5, 0.7}, {0.17, 2.2}}) {
      const Vector3d wo = f.to_world(local_dir(ct, phi));
      const Chi2 r = chi2_test(
          c.bsdf, f, wo, n, hash_coords({hash_string(c.name.c_str()), std::uint64_t(ct * 1000)}));
      INFO(c.name << " cos_o " << ct << ": chi2 " << r.chi2 << " dof " << r.dof << " p " << r.p);
      CHECK(r.p > threshold);
      if (verbose())
        std::printf("chi2 %-36s cos_o %.2f: chi2 %8.1f dof %3d p %.3g\n", c.name.c_str(), ct,
                    r.chi2, r.dof, r.p);
    }
  }
}

TEST_CASE("Sample weight is f cos / pdf") {
  const Frame f = test_frame();
  for (const Case& c : all_cases()) {
    Rng rng(hash_string(c.name.c_str()) + 1);
    int checked = 0;
    for (int i = 0; i < 20000; ++i) {
      const Vector3d wo = random_dir(f, rng);
      const Eigen::Vector3d u = rng.uniform3();
      const BsdfSample s = sample(c.bsdf, f, wo, u.x(), u.y(), u.z());
      INFO(c.name);
      if (s.delta) {
        DeltaLobe lobes[2];
        REQUIRE(delta_lobes(c.bsdf, f, wo, lobes) >= 1);
        CHECK((s.wi - lobes[0].wi).norm() < 1e-12);
        CHECK(std::abs(s.weight * s.pdf - lobes[0].reflectance) < 1e-12);
        continue;
      }
      if (!(s.pdf > 0)) {
        CHECK(s.weight == 0);
        continue;
      }
      const double fv = eval(c.bsdf, f, s.wi, wo), p = pdf(c.bsdf, f, s.wi, wo);
      CHECK(std::abs(s.wi.norm() - 1) < 1e-12);
      CHECK(std::abs(s.pdf - p) <= 1e-9 * p);
      CHECK(std::abs(s.weight - fv * s.wi.dot(f.n) / p) <= 1e-9 * std::max(1.0, s.weight));
      ++checked;
    }
    if (has_glossy_part(c.bsdf)) CHECK(checked > 1000);
  }
}

TEST_CASE("Delta lobes: mirror direction and Fresnel energy") {
  const Frame f = test_frame();
  const auto osr = std::get<Mirror>(load_material(library_dir() + "/osr.yaml").bsdf);
  const auto mli = std::get<Mli>(load_material(library_dir() + "/mli.yaml").bsdf);
  const auto panel = std::get<SolarPanel>(load_material(library_dir() + "/solar_panel.yaml").bsdf);
  Rng rng(3);
  DeltaLobe lobes[2];
  for (int i = 0; i < 2000; ++i) {
    const Vector3d wo = random_dir(f, rng);
    const double c = wo.dot(f.n);
    const Vector3d mirror = 2 * c * f.n - wo;
    // OSR: R = R_f + (1 - R_f)^2 R_b / (1 - R_f R_b).
    REQUIRE(delta_lobes(osr, f, wo, lobes) == 1);
    CHECK((lobes[0].wi - mirror).norm() < 1e-12);
    const double rf = fresnel_dielectric(c, osr.glass_ior), rb = osr.back_reflectance;
    CHECK(std::abs(lobes[0].reflectance - (rf + (1 - rf) * (1 - rf) * rb / (1 - rf * rb))) < 1e-12);
    CHECK(lobes[0].reflectance <= 1.0);
    const Eigen::Vector3d u = rng.uniform3();
    const BsdfSample s = sample(osr, f, wo, u.x(), u.y(), u.z());
    CHECK(s.delta);
    CHECK(std::abs(s.weight - lobes[0].reflectance) < 1e-12);
    // MLI: the film's front Fresnel reflection.
    REQUIRE(delta_lobes(mli, f, wo, lobes) == 1);
    CHECK((lobes[0].wi - mirror).norm() < 1e-12);
    CHECK(std::abs(lobes[0].reflectance - fresnel_dielectric(c, mli.film_ior)) < 1e-12);
    // Solar panel: the cover glass, glass_reflectance at normal incidence.
    REQUIRE(delta_lobes(panel, f, wo, lobes) == 1);
    CHECK((lobes[0].wi - mirror).norm() < 1e-12);
  }
  REQUIRE(delta_lobes(osr, f, f.n, lobes) == 1);
  const double r_osr = lobes[0].reflectance;
  CHECK(std::abs(r_osr - 0.95) < 0.005);
  REQUIRE(delta_lobes(mli, f, f.n, lobes) == 1);
  const double r_mli = lobes[0].reflectance;
  CHECK(std::abs(r_mli - 0.07) < 0.01);
  REQUIRE(delta_lobes(panel, f, f.n, lobes) == 1);
  const double r_panel = lobes[0].reflectance;
  CHECK(std::abs(r_panel - panel.glass_reflectance) < 1e-12);
  // Grazing: every interface becomes a perfect mirror.
  CHECK(delta_lobes(osr, f, f.to_world(local_dir(1e-9, 0)), lobes) == 1);
  CHECK(lobes[0].reflectance > 0.999);
  // Models without a delta lobe, and light from below, have none.
  CHECK(delta_lobes(Lambertian{}, f, f.n, lobes) == 0);
  CHECK(delta_lobes(Conductor{}, f, f.n, lobes) == 0);
  CHECK(delta_lobes(GlossyPaint{}, f, f.n, lobes) == 0);
  CHECK(delta_lobes(osr, f, -f.n, lobes) == 0);
  if (verbose())
    std::printf("delta lobes at normal incidence: OSR %.4f, MLI front %.4f, solar glass %.4f\n",
                r_osr, r_mli, r_panel);
}

TEST_CASE("MLI wrinkle field: deterministic, RMS slope and correlation length as set") {
  const Frame f = test_frame();
  // Slope (dh/du, dh/dv) of the wrinkled normal n' ~ n - h_u t - h_v b.
  const auto slope = [&](const Vector3d& np) -> Vector2d {
    return Vector2d(-np.dot(f.t), -np.dot(f.b)) / np.dot(f.n);
  };
  const WrinkleField w{10, 5e-3};
  const Vector2d x(0.0123, -0.456);
  CHECK(wrinkle_normal(w, 42, x, f) == wrinkle_normal(w, 42, x, f));
  CHECK((wrinkle_normal(w, 42, x, f) - wrinkle_normal(w, 43, x, f)).norm() > 1e-6);
  CHECK(std::abs(wrinkle_normal(w, 42, x, f).norm() - 1) < 1e-12);
  CHECK((wrinkle_normal(WrinkleField{0, 5e-3}, 42, x, f) - f.n).norm() < 1e-15);
  // Smooth: a step of L/1000 moves the normal by much less than the RMS slope.
  CHECK((wrinkle_normal(w, 42, x, f) - wrinkle_normal(w, 42, x + Vector2d(5e-6, 0), f)).norm() <
        0.01 * std::tan(0.1745));

  for (double sigma_deg : {5.0, 10.0, 15.0})
    for (double length : {2e-3, 1e-2}) {
      const WrinkleField wf{sigma_deg, length};
      // RMS of tan(tilt) over a 200 L square, per seed; within 20 % of tan(sigma).
      for (std::uint64_t seed : {1ull, 2ull, 3ull}) {
        Rng rng(seed * 977);
        double s2 = 0, t2 = 0;
        const int n = 20000;
        for (int i = 0; i < n; ++i) {
          const Vector2d uv = 200 * length * rng.uniform2();
          const Vector3d np = wrinkle_normal(wf, seed, uv, f);
          s2 += slope(np).squaredNorm();
          t2 += std::pow(std::acos(std::clamp(np.dot(f.n), -1.0, 1.0)), 2);
        }
        const double rms_tan = std::sqrt(s2 / n), rms_angle_deg = std::sqrt(t2 / n) * 180 / kPi;
        INFO("sigma " << sigma_deg << " L " << length << " seed " << seed << ": RMS tan " << rms_tan
                      << ", RMS angle " << rms_angle_deg);
        CHECK(std::abs(rms_tan / std::tan(sigma_deg * kPi / 180) - 1) < 0.2);
        CHECK(std::abs(rms_angle_deg / sigma_deg - 1) < 0.2);
        if (verbose() && seed == 1)
          std::printf(
              "wrinkles sigma %4.1f deg L %.0e m: RMS tilt %.2f deg, RMS tan %.4f (set %.4f)\n",
              sigma_deg, length, rms_angle_deg, rms_tan, std::tan(sigma_deg * kPi / 180));
      }
      // Slope correlation rho(r) = <s(x).s(x + r)> / <|s|^2>; for a height correlation
      // exp(-r^2/L^2) it is (1 - r^2/L^2) exp(-r^2/L^2): 0.879 at L/4, 0.584 at L/2, 0 at L.
      double rho[4] = {0, 0, 0, 0}, norm = 0;
      const double rs[4] = {0.25, 0.5, 1.0, 2.0};
      for (std::uint64_t seed = 0; seed < 16; ++seed) {
        Rng rng(seed + 100);
        for (int i = 0; i < 1000; ++i) {
          const Vector2d uv = 200 * length * rng.uniform2();
          const double a = 2 * kPi * rng.uniform();
          const Vector2d s0 = slope(wrinkle_normal(wf, seed, uv, f));
          norm += s0.squaredNorm();
          for (int k = 0; k < 4; ++k)
            rho[k] += s0.dot(slope(wrinkle_normal(
                wf, seed, uv + rs[k] * length * Vector2d(std::cos(a), std::sin(a)), f)));
        }
      }
      for (double& r : rho) r /= norm;
      INFO("sigma " << sigma_deg << " L " << length << ": rho(L/4) " << rho[0] << " rho(L/2) "
                    << rho[1] << " rho(L) " << rho[2] << " rho(2L) " << rho[3]);
      CHECK(std::abs(rho[0] - 0.879) < 0.1);
      CHECK(std::abs(rho[1] - 0.584) < 0.1);
      CHECK(std::abs(rho[2]) < 0.1);
      CHECK(std::abs(rho[3] + 0.055) < 0.1);
      if (verbose())
        std::printf(
            "wrinkles sigma %4.1f deg L %.0e m: slope correlation %.3f %.3f %.3f %.3f at L/4 L/2 L "
            "2L "
            "(theory 0.879 0.584 0 -0.055)\n",
            sigma_deg, length, rho[0], rho[1], rho[2], rho[3]);
    }
  // at_surface_point hands an MLI the wrinkled frame, with the tangent kept near t.
  const Mli mli = std::get<Mli>(load_material(library_dir() + "/mli.yaml").bsdf);
  const SurfacePoint p = at_surface_point(mli, f, x, 42);
  CHECK((p.frame.n - wrinkle_normal(mli.wrinkles, 42, x, f)).norm() < 1e-12);
  CHECK(std::abs(p.frame.t.dot(p.frame.n)) < 1e-12);
  CHECK((p.frame.t.cross(p.frame.b) - p.frame.n).norm() < 1e-12);
  CHECK(p.frame.t.dot(f.t) > 0.9);
}

TEST_CASE("Solar-cell grid lines") {
  const GridLines g{0.5e-3, 20e-6, 0.8};
  CHECK(grid_fraction(g, Vector2d(0.3, 0.0)) == 1.0);
  CHECK(grid_fraction(g, Vector2d(0.3, 3 * g.pitch_m + 0.4 * g.width_m)) == 1.0);
  CHECK(grid_fraction(g, Vector2d(0.3, 3 * g.pitch_m + 0.6 * g.width_m)) == 0.0);
  CHECK(grid_fraction(g, Vector2d(0.3, 2.5 * g.pitch_m)) == 0.0);
  // Box-filtered cover against the mean of the mask over the footprint (a plain reference), for
  // random centres and footprints from a tenth of a line to three pitches.
  Rng rng(9);
  for (int i = 0; i < 300; ++i) {
    const double v = 0.01 * (rng.uniform() - 0.5);
    const double fp = g.width_m * 0.1 + 3 * g.pitch_m * rng.uniform();
    const int m = 20000;
    double ref = 0;
    for (int j = 0; j < m; ++j)
      ref += grid_fraction(g, Vector2d(0, v + fp * ((j + 0.5) / m - 0.5)));
    ref /= m;
    INFO("v " << v << " footprint " << fp);
    CHECK(std::abs(grid_fraction(g, Vector2d(0.2, v), fp) - ref) <
          2.0 / m * (fp / g.pitch_m + 1) + 1e-9);
    // A footprint of whole pitches covers exactly width / pitch, wherever it sits.
    CHECK(std::abs(grid_fraction(g, Vector2d(0, v), 7 * g.pitch_m) - g.width_m / g.pitch_m) < 1e-9);
  }
  CHECK(std::abs(grid_fraction(g, Vector2d(0, g.pitch_m - 0.25 * g.width_m), 0.5 * g.width_m) -
                 1.0) < 1e-9);
  CHECK(std::abs(grid_fraction(g, Vector2d(0, 0.5 * g.width_m), g.width_m) - 0.5) < 1e-9);
  // The area mean of the mask is width / pitch (binomial standard error 4.4e-4).
  double mean = 0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) mean += grid_fraction(g, Vector2d(0, 0.1 * (rng.uniform() - 0.5)));
  CHECK(std::abs(mean / n - 0.04) < 0.003);
  // On a line the panel is brighter than between lines; the area mean lies in between.
  const auto panel = std::get<SolarPanel>(load_material(library_dir() + "/solar_panel.yaml").bsdf);
  CHECK(std::abs(panel.grid_cover - 0.04) < 1e-12);
  const Frame f = test_frame();
  const auto on = at_surface_point(panel, f, Vector2d(0, 0), 0);
  const auto off = at_surface_point(panel, f, Vector2d(0, 0.5 * panel.grid.pitch_m), 0);
  CHECK(std::get<SolarPanel>(on.bsdf).grid_cover == 1.0);
  CHECK(std::get<SolarPanel>(off.bsdf).grid_cover == 0.0);
  const Vector3d z = f.n;
  CHECK(eval(on.bsdf, f, z, z) > eval(panel, f, z, z));
  CHECK(eval(panel, f, z, z) > eval(off.bsdf, f, z, z));
  CHECK(std::abs(eval(off.bsdf, f, z, z) - 0.98 * 0.98 * 0.05 / kPi) < 1e-12);
}

TEST_CASE("Every material file in the library loads") {
  int count = 0;
  for (const auto& e : fs::directory_iterator(library_dir())) {
    if (e.path().extension() != ".yaml") continue;
    INFO(e.path().string());
    Material m;
    REQUIRE_NOTHROW(m = load_material(e.path().string()));
    CHECK(m.name == e.path().stem().string());
    CHECK(!m.description.empty());
    ++count;
  }
  CHECK(count >= 12);
  const auto get = [](const std::string& name) {
    return load_material(library_dir() + "/" + name + ".yaml").bsdf;
  };
  CHECK(std::get<Lambertian>(get("black_paint")).albedo == 0.05);
  CHECK(std::get<Lambertian>(get("white_plastic")).albedo == 0.80);
  const auto al = std::get<Conductor>(get("brushed_aluminium"));
  CHECK((al.alpha_x == 0.09 && al.alpha_y == 0.13 && al.ior_n == 2.7 && al.ior_k == 8.2 &&
         al.diffuse_albedo == 0.15));
  const auto pm = std::get<Conductor>(get("polished_metal"));
  CHECK((pm.alpha_x == pm.alpha_y && pm.alpha_x >= 0.01 && pm.alpha_x <= 0.03 &&
         pm.diffuse_albedo == 0));
  CHECK(std::get<GlossyPaint>(get("glossy_white_paint")).albedo == 0.8);
  CHECK(std::get<GlossyPaint>(get("glossy_black_paint")).albedo == 0.05);
  const auto mli = std::get<Mli>(get("mli"));
  CHECK((mli.film_ior == 1.70 && mli.wrinkles.slope_rms_deg >= 5 &&
         mli.wrinkles.slope_rms_deg <= 15));
  CHECK(std::get<SolarPanel>(get("solar_panel")).cell_albedo == 0.05);
  CHECK(std::get<Mirror>(get("osr")).back_reflectance == 0.95);
}

TEST_CASE("Bad material values fail naming the field") {
  struct Bad {
    std::string text, field;
  };
  const std::vector<Bad> bad = {
      {"model: lambertian\nalbedo: 1.5\n", "albedo"},
      {"model: lambertian\nalbedo: .nan\n", "albedo"},
      {"model: lambertian\nalbdo: 0.5\nalbedo: 0.5\n", "albdo"},
      {"model: lambertain\nalbedo: 0.5\n", "model"},
      {"model: oren_nayar\nalbedo: 0.5\n", "sigma_deg"},
      {"model: oren_nayar\nalbedo: 0.5\nsigma_deg: -3\n", "sigma_deg"},
      {"model: conductor\nalpha_x: -0.1\nalpha_y: 0.1\nior_n: 2.7\nior_k: 8.2\n", "alpha_x"},
      {"model: conductor\nalpha: 0\nior_n: 2.7\nior_k: 8.2\n", "alpha"},
      {"model: conductor\nalpha: 0.1\nalpha_x: 0.1\nior_n: 2.7\nior_k: 8.2\n", "alpha"},
      {"model: conductor\nalpha: 0.1\nior_n: 2.7\nior_k: -1\n", "ior_k"},
      {"model: conductor\nalpha: 0.1\nior_n: 2.7\nior_k: 8.2\ndiffuse_albedo: 1.2\n",
       "diffuse_albedo"},
      {"model: glossy_paint\nalbedo: 0.8\ncoat_ior: 0.5\ncoat_alpha: 0.1\n", "coat_ior"},
      {"model: mli\nfilm_ior: 1.7\nmetal_ior_n: 2.7\nmetal_ior_k: 8.2\nmetal_alpha: 0.03\n"
       "wrinkle_slope_deg: 60\nwrinkle_correlation_length_m: 0.005\n",
       "wrinkle_slope_deg"},
      {"model: mli\nfilm_ior: 1.7\nmetal_ior_n: 2.7\nmetal_ior_k: 8.2\nmetal_alpha: 0.03\n"
       "wrinkle_slope_deg: 10\nwrinkle_correlation_length_m: 0\n",
       "wrinkle_correlation_length_m"},
      {"model: solar_panel\nglass_reflectance: 0.02\ncell_albedo: 0.05\ngrid_pitch_m: 0.0005\n"
       "grid_width_m: 0.001\ngrid_albedo: 0.8\n",
       "grid_width_m"},
      {"model: mirror\nglass_ior: 1.453\nback_reflectance: 1.2\n", "back_reflectance"},
  };
  for (std::size_t i = 0; i < bad.size(); ++i) {
    const fs::path p = write_tmp("bad" + std::to_string(i) + ".yaml", "name: bad\n" + bad[i].text);
    INFO(bad[i].text);
    try {
      load_material(p.string());
      FAIL("accepted a bad value");
    } catch (const InputError& e) {
      CHECK(e.field() == bad[i].field);
      CHECK(e.file() == p.string());
      CHECK(e.line() > 0);
    }
  }
  // A good file written the same way loads (the failures above are the values, not the files).
  const fs::path good =
      write_tmp("good.yaml", "name: good\nmodel: conductor\nalpha: 0.1\nior_n: 2.7\nior_k: 8.2\n");
  CHECK(std::get<Conductor>(load_material(good.string()).bsdf).alpha_y == 0.1);
  try {
    load_material(write_tmp("range.yaml", "name: r\nmodel: lambertian\nalbedo: 1.5\n").string());
  } catch (const InputError& e) {
    CHECK_THAT(e.what(), Catch::Contains("must be in [0, 1], got 1.5"));
  }
}
