#include "sltwin/pose/pcl_icp.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>
#include <pcl/search/kdtree.h>

#include <cmath>

#include "sltwin/core/error.h"

namespace sltwin::pose {

namespace {
// Exposes PCL's iteration count, which it keeps protected.
struct Icp : pcl::IterativeClosestPointWithNormals<pcl::PointNormal, pcl::PointNormal> {
  int iterations() const { return nr_iterations_; }
};
}  // namespace

struct PclIcp::Impl {
  using Cloud = pcl::PointCloud<pcl::PointNormal>;
  Cloud::Ptr target{new Cloud};
  pcl::search::KdTree<pcl::PointNormal>::Ptr tree{new pcl::search::KdTree<pcl::PointNormal>};
};

PclIcp::PclIcp(const PointModel& model) : impl_(std::make_unique<Impl>()) {
  if (model.points.empty() || model.normals.size() != model.points.size())
    throw_input("<model>", "points", "expected a non-empty model with one normal per point");
  impl_->target->reserve(model.points.size());
  for (std::size_t i = 0; i < model.points.size(); ++i) {
    pcl::PointNormal p;
    p.x = float(model.points[i].x());
    p.y = float(model.points[i].y());
    p.z = float(model.points[i].z());
    p.normal_x = float(model.normals[i].x());
    p.normal_y = float(model.normals[i].y());
    p.normal_z = float(model.normals[i].z());
    p.curvature = 0;
    impl_->target->push_back(p);
  }
  impl_->tree->setInputCloud(impl_->target);
}
PclIcp::~PclIcp() = default;

PclIcpResult PclIcp::refine(std::span<const Eigen::Vector3d> scene, const Pose& scene_from_model_initial,
                            const PclIcpOptions& o) const {
  if (o.max_iterations < 1) throw_input("<options>", "max_iterations", "must be >= 1");
  if (!(o.max_correspondence_m > 0)) throw_input("<options>", "max_correspondence_m", "must be > 0");
  using Cloud = Impl::Cloud;
  Cloud::Ptr source(new Cloud);
  source->reserve(scene.size());
  for (const auto& q : scene) {
    pcl::PointNormal p;
    p.x = float(q.x());
    p.y = float(q.y());
    p.z = float(q.z());
    // Point-to-plane uses the target's normals only; the source's are unused.
    p.normal_x = p.normal_y = 0;
    p.normal_z = 1;
    p.curvature = 0;
    source->push_back(p);
  }
  Icp icp;
  icp.setInputSource(source);
  icp.setInputTarget(impl_->target);
  icp.setSearchMethodTarget(impl_->tree, true);  // the tree built once in the constructor
  icp.setMaximumIterations(o.max_iterations);
  icp.setMaxCorrespondenceDistance(o.max_correspondence_m);
  icp.setTransformationEpsilon(o.converge_translation_m * o.converge_translation_m);
  icp.setTransformationRotationEpsilon(std::cos(o.converge_rotation_rad));
  icp.setEuclideanFitnessEpsilon(0);            // relative MSE stop off
  icp.getConvergeCriteria()->setAbsoluteMSE(0);  // absolute MSE stop off
  Cloud aligned;
  const Eigen::Matrix4f guess = scene_from_model_initial.inverse().matrix().cast<float>();  // target_from_source
  icp.align(aligned, guess);
  PclIcpResult r;
  r.converged = icp.hasConverged();
  Pose model_from_scene;
  model_from_scene.matrix() = icp.getFinalTransformation().cast<double>();
  // Re-orthonormalise: PCL composes float increments.
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(model_from_scene.linear(), Eigen::ComputeFullU | Eigen::ComputeFullV);
  model_from_scene.linear() = svd.matrixU() * svd.matrixV().transpose();
  r.scene_from_model = model_from_scene.inverse();
  r.iterations = icp.iterations();
  r.fitness = icp.getFitnessScore(o.max_correspondence_m);
  return r;
}

}  // namespace sltwin::pose
