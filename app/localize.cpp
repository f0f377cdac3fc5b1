#include "localize.h"

#include <tbb/global_control.h>

#include <cmath>
#include <cstdio>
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
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r) {
    if (!m[r].is_array() || m[r].size() != 4)
      throw InputError(file, "scene_from_model[" + std::to_string(r) + "]", "expected a row of 4 numbers");
    for (int c = 0; c < 4; ++c) {
      if (!m[r][c].is_number())
        throw InputError(file, "scene_from_model[" + std::to_string(r) + "][" + std::to_string(c) + "]", "is not a number");
      M(r, c) = m[r][c].get<double>();
      if (!std::isfinite(M(r, c)))
        throw InputError(file, "scene_from_model[" + std::to_string(r) + "][" + std::to_string(c) + "]", "must be finite");
    }
  }
  // A pose is a rigid transform: anything else (a scale, a shear, a mirror, a projective row)
  // would be taken as a pose by ICP and give a wrong fit without a word.
  constexpr double kTol = 1e-6;
  if ((M.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > kTol)
    throw InputError(file, "scene_from_model[3]", "the last row of a rigid transform is [0, 0, 0, 1] (to 1e-6)");
  const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
  const double ortho = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double det = R.determinant();
  if (ortho > kTol || std::abs(det - 1) > kTol) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "max |R^T R - I| = %.3g, det R = %.9g", ortho, det);
    throw InputError(file, "scene_from_model",
                     std::string("the upper-left 3x3 is not a rotation (R^T R = I and det R = +1, each to 1e-6; here ") +
                         buf + "): a pose is a rigid transform");
  }
  const double t = M.topRightCorner<3, 1>().norm();
  if (!(t <= kMaxInitDistanceM))
    throw InputError(file, "scene_from_model",
                     "the translation is " + std::to_string(t) + " m from the camera: at most " +
                         std::to_string(int(kMaxInitDistanceM)) + " m (docs/limits.md, \"Parameter ranges\")");
  Pose p = Pose::Identity();
  p.matrix() = M;
  return p;
}

void check_model_samples(const mesh::TriangleMesh& model, double spacing_mm, const std::string& model_file) {
  const double n = model.area() / (spacing_mm * 1e-3 * spacing_mm * 1e-3);
  if (!(n <= kMaxModelSamples)) {
    char b[200];
    std::snprintf(b, sizeof b, "the model's %.4g m^2 at %.4g mm spacing would be %.3g points, more than %.0e: use a coarser spacing",
                  model.area(), spacing_mm, n, kMaxModelSamples);
    throw InputError(model_file, "--spacing-mm", std::string(b) + " (docs/limits.md, \"Parameter ranges\")");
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

// JSON has no infinity: an unbounded entry is null, and covariance_bounded says whether any is.
nlohmann::json covariance_json(const pose::IcpResult& r) {
  const auto number = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
  const double f = r.sigma_m * r.sigma_m * r.correlation_inflation;
  nlohmann::json cov = nlohmann::json::array(), info = nlohmann::json::array(), weak = nlohmann::json::array();
  for (int i = 0; i < 6; ++i) {
    nlohmann::json row = nlohmann::json::array(), irow = nlohmann::json::array();
    for (int j = 0; j < 6; ++j) {
      row.push_back(number(r.covariance(i, j)));
      irow.push_back(number(f > 0 ? r.information(i, j) / f : NAN));
    }
    cov.push_back(row);
    info.push_back(irow);
  }
  for (const auto& w : r.weak_directions)
    weak.push_back({{"description", w.description}, {"relative_eigenvalue", w.relative_eigenvalue}, {"unbounded", w.unbounded},
                    {"direction_scaled", {w.direction(0), w.direction(1), w.direction(2), w.direction(3), w.direction(4), w.direction(5)}}});
  const auto sigma = [&](int i, double unit) { return number(unit * std::sqrt(r.covariance(i, i))); };
  return {{"covariance", cov},
          {"covariance_order", "rx ry rz (rad, about the object's axes) tx ty tz (m, along them); "
                               "true = estimate * exp(xi)"},
          {"covariance_bounded", r.covariance_bounded},
          {"covariance_note", "the full inverse sigma^2 kappa H^-1: large along weak directions; null in the rows and columns "
                              "of axes that a direction with a singular information matrix moves (unbounded), and then "
                              "covariance_bounded is false"},
          {"information", info},
          {"correlation_inflation", r.correlation_inflation},
          {"correlation_radius_m", r.correlation_radius_m},
          {"sigma_rotation_mrad", {sigma(0, 1e3), sigma(1, 1e3), sigma(2, 1e3)}},
          {"sigma_translation_um", {sigma(3, 1e6), sigma(4, 1e6), sigma(5, 1e6)}},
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
  check_output(a.out, output_kinds::pose(), {a.recon, a.model, a.init});
  std::unique_ptr<tbb::global_control> limit;
  if (a.threads > 0) limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, a.threads);
  const SceneCloud cloud = read_recon_cloud(a.recon);
  const mesh::TriangleMesh model = mesh::load_gltf(a.model);
  check_model_samples(model, a.spacing_mm, a.model);
  const pose::PointModel full = pose::sample_mesh(model, a.spacing_mm * 1e-3, 1);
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
  out["written_by"] = written_by("localize");
  const OutputKind kind = output_kinds::pose();
  write_text_atomic(a.out, out.dump(2) + "\n", &kind);
  return out;
}

}  // namespace sltwin::app
