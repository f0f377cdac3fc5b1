// 6DOF localization on rendered data: the brushed-aluminium cube of the paper, rendered with
// speckle and reconstructed by the hardware pipeline, then fitted by point-to-plane ICP from a
// perturbed start. Measures what the whole chain gives, against the rendered truth.
#include <catch2/catch.hpp>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>

#include "sltwin/core/rng.h"
#include "sltwin/mesh/mesh.h"
#include "sltwin/pose/icp.h"
#include "sltwin/recon/recon.h"
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"

using namespace sltwin;

TEST_CASE("rendered cube: ICP on the reconstructed cloud recovers the pose from perturbed starts") {
  for (double z : {0.5, 0.9, 1.3}) {
    const std::filesystem::path p = std::filesystem::path(SLTWIN_TEST_TMP) / "localize" / ("cube_" + std::to_string(z) + ".yaml");
    std::filesystem::create_directories(p.parent_path());
    std::ofstream(p) << "seed: 4\nrig:\n  camera: " << SLTWIN_DATA_DIR << "/calib/prototype.yaml\n"
                     << "render: {speckle: true}\n"
                     << "objects:\n  - {name: cube, type: box, size: [0.1, 0.1, 0.1], material: brushed_aluminium, "
                        "pose: {position: [0.0, 0.0, " << z << "], rotation_deg: [25, 35, 10]}}\n";
    const scenes::Scene scene = scenes::load_scene(p.string());
    sim::RenderOptions ro;
    ro.progress = false;
    sim::RenderResult r = sim::render(scene, ro);
    const Stack st = sim::take_stack(r);
    const recon::ReconResult rec = recon::reconstruct(st, r.calib, recon::ReconOptions{});
    std::vector<Eigen::Vector3d> pts;
    std::vector<float> scores;
    for (std::size_t i = 0; i < rec.Z.size(); ++i)
      if (std::isfinite(rec.Z.data[i])) {
        pts.emplace_back(rec.X.data[i], rec.Y.data[i], rec.Z.data[i]);
        scores.push_back(rec.score.data[i]);
      }
    const Pose truth = scene.world_from_left().inverse() * scene.objects[0].world_from_object;  // left_from_cube
    const pose::PointModel full = pose::sample_mesh(mesh::make_box(Eigen::Vector3d(0.1, 0.1, 0.1)), 1e-3, 1);
    const pose::PointModel model = pose::visible_from(full, truth.inverse().translation());
    const pose::ModelIndex index(model);
    Rng rng(hash_coords({17, std::uint64_t(z * 1000)}));
    double worst_t = 0, worst_r = 0;
    for (int trial = 0; trial < 3; ++trial) {
      // 5 mm and 3 deg off, in random directions.
      Eigen::Vector3d dt(rng.normal(), rng.normal(), rng.normal()), ax(rng.normal(), rng.normal(), rng.normal());
      Pose init = truth;
      init.translation() += 5e-3 * dt.normalized();
      init.linear() = Eigen::AngleAxisd(3 * M_PI / 180, ax.normalized()).toRotationMatrix() * init.linear();
      pose::SceneOptions so;
      so.voxel_m = 2e-3;
      const std::vector<Eigen::Vector3d> scene_pts = pose::prepare_scene(pts, scores, model, init, so);
      const pose::IcpResult res = pose::refine_pose(index, scene_pts, init, pose::IcpOptions{});
      REQUIRE(res.converged);
      const Pose d = truth.inverse() * res.scene_from_model;
      worst_t = std::max(worst_t, d.translation().norm());
      worst_r = std::max(worst_r, Eigen::AngleAxisd(d.linear()).angle());
      INFO("z " << z << " m: " << scene_pts.size() << " scene points, " << res.inliers << " inliers, rmse "
                << res.rmse_m * 1e6 << " um, predicted sigma t " << std::sqrt(res.covariance(3, 3)) * 1e6 << " um");
      CHECK(res.weak_directions.empty());  // a cube from a corner constrains all six
    }
    INFO("z " << z << " m: worst error " << worst_t * 1e6 << " um, " << worst_r * 1e3 << " mrad");
    // Measured 14 / 20 / 42 um and 0.47 / 1.26 / 3.4 mrad at 0.5 / 0.9 / 1.3 m. Held at 0.1 % of
    // distance and 3 mrad per metre, so a regression shows; the paper's < 1 mrad holds at 0.5 m.
    CHECK(worst_t < 1e-3 * z);
    CHECK(worst_r < 3e-3 * z);
  }
}
