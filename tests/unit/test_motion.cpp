// Motion, rolling shutter and interreflection against closed forms (PHYSICS.md, "Motion";
// issue checks: zero velocity equals static, edge blur within 0.1 px of the analytic
// projection; a mirror chain returns R times the radiance of what it shows).
#include <catch2/catch.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <yaml-cpp/yaml.h>

#include "sltwin/calib/camera.h"
#include "sltwin/calib/projector.h"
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
// place, which every pixel sees in full.
constexpr double kZ = 0.6, kSlantDeg = 3.0, kExposure = 4e-3;
constexpr int kEdgeRig = 200;  // px: f = 760 px
std::string edge_scene(double v, int samples, double readout_s, bool reference, int supersampling = 3) {
  std::ostringstream o;
  o << rig_block(kEdgeRig) << "sensor: {shot_noise: false, read_noise: false, fixed_exposure_s: " << kExposure
    << ", rolling_shutter_readout_s: " << readout_s << "}\n"
    << "render: {supersampling: " << supersampling << ", motion_samples: " << samples << "}\n"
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
  std::size_t differing = 0;
  for (int f = 0; f < int(a.left.size()); ++f) {
    differing += a.left[f].data != b.left[f].data;
    differing += a.right[f].data != b.right[f].data;
    for (int c = 0; c < 2; ++c) differing += a.signal[c][f].data != b.signal[c][f].data;
  }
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
  // a pixel must see R_back * (rho/pi) * E(X2) at the point X2 its reflected ray reaches.
  const fs::path mat_dir = fs::path(SLTWIN_TEST_TMP) / "motion" / "materials";
  fs::create_directories(mat_dir);
  std::ofstream(mat_dir / "bare_mirror.yaml") << "name: bare_mirror\ndescription: test mirror\nmodel: mirror\n"
                                                 "glass_ior: 1.0\nback_reflectance: 0.9\n";
  auto body = [](int depth) { return rig_block(0) +
      "sensor: {shot_noise: false, read_noise: false, fixed_exposure_s: 0.004}\n"
      "projector: {visibility: 0}\n"
      "render: {supersampling: 1, interreflection_depth: " + std::to_string(depth) + "}\n"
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

TEST_CASE("thin-lens defocus: a sunlit edge spreads by the geometric blur circle", "[physics]") {
  // A white plane edge at 0.6 m lit by the sun only (the projector all but off), the lens
  // focused at 0.15 m: W20 = A^2/(8 lambda) (1/z - 1/z_f) = 2.7 waves, blur circle c = f A |1/z - 1/z_f|.
  // The spread of the occupancy derivative grows by the disc's variance R^2 / 4.
  auto scene = [&](const std::string& name, double focus, bool reference) {
    std::ostringstream o;
    o << "rig:\n  camera: " << rig_file(0) << "\n"
      << "sensor: {shot_noise: false, read_noise: false, fixed_exposure_s: 0.004}\n"
      << "projector: {power_w: 1.0e-9}\nrender: {supersampling: 3}\n"
      << "sun: {direction_to_sun: [0, 0, -1]}\n"
      << "objects:\n  - {name: p, type: plane, size: " << (reference ? "[2, 2]" : "[0.1, 0.3]")
      << ", material: white_plastic, pose: {position: [" << (reference ? 0.0 : -0.1) << ", 0, " << kZ
      << "], rotation_deg: [0, 0, " << kSlantDeg << "]}}\n";
    scenes::Scene s = scene_from_text(name, o.str());
    s.rig.focus_distance_m = focus;
    return s;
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
