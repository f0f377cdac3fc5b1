// PCL 1.13's point-to-plane ICP as a peer for tests and benchmarks of sltwin::pose. The only
// translation unit of the project that includes PCL (its headers take ~20 s to compile and its
// flags must not leak), so this header speaks Eigen only.
#pragma once
#include <Eigen/Core>
#include <memory>
#include <span>

#include "sltwin/core/transform.h"
#include "sltwin/pose/model.h"

namespace sltwin::pose {

struct PclIcpOptions {
  int max_iterations = 60;
  double max_correspondence_m = 0.01;
  // The increment thresholds of pcl::registration::DefaultConvergenceCriteria: translation
  // (|t| of the last increment) and rotation (its angle). MSE-based stops are disabled.
  double converge_translation_m = 1e-6;
  double converge_rotation_rad = 1e-6;
};

struct PclIcpResult {
  Pose scene_from_model = Pose::Identity();
  bool converged = false;
  int iterations = 0;  // as far as PCL reports them: the last convergence-criteria count
  double fitness = 0;  // PCL's fitness score: mean squared point distance of the pairs, m²
};

// pcl::IterativeClosestPointWithNormals<PointNormal, PointNormal> (point-to-plane, linear
// least squares, no robust kernel) with the scene as source and the model as target. The
// target cloud and its k-d tree are built once here and reused by every refine() (PCL's
// setSearchMethodTarget with no recompute), as ModelIndex is for sltwin's ICP. Coordinates go
// to PCL in float: the target in the model's frame, the source in the scene's.
class PclIcp {
 public:
  explicit PclIcp(const PointModel& model);
  ~PclIcp();
  PclIcp(const PclIcp&) = delete;
  PclIcp& operator=(const PclIcp&) = delete;
  PclIcpResult refine(std::span<const Eigen::Vector3d> scene_points, const Pose& scene_from_model_initial,
                      const PclIcpOptions& options) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sltwin::pose
