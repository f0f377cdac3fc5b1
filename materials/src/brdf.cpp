#include "sltwin/materials/brdf.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <complex>
#include <numbers>

#include "sltwin/core/phase.h"
#include "sltwin/core/rng.h"

namespace sltwin::materials {

using Vec3 = Eigen::Vector3d;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kInvPi = std::numbers::inv_pi;

double sq(double x) { return x * x; }
double deg2rad(double d) { return d * (kPi / 180.0); }

// Mirror direction of w about the unit vector m.
Vec3 reflect(const Vec3& w, const Vec3& m) { return 2.0 * w.dot(m) * m - w; }

// Cosine-weighted hemisphere (Malley's method: uniform on the disk, projected up); pdf cos/pi.
Vec3 sample_cosine(double u1, double u2) {
  const double r = std::sqrt(u1), phi = 2.0 * kPi * u2;
  return {r * std::cos(phi), r * std::sin(phi), std::sqrt(std::max(0.0, 1.0 - u1))};
}

// Direction inside a smooth film of index eta (> 1) of the external direction w (local, w.z > 0):
// Snell's law, the tangential component shrinks by 1/eta; both point away from the surface.
Vec3 refract_in(const Vec3& w, double eta) {
  const double x = w.x() / eta, y = w.y() / eta;
  return {x, y, std::sqrt(std::max(0.0, 1.0 - x * x - y * y))};
}

// --- GGX (Trowbridge-Reitz) microfacets ----------------------------------------------------------

struct Ggx {
  double ax, ay;
  double d(const Vec3& m) const { return ggx_d(m, ax, ay); }
  double lambda(const Vec3& w) const { return ggx_lambda(w, ax, ay); }
  double g1(const Vec3& w) const { return 1.0 / (1.0 + lambda(w)); }
  // Smith height-correlated masking-shadowing, Heitz 2014: G2 = 1 / (1 + Lambda(wi) + Lambda(wo)).
  double g2(const Vec3& wi, const Vec3& wo) const { return 1.0 / (1.0 + lambda(wi) + lambda(wo)); }

  // Specular microfacet BRDF without Fresnel, f / F = D(h) G2 / (4 cos_i cos_o) (Walter et al.
  // 2007 eq. 20); h the half vector. Needs wi.z, wo.z > 0.
  double f_over_fresnel(const Vec3& wi, const Vec3& wo, const Vec3& h) const {
    return d(h) * g2(wi, wo) / (4.0 * wi.z() * wo.z());
  }

  // Visible-normal sampling, Heitz 2018, "Sampling the GGX distribution of visible normals",
  // JCGT 7(4): stretch wo to the alpha = 1 configuration, sample the projected hemisphere
  // (a disk, warped towards the visible half), unstretch. Density of m: G1(wo) max(0, wo.m)
  // D(m) / wo.z.
  Vec3 sample_visible_normal(const Vec3& wo, double u1, double u2) const {
    const Vec3 vh = Vec3(ax * wo.x(), ay * wo.y(), wo.z()).normalized();
    const double len2 = sq(vh.x()) + sq(vh.y());
    const Vec3 t1 = len2 > 0 ? Vec3(-vh.y(), vh.x(), 0) / std::sqrt(len2) : Vec3(1, 0, 0);
    const Vec3 t2 = vh.cross(t1);
    const double r = std::sqrt(u1), phi = 2.0 * kPi * u2;
    const double p1 = r * std::cos(phi);
    const double s = 0.5 * (1.0 + vh.z());
    const double p2 = (1.0 - s) * std::sqrt(std::max(0.0, 1.0 - p1 * p1)) + s * r * std::sin(phi);
    const Vec3 nh = p1 * t1 + p2 * t2 + std::sqrt(std::max(0.0, 1.0 - p1 * p1 - p2 * p2)) * vh;
    return Vec3(ax * nh.x(), ay * nh.y(), std::max(0.0, nh.z())).normalized();
  }
  // Density of wi = reflect(wo, m) under visible-normal sampling: the Jacobian of the reflection
  // is 1 / (4 wo.h) (Walter et al. 2007 eq. 14), so pdf = G1(wo) D(h) / (4 wo.z).
  double pdf_reflect(const Vec3& wo, const Vec3& h) const { return g1(wo) * d(h) / (4.0 * wo.z()); }
};

Vec3 half_vector(const Vec3& wi, const Vec3& wo) { return (wi + wo).normalized(); }

bool upper(const Vec3& wi, const Vec3& wo) { return wi.z() > 0 && wo.z() > 0; }

// A failed sample: no direction, weight 0, pdf 0.
BsdfSample failed() { return {}; }

// p = a / (a + b), 0 when both are 0 (lobe-selection probabilities).
double share(double a, double b) { return a + b > 0 ? a / (a + b) : 0.0; }

// --- Lambertian ----------------------------------------------------------------------------------
double eval_local(const Lambertian& m, const Vec3& wi, const Vec3& wo) {
  return upper(wi, wo) ? m.albedo * kInvPi : 0.0;
}
double pdf_local(const Lambertian&, const Vec3& wi, const Vec3& wo) {
  return upper(wi, wo) ? wi.z() * kInvPi : 0.0;
}
BsdfSample sample_local(const Lambertian& m, const Vec3& wo, double u1, double u2, double) {
  if (wo.z() <= 0) return failed();
  const Vec3 wi = sample_cosine(u1, u2);
  return {wi, m.albedo, wi.z() * kInvPi, false};
}

// --- Oren-Nayar ----------------------------------------------------------------------------------

// Oren & Nayar 1994, "Generalization of Lambert's reflectance model", qualitative model:
// f = rho/pi (A + B max(0, cos(phi_i - phi_o)) sin(alpha) tan(beta)), alpha = max(theta_i,
// theta_o), beta = min, A = 1 - 0.5 s2 / (s2 + 0.33), B = 0.45 s2 / (s2 + 0.09), s2 = sigma^2.
// cos(dphi) sin(alpha) tan(beta) = (wi_xy . wo_xy) / max(cos_i, cos_o), exactly symmetric.
// The published fit gains energy at grazing view for sigma < 18.7 deg (albedo A + B/2 at
// theta_o = 90 deg, up to 1.5 % above rho); B is capped at 2 (1 - A) so that A + B/2 <= 1,
// which leaves the model unchanged for sigma >= 18.7 deg.
struct OrenNayarAB {
  double a, b;
};
OrenNayarAB oren_nayar_ab(double sigma_deg) {
  const double s2 = sq(deg2rad(sigma_deg));
  const double a = 1.0 - 0.5 * s2 / (s2 + 0.33);
  const double b = std::min(0.45 * s2 / (s2 + 0.09), 2.0 * (1.0 - a));
  return {a, b};
}
double eval_local(const OrenNayar& m, const Vec3& wi, const Vec3& wo) {
  if (!upper(wi, wo)) return 0.0;
  const auto [a, b] = oren_nayar_ab(m.sigma_deg);
  const double proj = std::max(0.0, wi.x() * wo.x() + wi.y() * wo.y());
  return m.albedo * kInvPi * (a + b * proj / std::max(wi.z(), wo.z()));
}
double pdf_local(const OrenNayar&, const Vec3& wi, const Vec3& wo) {
  return upper(wi, wo) ? wi.z() * kInvPi : 0.0;
}
BsdfSample sample_local(const OrenNayar& m, const Vec3& wo, double u1, double u2, double) {
  if (wo.z() <= 0) return failed();
  const Vec3 wi = sample_cosine(u1, u2);
  return {wi, kPi * eval_local(m, wi, wo), wi.z() * kInvPi, false};
}

// --- Conductor -----------------------------------------------------------------------------------

double conductor_specular(const Conductor& m, const Vec3& wi, const Vec3& wo) {
  const Ggx g{m.alpha_x, m.alpha_y};
  const Vec3 h = half_vector(wi, wo);
  return fresnel_conductor(wo.dot(h), m.ior_n, m.ior_k) * g.f_over_fresnel(wi, wo, h);
}
// Probability of sampling the diffuse lobe: its share of the albedo, with the specular share
// estimated by the Fresnel reflectance at wo.
double conductor_p_diffuse(const Conductor& m, const Vec3& wo) {
  if (m.diffuse_albedo <= 0) return 0.0;
  const double spec = (1.0 - m.diffuse_albedo) * fresnel_conductor(wo.z(), m.ior_n, m.ior_k);
  return share(m.diffuse_albedo, spec);
}
double eval_local(const Conductor& m, const Vec3& wi, const Vec3& wo) {
  if (!upper(wi, wo)) return 0.0;
  return (1.0 - m.diffuse_albedo) * conductor_specular(m, wi, wo) + m.diffuse_albedo * kInvPi;
}
double pdf_local(const Conductor& m, const Vec3& wi, const Vec3& wo) {
  if (!upper(wi, wo)) return 0.0;
  const Ggx g{m.alpha_x, m.alpha_y};
  const double pd = conductor_p_diffuse(m, wo);
  return pd * wi.z() * kInvPi + (1.0 - pd) * g.pdf_reflect(wo, half_vector(wi, wo));
}
BsdfSample sample_local(const Conductor& m, const Vec3& wo, double u1, double u2, double u3) {
  if (wo.z() <= 0) return failed();
  const Ggx g{m.alpha_x, m.alpha_y};
  const double pd = conductor_p_diffuse(m, wo);
  Vec3 wi;
  if (u3 < pd) {
    wi = sample_cosine(u1, u2);
  } else {
    const Vec3 h = g.sample_visible_normal(wo, u1, u2);
    wi = reflect(wo, h);
    if (wi.z() <= 0) return failed();
    if (pd == 0) {  // a single GGX lobe: f cos / pdf = F G2 / G1 (Heitz 2018)
      const double w = fresnel_conductor(wo.dot(h), m.ior_n, m.ior_k) * g.g2(wi, wo) / g.g1(wo);
      return {wi, w, g.pdf_reflect(wo, h), false};
    }
  }
  const double p = pdf_local(m, wi, wo);
  if (!(p > 0)) return failed();
  return {wi, eval_local(m, wi, wo) * wi.z() / p, p, false};
}

// --- Glossy paint --------------------------------------------------------------------------------

double paint_coat(const GlossyPaint& m, const Vec3& wi, const Vec3& wo) {
  const Ggx g{m.coat_alpha, m.coat_alpha};
  const Vec3 h = half_vector(wi, wo);
  return fresnel_dielectric(wo.dot(h), m.coat_ior) * g.f_over_fresnel(wi, wo, h);
}
double paint_p_coat(const GlossyPaint& m, const Vec3& wo) {
  const double f = fresnel_dielectric(wo.z(), m.coat_ior);
  return m.albedo > 0 ? share(f, m.albedo * (1.0 - f)) : 1.0;
}
double eval_local(const GlossyPaint& m, const Vec3& wi, const Vec3& wo) {
  if (!upper(wi, wo)) return 0.0;
  const double ti = 1.0 - fresnel_dielectric(wi.z(), m.coat_ior);
  const double to = 1.0 - fresnel_dielectric(wo.z(), m.coat_ior);
  return paint_coat(m, wi, wo) + ti * to * m.albedo * kInvPi;
}
double pdf_local(const GlossyPaint& m, const Vec3& wi, const Vec3& wo) {
  if (!upper(wi, wo)) return 0.0;
  const Ggx g{m.coat_alpha, m.coat_alpha};
  const double pc = paint_p_coat(m, wo);
  return pc * g.pdf_reflect(wo, half_vector(wi, wo)) + (1.0 - pc) * wi.z() * kInvPi;
}
BsdfSample sample_local(const GlossyPaint& m, const Vec3& wo, double u1, double u2, double u3) {
  if (wo.z() <= 0) return failed();
  const Vec3 wi =
      u3 < paint_p_coat(m, wo)
          ? reflect(wo, Ggx{m.coat_alpha, m.coat_alpha}.sample_visible_normal(wo, u1, u2))
          : sample_cosine(u1, u2);
  if (wi.z() <= 0) return failed();
  const double p = pdf_local(m, wi, wo);
  if (!(p > 0)) return failed();
  return {wi, eval_local(m, wi, wo) * wi.z() / p, p, false};
}

// --- MLI -----------------------------------------------------------------------------------------

double mli_front(const Mli& m, const Vec3& wo) { return fresnel_dielectric(wo.z(), m.film_ior); }
// GGX lobe of the metal inside the film, directions inside; Fresnel against the film index.
double mli_metal(const Mli& m, const Vec3& wi_f, const Vec3& wo_f) {
  const Ggx g{m.metal_alpha, m.metal_alpha};
  const Vec3 h = half_vector(wi_f, wo_f);
  return fresnel_conductor(wo_f.dot(h), m.metal_ior_n / m.film_ior, m.metal_ior_k / m.film_ior) *
         g.f_over_fresnel(wi_f, wo_f, h);
}
// Probability of the delta lobe: front reflectance against the metal's, both at wo.
double mli_p_delta(const Mli& m, const Vec3& wo) {
  const double rf = mli_front(m, wo);
  const double rm = fresnel_conductor(refract_in(wo, m.film_ior).z(), m.metal_ior_n / m.film_ior,
                                      m.metal_ior_k / m.film_ior);
  return share(rf, (1.0 - rf) * rm);
}
double eval_local(const Mli& m, const Vec3& wi, const Vec3& wo) {
  if (!upper(wi, wo)) return 0.0;
  const double ti = 1.0 - fresnel_dielectric(wi.z(), m.film_ior);
  const double to = 1.0 - fresnel_dielectric(wo.z(), m.film_ior);
  return ti * to * mli_metal(m, refract_in(wi, m.film_ior), refract_in(wo, m.film_ior)) /
         sq(m.film_ior);
}
double pdf_local(const Mli& m, const Vec3& wi, const Vec3& wo) {
  if (!upper(wi, wo)) return 0.0;
  const Ggx g{m.metal_alpha, m.metal_alpha};
  const Vec3 wi_f = refract_in(wi, m.film_ior), wo_f = refract_in(wo, m.film_ior);
  // Solid angle inside the film per solid angle outside: dw' / dw = cos_i / (eta^2 cos_i').
  const double jacobian = wi.z() / (sq(m.film_ior) * wi_f.z());
  return (1.0 - mli_p_delta(m, wo)) * g.pdf_reflect(wo_f, half_vector(wi_f, wo_f)) * jacobian;
}
BsdfSample sample_local(const Mli& m, const Vec3& wo, double u1, double u2, double u3) {
  if (wo.z() <= 0) return failed();
  const double pdelta = mli_p_delta(m, wo);
  if (u3 < pdelta) return {Vec3(-wo.x(), -wo.y(), wo.z()), mli_front(m, wo) / pdelta, pdelta, true};
  const Vec3 wo_f = refract_in(wo, m.film_ior);
  const Vec3 h = Ggx{m.metal_alpha, m.metal_alpha}.sample_visible_normal(wo_f, u1, u2);
  const Vec3 wi_f = reflect(wo_f, h);
  if (wi_f.z() <= 0) return failed();
  // Out through the film; beyond the critical angle the light is trapped (dropped).
  const double x = wi_f.x() * m.film_ior, y = wi_f.y() * m.film_ior;
  if (x * x + y * y >= 1.0) return failed();
  const Vec3 wi(x, y, std::sqrt(1.0 - x * x - y * y));
  const double p = pdf_local(m, wi, wo);
  if (!(p > 0)) return failed();
  return {wi, eval_local(m, wi, wo) * wi.z() / p, p, false};
}

// --- Solar panel ---------------------------------------------------------------------------------

// Index of the single interface that reflects r0 at normal incidence: sqrt(r0) = (n-1)/(n+1).
double equivalent_ior(double r0) {
  const double s = std::sqrt(std::max(0.0, r0));
  return (1.0 + s) / (1.0 - s);
}
double panel_glass(const SolarPanel& m, double cos_theta) {
  return fresnel_dielectric(cos_theta, equivalent_ior(m.glass_reflectance));
}
double panel_diffuse_albedo(const SolarPanel& m) {
  return (1.0 - m.grid_cover) * m.cell_albedo + m.grid_cover * m.grid.albedo;
}
double panel_p_delta(const SolarPanel& m, const Vec3& wo) {
  const double r = panel_glass(m, wo.z());
  return share(r, (1.0 - r) * panel_diffuse_albedo(m));
}
double eval_local(const SolarPanel& m, const Vec3& wi, const Vec3& wo) {
  if (!upper(wi, wo)) return 0.0;
  return (1.0 - panel_glass(m, wi.z())) * (1.0 - panel_glass(m, wo.z())) * panel_diffuse_albedo(m) *
         kInvPi;
}
double pdf_local(const SolarPanel& m, const Vec3& wi, const Vec3& wo) {
  return upper(wi, wo) ? (1.0 - panel_p_delta(m, wo)) * wi.z() * kInvPi : 0.0;
}
BsdfSample sample_local(const SolarPanel& m, const Vec3& wo, double u1, double u2, double u3) {
  if (wo.z() <= 0) return failed();
  const double pdelta = panel_p_delta(m, wo);
  if (u3 < pdelta)
    return {Vec3(-wo.x(), -wo.y(), wo.z()), panel_glass(m, wo.z()) / pdelta, pdelta, true};
  const Vec3 wi = sample_cosine(u1, u2);
  const double p = pdf_local(m, wi, wo);
  if (!(p > 0)) return failed();
  return {wi, eval_local(m, wi, wo) * wi.z() / p, p, false};
}

// --- Mirror (OSR) --------------------------------------------------------------------------------

double mirror_reflectance(const Mirror& m, double cos_theta) {
  const double rf = fresnel_dielectric(cos_theta, m.glass_ior), rb = m.back_reflectance;
  return rf + sq(1.0 - rf) * rb / (1.0 - rf * rb);
}
double eval_local(const Mirror&, const Vec3&, const Vec3&) { return 0.0; }
double pdf_local(const Mirror&, const Vec3&, const Vec3&) { return 0.0; }
BsdfSample sample_local(const Mirror& m, const Vec3& wo, double, double, double) {
  if (wo.z() <= 0) return failed();
  return {Vec3(-wo.x(), -wo.y(), wo.z()), mirror_reflectance(m, wo.z()), 1.0, true};
}

// Reflectance of each model's delta lobe at wo (local), 0 for none.
double delta_reflectance(const Bsdf& bsdf, const Vec3& wo) {
  if (const auto* m = std::get_if<Mli>(&bsdf)) return mli_front(*m, wo);
  if (const auto* m = std::get_if<SolarPanel>(&bsdf)) return panel_glass(*m, wo.z());
  if (const auto* m = std::get_if<Mirror>(&bsdf)) return mirror_reflectance(*m, wo.z());
  return 0.0;
}

}  // namespace

// --- Public interface ----------------------------------------------------------------------------

Frame make_frame(const Vec3& n, const Vec3& tangent) {
  const Vec3 t = tangent - n * n.dot(tangent);
  const double len2 = t.squaredNorm();
  if (!(len2 > 1e-24 * tangent.squaredNorm())) return make_frame(n);  // parallel or zero
  const Vec3 tu = t / std::sqrt(len2);
  return {tu, n.cross(tu), n};
}

double eval(const Bsdf& bsdf, const Frame& frame, const Vec3& wi, const Vec3& wo) {
  const Vec3 li = frame.to_local(wi), lo = frame.to_local(wo);
  return std::visit([&](const auto& m) { return eval_local(m, li, lo); }, bsdf);
}

double pdf(const Bsdf& bsdf, const Frame& frame, const Vec3& wi, const Vec3& wo) {
  const Vec3 li = frame.to_local(wi), lo = frame.to_local(wo);
  return std::visit([&](const auto& m) { return pdf_local(m, li, lo); }, bsdf);
}

BsdfSample sample(const Bsdf& bsdf, const Frame& frame, const Vec3& wo, double u1, double u2,
                  double u3) {
  const Vec3 lo = frame.to_local(wo);
  BsdfSample s = std::visit([&](const auto& m) { return sample_local(m, lo, u1, u2, u3); }, bsdf);
  if (s.delta)
    s.wi = reflect(wo, frame.n);  // exactly 2 (n.wo) n - wo
  else if (s.pdf > 0)
    s.wi = frame.to_world(s.wi);
  return s;
}

int delta_lobes(const Bsdf& bsdf, const Frame& frame, const Vec3& wo, DeltaLobe out[2]) {
  const Vec3 lo = frame.to_local(wo);
  if (lo.z() <= 0) return 0;
  const double r = delta_reflectance(bsdf, lo);
  if (std::holds_alternative<Mirror>(bsdf) || r > 0) {
    out[0] = {reflect(wo, frame.n), r};
    return 1;
  }
  return 0;
}

double albedo_estimate(const Bsdf& bsdf, const Frame& frame, const Vec3& wo, int n_sqrt) {
  double sum = 0;
  for (int i = 0; i < n_sqrt; ++i)
    for (int j = 0; j < n_sqrt; ++j) {
      Rng rng(hash_coords({0x616c6265646fULL, std::uint64_t(i), std::uint64_t(j)}));
      const double u1 = (i + rng.uniform()) / n_sqrt, u2 = (j + rng.uniform()) / n_sqrt;
      sum += sample(bsdf, frame, wo, u1, u2, rng.uniform()).weight;
    }
  return sum / sq(n_sqrt);
}

double eval_brdf(const Bsdf& bsdf, const Vec3& wi, const Vec3& wo, const Vec3& n) {
  return eval(bsdf, make_frame(n), wi, wo);
}

double fresnel_dielectric(double cos_i, double eta) {
  if (cos_i < 0) {
    cos_i = -cos_i;
    eta = 1.0 / eta;
  }
  cos_i = std::min(cos_i, 1.0);
  const double sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
  if (sin2_t >= 1.0) return 1.0;  // total internal reflection
  const double cos_t = std::sqrt(1.0 - sin2_t);
  const double rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
  const double rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
  return 0.5 * (rs * rs + rp * rp);
}

double fresnel_conductor(double cos_i, double n, double k) {
  // Complex Snell law: eta cos_t = w = sqrt(eta^2 - sin^2_i) (the principal root is the decaying
  // wave for k > 0); then the s and p amplitude coefficients (Born & Wolf, Sec. 14.2),
  // rs = (c - w) / (c + w) and rp = (eta^2 c - w) / (eta^2 c + w). Written out in real
  // arithmetic: eta^2 = A + iB, w = a + ib with |w|^2 = sqrt((A - s^2)^2 + B^2).
  const double c = std::clamp(cos_i, 0.0, 1.0);
  const double A = n * n - k * k, B = 2.0 * n * k;
  const double t = A - (1.0 - c * c);
  const double m = std::sqrt(t * t + B * B);
  const double a = std::sqrt(std::max(0.0, 0.5 * (m + t))), b = std::sqrt(std::max(0.0, 0.5 * (m - t)));
  const double rs = (sq(c - a) + b * b) / (sq(c + a) + b * b);
  const double rp = (sq(A * c - a) + sq(B * c - b)) / (sq(A * c + a) + sq(B * c + b));
  return 0.5 * (rs + rp);
}

double ggx_d(const Vec3& m, double alpha_x, double alpha_y) {
  if (m.z() <= 0) return 0.0;
  const double t = sq(m.x() / alpha_x) + sq(m.y() / alpha_y) + sq(m.z());
  return 1.0 / (kPi * alpha_x * alpha_y * t * t);
}

double ggx_lambda(const Vec3& w, double alpha_x, double alpha_y) {
  // Lambda = (-1 + sqrt(1 + a^2 tan^2 theta)) / 2 with a^2 the roughness projected on w's
  // azimuth; written as x / (2 (1 + sqrt(1 + x))) to stay accurate near the normal.
  const double x = (sq(alpha_x * w.x()) + sq(alpha_y * w.y())) / sq(w.z());
  return 0.5 * x / (1.0 + std::sqrt(1.0 + x));
}

// --- Spatial variation ---------------------------------------------------------------------------

namespace {

constexpr int kWrinkleWaves = 32;

// sin(kx u + ky v + phase) of every wave, built for AVX-512, AVX2 and the x86-64 baseline and
// picked at load time (4, 8 and 16 iterations of the phase kernel; a call per wave before).
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
void wave_sines(const double* __restrict kx, const double* __restrict ky, const double* __restrict phase, double u,
                double v, double* __restrict s) {
  for (int j = 0; j < kWrinkleWaves; ++j) s[j] = sincos_phase(kx[j] * u + ky[j] * v + phase[j]).s;
}

// Height-field gradient (dh/du, dh/dv) of the wrinkle field: h = a sum_j cos(k_j . x + phi_j)
// with k_j drawn from the 2D Gaussian spectrum of exp(-r^2 / L^2) (per-component standard
// deviation sqrt(2) / L, magnitude Rayleigh-distributed), phi_j uniform (spectral synthesis,
// e.g. Shinozuka & Deodatis 1991). The amplitude a sets the spatial mean of |grad h|^2,
// a^2 / 2 sum |k_j|^2, to tan^2(slope_rms).
Eigen::Vector2d wrinkle_gradient(const WrinkleField& w, std::uint64_t seed,
                                 const Eigen::Vector2d& uv) {
  if (w.slope_rms_deg <= 0) return Eigen::Vector2d::Zero();
  // The waves depend only on the seed and the field's parameters: the last set drawn is kept
  // per thread, since a renderer asks for one surface's normals many times in a row.
  struct Waves {
    std::uint64_t seed;
    double correlation_length_m, slope_rms_deg;
    double kx[kWrinkleWaves], ky[kWrinkleWaves], phase[kWrinkleWaves], a;
  };
  thread_local Waves last{~0ull, -1.0, -1.0, {}, {}, {}, 0.0};
  Waves& wv = last;
  if (wv.seed != seed || wv.correlation_length_m != w.correlation_length_m || wv.slope_rms_deg != w.slope_rms_deg) {
    const double sigma_k = std::sqrt(2.0) / w.correlation_length_m;
    double sum_k2 = 0;
    for (int j = 0; j < kWrinkleWaves; ++j) {
      Rng rng(hash_coords({seed, 0x77726e6b6cULL, std::uint64_t(j)}));
      const double r = sigma_k * std::sqrt(-2.0 * std::log(1.0 - rng.uniform()));
      const double theta = 2.0 * kPi * rng.uniform();
      wv.kx[j] = r * std::cos(theta);
      wv.ky[j] = r * std::sin(theta);
      wv.phase[j] = 2.0 * kPi * rng.uniform();
      sum_k2 += r * r;
    }
    wv.a = sum_k2 > 0 ? std::tan(deg2rad(w.slope_rms_deg)) * std::sqrt(2.0 / sum_k2) : 0.0;
    wv.seed = seed;
    wv.correlation_length_m = w.correlation_length_m;
    wv.slope_rms_deg = w.slope_rms_deg;
  }
  if (!(wv.a > 0)) return Eigen::Vector2d::Zero();
  // The waves' sines in one vectorised loop, then summed in wave order (the same sums on every
  // ISA: this file is compiled with -ffp-contract=off).
  double s[kWrinkleWaves];
  wave_sines(wv.kx, wv.ky, wv.phase, uv.x(), uv.y(), s);
  const double a = wv.a;
  double gx = 0, gy = 0;
  for (int j = 0; j < kWrinkleWaves; ++j) {
    const double as = a * s[j];
    gx -= as * wv.kx[j];
    gy -= as * wv.ky[j];
  }
  return {gx, gy};
}

// Length of [0, v] covered by lines of width w centred at multiples of the pitch p.
double grid_covered(double v, double p, double w) {
  const double k = std::floor(v / p), x = v - k * p;
  return k * w + std::min(x, 0.5 * w) + std::max(0.0, x - (p - 0.5 * w));
}

}  // namespace

Vec3 wrinkle_normal(const WrinkleField& w, std::uint64_t seed, const Eigen::Vector2d& uv_m,
                    const Frame& frame) {
  // Surface p = u t + v b + h n: the normal dp/du x dp/dv is n - h_u t - h_v b.
  const Eigen::Vector2d g = wrinkle_gradient(w, seed, uv_m);
  return (frame.n - g.x() * frame.t - g.y() * frame.b).normalized();
}

double grid_fraction(const GridLines& g, const Eigen::Vector2d& uv_m, double footprint_m) {
  const double v = uv_m.y();
  if (footprint_m <= 0)
    return std::abs(v - g.pitch_m * std::round(v / g.pitch_m)) < 0.5 * g.width_m ? 1.0 : 0.0;
  const double lo = v - 0.5 * footprint_m, hi = v + 0.5 * footprint_m;
  return std::clamp(
      (grid_covered(hi, g.pitch_m, g.width_m) - grid_covered(lo, g.pitch_m, g.width_m)) /
          footprint_m,
      0.0, 1.0);
}

SurfacePoint at_surface_point(const Bsdf& bsdf, const Frame& frame, const Eigen::Vector2d& uv_m,
                              std::uint64_t seed, double footprint_m) {
  SurfacePoint p{bsdf, frame};
  if (const auto* m = std::get_if<Mli>(&bsdf)) {
    p.frame = make_frame(wrinkle_normal(m->wrinkles, seed, uv_m, frame), frame.t);
  } else if (const auto* s = std::get_if<SolarPanel>(&bsdf)) {
    SolarPanel local = *s;
    local.grid_cover = grid_fraction(s->grid, uv_m, footprint_m);
    p.bsdf = local;
  }
  return p;
}

}  // namespace sltwin::materials
