// Motion, rolling shutter and interreflection against closed forms (PHYSICS.md, "Motion";
// issue checks: zero velocity equals static, edge blur within 0.1 px of the analytic
// projection; a mirror chain returns R times the radiance of what it shows), thin-lens defocus,
// and the lens PSF on speckle-free laser light (render.lens_psf).
#include <catch2/catch.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <complex>
#include <filesystem>
#include <fstream>

#include <yaml-cpp/yaml.h>

#include "sltwin/calib/camera.h"
#include "sltwin/calib/projector.h"
#include "sltwin/core/error.h"
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"
#include "sltwin/sim/sensor.h"
#include "sltwin/sim/speckle.h"
#include "sltwin/sim/spectral.h"

using namespace sltwin;
namespace fs = std::filesystem;

namespace {

scenes::Scene scene_from_text(const std::string& name, const std::string& body) {
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / "motion" / (name + ".yaml");
  fs::create_directories(p.parent_path());
  std::ofstream(p) << "seed: 11\n" << body;
  return scenes::load_scene(p.string());
}

// The prototype rig at a smaller image size (same field of view), so that motion captures of
// many instants stay quick; size 0 keeps the prototype.
std::string rig_file(int size) {
  const std::string proto = std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml";
  if (size == 0) return proto;
  YAML::Node root = YAML::LoadFile(proto);
  root["projector"]["patterns"] = std::string(SLTWIN_DATA_DIR) + "/calib/prototype_patterns.json";
  root["image_size"] = std::vector<int>{size, size};
  YAML::Emitter em;
  em << root;
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / "motion" / ("rig_" + std::to_string(size) + ".yaml");
  fs::create_directories(p.parent_path());
  std::ofstream(p) << em.c_str();
  return p.string();
}

std::string rig_block(int size, const std::string& rig_motion = "") {
  return "rig:\n  camera: " + rig_file(size) + "\n" + rig_motion;
}

sim::RenderResult render_signal(const scenes::Scene& s, std::vector<int> frames = {}) {
  sim::RenderOptions ro;
  ro.keep_signal = true;
  ro.progress = false;
  ro.frames = std::move(frames);
  return sim::render(s, ro);
}

// The sideways-moving edge scene: a 0.1 x 0.3 m white plane at z = 0.6 m whose right edge
// crosses the left image near its centre, turned 3 deg about z so that the edge's sub-pixel
// phase runs through all values over the rows; "reference" is a 2 x 2 m plane in the same
// place, which every pixel sees in full. The lens is ideal (render.lens_psf false): these
// tests hold the edge to the geometric projection of the motion, and the Airy PSF's tails
// (0.35 % of the light beyond 25 px on each side) would leave the measurement window.
// How many of the DN and signal images (both cameras, every frame) differ between two renders.
std::size_t differing_images(const sim::RenderResult& a, const sim::RenderResult& b) {
  std::size_t n = 0;
  for (int f = 0; f < int(a.left.size()); ++f) {
    n += a.left[f].data != b.left[f].data;
    n += a.right[f].data != b.right[f].data;
    for (int c = 0; c < 2; ++c) n += a.signal[c][f].data != b.signal[c][f].data;
  }
  return n;
}

constexpr double kZ = 0.6, kSlantDeg = 3.0, kExposure = 4e-3;
constexpr int kEdgeRig = 200;  // px: f = 760 px
std::string edge_scene(double v, int samples, double readout_s, bool reference, int supersampling = 3) {
  std::ostringstream o;
  o << rig_block(kEdgeRig) << "sensor: {shot_noise: false, read_noise: false, fixed_exposure_s: " << kExposure
    << ", rolling_shutter_readout_s: " << readout_s << "}\n"
    << "render: {supersampling: " << supersampling << ", motion_samples: " << samples << ", lens_psf: false}\n"
    << "projector: {visibility: 0}\n"  // no fringes: every supersample of a pixel weighs the same
    << "objects:\n  - name: p\n    type: plane\n    size: " << (reference ? "[2, 2]" : "[0.1, 0.3]") << "\n"
    << "    material: white_plastic\n"
    << "    pose: {position: [" << (reference ? 0.0 : -0.05 - 0.05) << ", 0, " << kZ << "], rotation_deg: [0, 0, "
    << kSlantDeg << "]}\n"
    << "    motion: {velocity_m_s: [" << v * std::cos(kSlantDeg * M_PI / 180) << ", "
    << v * std::sin(kSlantDeg * M_PI / 180) << ", 0]}\n";
  return o.str();
}

// Occupancy of frame 0 in the left camera: moving-plane signal over the full-plane signal (the
// plane moves within its own plane, so the light at every world point is the same in both).
ImageF occupancy(const sim::RenderResult& m, const sim::RenderResult& ref) {
  const ImageF& a = m.signal[0][0];
  const ImageF& b = ref.signal[0][0];
  ImageF r(a.width, a.height, 0.f);
  for (std::size_t i = 0; i < a.size(); ++i) r.data[i] = b.data[i] > 0 ? a.data[i] / b.data[i] : 0.f;
  return r;
}

struct EdgeStats {
  double variance = 0;   // mean over rows of the variance of -d(occupancy)/dx (px^2)
  double centre = 0;     // mean over rows of its centroid (px)
  double slope = 0;      // d(edge x)/d(row), least squares
  double x_mid = 0;      // edge x at the middle row
};

// Rows H/5 .. 4H/5: the 50 % crossing of the falling occupancy and the spread of its derivative.
constexpr int kRow0 = kEdgeRig / 5, kRow1 = 4 * kEdgeRig / 5, kRowMid = kEdgeRig / 2;
EdgeStats edge_stats(const ImageF& r, int row0 = kRow0, int row1 = kRow1, int half = 25, double m0_tol = 1e-3) {
  EdgeStats st;
  double sy = 0, sx = 0, syy = 0, sxy = 0;
  int rows = 0;
  for (int y = row0; y < row1; ++y) {
    int xc = -1;
    for (int x = 1; x < r.width - 1; ++x)
      if (r(x - 1, y) >= 0.5f && r(x, y) < 0.5f) {
        xc = x;
        break;
      }
    REQUIRE(xc > half + 5);
    REQUIRE(xc < r.width - half - 5);
    const double t = (r(xc - 1, y) - 0.5) / (r(xc - 1, y) - r(xc, y));
    const double xe = xc - 1 + t;
    double m0 = 0, m1 = 0, m2 = 0;
    for (int x = xc - half; x < xc + half; ++x) {
      const double q = double(r(x, y)) - double(r(x + 1, y));
      m0 += q;
      m1 += q * (x + 0.5);
      m2 += q * (x + 0.5) * (x + 0.5);
    }
    CHECK(m0 == Approx(1.0).margin(m0_tol));  // full occupancy on one side, none on the other
    st.variance += m2 / m0 - (m1 / m0) * (m1 / m0);
    st.centre += m1 / m0;
    sy += y;
    sx += xe;
    syy += double(y) * y;
    sxy += xe * y;
    ++rows;
    if (y == (row0 + row1) / 2) st.x_mid = xe;
  }
  st.variance /= rows;
  st.centre /= rows;
  st.slope = (rows * sxy - sy * sx) / (rows * syy - sy * sy);
  return st;
}

Eigen::Vector3d slant_dir() { return {std::cos(kSlantDeg * M_PI / 180), std::sin(kSlantDeg * M_PI / 180), 0}; }

// How far along image row y the edge through pixel (x, y) moves when the plane moves by d (m):
// project the moved edge line (direction: the plane's local y axis) and cut it with the row.
double edge_shift(const scenes::Scene& s, double x, double y, const Eigen::Vector3d& d) {
  const Pose world_from_left = s.world_from_left();
  const Eigen::Vector3d ray = world_from_left.linear() * calib::unproject(s.rig.left, Eigen::Vector2d(x, y));
  const Eigen::Vector3d o = world_from_left.translation();
  const Eigen::Vector3d P = o + ray * ((kZ - o.z()) / ray.z());
  const Eigen::Vector3d along(-std::sin(kSlantDeg * M_PI / 180), std::cos(kSlantDeg * M_PI / 180), 0);
  const Pose left_from_world = world_from_left.inverse();
  const Eigen::Vector2d q1 = calib::project<double>(s.rig.left, left_from_world * (P + d));
  const Eigen::Vector2d q2 = calib::project<double>(s.rig.left, left_from_world * (P + d + 1e-3 * along));
  return q1.x() + (y - q1.y()) * (q2.x() - q1.x()) / (q2.y() - q1.y()) - x;
}

}  // namespace

TEST_CASE("motion at zero velocity gives the static stack bit for bit", "[physics]") {
  const std::string objects =
      "render: {speckle: true, motion_samples: 2}\n"
      "sun: {direction_to_sun: [0.3, -0.2, -1], spectrum: AM0}\n"
      "objects:\n"
      "  - {name: wall, type: plane, size: [1, 1], pose: {position: [0, 0, 0.7], rotation_deg: [0, 15, 0]}, material: mli}\n"
      "  - name: cube\n    type: box\n    size: [0.08, 0.08, 0.08]\n    material: brushed_aluminium\n"
      "    pose: {position: [0.02, 0.01, 0.55], rotation_deg: [20, 30, 5]}\n";
  const auto still = scene_from_text("still", rig_block(160) + objects);
  const auto moving = scene_from_text("zero_velocity",
      rig_block(160, "  motion: {velocity_m_s: [0, 0, 0], angular_velocity_deg_s: [0, 0, 0]}\n") + objects +
      "    motion: {velocity_m_s: [0, 0, 0]}\n");
  REQUIRE(!still.has_motion());
  REQUIRE(moving.has_motion());
  const sim::RenderResult a = render_signal(still), b = render_signal(moving);
  REQUIRE(b.meta.extra.at("motion").get<bool>());
  CHECK(a.meta.exposure_s == b.meta.exposure_s);
  const std::size_t differing = differing_images(a, b);
  CHECK(differing == 0);
  for (int c = 0; c < 2; ++c) {
    CHECK(a.truth[c].depth.data == b.truth[c].depth.data);
    CHECK(a.truth[c].valid.data == b.truth[c].valid.data);
  }
}

TEST_CASE("motion blur: the edge spread equals the analytic projection of v * exposure", "[physics]") {
  const double v = 1.0;  // m/s across the edge, in the plane
  const int S = 16;
  const auto ref_scene = scene_from_text("edge_ref", edge_scene(v, 1, 0, true));
  const auto blur_scene = scene_from_text("edge_blur", edge_scene(v, S, 0, false));
  const auto sharp_scene = scene_from_text("edge_sharp", edge_scene(v, 1, 0, false));
  const sim::RenderResult ref = render_signal(ref_scene, {0});
  const EdgeStats blur = edge_stats(occupancy(render_signal(blur_scene, {0}), ref));
  const EdgeStats sharp = edge_stats(occupancy(render_signal(sharp_scene, {0}), ref));
  // The derivative of the occupancy is the pixel and supersample footprint (measured on the
  // instantaneous edge) convolved with the motion box: variances add, and S midpoint samples of
  // a box of length L have the variance L^2 (1 - 1/S^2) / 12.
  const double L = std::sqrt(12.0 * (blur.variance - sharp.variance) / (1.0 - 1.0 / (double(S) * S)));
  const double expected = edge_shift(blur_scene, blur.x_mid, kRowMid, v * kExposure * slant_dir());
  INFO("blur length " << L << " px, analytic " << expected << " px");
  CHECK(expected > 4.0);
  CHECK(std::abs(L - expected) < 0.1);
  // The blurred edge's centre is the instantaneous edge at mid-exposure.
  CHECK(std::abs(blur.centre - sharp.centre) < 0.05);
}

TEST_CASE("rolling shutter shears a moving edge by the readout time", "[physics]") {
  const double v = 1.0, readout = 0.01;
  const auto ref_scene = scene_from_text("rs_ref", edge_scene(v, 1, 0, true, 1));
  const auto global_scene = scene_from_text("rs_global", edge_scene(v, 1, 0, false, 1));
  const auto rolling_scene = scene_from_text("rs_rolling", edge_scene(v, 1, readout, false, 1));
  const sim::RenderResult ref = render_signal(ref_scene, {0});
  const EdgeStats g = edge_stats(occupancy(render_signal(global_scene, {0}), ref));
  const EdgeStats r = edge_stats(occupancy(render_signal(rolling_scene, {0}), ref));
  // Over the measured rows the rolling shutter's edge moves on by v * readout * rows / H.
  const double H = global_scene.rig.left.height, rows = kRow1 - kRow0;
  const double measured = (r.slope - g.slope) * rows;
  const double expected = edge_shift(rolling_scene, r.x_mid, kRowMid, v * readout * rows / H * slant_dir());
  INFO("shear over " << rows << " rows " << measured << " px, analytic " << expected << " px");
  CHECK(expected > 5.0);
  CHECK(std::abs(measured - expected) < 0.1);
}

TEST_CASE("moving rig and moving object see the same relative motion", "[physics]") {
  // The rig moving by +v sees what a static rig sees of the scene moving by -v (no sun, whose
  // direction is fixed in the world).
  const std::string common = "sensor: {shot_noise: false, read_noise: false, fixed_exposure_s: 0.004}\n"
                             "render: {supersampling: 2, motion_samples: 4}\n"
                             "objects:\n  - name: p\n    type: box\n    size: [0.1, 0.1, 0.1]\n"
                             "    material: white_plastic\n"
                             "    pose: {position: [0.01, 0, 0.6], rotation_deg: [10, 25, 0]}\n";
  const auto rig_moves = scene_from_text("rig_moves", rig_block(200, "  motion: {velocity_m_s: [0.1, 0.05, 0.1]}\n") + common);
  const auto obj_moves = scene_from_text("obj_moves", rig_block(200) + common + "    motion: {velocity_m_s: [-0.1, -0.05, -0.1]}\n");
  const sim::RenderResult a = render_signal(rig_moves, {0, 7, 14}), b = render_signal(obj_moves, {0, 7, 14});
  double num = 0, den = 0, worst = 0;
  for (int f : {0, 7, 14})
    for (std::size_t i = 0; i < a.signal[0][f].size(); ++i) {
      const double x = a.signal[0][f].data[i], y = b.signal[0][f].data[i];
      num += (x - y) * (x - y);
      den += y * y;
      worst = std::max(worst, std::abs(x - y));
    }
  INFO("relative RMS difference " << std::sqrt(num / den));
  CHECK(std::sqrt(num / den) < 2e-3);
  // Truth at mid-exposure of the middle frame: both see the same depth map.
  std::size_t n = 0, off = 0;
  for (std::size_t i = 0; i < a.truth[0].depth.size(); ++i)
    if (a.truth[0].valid.data[i] && b.truth[0].valid.data[i]) {
      ++n;
      off += std::abs(a.truth[0].depth.data[i] - b.truth[0].depth.data[i]) > 1e-6f;
    }
  CHECK(n > 5000);
  CHECK(off == 0);
}

TEST_CASE("interreflection: a mirror shows R times the radiance of the plane it reflects", "[physics]") {
  // A vertical mirror wall along the optical axis, left of the left camera, reflects a white
  // Lambertian plane that the projector lights directly. Through the wall at grazing incidence
  // a pixel must see R_back * (rho/pi) * E(X2) at the point X2 its reflected ray reaches. The
  // lens is ideal (render.lens_psf false): the closed form is per point, and under the PSF the
  // lit plane beside the wall would also light the black wall at depth 0.
  const fs::path mat_dir = fs::path(SLTWIN_TEST_TMP) / "motion" / "materials";
  fs::create_directories(mat_dir);
  std::ofstream(mat_dir / "bare_mirror.yaml") << "name: bare_mirror\ndescription: test mirror\nmodel: mirror\n"
                                                 "glass_ior: 1.0\nback_reflectance: 0.9\n";
  auto body = [](int depth) { return rig_block(0) +
      "sensor: {shot_noise: false, read_noise: false, fixed_exposure_s: 0.004}\n"
      "projector: {visibility: 0}\n"
      "render: {supersampling: 1, lens_psf: false, interreflection_depth: " + std::to_string(depth) + "}\n"
      "objects:\n"
      "  - {name: target, type: plane, size: [1.2, 1.2], pose: {position: [0, 0, 0.65]}, material: white_plastic}\n"
      "  - {name: wall, type: plane, size: [0.5, 0.3], pose: {position: [-0.085, 0, 0.4], rotation_deg: [0, 90, 0]},"
      " material: bare_mirror}\n"; };
  auto with_depth = [&](int d) { return scene_from_text("mirror_d" + std::to_string(d), body(d)); };
  const auto scene = with_depth(2);
  const sim::RenderResult r = render_signal(scene);
  const sim::RenderResult r0 = render_signal(with_depth(0));
  const auto& rig = scene.rig;
  const Pose wl = scene.world_from_left();
  const Pose proj_from_world = scene.world_from_projector().inverse();
  const double e_per_rad = sim::electrons_per_radiance(rig.sensor, rig.f_number, rig.transmission, rig.projector.wavelength_m);
  const ImageF filt = sim::laser_filter_factor_map(rig, rig.left);
  const double rho = std::get<materials::Lambertian>(scene.materials[scene.objects[0].material_id - 1].bsdf).albedo;
  int n = 0;
  double worst = 0;
  for (int y = 150; y < 350; y += 5)
    for (int x = 0; x < 500; x += 2) {
      const Eigen::Vector3d dc = calib::unproject(rig.left, Eigen::Vector2d(x, y)).normalized();
      const Eigen::Vector3d d = wl.linear() * dc, o = wl.translation();
      const double tw = (-0.085 - o.x()) / d.x();  // the wall plane x = -0.085
      if (!(d.x() < 0 && tw > 0)) continue;
      const Eigen::Vector3d P = o + tw * d;
      if (!(P.z() > 0.26 && P.z() < 0.64 && std::abs(P.y()) < 0.14)) continue;
      const Eigen::Vector3d d2(-d.x(), d.y(), d.z());
      const Eigen::Vector3d X2 = P + d2 * ((0.65 - P.z()) / d2.z());
      const double E = calib::mean_irradiance(rig.projector, proj_from_world * X2,
                                              proj_from_world.linear() * Eigen::Vector3d(0, 0, -1));
      const double expected = 0.9 * rho / M_PI * E * e_per_rad * std::pow(dc.z(), 4) * filt(x, y);
      double got = 0;
      for (const auto& im : r.signal[0]) got += im(x, y) / double(r.signal[0].size());
      worst = std::max(worst, std::abs(got / expected - 1));
      CHECK(r0.signal[0][0](x, y) == 0.f);  // depth 0: the mirror is black
      ++n;
    }
  INFO(n << " mirror pixels, worst relative error " << worst);
  CHECK(n > 200);
  CHECK(worst < 2e-3);
}

TEST_CASE("thin-lens defocus: the OTF reduces to the in-focus and to the geometric blur-circle limits", "[physics]") {
  const double lambda = 810e-9, F = 5.6, nu_c = 1 / (lambda * F);
  for (double u : {0.0, 0.1, 0.3, 0.6, 0.9})
    CHECK(sim::OtfFilter::otf_defocus(u * nu_c, lambda, F, 0.0) == Approx(sim::OtfFilter::otf(u * nu_c, lambda, F)).margin(1e-9));
  // At 8 waves of defocus geometric optics holds at low frequencies: the blur circle of diameter
  // c = 8 lambda F# W20 has the OTF 2 J1(pi c nu) / (pi c nu) (its Fourier transform).
  const double w20 = 8, c = 8 * lambda * F * w20;
  double worst = 0;
  for (double x = 0.5; x <= 3.5; x += 0.5) {
    const double nu = x / (M_PI * c);
    worst = std::max(worst, std::abs(sim::OtfFilter::otf_defocus(nu, lambda, F, w20) - 2 * std::cyl_bessel_j(1.0, x) / x));
  }
  INFO("worst difference from the geometric OTF " << worst);
  CHECK(worst < 0.03);
  // The OTF at zero frequency is 1 at any defocus (energy is kept).
  CHECK(sim::OtfFilter::otf_defocus(0.0, lambda, F, 3.0) == Approx(1.0).margin(1e-6));
}

// The defocus-edge scenes: a white plane edge at kZ (or, as the reference, a plane filling the
// view) lit as `lighting` (YAML lines) says, the lens focused at `focus`.
scenes::Scene edge_scene(const std::string& name, const std::string& lighting, double focus, bool reference) {
  std::ostringstream o;
  o << "rig:\n  camera: " << rig_file(0) << "\n"
    << "sensor: {shot_noise: false, read_noise: false, fixed_exposure_s: 0.004}\n" << lighting
    << "objects:\n  - {name: p, type: plane, size: " << (reference ? "[2, 2]" : "[0.1, 0.3]")
    << ", material: white_plastic, pose: {position: [" << (reference ? 0.0 : -0.1) << ", 0, " << kZ
    << "], rotation_deg: [0, 0, " << kSlantDeg << "]}}\n";
  scenes::Scene s = scene_from_text(name, o.str());
  s.rig.focus_distance_m = focus;
  return s;
}

TEST_CASE("thin-lens defocus: a sunlit edge spreads by the geometric blur circle", "[physics]") {
  // A white plane edge at 0.6 m lit by the sun only (the projector all but off), the lens
  // focused at 0.15 m: W20 = A^2/(8 lambda) (1/z - 1/z_f) = 2.7 waves, blur circle c = f A |1/z - 1/z_f|.
  // The spread of the occupancy derivative grows by the disc's variance R^2 / 4.
  auto scene = [&](const std::string& name, double focus, bool reference) {
    return edge_scene(name, "projector: {power_w: 1.0e-9}\nrender: {supersampling: 3}\nsun: {direction_to_sun: [0, 0, -1]}\n",
                      focus, reference);
  };
  const double focus = 0.15;
  const scenes::Scene blurred = scene("defocus_edge", focus, false), sharp = scene("focus_edge", kZ, false);
  const sim::RenderResult ref = render_signal(scene("defocus_ref", focus, true), {0});
  // The defocused pupil's diffraction halo reaches past the blur circle: a wider window.
  const EdgeStats b = edge_stats(occupancy(render_signal(blurred, {0}), ref), 100, 400, 60, 5e-3);
  const EdgeStats s = edge_stats(occupancy(render_signal(sharp, {0}), render_signal(scene("focus_ref", kZ, true), {0})), 100, 400, 60, 5e-3);
  const auto& K = blurred.rig.left;
  const double f_m = K.fx * blurred.rig.sensor.pitch_um * 1e-6, A = f_m / blurred.rig.f_number;
  const double z_axis = kZ / std::cos(std::atan(0.05 / 0.8));  // the plane along the toed-in axis, near enough
  const double R_px = 0.5 * f_m * A * std::abs(1 / z_axis - 1 / focus) / (blurred.rig.sensor.pitch_um * 1e-6);
  const double R_measured = std::sqrt(4 * (b.variance - s.variance));
  INFO("blur circle radius " << R_measured << " px measured, " << R_px << " px geometric");
  CHECK(R_px > 6);
  CHECK(std::abs(R_measured / R_px - 1) < 0.1);
}

// ---- The lens PSF on speckle-free laser light (render.lens_psf) ----

namespace {

// The closed forms, written out here rather than taken from the renderer: the diffraction-
// limited incoherent OTF of a circular pupil at u = nu / nu_c, nu_c = 1 / (lambda F#), and its
// line-spread function along one axis, LSF(t) = integral of OTF(|nu|/nu_c) cos(2 pi nu t) dnu
// (t in pixels, nu_c in cycles per pixel), by Simpson's rule.
double otf_closed_form(double u) {
  if (u >= 1) return 0;
  return 2 / M_PI * (std::acos(u) - u * std::sqrt(1 - u * u));
}
double lsf_closed_form(double t, double nu_c) {
  constexpr int N = 2048;
  double sum = 0;
  for (int i = 0; i <= N; ++i) {
    const double u = double(i) / N;
    sum += (i == 0 || i == N ? 1 : (i % 2 ? 4 : 2)) * otf_closed_form(u) * std::cos(2 * M_PI * nu_c * u * t);
  }
  return 2 * nu_c * sum / (3.0 * N);
}

// Incoherent cutoff in cycles per pixel at the emitted laser wavelength.
double cutoff_cycles_per_px(const scenes::Scene& s) {
  return s.rig.sensor.pitch_um * 1e-6 / (sim::laser_wavelength_nm(s.rig) * 1e-9 * s.rig.f_number);
}

// The edge response of the renderer's imaging, from the closed-form LSF: each of a pixel's n x n
// supersamples sits on a grid of pitch h = 1/n px and is lit when its point lies on the plane
// (x below the edge xe of its row); the lens convolves the grid with the sampled LSF (exact for
// a band-limited PSF, nu_c < n/2); the pixel averages its supersamples. With the grid index
// G of the last lit supersample, the value at grid index g is T(g - G) = sum_{k >= g - G} h
// LSF(k h). width scales the PSF (nu_c / width); width 0 is the ideal lens (T = [k <= 0]).
struct EdgeModel {
  int n;
  int kmax;
  std::vector<double> tail;  // T(K) for K = -kmax .. kmax + 1
  EdgeModel(int n_, double nu_c, double width) : n(n_), kmax(80 * n_) {
    tail.assign(2 * kmax + 2, 0.0);
    const double h = 1.0 / n;
    for (int K = kmax; K >= -kmax; --K) {
      const double term = width > 0 ? h * lsf_closed_form(K * h, nu_c / width) : (K == 0 ? 1.0 : 0.0);
      tail[K + kmax] = tail[K + kmax + 1] + term;
    }
  }
  double T(int K) const { return K < -kmax ? 1.0 : K > kmax ? 0.0 : tail[K + kmax]; }
  // Occupancy of pixel x given the edge's x at each of its n supersample rows.
  double pixel(int x, const std::vector<double>& xe_rows) const {
    double v = 0;
    for (double xe : xe_rows) {
      const int G = int(std::ceil(n * (xe + 0.5) - 0.5)) - 1;
      for (int j = 0; j < n; ++j) v += T(x * n + j - G);
    }
    return v / (n * double(xe_rows.size()));
  }
};

// Image x (left camera) of the plane's right edge (object x = +0.05) at image row v, from the
// projected edge line.
struct EdgeLine {
  std::vector<Eigen::Vector2d> pts;
  explicit EdgeLine(const scenes::Scene& s) {
    const Pose left_from_world = s.world_from_left().inverse();
    for (double t = -0.15; t <= 0.15; t += 2e-5)
      pts.push_back(calib::project<double>(
          s.rig.left, Eigen::Vector3d(left_from_world * (s.objects[0].world_from_object * Eigen::Vector3d(0.05, t, 0)))));
  }
  double x_at(double v) const {
    for (std::size_t i = 0; i + 1 < pts.size(); ++i)
      if ((pts[i].y() - v) * (pts[i + 1].y() - v) <= 0)
        return pts[i].x() + (v - pts[i].y()) * (pts[i + 1].x() - pts[i].x()) / (pts[i + 1].y() - pts[i].y());
    FAIL("row outside the edge");
    return 0;
  }
};

// The laser-lit edge of the motion tests (200 px rig, plane edge near x = 52), static, with the
// lens PSF on or off. Fringes are off, so every supersample weighs the same. The occupancy
// (edge over full plane) is the edge response only under uniform light: a 50 deg beam keeps the
// envelope within 0.06 % per pixel across the edge (the default 10 deg changes it by 1 % per
// pixel there, which the PSF turns into a 3e-3 error). A 0.5 deg slant runs the edge's
// sub-pixel phase over 1 px across the 120 measured rows.
constexpr double kPsfSlantDeg = 0.5;
std::string laser_edge_scene(bool reference, bool lens_psf) {
  std::ostringstream o;
  o << rig_block(kEdgeRig) << "sensor: {shot_noise: false, read_noise: false, fixed_exposure_s: " << kExposure << "}\n"
    << "render: {supersampling: 3, lens_psf: " << (lens_psf ? "true" : "false") << "}\n"
    << "projector: {visibility: 0, beam_half_angle_deg: 50}\n"
    << "objects:\n  - {name: p, type: plane, size: " << (reference ? "[2, 2]" : "[0.1, 0.3]")
    << ", material: white_plastic, pose: {position: [" << (reference ? 0.0 : -0.1) << ", 0, " << kZ
    << "], rotation_deg: [0, 0, " << kPsfSlantDeg << "]}}\n";
  return o.str();
}

// 10-90 % rise distance (px) of a falling occupancy row, by linear interpolation.
double rise_10_90(const ImageF& r, int y) {
  auto crossing = [&](double level) {
    for (int x = 1; x < r.width; ++x)
      if (r(x - 1, y) >= level && r(x, y) < level) return x - 1 + (r(x - 1, y) - level) / (r(x - 1, y) - r(x, y));
    return -1.0;
  };
  return crossing(0.1) - crossing(0.9);
}

}  // namespace

TEST_CASE("lens PSF: an in-focus laser-lit edge has the diffraction-limited edge response", "[physics]") {
  const auto edge_on = scene_from_text("psf_edge_on", laser_edge_scene(false, true));
  const auto edge_off = scene_from_text("psf_edge_off", laser_edge_scene(false, false));
  const ImageF on = occupancy(render_signal(edge_on, {0}),
                              render_signal(scene_from_text("psf_ref_on", laser_edge_scene(true, true)), {0}));
  const ImageF off = occupancy(render_signal(edge_off, {0}),
                               render_signal(scene_from_text("psf_ref_off", laser_edge_scene(true, false)), {0}));
  const int n = edge_on.render.supersampling;
  const double nu_c = cutoff_cycles_per_px(edge_on);
  const EdgeLine line(edge_on);
  // Pixels within 8 px of the edge over the measured rows, with the edge's x at their
  // supersample rows.
  struct Px {
    int x, y;
    std::vector<double> xe;
  };
  std::vector<Px> px;
  std::vector<int> first_x;  // per measured row, the first pixel of its fitted run
  for (int y = kRow0; y < kRow1; ++y) {
    std::vector<double> xe;
    for (int sy = 0; sy < n; ++sy) xe.push_back(line.x_at(y - 0.5 + (sy + 0.5) / n));
    first_x.push_back(int(xe[0]) - 8);
    for (int x = first_x.back(); x <= int(xe[0]) + 8; ++x) px.push_back({x, y, xe});
  }
  auto rms = [&](const ImageF& r, const EdgeModel& m) {
    double s = 0;
    for (const Px& p : px) s += std::pow(r(p.x, p.y) - m.pixel(p.x, p.xe), 2);
    return std::sqrt(s / px.size());
  };
  const EdgeModel ideal(n, nu_c, 0), lens(n, nu_c, 1);
  const double off_ideal = rms(off, ideal), off_lens = rms(off, lens), on_lens = rms(on, lens), on_ideal = rms(on, ideal);
  // The PSF width that fits best (golden section over a scale of the closed form's width).
  auto fit = [&](double w) { return rms(on, EdgeModel(n, nu_c, w)); };
  double a = 0.5, b = 1.5;
  const double g = 0.5 * (std::sqrt(5.0) - 1);
  for (int i = 0; i < 25; ++i) {
    const double c1 = b - g * (b - a), c2 = a + g * (b - a);
    if (fit(c1) < fit(c2))
      b = c2;
    else
      a = c1;
  }
  const double width = 0.5 * (a + b);
  // 10-90 % rise per row (linear interpolation between pixels), on the renders and on the
  // models' images (1 left of the fitted pixels, 0 right of them).
  auto model_image = [&](const EdgeModel& m) {
    ImageF r(on.width, on.height, 0.f);
    for (int y = kRow0; y < kRow1; ++y)
      for (int x = 0; x < first_x[y - kRow0]; ++x) r(x, y) = 1.f;
    for (const Px& p : px) r(p.x, p.y) = float(m.pixel(p.x, p.xe));
    return r;
  };
  const ImageF lens_image = model_image(lens), ideal_image = model_image(ideal);
  double rise_on = 0, rise_off = 0, rise_lens = 0, rise_ideal = 0;
  for (int y = kRow0; y < kRow1; ++y) {
    rise_on += rise_10_90(on, y) / (kRow1 - kRow0);
    rise_off += rise_10_90(off, y) / (kRow1 - kRow0);
    rise_lens += rise_10_90(lens_image, y) / (kRow1 - kRow0);
    rise_ideal += rise_10_90(ideal_image, y) / (kRow1 - kRow0);
  }
  INFO("RMS occupancy residual: PSF off vs ideal lens " << off_ideal << ", vs diffraction " << off_lens
       << "; PSF on vs diffraction " << on_lens << ", vs ideal " << on_ideal << "; best-fit PSF width " << width
       << " x closed form; 10-90 rise on " << rise_on << " px (closed form " << rise_lens << "), off " << rise_off
       << " px (ideal lens " << rise_ideal << ")");
  // Without the PSF the image is the geometric one, the supersample staircase, up to the
  // variation of the light over a pixel's supersamples (a few 1e-5): this checks the edge
  // geometry the model uses.
  CHECK(off_ideal < 2e-4);
  // With the PSF the rendered edge is the closed-form diffraction edge: the model leaves out
  // the PSF's mixing of neighbouring rows, whose edges are 0.009 px apart (6e-4 measured; 3e-4
  // with no slant). The two models differ by 0.04, so 2e-3 separates them by a factor 20, and
  // the best-fit width is within 1 % of the closed form's.
  CHECK(on_lens < 2e-3);
  CHECK(on_ideal > 10 * on_lens);
  CHECK(off_lens > 10 * on_lens);
  CHECK(std::abs(width - 1) < 0.01);
  // The same in the 10-90 % rise: the closed form's within 0.03 px (2 %), and without the PSF the
  // edge is measurably sharper.
  CHECK(std::abs(rise_on - rise_lens) < 0.03);
  CHECK(std::abs(rise_off - rise_ideal) < 0.03);
  CHECK(rise_off < 0.8 * rise_on);
}

TEST_CASE("lens PSF: a defocused laser-lit edge spreads by the geometric blur circle", "[physics]") {
  // The sunlit-edge test above with the projector's light instead (fringes off, a 50 deg beam for
  // a flat envelope across the edge, no sun): the plane edge at 0.6 m, the lens focused at
  // 0.15 m (2.7 waves); the spread of the occupancy derivative grows by the blur circle's R^2/4.
  auto scene = [&](const std::string& name, double focus, bool reference) {
    return edge_scene(name, "projector: {visibility: 0, beam_half_angle_deg: 50}\nrender: {supersampling: 3}\n", focus, reference);
  };
  const double focus = 0.15;
  const scenes::Scene blurred = scene("laser_defocus_edge", focus, false), sharp = scene("laser_focus_edge", kZ, false);
  const EdgeStats b = edge_stats(occupancy(render_signal(blurred, {0}), render_signal(scene("laser_defocus_ref", focus, true), {0})),
                                 100, 400, 60, 5e-3);
  const EdgeStats s = edge_stats(occupancy(render_signal(sharp, {0}), render_signal(scene("laser_focus_ref", kZ, true), {0})),
                                 100, 400, 60, 5e-3);
  const auto& K = blurred.rig.left;
  const double f_m = K.fx * blurred.rig.sensor.pitch_um * 1e-6, A = f_m / blurred.rig.f_number;
  const double z_axis = kZ / std::cos(std::atan(0.05 / 0.8));  // the plane along the toed-in axis, near enough
  const double R_px = 0.5 * f_m * A * std::abs(1 / z_axis - 1 / focus) / (blurred.rig.sensor.pitch_um * 1e-6);
  const double R_measured = std::sqrt(4 * (b.variance - s.variance));
  // Without the lens PSF neither edge is blurred (the defocus is part of the PSF).
  scenes::Scene ideal = blurred;
  ideal.render.lens_psf = false;
  const EdgeStats i = edge_stats(occupancy(render_signal(ideal, {0}), render_signal(scene("laser_defocus_ref", focus, true), {0})),
                                 100, 400, 60, 5e-3);
  INFO("blur circle radius " << R_measured << " px measured, " << R_px << " px geometric; edge variance "
       << b.variance << " px^2 defocused, " << s.variance << " in focus, " << i.variance << " without the PSF");
  CHECK(R_px > 6);
  CHECK(std::abs(R_measured / R_px - 1) < 0.1);
  CHECK(i.variance < s.variance);
}

namespace {

// The full plane of the edge scenes under the 6 mrad fringes (0.1 cycles/px on the 200 px rig),
// the three phase steps of that tilt, with the lens PSF on or off. A 50 deg beam lights it
// uniformly: the Airy PSF keeps about 1 % of the light beyond 50 px, so under the default 10 deg
// envelope (25 % darker at the image edge) the centre loses 0.2 % to the darker border.
struct FringePlane {
  scenes::Scene scene;
  sim::RenderResult r;
};
FringePlane fringe_plane(bool lens_psf) {
  std::ostringstream o;
  o << rig_block(kEdgeRig) << "sensor: {shot_noise: false, read_noise: false, fixed_exposure_s: " << kExposure << "}\n"
    << "render: {supersampling: 3, lens_psf: " << (lens_psf ? "true" : "false") << "}\n"
    << "projector: {beam_half_angle_deg: 50}\n"
    << "objects:\n  - {name: p, type: plane, size: [2, 2], material: white_plastic, pose: {position: [0, 0, " << kZ
    << "]}}\n";
  FringePlane p{scene_from_text(lens_psf ? "fringe_plane_psf" : "fringe_plane_ideal", o.str()), {}};
  REQUIRE(p.scene.rig.projector.patterns[0].tilt_rad == p.scene.rig.projector.patterns[2].tilt_rad);
  p.r = render_signal(p.scene, {0, 1, 2});
  return p;
}

// The central 100 x 100 px, away from the image border.
constexpr int kLo = kEdgeRig / 4, kHi = 3 * kEdgeRig / 4;

}  // namespace

TEST_CASE("lens PSF: the signal of a uniformly lit region keeps its energy", "[physics]") {
  const sim::RenderResult on = fringe_plane(true).r, off = fringe_plane(false).r;
  // The mean of the three phase steps is the fringe-free signal; the PSF moves light around but
  // keeps its sum (OTF(0) = 1), and what it moves across the region's border balances where the
  // light is smooth.
  double sum_on = 0, sum_off = 0, worst = 0;
  for (int y = kLo; y < kHi; ++y)
    for (int x = kLo; x < kHi; ++x) {
      double a = 0, b = 0;
      for (int f = 0; f < 3; ++f) {
        a += on.signal[0][f](x, y) / 3.0;
        b += off.signal[0][f](x, y) / 3.0;
      }
      sum_on += a;
      sum_off += b;
      worst = std::max(worst, std::abs(a / b - 1));
    }
  // Single frames do change: the PSF acts on this image.
  double frame_change = 0;
  for (int y = kLo; y < kHi; ++y)
    for (int x = kLo; x < kHi; ++x)
      frame_change = std::max(frame_change, std::abs(double(on.signal[0][0](x, y)) / off.signal[0][0](x, y) - 1));
  INFO("region sum with / without the PSF - 1: " << sum_on / sum_off - 1 << "; worst pixel of the phase mean " << worst
       << "; worst pixel of frame 0 " << frame_change);
  CHECK(std::abs(sum_on / sum_off - 1) < 1e-3);
  CHECK(frame_change > 1e-2);
}

TEST_CASE("lens PSF: fringe modulation falls by the OTF at the fringe frequency", "[physics]") {
  const FringePlane on = fringe_plane(true), off = fringe_plane(false);
  // Per pixel, the three steps of 120 deg give the fringe's complex amplitude
  // (2/3) sum_k I_k e^{-i k 2 pi/3}. Its phase gradient is the local fringe frequency nu, and the
  // PSF multiplies its modulus by OTF(nu) (the pixel's own box is in both images).
  auto amplitude = [&](const sim::RenderResult& r, int x, int y) {
    std::complex<double> z = 0;
    for (int f = 0; f < 3; ++f) z += double(r.signal[0][f](x, y)) * std::polar(1.0, -2 * M_PI * f / 3);
    return 2.0 / 3.0 * z;
  };
  const double nu_c = cutoff_cycles_per_px(on.scene);
  double ratio = 0, expected = 0, nu_mean = 0, worst = 0;
  int count = 0;
  for (int y = kLo; y < kHi; ++y)
    for (int x = kLo; x < kHi; ++x) {
      const double gx = std::arg(amplitude(off.r, x + 1, y) / amplitude(off.r, x - 1, y)) / 2;
      const double gy = std::arg(amplitude(off.r, x, y + 1) / amplitude(off.r, x, y - 1)) / 2;
      const double nu = std::hypot(gx, gy) / (2 * M_PI);
      const double q = std::abs(amplitude(on.r, x, y)) / std::abs(amplitude(off.r, x, y));
      const double e = otf_closed_form(nu / nu_c);
      ratio += q;
      expected += e;
      nu_mean += nu;
      worst = std::max(worst, std::abs(q - e));
      ++count;
    }
  ratio /= count;
  expected /= count;
  nu_mean /= count;
  INFO("fringe " << nu_mean << " cycles/px; modulation with / without the PSF " << ratio << ", closed-form OTF "
       << expected << "; worst pixel difference " << worst);
  CHECK(nu_mean > 0.08);
  CHECK(expected < 0.92);
  CHECK(std::abs(ratio - expected) < 2e-3);
}

TEST_CASE("lens PSF: output is bit-identical for 1 and 2 threads", "[physics]") {
  // Fringes with mirror jitter (every frame its own tilt), chains on a glossy cube, the sun, and a
  // lens focused at 0.3 m so that the wall and the cube fall into many defocus layers.
  const std::string body = rig_block(160) +
      "lens: {focus_distance_m: 0.3}\n"
      "projector: {tilt_jitter_urad: 5, piston_jitter_nm: 15}\n"
      "laser: {wavelength_drift_nm: 0.4}\n"
      "sun: {direction_to_sun: [0.3, -0.2, -1], spectrum: AM0}\n"
      "objects:\n"
      "  - {name: wall, type: plane, size: [1, 1], pose: {position: [0, 0, 0.7], rotation_deg: [0, 15, 0]}, material: white_plastic}\n"
      "  - name: cube\n    type: box\n    size: [0.08, 0.08, 0.08]\n    material: glossy_white_paint\n"
      "    pose: {position: [0.02, 0.01, 0.55], rotation_deg: [20, 30, 5]}\n";
  const auto scene = scene_from_text("psf_threads", body);
  auto with_threads = [&](int t) {
    sim::RenderOptions ro;
    ro.keep_signal = true;
    ro.progress = false;
    ro.threads = t;
    return sim::render(scene, ro);
  };
  const sim::RenderResult a = with_threads(1), b = with_threads(2);
  REQUIRE(a.meta.extra.at("lens_psf").get<bool>());
  const std::size_t differing = differing_images(a, b);
  CHECK(differing == 0);
  // The PSF is in these images: without it they differ.
  scenes::Scene ideal = scene;
  ideal.render.lens_psf = false;
  sim::RenderOptions ro;
  ro.keep_signal = true;
  ro.progress = false;
  const sim::RenderResult c = sim::render(ideal, ro);
  CHECK_FALSE(c.meta.extra.at("lens_psf").get<bool>());
  CHECK(c.signal[0][0].data != a.signal[0][0].data);
}

TEST_CASE("render.lens_psf: a bad value names the file and the field", "[physics]") {
  const std::string objects =
      "objects:\n  - {name: p, type: plane, size: [1, 1], pose: {position: [0, 0, 0.6]}, material: white_plastic}\n";
  for (const auto& [name, render] : {std::pair<std::string, std::string>{"psf_bad_value", "render: {lens_psf: sometimes}\n"},
                                     {"psf_with_speckle", "render: {speckle: true, lens_psf: false}\n"}}) {
    INFO(name);
    try {
      scene_from_text(name, rig_block(160) + render + objects);
      FAIL("accepted");
    } catch (const InputError& e) {
      CHECK_THAT(e.file(), Catch::Contains(name + ".yaml"));
      CHECK(e.field() == "render.lens_psf");
    }
  }
  // true and false are read and kept.
  CHECK_FALSE(scene_from_text("psf_false", rig_block(160) + "render: {lens_psf: false}\n" + objects).render.lens_psf);
  CHECK(scene_from_text("psf_default", rig_block(160) + objects).render.lens_psf);
}
