// Tracking a known object through a sequence of reconstructions, as the paper does along an
// approach: the first pose from the user, each next one predicted from the previous ones
// (constant velocity or hold), the scene cropped around the prediction, point-to-plane ICP,
// and gates on the fit that trigger re-initialization attempts. No dependency on the
// simulator: the same code runs on hardware clouds.
#pragma once
#include <Eigen/Core>
#include <optional>
#include <span>
#include <string>

#include "sltwin/core/transform.h"
#include "sltwin/pose/icp.h"
#include "sltwin/pose/model.h"

namespace sltwin::pose {

struct TrackOptions {
  bool constant_velocity = true;  // predict with the last velocity (else hold the last pose)
  // The model is culled to the faces seen from the predicted viewpoint; it is re-culled when
  // that viewpoint's direction in the object frame turns by more than this.
  double recull_angle_rad = 10 * M_PI / 180;
  // Gates of an accepted fit: converged, point-to-plane RMSE, inliers and the inlier fraction of
  // the cropped scene points.
  double max_rmse_m = 1e-3;
  int min_inliers = 100;
  double min_inlier_fraction = 0.5;
  // Re-initialization after a failed fit: from the last accepted pose held still, then from it
  // with the crop margin and correspondence distance widened by this factor. A lost frame
  // keeps the last accepted pose and velocity; the next fit measures the velocity across it.
  double reinit_distance_factor = 3;
  SceneOptions scene;
  IcpOptions icp;
  void check() const;  // throws InputError naming the bad field
};

enum class TrackStatus { tracked, reinitialized, lost };
std::string to_string(TrackStatus s);

struct TrackFrame {
  int index = 0;
  double time_s = 0;
  TrackStatus status = TrackStatus::lost;
  Pose predicted = Pose::Identity();
  Pose scene_from_model = Pose::Identity();  // the accepted fit; the prediction when lost
  int attempts = 0;                          // fits tried (1 = the prediction was accepted)
  std::size_t scene_points = 0;              // after crop and voxel grid (accepted or last try)
  IcpResult fit;                             // of the accepted (or the last) attempt
  std::string reason;                        // why the prediction (and the others) failed
};

class Tracker {
 public:
  // `model` is the whole object (sampled); the tracker culls it per viewpoint.
  Tracker(PointModel model, const Pose& scene_from_model_initial, const TrackOptions& options);

  // One frame: the reconstructed points (scene frame) with their ZNCC scores (or none) and the
  // frame's time (mid-exposure). Times must increase.
  TrackFrame update(std::span<const Eigen::Vector3d> points, std::span<const float> scores, double time_s);

 private:
  const ModelIndex& index_for(const Pose& predicted);
  std::optional<std::string> gate(const IcpResult& r, std::size_t scene_points) const;

  PointModel model_;
  TrackOptions opt_;
  std::optional<ModelIndex> index_;
  Eigen::Vector3d index_view_ = Eigen::Vector3d::Zero();  // unit viewing direction it was culled for
  Pose last_ = Pose::Identity();
  Pose previous_ = Pose::Identity();  // the accepted pose before last_ (once accepted_ >= 2)
  double last_time_ = 0, previous_time_ = 0;  // of last_ and previous_
  double latest_time_ = 0;                     // of the latest frame, accepted or not
  int frames_ = 0, accepted_ = 0;
};

}  // namespace sltwin::pose
