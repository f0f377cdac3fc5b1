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
#include <cstddef>
#include <limits>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "sltwin/core/transform.h"
#include "sltwin/pose/model.h"

namespace sltwin::pose {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

// How ModelIndex finds the model point nearest to a query.
enum class NeighbourSearch {
  kdtree,  // exact: a nanoflann k-d tree
  // A uniform bucket grid precomputed once per model, with the model point nearest to each
  // cell's centre as a seed. A query takes the seed (or a given previous match, whichever is
  // nearer: ICP passes each scene point's match from the last iteration) as an upper bound of
  // the distance and scans the cells that this ball overlaps. Exact up to float rounding of
  // the distances (of exactly equal ones, the candidate wins); queries outside the grid use the
  // k-d tree.
  // The model is stored sorted by cell.
  grid,
};

struct IndexOptions {
  NeighbourSearch search = NeighbourSearch::grid;
  double grid_margin_m = 0.02;  // the grid covers the model's bounding box grown by this
  double cell_m = 0;            // grid cell edge; 0 = 1.5 x the mean point spacing
  std::size_t max_cells = std::size_t(1) << 23;  // cells grow until the grid fits (32 MiB)
  void check() const;           // throws InputError naming the bad field
};

// A model with its search structures, built once and reused for every scene and iteration.
class ModelIndex {
 public:
  explicit ModelIndex(PointModel model, const IndexOptions& options = {});
  ~ModelIndex();
  ModelIndex(ModelIndex&&) noexcept;
  ModelIndex& operator=(ModelIndex&&) noexcept;

  // The model as indexed (NeighbourSearch::grid sorts its points by cell); indices refer to it.
  const PointModel& model() const;
  // Index of the model point nearest to p (model frame) and its squared distance.
  std::pair<std::size_t, double> nearest(const Eigen::Vector3d& p) const;
  // The same, with model point `start` as the first candidate (NeighbourSearch::grid; an
  // out-of-range start means none). The result depends on the start only through exact ties.
  std::pair<std::size_t, double> nearest_from(const Eigen::Vector3d& p, std::size_t start) const;
  // The same by the k-d tree, whatever the search option.
  std::pair<std::size_t, double> nearest_exact(const Eigen::Vector3d& p) const;
  // nearest_from, plus a lower bound `others` on the distance (m, not squared) from p to every
  // other model point: the second-nearest point scanned, or the distance from p to the edge of
  // the scanned cells. A query that has moved by delta since keeps the same nearest point as
  // long as sqrt(d2) + 2 delta < others. With the k-d tree, others = 0 (no bound).
  struct Nearest {
    std::size_t index = 0;
    double d2 = 0;
    double others = 0;
  };
  Nearest nearest_bounded(const Eigen::Vector3d& p, std::size_t start) const;
  // Float copies (x, y, z, 0) of model().points and model().normals, for the ICP kernels.
  std::span<const Eigen::Vector4f> packed_points() const;
  std::span<const Eigen::Vector4f> packed_normals() const;
  double cell_m() const;  // the grid's cell edge (0 without a grid)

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
  // ... and the information matrix is singular along it when the eigenvalue is at most this
  // fraction: its variance is unbounded (the eigen-decomposition's rounding is ~1e-16 of the
  // largest, so smaller eigenvalues are noise, and their inverse would be too). In (0,
  // degenerate_ratio].
  double singular_ratio = 1e-10;
  int min_correspondences = 12;
  // Warm-up: until both the translation and the rotation (times the model radius) of an
  // increment fall below coarse_until_m, or for at most a third of max_iterations, iterate on
  // every coarse_stride-th scene point (1 = all; scenes with fewer than
  // 4·stride·min_correspondences points use all) and with Huber's kernel where Tukey's is
  // chosen; then on all points with the chosen kernel, where convergence is declared.
  // Residuals of neighbouring scene points are correlated (stereo matching windows, rectifying
  // interpolation, median filters, voxel averaging), which sigma²H⁻¹ ignores. With this on the
  // covariance is inflated by a spatial HAC factor measured on the residuals within
  // correlation_radius_m (<= 0: 1.5 x the median point spacing); see IcpResult.
  bool correlated_residuals = true;
  double correlation_radius_m = 0;
  int coarse_stride = 8;
  double coarse_until_m = 5e-6;
  void check() const;  // throws InputError naming the bad field
};

struct WeakDirection {
  std::string description;  // its dominant component: "rotation about object z", ...
  // Unit vector in the scaled coordinates [rx·L, ry·L, rz·L, tx, ty, tz], L = rotation_scale_m.
  Vector6d direction;
  double relative_eigenvalue;  // its curvature / the largest eigenvalue
  // It has a component along a direction where the information matrix is singular
  // (IcpOptions::singular_ratio): nothing in the data bounds it.
  bool unbounded = false;
};

// The covariance of a fit that bounds nothing: +inf variances, undefined (NaN) covariances.
inline Matrix6d unbounded_covariance() {
  Matrix6d c = Matrix6d::Constant(std::numeric_limits<double>::quiet_NaN());
  c.diagonal().setConstant(std::numeric_limits<double>::infinity());
  return c;
}

// After convergence the statistics below come from the last iteration's evaluation, one
// increment (below the convergence thresholds) away from scene_from_model.
struct IcpResult {
  Pose scene_from_model = Pose::Identity();
  bool converged = false;
  int iterations = 0;
  int correspondences = 0;  // pairs within max_correspondence_m at the final pose
  int inliers = 0;          // of those, |residual| <= 3 robust scales
  double rmse_m = 0;        // point-to-plane RMS over the inliers
  double sigma_m = 0;       // residual standard deviation used in the covariance
  Matrix6d information = Matrix6d::Zero();  // H = Σ w J Jᵀ in xi's units
  // sigma² H⁻¹ in xi's units, times correlation_inflation: the full inverse, so a weakly
  // constrained direction has the large variance it has (and is listed in weak_directions).
  // Where H is singular (a scaled eigenvalue at most singular_ratio of the largest) every axis
  // that a free direction moves is unbounded: +inf on the diagonal and NaN (undefined) in the
  // rest of its row and column; the other entries are those of the inverse over the bounded
  // subspace, which is exact for them. All of it is unbounded where the fit lost its pairs
  // (fewer than min_correspondences) or the residual scale has none to come from (at most 6).
  // It covers errors that vary from capture to capture; static errors (frozen speckle,
  // calibration) are not in it.
  Matrix6d covariance = unbounded_covariance();
  bool covariance_bounded = false;  // every entry of covariance is finite
  // kappa = 1 + sum psi_i psi_j / sum psi_i² over neighbour pairs within correlation_radius_m
  // (1 when off or uncorrelated; held >= 1).
  double correlation_inflation = 1;
  double correlation_radius_m = 0;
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
