// `sltwin localize`: the pose of a known object in a reconstruction (point-to-plane ICP).
#pragma once
#include <string>

#include <nlohmann/json.hpp>
#include <vector>

#include "sltwin/core/transform.h"
#include "sltwin/mesh/mesh.h"
#include "sltwin/pose/icp.h"
#include "sltwin/pose/model.h"
#include "sltwin/recon/recon.h"

namespace sltwin::app {

// Shared by `localize` and `track`; each throws InputError naming the file or field.
// The initial pose must be rigid (orthonormal rotation, det +1, last row 0 0 0 1, each to 1e-6)
// and lie within kMaxInitDistanceM of the camera.
inline constexpr double kMaxInitDistanceM = 1000;
Pose read_initial_pose(const std::string& file);  // {"scene_from_model": 4x4} or a bare 4x4
// The model's sample count (area / spacing^2) before it is sampled: at most kMaxModelSamples.
inline constexpr double kMaxModelSamples = 1e7;
void check_model_samples(const mesh::TriangleMesh& model, double spacing_mm, const std::string& model_file);
pose::RobustKernel parse_kernel(const std::string& name);
struct SceneCloud {
  std::vector<Eigen::Vector3d> points;
  std::vector<float> scores;
};
SceneCloud read_recon_cloud(const std::string& recon_dir);  // RECON/cloud.ply, valid points
SceneCloud cloud_of(const recon::ReconResult& r);            // the valid points of a reconstruction
// The fit `localize` runs: model culled from init's viewpoint, scene cropped and voxelised
// around it, point-to-plane ICP. Options from `a` (spacing is the caller's: `full` is sampled).
struct ObjectFit {
  pose::IcpResult fit;
  std::size_t scene_points = 0;
};
ObjectFit fit_object(const SceneCloud& cloud, const pose::PointModel& full, const Pose& init, const struct LocalizeArgs& a);
nlohmann::json covariance_json(const pose::IcpResult& r);     // the pose.json fields of a fit

struct LocalizeArgs {
  std::string recon;  // reconstruction directory (cloud.ply)
  std::string model;  // glTF mesh of the object, metres
  std::string init;   // JSON: {"scene_from_model": 4x4} or a bare 4x4, left-camera frame
  std::string out;    // pose.json
  double spacing_mm = 1.0, voxel_mm = 2.0, crop_margin_mm = 10, max_distance_mm = 10;
  float min_score = 0.f;
  std::string kernel = "tukey";
  int threads = 0;
};

// Runs the command; throws InputError for bad input. Returns what it writes to `out`.
nlohmann::json run_localize(const LocalizeArgs& a);

}  // namespace sltwin::app
