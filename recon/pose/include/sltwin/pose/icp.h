// Point-to-plane ICP of scene points against a known object model, with the pose covariance
// and a report of poorly constrained directions.
//
// Pose convention: the result is `scene_from_model`, the object's pose in the scene (camera)
// frame. The 6-vector convention for increments, covariance and directions is
//   xi = [rx, ry, rz, tx, ty, tz]  with  scene_from_model_true = scene_from_model_est * exp(xi),
// i.e. a small rotation about the OBJECT's axes through its origin, then a translation along the
// object's axes (a right perturbation of scene_from_model). Rotations in rad, translations in m.
#pragma once
#include <Eigen/Core>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "sltwin/core/transform.h"
#include "sltwin/pose/model.h"

namespace sltwin::pose {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

// A model with its k-d tree, built once and reused for every scene and iteration.
class ModelIndex {
 public:
  explicit ModelIndex(PointModel model);
  ~ModelIndex();
  ModelIndex(ModelIndex&&) noexcept;
  ModelIndex& operator=(ModelIndex&&) noexcept;

  const PointModel& model() const;
  // Index of the model point nearest to p (model frame) and its squared distance.
  std::pair<std::size_t, double> nearest(const Eigen::Vector3d& p) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

enum class RobustKernel { none, huber, tukey };

struct IcpOptions {
  int max_iterations = 60;
  double max_correspondence_m = 0.01;  // pairs farther apart are ignored
  RobustKernel kernel = RobustKernel::tukey;
  // Kernel constants in units of the robust scale 1.4826·MAD(residuals), the usual values
  // for 95 % efficiency under Gaussian noise.
  double huber_k = 1.345;
  double tukey_c = 4.685;
  double min_scale_m = 1e-7;  // floor of the robust scale, so noise-free data cannot collapse it
  // Converged when the last increment is below both thresholds.
  double converge_translation_m = 1e-8;
  double converge_rotation_rad = 1e-8;
  // A direction is poorly constrained when its eigenvalue of the scaled information matrix is
  // below this fraction of the largest.
  double degenerate_ratio = 1e-3;
  int min_correspondences = 12;
  void check() const;  // throws InputError naming the bad field
};

struct WeakDirection {
  std::string description;  // its dominant component: "rotation about object z", ...
  // Unit vector in the scaled coordinates [rx·L, ry·L, rz·L, tx, ty, tz], L = rotation_scale_m.
  Vector6d direction;
  double relative_eigenvalue;  // its curvature / the largest eigenvalue
};

struct IcpResult {
  Pose scene_from_model = Pose::Identity();
  bool converged = false;
  int iterations = 0;
  int correspondences = 0;  // pairs within max_correspondence_m at the final pose
  int inliers = 0;          // of those, |residual| <= 3 robust scales
  double rmse_m = 0;        // point-to-plane RMS over the inliers
  double sigma_m = 0;       // residual standard deviation used in the covariance
  Matrix6d information = Matrix6d::Zero();  // H = Σ w J Jᵀ in xi's units
  // sigma² H⁻¹ in xi's units. Weak directions are left out (pseudo-inverse over the
  // well-constrained subspace): their variance is unbounded and they are listed instead.
  Matrix6d covariance = Matrix6d::Zero();
  // Rotations are scaled by L (the model's bounding radius) so that all six eigenvalues are in
  // m⁻²·(weight) and comparable: eigenvalues of diag(1/L,1/L,1/L,1,1,1)·H·diag(...), ascending.
  double rotation_scale_m = 0;
  Vector6d eigenvalues = Vector6d::Zero();
  std::vector<WeakDirection> weak_directions;
};

// Refines scene_from_model from an initial guess. Gauss-Newton on the point-to-plane residual
// n·(T p − m) (Chen & Medioni 1991; small-angle linearisation as in Low 2004) with a
// left-multiplicative increment on model_from_scene, IRLS robust weights and nearest-neighbour
// correspondences. Parallel (TBB), and bit-identical for any thread count.
IcpResult refine_pose(const ModelIndex& model, std::span<const Eigen::Vector3d> scene_points,
                      const Pose& scene_from_model_initial, const IcpOptions& options);

}  // namespace sltwin::pose
