#include "localize.h"

#include <tbb/global_control.h>

#include <cmath>
#include <filesystem>
#include <thread>

#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
#include "sltwin/core/transform.h"
#include "sltwin/mesh/mesh.h"
#include "sltwin/pose/icp.h"

namespace fs = std::filesystem;

namespace sltwin::app {

Pose read_initial_pose(const std::string& file) {
  if (!path_exists(file)) throw InputError(file, "init", "file does not exist");
  const nlohmann::json ij = read_json(file);
  const nlohmann::json& m = ij.is_object() ? ij.value("scene_from_model", nlohmann::json()) : ij;
  if (!m.is_array() || m.size() != 4) throw InputError(file, "scene_from_model", "expected a 4x4 matrix (rows)");
  try {
    return pose_from_json(m);
  } catch (const std::exception& e) {
    throw InputError(file, "scene_from_model", std::string("not a 4x4 matrix of numbers: ") + e.what());
  }
}

pose::RobustKernel parse_kernel(const std::string& k) {
  if (k == "tukey") return pose::RobustKernel::tukey;
  if (k == "huber") return pose::RobustKernel::huber;
  if (k == "none") return pose::RobustKernel::none;
  throw InputError("<options>", "kernel", "expected tukey, huber or none");
}

SceneCloud read_recon_cloud(const std::string& recon) {
  const fs::path cloud = fs::path(recon) / "cloud.ply";
  if (!path_exists(cloud)) throw InputError(recon, "RECON_DIR", "no cloud.ply in the reconstruction directory");
  SceneCloud c;
  for (const auto& p : read_ply_organized(cloud))
    if (p.valid && std::isfinite(p.z)) {
      c.points.emplace_back(p.x, p.y, p.z);
      c.scores.push_back(p.score);
    }
  return c;
}

SceneCloud cloud_of(const recon::ReconResult& rec) {
  SceneCloud c;
  recon::valid_points(rec, c.points, c.scores);
  return c;
}

ObjectFit fit_object(const SceneCloud& cloud, const pose::PointModel& full, const Pose& init, const LocalizeArgs& a) {
  pose::IcpOptions io;
  io.max_correspondence_m = a.max_distance_mm * 1e-3;
  io.kernel = parse_kernel(a.kernel);
  // The model seen from the predicted camera position: back faces never match.
  const pose::ModelIndex index(pose::visible_from(full, init.inverse().translation()));
  pose::SceneOptions so;
  so.voxel_m = a.voxel_mm * 1e-3;
  so.crop_margin_m = a.crop_margin_mm * 1e-3;
  so.min_score = a.min_score;
  const std::vector<Eigen::Vector3d> scene = pose::prepare_scene(cloud.points, cloud.scores, index.model(), init, so);
  return {pose::refine_pose(index, scene, init, io), scene.size()};
}

nlohmann::json covariance_json(const pose::IcpResult& r) {
  nlohmann::json cov = nlohmann::json::array(), weak = nlohmann::json::array();
  for (int i = 0; i < 6; ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (int j = 0; j < 6; ++j) row.push_back(r.covariance(i, j));
    cov.push_back(row);
  }
  for (const auto& w : r.weak_directions)
    weak.push_back({{"description", w.description}, {"relative_eigenvalue", w.relative_eigenvalue},
                    {"direction_scaled", {w.direction(0), w.direction(1), w.direction(2), w.direction(3), w.direction(4), w.direction(5)}}});
  return {{"covariance", cov},
          {"covariance_order", "rx ry rz (rad, about the object's axes) tx ty tz (m, along them); "
                               "true = estimate * exp(xi)"},
          {"correlation_inflation", r.correlation_inflation},
          {"correlation_radius_m", r.correlation_radius_m},
          {"sigma_rotation_mrad", {1e3 * std::sqrt(r.covariance(0, 0)), 1e3 * std::sqrt(r.covariance(1, 1)), 1e3 * std::sqrt(r.covariance(2, 2))}},
          {"sigma_translation_um", {1e6 * std::sqrt(r.covariance(3, 3)), 1e6 * std::sqrt(r.covariance(4, 4)), 1e6 * std::sqrt(r.covariance(5, 5))}},
          {"eigenvalues_scaled", {r.eigenvalues(0), r.eigenvalues(1), r.eigenvalues(2), r.eigenvalues(3), r.eigenvalues(4), r.eigenvalues(5)}},
          {"rotation_scale_m", r.rotation_scale_m},
          {"weak_directions", weak}};
}

nlohmann::json run_localize(const LocalizeArgs& a) {
  if (!(a.spacing_mm > 0 && a.voxel_mm >= 0 && a.crop_margin_mm >= 0 && a.max_distance_mm > 0))
    throw InputError("<options>", "spacing/voxel/margin/max-distance", "must be positive (voxel and margin may be 0)");
  if (!path_exists(fs::path(a.recon) / "cloud.ply")) throw InputError(a.recon, "RECON_DIR", "no cloud.ply in the reconstruction directory");
  if (!path_exists(a.model)) throw InputError(a.model, "model", "file does not exist");
  const Pose init = read_initial_pose(a.init);
  parse_kernel(a.kernel);  // a bad kernel name fails before any work
  std::unique_ptr<tbb::global_control> limit;
  if (a.threads > 0) limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, a.threads);
  const SceneCloud cloud = read_recon_cloud(a.recon);
  const pose::PointModel full = pose::sample_mesh(mesh::load_gltf(a.model), a.spacing_mm * 1e-3, 1);
  const ObjectFit of = fit_object(cloud, full, init, a);
  const pose::IcpResult& r = of.fit;
  nlohmann::json out = {
      {"scene_from_model", pose_to_json(r.scene_from_model)},
      {"frame", "left camera (the reconstruction's frame); scene_from_model is the object's pose"},
      {"converged", r.converged},
      {"iterations", r.iterations},
      {"scene_points", of.scene_points},
      {"correspondences", r.correspondences},
      {"inliers", r.inliers},
      {"rmse_m", r.rmse_m},
      {"sigma_m", r.sigma_m},
      {"inputs", {{"recon", fs::absolute(a.recon).string()}, {"model", fs::absolute(a.model).string()},
                  {"init", fs::absolute(a.init).string()}, {"spacing_mm", a.spacing_mm}, {"voxel_mm", a.voxel_mm},
                  {"crop_margin_mm", a.crop_margin_mm}, {"max_distance_mm", a.max_distance_mm},
                  {"min_score", a.min_score}, {"kernel", a.kernel}}}};
  out.update(covariance_json(r));
  write_json(a.out, out);
  return out;
}

}  // namespace sltwin::app
