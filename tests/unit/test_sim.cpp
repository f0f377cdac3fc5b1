#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <random>

#include "sltwin/calib/camera.h"
#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/ray_scene.h"
#include "sltwin/sim/render.h"

using namespace sltwin;
namespace fs = std::filesystem;

namespace {
scenes::Scene scene_from_text(const std::string& name, const std::string& body) {
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / (name + ".yaml");
  fs::create_directories(p.parent_path());
  std::ofstream(p) << "seed: 5\nrig:\n  camera: " << SLTWIN_DATA_DIR << "/calib/prototype.yaml\n" << body;
  return scenes::load_scene(p.string());
}
const char* kNoNoise = "sensor: {shot_noise: false, read_noise: false}\nrender: {supersampling: 1}\n";
// For checks against the closed form at the pixel centre: an ideal lens (no PSF).
const char* kNoNoiseIdealLens = "sensor: {shot_noise: false, read_noise: false}\nrender: {supersampling: 1, lens_psf: false}\n";
}  // namespace

TEST_CASE("Embree hits equal brute-force intersection on a tiny scene") {
  std::vector<mesh::TriangleMesh> meshes;
  mesh::TriangleMesh a = mesh::make_box({0.1, 0.1, 0.1});
  a.transform(Pose(Eigen::Translation3d(0.02, 0, 0.5) * Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 1, 0).normalized())));
  mesh::TriangleMesh b = mesh::make_sphere(0.05, 24);
  b.transform(Pose(Eigen::Translation3d(-0.06, 0.03, 0.6)));
  mesh::TriangleMesh c = mesh::make_plane(1, 1);
  c.transform(Pose(Eigen::Translation3d(0, 0, 0.8)));
  meshes = {a, b, c};
  const sim::RayScene rs(meshes);
  std::mt19937 gen(11);
  std::uniform_real_distribution<float> U(-0.2f, 0.2f);
  int hits = 0;
  for (int i = 0; i < 3000; ++i) {
    const Eigen::Vector3f o(U(gen) * 0.1f, U(gen) * 0.1f, 0);
    const Eigen::Vector3f d = Eigen::Vector3f(U(gen), U(gen), 1).normalized();
    const sim::Hit e = rs.intersect(o, d);
    const sim::Hit r = sim::brute_force_intersect(meshes, o, d);
    REQUIRE(e.valid == r.valid);
    if (!e.valid) continue;
    ++hits;
    CHECK(e.mesh == r.mesh);
    CHECK(std::abs(e.t - r.t) < 1e-5f * (1 + r.t));
    CHECK(rs.occluded(o, d, 0, r.t * 1.001f));
    CHECK(!rs.occluded(o, d, 0, r.t * 0.999f));
  }
  CHECK(hits > 2000);
}

TEST_CASE("rendered fringe phase equals the exact two-source phase on a plane") {
  const auto scene = scene_from_text("phase_plane", std::string(kNoNoiseIdealLens) +
      "objects:\n  - {name: p, type: plane, size: [1, 1], pose: {position: [0, 0, 0.7], rotation_deg: [10, 20, 0]}, material: white_plastic}\n");
  sim::RenderOptions ro;
  ro.keep_signal = true;
  ro.progress = false;
  const sim::RenderResult r = sim::render(scene, ro);
  const auto& proj = scene.rig.projector;
  const Pose proj_from_world = scene.world_from_projector().inverse();
  const Pose world_from_left = scene.world_from_left();
  // The plane in world coordinates: point and normal.
  const Pose wo = scene.objects[0].world_from_object;
  const Eigen::Vector3d p0 = wo.translation(), nrm = wo.linear().col(2);
  double worst = 0;
  int n = 0;
  for (std::size_t f0 = 0; f0 + 2 < proj.patterns.size(); f0 += 3) {
    const double tilt = proj.patterns[f0].tilt_rad;
    for (int y = 20; y < 480; y += 23)
      for (int x = 20; x < 480; x += 23) {
        // Three-step phase from the rendered signal (phases 0, 120, 240 deg).
        double sc = 0, ss = 0;
        for (int k = 0; k < 3; ++k) {
          const double I = r.signal[0][f0 + k](x, y);
          const double dk = proj.patterns[f0 + k].phase_rad;
          sc += I * std::cos(dk);
          ss += I * std::sin(dk);
        }
        if (std::hypot(sc, ss) <= 0) continue;
        const double rendered = std::atan2(-ss, sc);
        // Exact: intersect the pixel-centre ray with the plane in double precision.
        const Eigen::Vector3d dc = calib::unproject(scene.rig.left, Eigen::Vector2d(x, y));
        const Eigen::Vector3d o = world_from_left.translation(), d = world_from_left.linear() * dc;
        const double t = (p0 - o).dot(nrm) / d.dot(nrm);
        const Eigen::Vector3d X = proj_from_world * (o + t * d);
        const calib::FringeSources src = calib::fringe_sources(proj, tilt, 0.0);
        const double exact = proj.k() * ((X - src.p1).norm() - (X - src.p2).norm());
        const double err = std::remainder(rendered - exact, 2 * M_PI);
        worst = std::max(worst, std::abs(err));
        ++n;
      }
  }
  CHECK(n > 1000);
  CHECK(worst < 1e-3);
}

TEST_CASE("irradiance on a Lambertian plane falls as 1/r^2") {
  double rate[2];
  const double z[2] = {0.5, 1.0};
  for (int i = 0; i < 2; ++i) {
    const auto scene = scene_from_text("falloff" + std::to_string(i), std::string(kNoNoise) +
        "objects:\n  - {name: p, type: plane, size: [2, 2], pose: {position: [0, 0, " + std::to_string(z[i]) +
        "]}, material: white_plastic}\n");
    sim::RenderOptions ro;
    ro.keep_signal = true;
    ro.progress = false;
    const sim::RenderResult r = sim::render(scene, ro);
    // The pixel that sees the point on the projector axis; there the envelope is at its peak
    // and the incidence is normal.
    const Eigen::Vector3d X = scene.world_from_left().inverse() * Eigen::Vector3d(0, 0, z[i]);
    const Eigen::Vector2d px = calib::project<double>(scene.rig.left, X);
    const int u = int(std::lround(px.x())), v = int(std::lround(px.y()));
    double mean = 0;
    for (const auto& im : r.signal[0]) mean += im(u, v) / double(r.signal[0].size());
    const double cos_field = calib::unproject(scene.rig.left, Eigen::Vector2d(u, v)).normalized().z();
    rate[i] = mean / std::pow(cos_field, 4);  // remove the natural vignetting
  }
  CHECK(rate[0] / rate[1] == Approx(std::pow(z[1] / z[0], 2)).epsilon(0.005));
}

TEST_CASE("same seed gives byte-identical frames with 1 and 2 threads") {
  const auto scene = scenes::load_scene(scenes::scenes_dir() + "/satellite_mockup.yaml");
  std::vector<std::string> dirs;
  for (int threads : {1, 2}) {
    sim::RenderOptions ro;
    ro.threads = threads;
    ro.progress = false;
    const sim::RenderResult r = sim::render(scene, ro);
    const fs::path dir = fs::path(SLTWIN_TEST_TMP) / ("det_" + std::to_string(threads));
    sim::write_stack(dir, scene, r);
    dirs.push_back(dir.string());
  }
  auto bytes = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  int compared = 0;
  for (const char* cam : {"left", "right"})
    for (int f = 0; f < 15; ++f) {
      const std::string name = std::string(cam) + "/" + frame_name(f);
      const std::string a = bytes(fs::path(dirs[0]) / name), b = bytes(fs::path(dirs[1]) / name);
      REQUIRE(!a.empty());
      CHECK(a == b);
      ++compared;
    }
  CHECK(compared == 30);
  CHECK(bytes(fs::path(dirs[0]) / "truth/depth_left.exr") == bytes(fs::path(dirs[1]) / "truth/depth_left.exr"));
}

TEST_CASE("MEMS jitter and drift: frames follow the true mirror state, truth records it", "[physics]") {
  const std::string objs =
      "objects:\n  - {name: p, type: plane, size: [1, 1], pose: {position: [0, 0, 0.7], rotation_deg: [10, 20, 0]}, "
      "material: white_plastic}\n";
  const auto still = scene_from_text("mems_off", std::string(kNoNoiseIdealLens) + objs);
  const auto shaky = scene_from_text(
      "mems_on", std::string(kNoNoiseIdealLens) + objs +
                     "projector: {tilt_jitter_urad: 40, piston_jitter_nm: 15, tilt_drift_urad_per_s: 200}\n");
  sim::RenderOptions ro;
  ro.keep_signal = true;
  ro.progress = false;
  const sim::RenderResult a = sim::render(still, ro), b = sim::render(shaky, ro);
  const auto& proj = still.rig.projector;
  REQUIRE(b.mirror.size() == proj.patterns.size());
  double max_dev = 0;
  for (std::size_t f = 0; f < a.mirror.size(); ++f) {
    CHECK(a.mirror[f].tilt_rad == a.mirror[f].commanded_tilt_rad);  // no error configured: exact
    CHECK(a.mirror[f].piston_m == a.mirror[f].commanded_piston_m);
    max_dev = std::max(max_dev, std::abs(b.mirror[f].tilt_rad - b.mirror[f].commanded_tilt_rad));
  }
  CHECK(max_dev > 10e-6);
  CHECK(max_dev < 400e-6);
  const Pose proj_from_world = still.world_from_projector().inverse();
  const Pose world_from_left = still.world_from_left();
  const Pose wo = still.objects[0].world_from_object;
  const Eigen::Vector3d p0 = wo.translation(), nrm = wo.linear().col(2);
  // Per frame, the jittered signal over the pattern-free mean A (from the still stack's three
  // phase steps) is 1 + V cos(phase of the TRUE mirror state), not of the commanded one.
  double worst_true = 0, worst_cmd = 0;
  for (std::size_t f = 0; f < proj.patterns.size(); ++f) {
    const std::size_t f0 = f / 3 * 3;
    for (int y = 40; y < 460; y += 37)
      for (int x = 40; x < 460; x += 37) {
        const double A = (a.signal[0][f0](x, y) + a.signal[0][f0 + 1](x, y) + a.signal[0][f0 + 2](x, y)) / 3.0;
        if (!(A > 0)) continue;
        const Eigen::Vector3d dc = calib::unproject(still.rig.left, Eigen::Vector2d(x, y));
        const Eigen::Vector3d o = world_from_left.translation(), d = world_from_left.linear() * dc;
        const double t = (p0 - o).dot(nrm) / d.dot(nrm);
        const Eigen::Vector3d X = proj_from_world * (o + t * d);
        auto model = [&](double tilt, double piston) {
          return 1 + proj.visibility * std::cos(calib::fringe_phase(calib::fringe_sources(proj, tilt, piston), X));
        };
        const double measured = b.signal[0][f](x, y) / A;
        worst_true = std::max(worst_true, std::abs(measured - model(b.mirror[f].tilt_rad, b.mirror[f].piston_m)));
        worst_cmd = std::max(worst_cmd, std::abs(measured - model(b.mirror[f].commanded_tilt_rad, b.mirror[f].commanded_piston_m)));
      }
  }
  INFO("worst |signal/A - model|: true state " << worst_true << ", commanded " << worst_cmd);
  CHECK(worst_true < 5e-3);  // one sample at the pixel centre: the same point as the model
  CHECK(worst_cmd > 0.05);
}

TEST_CASE("rig.camera_overrides replace camera-definition keys; bad ones name the scene and key") {
  const char* obj = "objects:\n  - {name: p, type: plane, size: [0.5, 0.5], pose: {position: [0, 0, 0.6]}, material: white_plastic}\n";
  const scenes::Scene base = scene_from_text("ovr_base", obj);
  const scenes::Scene s = scene_from_text(
      "ovr", std::string("  camera_overrides: {geometry: {baseline_m: 0.08}, filter: {fwhm_nm: 2.5}, lens: {f_number: 8}}\n") + obj);
  CHECK(s.rig.baseline_m == Approx(0.08));
  CHECK(s.rig.right_from_left().translation().norm() == Approx(0.08).epsilon(1e-9));
  CHECK(s.rig.filter.fwhm_nm == Approx(2.5));
  CHECK(s.rig.f_number == Approx(8));
  // Untouched keys keep the file's values, the pattern file included.
  CHECK(s.rig.convergence_m == base.rig.convergence_m);
  CHECK(s.rig.projector.patterns.size() == base.rig.projector.patterns.size());
  CHECK(s.rig.left.fx == base.rig.left.fx);
  auto fails_with = [&](const std::string& ovr, const std::string& field) {
    try {
      scene_from_text("ovr_bad", "  camera_overrides: " + ovr + "\n" + obj);
      FAIL("accepted " << ovr);
    } catch (const InputError& e) {
      INFO(e.what());
      CHECK(e.file().find("ovr_bad.yaml") != std::string::npos);
      CHECK(e.field() == field);
    }
  };
  fails_with("{geometry: {baseline_mm: 80}}", "rig.camera_overrides.geometry.baseline_mm");
  fails_with("{geometry: {baseline_m: -1}}", "rig.camera_overrides.geometry.baseline_m");
  fails_with("{name: {a: 1}}", "rig.camera_overrides.name");
  fails_with("[1, 2]", "rig.camera_overrides");
}
