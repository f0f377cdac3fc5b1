// 6DOF localization on rendered data: objects rendered by the simulator, reconstructed by the
// hardware pipeline, and fitted by point-to-plane ICP, against the rendered truth. The paper's
// object is a 100 mm brushed-aluminium cube; its claim is < 50 um and < 1 mrad precision and
// trueness within 1 % of distance.
#include <catch2/catch.hpp>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <set>
#include <sstream>

#include "sltwin/core/rng.h"
#include "sltwin/mesh/mesh.h"
#include "sltwin/pose/icp.h"
#include "sltwin/pose/pcl_icp.h"
#include "sltwin/recon/recon.h"
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/expose.h"
#include "sltwin/sim/render.h"
#include "support/text.h"

using namespace sltwin;

namespace {
constexpr double kEdge = 0.1;

struct Cloud {
  std::vector<Eigen::Vector3d> points;
  std::vector<float> scores;
};

Cloud to_cloud(const recon::ReconResult& rec) {
  Cloud c;
  recon::valid_points(rec, c.points, c.scores);
  return c;
}

Eigen::Vector3d random_unit(Rng& rng) { return rng.normal3().normalized(); }

// A random pose of the cube at `z` in front of the left camera that shows it from near a
// corner: the camera's direction in the cube frame is a random octant's diagonal tilted by up
// to ~15 deg, with a random roll about the line of sight.
Pose random_corner_pose(double z, Rng& rng) {
  const Eigen::Vector3d c = rng.uniform3();
  Eigen::Vector3d corner(c.x() < 0.5 ? -1 : 1, c.y() < 0.5 ? -1 : 1, c.z() < 0.5 ? -1 : 1);
  const Eigen::Vector3d view = (corner.normalized() + 0.25 * random_unit(rng)).normalized();
  const Eigen::Vector2d u = rng.uniform2();
  const Eigen::Vector3d t(0.01 * (u.x() - 0.5), 0.01 * (u.y() - 0.5), z);
  const Eigen::Vector3d to_cam = -t.normalized();
  Pose p = Pose::Identity();
  p.linear() = (Eigen::AngleAxisd(2 * M_PI * rng.uniform(), to_cam) * Eigen::Quaterniond::FromTwoVectors(view, to_cam))
                   .toRotationMatrix();
  p.translation() = t;
  return p;
}

// A scene with one object at left_from_object, written as YAML (rotation_deg is R = Rz·Ry·Rx
// about fixed axes) and loaded through the scene loader.
scenes::Scene object_scene(const std::string& name, const std::string& object_yaml, const Pose& left_from_object,
                           bool speckle, const std::string& render_yaml = "") {
  const std::filesystem::path p = std::filesystem::path(SLTWIN_TEST_TMP) / "localize" / (name + ".yaml");
  std::filesystem::create_directories(p.parent_path());
  auto write = [&](const Pose& world_from_object) {
    const Eigen::Vector3d e = world_from_object.linear().eulerAngles(2, 1, 0) * 180 / M_PI;  // z, y, x
    const Eigen::Vector3d t = world_from_object.translation();
    std::ofstream f(p);
    f << std::setprecision(17) << "seed: 4\nrig:\n  camera: " << SLTWIN_DATA_DIR << "/calib/prototype.yaml\n"
      << "render: {speckle: " << (speckle ? "true" : "false") << render_yaml << "}\n"
      << "objects:\n  - {name: target, " << object_yaml << ", pose: {position: [" << t.x() << ", " << t.y() << ", "
      << t.z() << "], rotation_deg: [" << e[2] << ", " << e[1] << ", " << e[0] << "]}}\n";
  };
  // The world is the device frame; the left camera sits off its origin. Load once to learn
  // where, then place the object in the left camera's frame.
  write(left_from_object);
  const Pose world_from_left = scenes::load_scene(p.string()).world_from_left();
  write(world_from_left * left_from_object);
  scenes::Scene scene = scenes::load_scene(p.string());
  const Pose truth = scene.world_from_left().inverse() * scene.objects[0].world_from_object;
  REQUIRE((truth.matrix() - left_from_object.matrix()).norm() < 1e-9);
  return scene;
}

sim::RenderResult render(const scenes::Scene& scene, bool keep_signal = false) {
  sim::RenderOptions ro;
  ro.progress = false;
  ro.keep_signal = keep_signal;
  return sim::render(scene, ro);
}

Cloud reconstruct(const Stack& st, const calib::StereoCalibration& cal) {
  return to_cloud(recon::reconstruct(st, cal, recon::ReconOptions{}));
}

// The cube model as `sltwin localize` prepares it: 1 mm sampling, back faces culled from the
// predicted viewpoint.
pose::ModelIndex cube_model(const Pose& predicted) {
  const pose::PointModel full = pose::sample_mesh(mesh::make_box(Eigen::Vector3d::Constant(kEdge)), 1e-3, 1);
  return pose::ModelIndex(pose::visible_from(full, predicted.inverse().translation()));
}

pose::IcpResult fit(const pose::ModelIndex& model, const Cloud& cloud, const Pose& init,
                    pose::RobustKernel kernel = pose::RobustKernel::tukey, std::vector<Eigen::Vector3d>* used = nullptr) {
  pose::SceneOptions so;
  so.voxel_m = 2e-3;
  const std::vector<Eigen::Vector3d> pts = pose::prepare_scene(cloud.points, cloud.scores, model.model(), init, so);
  if (used) *used = pts;
  pose::IcpOptions io;
  io.kernel = kernel;
  return pose::refine_pose(model, pts, init, io);
}

// scene_from_model moved by exactly t_m and r_rad, along the given directions.
Pose perturbed(const Pose& p, const Eigen::Vector3d& dt, const Eigen::Vector3d& axis, double t_m, double r_rad) {
  Pose d = Pose::Identity();
  d.linear() = Eigen::AngleAxisd(r_rad, axis.normalized()).toRotationMatrix();
  d.translation() = t_m * dt.normalized();
  return p * d;
}

// xi with truth = estimate * exp(xi) (icp.h's convention): rotation about, translation along
// the object's axes.
pose::Vector6d error_xi(const Pose& estimate, const Pose& truth) {
  const Pose e = estimate.inverse() * truth;
  const Eigen::AngleAxisd aa(e.linear());
  pose::Vector6d xi;
  xi << aa.angle() * aa.axis(), e.translation();
  return xi;
}

double rot_err(const Pose& a, const Pose& b) { return Eigen::AngleAxisd((a.inverse() * b).linear()).angle(); }
double trans_err(const Pose& a, const Pose& b) { return (a.translation() - b.translation()).norm(); }

using sltwin::test::base64;

// The kEdge cube as CAD tools often export it: make_box's 12 triangles (same order and
// winding) on 8 shared corners, in a .gltf with an embedded buffer. With `corner_normals` it
// also carries a NORMAL per corner, the average of the faces meeting there (along the body
// diagonal): the smooth normals that averaging over the shared corners gives.
std::string write_welded_cube(const std::string& name, bool corner_normals) {
  const mesh::TriangleMesh box = mesh::make_box(Eigen::Vector3d::Constant(kEdge));
  std::vector<Eigen::Vector3f> corners;
  std::vector<std::uint32_t> idx;
  for (const auto& t : box.triangles)
    for (int k = 0; k < 3; ++k) {
      const auto it = std::find(corners.begin(), corners.end(), box.positions[t[k]]);
      idx.push_back(std::uint32_t(it - corners.begin()));
      if (it == corners.end()) corners.push_back(box.positions[t[k]]);
    }
  REQUIRE(corners.size() == 8);
  std::string buf(reinterpret_cast<const char*>(corners.data()), corners.size() * 12);
  if (corner_normals)
    for (const auto& c : corners) {
      const Eigen::Vector3f n = c.normalized();
      buf.append(reinterpret_cast<const char*>(n.data()), 12);
    }
  const std::size_t idx_at = buf.size();
  buf.append(reinterpret_cast<const char*>(idx.data()), idx.size() * 4);
  const float h = float(kEdge / 2);
  std::ostringstream j;
  j << R"({"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],)"
    << R"( "meshes": [{"primitives": [{"attributes": {"POSITION": 0)" << (corner_normals ? R"(, "NORMAL": 2)" : "")
    << R"(}, "indices": 1, "mode": 4}]}], "buffers": [{"byteLength": )" << buf.size()
    << R"(, "uri": "data:application/octet-stream;base64,)" << base64(buf) << R"("}],)"
    << R"( "bufferViews": [{"buffer": 0, "byteLength": 96}, {"buffer": 0, "byteOffset": )" << idx_at << R"(, "byteLength": 144})"
    << (corner_normals ? R"(, {"buffer": 0, "byteOffset": 96, "byteLength": 96})" : "") << "],"
    << R"( "accessors": [{"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3", "min": [)" << -h << ", "
    << -h << ", " << -h << "], \"max\": [" << h << ", " << h << ", " << h << "]},"
    << R"( {"bufferView": 1, "componentType": 5125, "count": 36, "type": "SCALAR"})"
    << (corner_normals ? R"(, {"bufferView": 2, "componentType": 5126, "count": 8, "type": "VEC3"})" : "") << "]}";
  const std::filesystem::path p = std::filesystem::path(SLTWIN_TEST_TMP) / "localize" / (name + ".gltf");
  std::filesystem::create_directories(p.parent_path());
  std::ofstream(p) << j.str();
  return p.string();
}

// Per-DOF sample standard deviation of a set of xi vectors.
pose::Vector6d spread(const std::vector<pose::Vector6d>& xs) {
  pose::Vector6d mean = pose::Vector6d::Zero(), var = pose::Vector6d::Zero();
  for (const auto& x : xs) mean += x;
  mean /= double(xs.size());
  for (const auto& x : xs) var += (x - mean).cwiseAbs2();
  return (var / double(xs.size() - 1)).cwiseSqrt();
}
}  // namespace

TEST_CASE("rendered cube: recovery from random starts in both directions, agreement with PCL") {
  Rng rng(2024);
  for (double z : {0.5, 0.9, 1.3}) {
    const Pose truth = random_corner_pose(z, rng);
    const scenes::Scene scene =
        object_scene("recovery_" + std::to_string(int(z * 1000)), "type: box, size: [0.1, 0.1, 0.1], material: brushed_aluminium", truth, true);
    sim::RenderResult r = render(scene);
    const Stack st = sim::take_stack(r);
    const Cloud cloud = reconstruct(st, r.calib);
    const pose::ModelIndex model = cube_model(truth);
    // The optimum the data defines: the fit started at the truth.
    const pose::IcpResult ref = fit(model, cloud, truth);
    REQUIRE(ref.converged);
    CHECK(ref.weak_directions.empty());  // a cube from near a corner constrains all six
    double worst_spread_t = 0, worst_spread_r = 0;
    for (int trial = 0; trial < 3; ++trial) {
      const Eigen::Vector3d dt = random_unit(rng), ax = random_unit(rng);
      for (double sign : {1.0, -1.0}) {  // a random direction and its inverse
        const Pose init = perturbed(truth, sign * dt, sign * ax, 5e-3, 3 * M_PI / 180);
        const pose::IcpResult res = fit(model, cloud, init);
        INFO("z " << z << " m, trial " << trial << ", sign " << sign);
        REQUIRE(res.converged);
        worst_spread_t = std::max(worst_spread_t, trans_err(res.scene_from_model, ref.scene_from_model));
        worst_spread_r = std::max(worst_spread_r, rot_err(res.scene_from_model, ref.scene_from_model));
      }
    }
    const double et = trans_err(ref.scene_from_model, truth), er = rot_err(ref.scene_from_model, truth);
    std::printf("[localize] z %.1f m: error %.1f um, %.3f mrad; 6 starts (5 mm / 3 deg, +-) land within %.3f um, "
                "%.4f mrad of the start-at-truth fit\n",
                z, et * 1e6, er * 1e3, worst_spread_t * 1e6, worst_spread_r * 1e3);
    // Every start reaches the same optimum (to well below the precision test's 50 um / 1 mrad).
    CHECK(worst_spread_t < 5e-6);
    CHECK(worst_spread_r < 5e-5);
    // Error against the truth: held at 0.1 % of distance and 3 mrad per metre (measured
    // values are in the note); the paper's trueness claim is 1 % of distance.
    CHECK(et < 1e-3 * z);
    CHECK(er < 3e-3 * z);

    // PCL on the same cloud, model and start, with the robust kernel off in both.
    const Pose init = perturbed(truth, random_unit(rng), random_unit(rng), 2e-3, 1 * M_PI / 180);
    std::vector<Eigen::Vector3d> used;
    const pose::IcpResult ours = fit(model, cloud, init, pose::RobustKernel::none, &used);
    const pose::PclIcp pcl(model.model());
    pose::PclIcpOptions po;
    po.converge_translation_m = 1e-7;
    po.converge_rotation_rad = 1e-7;
    const pose::PclIcpResult theirs = pcl.refine(used, init, po);
    const double dt_pcl = trans_err(ours.scene_from_model, theirs.scene_from_model);
    const double dr_pcl = rot_err(ours.scene_from_model, theirs.scene_from_model);
    std::printf("[localize] z %.1f m: no kernel, sltwin vs PCL differ by %.3f um, %.4f mrad (PCL %d iterations)\n", z,
                dt_pcl * 1e6, dr_pcl * 1e3, theirs.iterations);
    CHECK(ours.converged);
    CHECK(dt_pcl < 10e-6);
    CHECK(dr_pcl < 1e-4);
  }
}

TEST_CASE("rendered cube: static precision and trueness over 10 captures, predicted against empirical spread") {
  Rng rng(77);
  for (double z : {0.5, 0.9, 1.3}) {
    const Pose truth = random_corner_pose(z, rng);
    const scenes::Scene scene =
        object_scene("static_" + std::to_string(int(z * 1000)), "type: box, size: [0.1, 0.1, 0.1], material: brushed_aluminium", truth, true);
    const sim::RenderResult r = render(scene, true);
    const pose::ModelIndex model = cube_model(truth);
    const Pose init = perturbed(truth, random_unit(rng), random_unit(rng), 2e-3, 1 * M_PI / 180);
    std::vector<pose::Vector6d> xs;
    std::vector<Eigen::Vector3d> ts;
    pose::Vector6d predicted = pose::Vector6d::Zero();
    for (std::uint64_t capture = 1; capture <= 10; ++capture) {
      // Independent sensor noise per capture; the speckle is frozen to the surface, as on the
      // real camera.
      const Cloud cloud = reconstruct(sim::reexpose(scene, r, capture), r.calib);
      const pose::IcpResult res = fit(model, cloud, init);
      INFO("capture " << capture << ": " << res.iterations << " iterations, " << res.correspondences << " pairs");
      REQUIRE(res.converged);
      xs.push_back(error_xi(res.scene_from_model, truth));
      ts.push_back(res.scene_from_model.translation());
      predicted += res.covariance.diagonal().cwiseSqrt() / 10.0;
    }
    const pose::Vector6d sd = spread(xs);
    pose::Vector6d mean = pose::Vector6d::Zero();
    for (const auto& x : xs) mean += x / 10.0;
    Eigen::Vector3d tmean = Eigen::Vector3d::Zero();
    for (const auto& t : ts) tmean += t / 10.0;
    const double sd_t = sd.tail<3>().maxCoeff(), sd_r = sd.head<3>().maxCoeff();
    const double bias_t = (tmean - truth.translation()).norm(), bias_r = mean.head<3>().norm();
    std::printf("[localize] z %.1f m, 10 captures: sigma t %.2f %.2f %.2f um, r %.4f %.4f %.4f mrad (object axes); "
                "predicted t %.2f %.2f %.2f um, r %.4f %.4f %.4f mrad; trueness %.1f um = %.4f %% of distance, %.3f mrad\n",
                z, sd[3] * 1e6, sd[4] * 1e6, sd[5] * 1e6, sd[0] * 1e3, sd[1] * 1e3, sd[2] * 1e3, predicted[3] * 1e6,
                predicted[4] * 1e6, predicted[5] * 1e6, predicted[0] * 1e3, predicted[1] * 1e3, predicted[2] * 1e3,
                bias_t * 1e6, 100 * bias_t / z, bias_r * 1e3);
    // The paper's precision claim, per DOF, up to 1.3 m.
    CHECK(sd_t <= 50e-6);
    CHECK(sd_r <= 1e-3);
    // Trueness with the ground-truth calibration: the paper's 1 % of distance, and the
    // measured size (0.1 %, 3 mrad per metre) so that a regression shows.
    CHECK(bias_t <= 0.01 * z);
    CHECK(bias_t <= 1e-3 * z);
    CHECK(bias_r <= 3e-3 * z);
  }
}

TEST_CASE("rendered cube, speckle off: the predicted covariance matches the spread over 30 captures") {
  // Without speckle the errors of different pixels and captures are independent sensor noise,
  // which is what sigma²H⁻¹ assumes; each DOF's empirical sigma over n = 30 captures must lie
  // within the 99 % chi-square bounds of the predicted one: sqrt(chi2(0.005, 29) / 29) = 0.673
  // and sqrt(chi2(0.995, 29) / 29) = 1.343.
  Rng rng(5);
  const double z = 0.9;
  const Pose truth = random_corner_pose(z, rng);
  const scenes::Scene scene = object_scene("covariance", "type: box, size: [0.1, 0.1, 0.1], material: brushed_aluminium", truth, false);
  const sim::RenderResult r = render(scene, true);
  const pose::ModelIndex model = cube_model(truth);
  const Pose init = perturbed(truth, random_unit(rng), random_unit(rng), 2e-3, 1 * M_PI / 180);
  constexpr int n = 30;
  std::vector<pose::Vector6d> xs;
  pose::Vector6d predicted = pose::Vector6d::Zero();
  double kappa = 0;
  for (int capture = 1; capture <= n; ++capture) {
    const Cloud cloud = reconstruct(sim::reexpose(scene, r, std::uint64_t(capture)), r.calib);
    const pose::IcpResult res = fit(model, cloud, init);
    REQUIRE(res.converged);
    kappa += res.correlation_inflation / n;
    xs.push_back(error_xi(res.scene_from_model, truth));
    predicted += res.covariance.diagonal() / double(n);  // mean predicted variance
  }
  const pose::Vector6d ratio = spread(xs).cwiseQuotient(predicted.cwiseSqrt());
  std::printf("[localize] speckle off, %d captures at %.1f m: empirical / predicted sigma rx ry rz tx ty tz = "
              "%.3f %.3f %.3f %.3f %.3f %.3f (predicted t %.2f %.2f %.2f um, with the correlation inflation %.2f)\n",
              n, z, ratio[0], ratio[1], ratio[2], ratio[3], ratio[4], ratio[5], std::sqrt(predicted[3]) * 1e6,
              std::sqrt(predicted[4]) * 1e6, std::sqrt(predicted[5]) * 1e6, kappa);
  for (int i = 0; i < 6; ++i) {
    INFO("DOF " << i);
    CHECK(ratio[i] >= 0.673);
    CHECK(ratio[i] <= 1.343);
  }
}

TEST_CASE("rendered degeneracy: a plane flags 3 DOF, a ring its roll, a cube from a corner none") {
  Rng rng(31);
  SECTION("plane") {
    Pose truth = Pose::Identity();
    truth.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()).toRotationMatrix();  // make_plane faces -z
    truth.translation() = Eigen::Vector3d(0, 0, 0.7);
    const scenes::Scene scene = object_scene("degenerate_plane", "type: plane, size: [0.3, 0.3], material: white_panel", truth, false);
    sim::RenderResult r = render(scene);
    const Cloud cloud = reconstruct(sim::take_stack(r), r.calib);
    // The model is a patch of the plane smaller than the visible part, so that it slides freely.
    const pose::PointModel full = pose::sample_mesh(mesh::make_plane(0.08, 0.08), 1e-3, 1);
    const pose::ModelIndex model(pose::visible_from(full, truth.inverse().translation()));
    const pose::IcpResult res = fit(model, cloud, perturbed(truth, random_unit(rng), random_unit(rng), 2e-3, 0.02));
    std::multiset<std::string> names;
    for (const auto& w : res.weak_directions) names.insert(w.description);
    CHECK(names == std::multiset<std::string>{"rotation about object z", "translation along object x", "translation along object y"});
    // Nothing bounds the slide and the spin: the covariance says so instead of a small number.
    CHECK_FALSE(res.covariance_bounded);
    for (int i : {2, 3, 4}) CHECK(std::isinf(res.covariance(i, i)));
    for (int i : {0, 1, 5}) CHECK(std::isfinite(res.covariance(i, i)));
  }
  SECTION("ring") {
    const Pose truth = [&] {
      Pose p = Pose::Identity();
      p.linear() = Eigen::AngleAxisd(2.4, Eigen::Vector3d(1, 0.2, 0).normalized()).toRotationMatrix();
      p.translation() = Eigen::Vector3d(0, 0.02, 0.9);
      return p;
    }();
    const scenes::Scene scene = object_scene(
        "degenerate_ring", "type: ring, outer_radius: 0.06, inner_radius: 0.05, height: 0.04, segments: 256, material: white_plastic", truth, false);
    sim::RenderResult r = render(scene);
    const Cloud cloud = reconstruct(sim::take_stack(r), r.calib);
    const pose::PointModel full = pose::sample_mesh(mesh::make_ring(0.06, 0.05, 0.04, 256), 1e-3, 1);
    const pose::ModelIndex model(pose::visible_from(full, truth.inverse().translation()));
    const pose::IcpResult res = fit(model, cloud, perturbed(truth, random_unit(rng), random_unit(rng), 2e-3, 0.02));
    REQUIRE(res.weak_directions.size() == 1);
    CHECK(res.weak_directions[0].description == "rotation about object z");
    // The five others converge to the truth.
    const pose::Vector6d xi = error_xi(res.scene_from_model, truth);
    CHECK(xi.tail<3>().norm() < 2e-4);
  }
  SECTION("cube from a corner") {
    const Pose truth = random_corner_pose(0.9, rng);
    const scenes::Scene scene = object_scene("degenerate_cube", "type: box, size: [0.1, 0.1, 0.1], material: white_plastic", truth, false);
    sim::RenderResult r = render(scene);
    const Cloud cloud = reconstruct(sim::take_stack(r), r.calib);
    const pose::ModelIndex model = cube_model(truth);
    const pose::IcpResult res = fit(model, cloud, perturbed(truth, random_unit(rng), random_unit(rng), 2e-3, 0.02));
    CHECK(res.weak_directions.empty());
    std::printf("[localize] rendered cube: smallest/largest scaled eigenvalue %.3f\n", res.eigenvalues[0] / res.eigenvalues[5]);
  }
}

TEST_CASE("reexpose equals rendering with that capture seed") {
  Rng rng(3);
  const scenes::Scene scene = object_scene("reexpose", "type: box, size: [0.1, 0.1, 0.1], material: brushed_aluminium",
                                           random_corner_pose(0.7, rng), true);
  const sim::RenderResult a = render(scene, true);
  scenes::Scene other = scene;
  other.seed = 99;
  sim::RenderResult b = render(other);
  const Stack re = sim::reexpose(scene, a, 99);
  const Stack direct = sim::take_stack(b);
  REQUIRE(re.left.size() == direct.left.size());
  for (std::size_t f = 0; f < re.left.size(); ++f) {
    CHECK(re.left[f].data == direct.left[f].data);
    CHECK(re.right[f].data == direct.right[f].data);
  }
  // And differs from the original capture (the noise changed).
  CHECK(re.left[0].data != a.left[0].data);
}

TEST_CASE("glTF normals: a welded cube without NORMAL renders and samples as the per-face cube") {
  // The same 100 mm cube from three files: per face (make_box written with its normals),
  // welded on 8 corners without NORMAL (flat normals, as glTF requires), and welded with
  // normals along the body diagonals (smooth shading, as averaging over the corners gives).
  const std::string welded = write_welded_cube("cube_welded", false), diagonal = write_welded_cube("cube_diagonal", true);
  const std::string per_face = (std::filesystem::path(SLTWIN_TEST_TMP) / "localize" / "cube_per_face.gltf").string();
  mesh::write_gltf(per_face, mesh::make_box(Eigen::Vector3d::Constant(kEdge)));
  // The pose model: the same points with the same normals, exactly.
  const pose::PointModel a = pose::sample_mesh(mesh::load_gltf(welded), 1e-3, 1);
  const pose::PointModel b = pose::sample_mesh(mesh::load_gltf(per_face), 1e-3, 1);
  CHECK(a.points == b.points);
  CHECK(a.normals == b.normals);
  CHECK(pose::sample_mesh(mesh::load_gltf(diagonal), 1e-3, 1).normals != b.normals);

  Rng rng(26);
  const Pose truth = random_corner_pose(0.8, rng);
  auto render_file = [&](const std::string& name, const std::string& file) {
    return render(object_scene(name, "type: mesh, file: " + file + ", material: brushed_aluminium", truth, true,
                               ", supersampling: 1"));
  };
  const sim::RenderResult rw = render_file("render_welded", welded), rf = render_file("render_per_face", per_face);
  // Bit for bit: the same triangles, vertex positions and (axis-aligned, so exactly equal)
  // normals reach the renderer, whose random streams depend only on the seed, pixels and
  // surface coordinates. No tolerance is needed.
  REQUIRE(rw.left.size() == rf.left.size());
  for (std::size_t f = 0; f < rw.left.size(); ++f) {
    INFO("frame " << f);
    CHECK(rw.left[f].data == rf.left[f].data);
    CHECK(rw.right[f].data == rf.right[f].data);
  }
  for (int c = 0; c < 2; ++c) {
    INFO("camera " << c);
    CHECK(rw.truth[c].depth.data == rf.truth[c].depth.data);
    CHECK(rw.truth[c].nx.data == rf.truth[c].nx.data);
    CHECK(rw.truth[c].ny.data == rf.truth[c].ny.data);
    CHECK(rw.truth[c].nz.data == rf.truth[c].nz.data);
    CHECK(rw.truth[c].object_id.data == rf.truth[c].object_id.data);
    CHECK(rw.truth[c].valid.data == rf.truth[c].valid.data);
  }
  // The test can fail: diagonal normals shade the same geometry differently.
  const sim::RenderResult rd = render_file("render_diagonal", diagonal);
  CHECK(rd.truth[0].depth.data == rf.truth[0].depth.data);
  CHECK(rd.truth[0].nz.data != rf.truth[0].nz.data);
  CHECK(rd.left[0].data != rf.left[0].data);
}

TEST_CASE("a welded glTF cube without NORMAL localizes within 1 mrad and 20 um on a rendered capture") {
  // The file as a CAD tool writes it, rendered and used as the model: both see flat faces.
  const std::string file = write_welded_cube("cube_welded_localize", false);
  Rng rng(2603);
  const Pose truth = random_corner_pose(0.8, rng);
  sim::RenderResult r = render(object_scene("welded_localize", "type: mesh, file: " + file + ", material: brushed_aluminium", truth, true));
  const Cloud cloud = reconstruct(sim::take_stack(r), r.calib);
  const pose::PointModel full = pose::sample_mesh(mesh::load_gltf(file), 1e-3, 1);
  const pose::ModelIndex model(pose::visible_from(full, truth.inverse().translation()));
  const pose::IcpResult res = fit(model, cloud, perturbed(truth, random_unit(rng), random_unit(rng), 3e-3, 2 * M_PI / 180));
  const double et = trans_err(res.scene_from_model, truth), er = rot_err(res.scene_from_model, truth);
  std::printf("[localize] welded glTF cube at 0.8 m from 3 mm / 2 deg: error %.1f um, %.3f mrad, %d iterations, "
              "sigma t %.1f %.1f %.1f um\n", et * 1e6, er * 1e3, res.iterations, 1e6 * std::sqrt(res.covariance(3, 3)),
              1e6 * std::sqrt(res.covariance(4, 4)), 1e6 * std::sqrt(res.covariance(5, 5)));
  CHECK(res.converged);
  CHECK(res.covariance_bounded);
  CHECK(et < 20e-6);
  CHECK(er < 1e-3);
}
