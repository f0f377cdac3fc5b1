// Model and scene preparation for pose refinement against a known object.
#pragma once
#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "sltwin/core/transform.h"
#include "sltwin/mesh/mesh.h"

namespace sltwin::pose {

// Oriented points on an object's surface, in the object (model) frame.
struct PointModel {
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector3d> normals;  // unit, outward
  // Bounding sphere of the points (centre of the bounding box, largest distance from it).
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 0;
};

// Area-weighted sampling, about one point per spacing_m² of surface. Each triangle gets
// floor(area/spacing² + u) points (u uniform), uniformly placed, so the count follows the area
// without the clumping of a global draw. Normals interpolate the mesh's vertex normals (the face
// normal where the mesh has none). Deterministic for a given seed.
PointModel sample_mesh(const mesh::TriangleMesh& m, double spacing_m, std::uint64_t seed);

// The points whose normal faces `viewpoint_in_model` (back-face culling only: there is no
// occlusion test, so a concave object keeps points that another part of it hides).
PointModel visible_from(const PointModel& model, const Eigen::Vector3d& viewpoint_in_model);

struct SceneOptions {
  double crop_margin_m = 0.01;  // added to the model's bounding radius
  double voxel_m = 0.002;       // voxel edge for subsampling; 0 keeps every point
  float min_score = 0.f;        // points scoring below this are dropped (when scores are given)
  void check() const;           // throws InputError naming the bad field
};

// Scene points (any frame, here the camera's) ready for ICP: finite, scoring at least
// min_score (`scores` empty: no score test, else one per point), within the model's bounding
// sphere + margin placed at the predicted scene_from_model, then reduced to the centroid of
// each occupied voxel. Output order is the voxels' (x, y, z) index order, so it depends only
// on the input set.
std::vector<Eigen::Vector3d> prepare_scene(std::span<const Eigen::Vector3d> points,
                                           std::span<const float> scores, const PointModel& model,
                                           const Pose& scene_from_model_predicted,
                                           const SceneOptions& options);

}  // namespace sltwin::pose
