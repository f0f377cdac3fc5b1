// BRDF models of the materials module: pure functions of (model parameters, shading frame,
// directions), monochromatic at the laser wavelength (810 nm), double precision, no state.
//
// Conventions: wi and wo are unit vectors pointing away from the surface; f(wi, wo) is in 1/sr.
// Directions below the frame's normal give f = 0 (reflection only; no model here transmits).
// The set of models is closed, so it is a std::variant dispatched with std::visit.
// Material files and their loading live in material.h; PHYSICS.md ("Materials") has the table
// the parameters come from.
#pragma once
#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <variant>

namespace sltwin::materials {

// ---------------------------------------------------------------------------------------------
// Shading frame

// Orthonormal, right-handed (t x b = n). n is the normal; t is the direction that anisotropic
// models measure alpha_x along (the brushing direction of brushed metal, the grid-line direction
// of a solar cell); surface coordinates uv_m are metres along (t, b).
struct Frame {
  Eigen::Vector3d t, b, n;
  Eigen::Vector3d to_local(const Eigen::Vector3d& v) const {
    return {v.dot(t), v.dot(b), v.dot(n)};
  }
  Eigen::Vector3d to_world(const Eigen::Vector3d& v) const {
    return v.x() * t + v.y() * b + v.z() * n;
  }
};

// A frame from the unit normal alone (the tangent is arbitrary; it is continuous in n except
// where n.z changes sign). Duff et al. 2017, "Building an orthonormal basis, revisited", JCGT 6(1).
inline Frame make_frame(const Eigen::Vector3d& n) {
  const double s = std::copysign(1.0, n.z());
  const double a = -1.0 / (s + n.z());
  const double c = n.x() * n.y() * a;
  return {Eigen::Vector3d(1.0 + s * n.x() * n.x() * a, s * c, -s * n.x()),
          Eigen::Vector3d(c, s + n.y() * n.y() * a, -n.y()), n};
}
// A frame from the unit normal and a tangent hint (Gram-Schmidt; the hint need not be unit or
// orthogonal to n). Falls back to make_frame(n) when the hint is parallel to n.
Frame make_frame(const Eigen::Vector3d& n, const Eigen::Vector3d& tangent);

// ---------------------------------------------------------------------------------------------
// Models. Every parameter is at 810 nm. Defaults are the PHYSICS.md values.

// Ideal diffuse reflector: f = albedo / pi.
struct Lambertian {
  double albedo = 0.5;  // hemispherical reflectance at the laser wavelength
};

// Rough diffuse surface of V-grooves (Oren & Nayar 1994, the "qualitative" model).
struct OrenNayar {
  double albedo = 0.5;    // albedo of the facets (the surface reflects less than this)
  double sigma_deg = 20;  // RMS facet slope angle; 0 is Lambertian
};

// Metal: GGX / Trowbridge-Reitz microfacets (Walter et al. 2007) with anisotropic roughness and
// Smith height-correlated masking-shadowing (Heitz 2014), exact unpolarised conductor Fresnel,
// plus an optional diffuse lobe (Ward 1992's measured fits of brushed metal have one).
// The diffuse lobe is taken out of the specular one, f = (1 - rho_d) f_ggx + rho_d / pi, so the
// sum never exceeds 1; adding them as Ward does would, since R(0) = 0.87 for aluminium.
struct Conductor {
  double alpha_x = 0.09, alpha_y = 0.13;  // GGX roughness along t and along b
  double ior_n = 2.7, ior_k = 8.2;        // complex refractive index n + i k
  double diffuse_albedo = 0;              // rho_d
};

// Lambertian base under a smooth-on-average dielectric clear coat with GGX roughness.
// Layering: f = f_coat(wi, wo) + (1 - F(cos_i)) (1 - F(cos_o)) albedo / pi, where F is the
// coat's Fresnel reflectance at the macro-surface angles. The base is reached through the coat
// in and out; the internal reflections of the coat (Saunderson's correction) are folded into
// `albedo`, which is thus the base albedo as seen through the coat. Reciprocal, and the
// directional albedo E_coat(wo) + (1 - F(cos_o)) albedo (1 - F_avg) stays <= 1 (F_avg = 0.09, the
// cosine-weighted mean of F, leaves room for the coat's lobe; the white furnace test checks it).
struct GlossyPaint {
  double albedo = 0.8;      // rho of the base
  double coat_ior = 1.5;    // clear coat refractive index
  double coat_alpha = 0.1;  // GGX roughness of the coat, isotropic
};

// Wrinkle normal field of MLI blankets: a Gaussian random height field h(u, v) with correlation
// <h(x) h(x + r)> ~ exp(-|r|^2 / L^2), realised as a sum of hashed sinusoids (spectral
// synthesis). The slope correlation then crosses zero at |r| = L. The RMS of tan(tilt) is
// tan(slope_rms_deg) exactly over the realisation.
struct WrinkleField {
  double slope_rms_deg = 10;           // RMS tilt angle of the wrinkled normal (PHYSICS.md 5-15)
  double correlation_length_m = 5e-3;  // L (PHYSICS.md: mm to cm)
};

// MLI, aluminised Kapton seen from the Kapton side: a smooth dielectric film (front reflection, a
// delta lobe) over aluminium inside the film (GGX conductor with Fresnel against the film index).
// The glossy lobe is f = T(cos_i) T(cos_o) f_metal(wi', wo') / n_film^2, with wi', wo' the
// refracted directions and T = 1 - F the film's transmittance (Weidlich & Wilkie 2007); light
// reflected back at the film's inner face is dropped (second order: 7 % x 79 %).
// The wrinkle field is macroscopic: apply it with at_surface_point() / wrinkle_normal().
struct Mli {
  double film_ior = 1.70;                       // Kapton
  double metal_ior_n = 2.7, metal_ior_k = 8.2;  // aluminium
  double metal_alpha = 0.03;                    // GGX roughness of the vapour-deposited metal
  WrinkleField wrinkles;
};

// Parallel metal grid lines of a solar cell, running along t, spaced along b.
struct GridLines {
  double pitch_m = 0.5e-3;  // centre-to-centre distance
  double width_m = 20e-6;   // line width
  double albedo = 0.8;      // diffuse reflectance of the (rounded, screen-printed) silver lines
};

// Solar panel: smooth AR-coated cover glass (a delta lobe) over the GaAs cell and its silver
// grid, both diffuse, seen through the glass as in GlossyPaint:
// f = (1 - R(cos_i)) (1 - R(cos_o)) ((1 - c) cell_albedo + c grid.albedo) / pi.
// The AR stack is replaced by one interface of the index that gives glass_reflectance at normal
// incidence, so R(theta) rises towards grazing like a Fresnel curve.
struct SolarPanel {
  double glass_reflectance = 0.02;  // specular reflectance at normal incidence (AR: 1-4 %)
  double cell_albedo = 0.05;        // GaAs absorbs at 810 nm
  GridLines grid;
  // c, the fraction of the shaded footprint covered by grid lines: the area mean
  // width_m / pitch_m by default, the local value from at_surface_point().
  double grid_cover = 0.04;
};

// Second-surface mirror (optical solar reflector): smooth glass over a metal back mirror, one
// delta lobe. R = R_f + (1 - R_f)^2 R_b / (1 - R_f R_b) (incoherent sum over the internal
// bounces; the glass is ~100 um thick), R_f the glass Fresnel reflectance at the incidence angle.
// glass_ior 1 makes it a bare mirror of reflectance back_reflectance.
struct Mirror {
  double glass_ior = 1.453;        // fused silica at 810 nm
  double back_reflectance = 0.95;  // silver as seen from inside the glass, angle-independent
};

using Bsdf = std::variant<Lambertian, OrenNayar, Conductor, GlossyPaint, Mli, SolarPanel, Mirror>;

// ---------------------------------------------------------------------------------------------
// Evaluation and sampling

// f(wi, wo) in 1/sr, the non-delta part only.
double eval(const Bsdf& bsdf, const Frame& frame, const Eigen::Vector3d& wi,
            const Eigen::Vector3d& wo);

struct BsdfSample {
  Eigen::Vector3d wi = Eigen::Vector3d::Zero();
  // Monte Carlo weight: f cos_i / pdf for a non-delta sample; for a delta sample the lobe's
  // reflectance divided by pdf, the probability of having picked that lobe. 0 on failure.
  double weight = 0;
  double pdf = 0;  // solid-angle density (non-delta) or the discrete lobe probability (delta)
  bool delta = false;
};

// Draws wi given wo. u1, u2 place the direction, u3 picks the lobe; all in [0, 1).
// A failed sample (wi below the surface, total internal reflection) has weight 0 and pdf 0.
BsdfSample sample(const Bsdf& bsdf, const Frame& frame, const Eigen::Vector3d& wo, double u1,
                  double u2, double u3);

// Density of sample()'s non-delta output in solid angle: it integrates to 1 - (probability of
// a delta lobe) - (probability of failure) over the hemisphere.
double pdf(const Bsdf& bsdf, const Frame& frame, const Eigen::Vector3d& wi,
           const Eigen::Vector3d& wo);

// Delta (mirror) lobes, for next-event estimation along specular chains: fills out[0..count)
// and returns count (0, 1 or 2).
struct DeltaLobe {
  Eigen::Vector3d wi;  // the mirror direction 2 (n.wo) n - wo
  double reflectance;  // the fraction of energy it carries
};
int delta_lobes(const Bsdf& bsdf, const Frame& frame, const Eigen::Vector3d& wo, DeltaLobe out[2]);

// Directional albedo (integral of f cos dwi plus the delta lobes) by n_sqrt^2 stratified
// samples of sample(); deterministic.
double albedo_estimate(const Bsdf& bsdf, const Frame& frame, const Eigen::Vector3d& wo,
                       int n_sqrt = 64);

// The original interface: f(wi, wo) with a frame built from n alone (make_frame(n)). Exact for
// isotropic models; anisotropic ones need a Frame with the right tangent. Spatial variation
// (MLI wrinkles, solar grid lines) is the area mean here.
double eval_brdf(const Bsdf& bsdf, const Eigen::Vector3d& wi, const Eigen::Vector3d& wo,
                 const Eigen::Vector3d& n);
inline double eval_brdf(const Lambertian& m, const Eigen::Vector3d& wi, const Eigen::Vector3d& wo,
                        const Eigen::Vector3d& n) {
  return (wi.dot(n) > 0 && wo.dot(n) > 0) ? m.albedo * std::numbers::inv_pi : 0.0;
}

// ---------------------------------------------------------------------------------------------
// Spatial variation

// Unit normal of the wrinkled surface at surface coordinates uv_m (metres along frame.t,
// frame.b): n' ~ n - dh/du t - dh/dv b. Deterministic in (seed, uv_m).
Eigen::Vector3d wrinkle_normal(const WrinkleField& w, std::uint64_t seed,
                               const Eigen::Vector2d& uv_m, const Frame& frame);

// Fraction of the segment of length footprint_m along b centred at uv_m covered by grid lines
// (lines centred at v = j pitch); footprint_m = 0 gives the mask (0 or 1).
double grid_fraction(const GridLines& g, const Eigen::Vector2d& uv_m, double footprint_m = 0);

// What to shade with at a surface point: MLI gets the wrinkled frame (tangent kept as close to
// frame.t as possible), a solar panel gets the local grid cover over footprint_m; the others are
// unchanged. seed picks the wrinkle realisation (e.g. hashed from the object). A direction below
// the wrinkled normal gets f = 0, as for any frame.
struct SurfacePoint {
  Bsdf bsdf;
  Frame frame;
};
SurfacePoint at_surface_point(const Bsdf& bsdf, const Frame& frame, const Eigen::Vector2d& uv_m,
                              std::uint64_t seed, double footprint_m = 0);

// ---------------------------------------------------------------------------------------------
// Building blocks (exposed for the tests and for renderers)

// Unpolarised Fresnel reflectance of a smooth dielectric interface; eta = n_transmitted /
// n_incident, cos_i > 0 from the incident side (cos_i < 0: from the other side, eta inverted).
// Total internal reflection gives 1.
double fresnel_dielectric(double cos_i, double eta);
// Unpolarised Fresnel reflectance of a conductor of complex relative index n + i k (exact, from
// the complex Snell law); at normal incidence ((n-1)^2 + k^2) / ((n+1)^2 + k^2).
double fresnel_conductor(double cos_i, double n, double k);

// Anisotropic GGX distribution D(m) (1/sr, normalised so that the integral of D(m) m.z dm = 1)
// and Smith's Lambda, in the local frame (z the normal). Walter et al. 2007, "Microfacet models
// for refraction through rough surfaces", eq. 33; the anisotropic forms are those of Heitz 2014,
// "Understanding the masking-shadowing function in microfacet-based BRDFs", JCGT 3(2).
double ggx_d(const Eigen::Vector3d& m, double alpha_x, double alpha_y);
double ggx_lambda(const Eigen::Vector3d& w, double alpha_x, double alpha_y);

}  // namespace sltwin::materials
