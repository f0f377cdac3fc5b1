// The renderer's only view of geometry: intersect and occluded queries against a set of
// world-space triangle meshes. All Embree calls live in ray_scene.cpp (Mitsuba's pattern);
// a brute-force implementation sits beside it for tests on tiny scenes.
#pragma once
#include <Eigen/Core>
#include <memory>
#include <vector>

#include "sltwin/mesh/mesh.h"

namespace sltwin::sim {

struct Hit {
  bool valid = false;
  float t = 0;        // distance along the (unit) ray
  int mesh = -1;      // index into the mesh list
  int prim = -1;      // triangle index
  float u = 0, v = 0; // barycentrics of vertices 1 and 2
};

class RayScene {
 public:
  explicit RayScene(std::vector<mesh::TriangleMesh> world_meshes);
  ~RayScene();
  RayScene(const RayScene&) = delete;
  RayScene& operator=(const RayScene&) = delete;

  // Closest hit along o + t d, t in (tnear, tfar); d must be unit length.
  Hit intersect(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float tnear = 0,
                float tfar = 1e30f) const;
  bool occluded(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float tnear, float tfar) const;

  const mesh::TriangleMesh& mesh(int i) const { return meshes_[i]; }
  int mesh_count() const { return int(meshes_.size()); }
  // Interpolated unit shading normal at a hit.
  Eigen::Vector3f shading_normal(const Hit& h) const;
  Eigen::Vector3f geometric_normal(const Hit& h) const;

 private:
  struct Impl;
  std::vector<mesh::TriangleMesh> meshes_;
  std::unique_ptr<Impl> impl_;
};

// Reference: loops over every triangle (Moeller-Trumbore). For tests only.
Hit brute_force_intersect(const std::vector<mesh::TriangleMesh>& meshes, const Eigen::Vector3f& o,
                          const Eigen::Vector3f& d, float tnear = 0, float tfar = 1e30f);

}  // namespace sltwin::sim
