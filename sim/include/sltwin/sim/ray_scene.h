// The renderer's only view of geometry: intersect and occluded queries against a set of
// world-space triangle meshes. All Embree calls live in ray_scene.cpp (Mitsuba's pattern);
// a brute-force implementation sits beside it for tests on tiny scenes.
#pragma once
#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "sltwin/core/trajectory.h"
#include "sltwin/mesh/mesh.h"

namespace sltwin::sim {

struct Hit {
  bool valid = false;
  float t = 0;        // distance along the (unit) ray
  int mesh = -1;      // index into the mesh list
  int prim = -1;      // triangle index
  float u = 0, v = 0; // barycentrics of vertices 1 and 2
};

// An occlusion query: is anything on o + t d, t in (tnear, tfar)? d must be unit length.
struct ShadowRay {
  Eigen::Vector3f o, d;
  float tnear, tfar;
};

// The rays a RayScene traces, kept so that they can be traced again as bare 16-wide packets:
// the ray-only bound of a render (`sltwin bench render`). Each batch (a camera row's rays, a
// row's shadow rays toward one source, one chain ray) is kept with probability `fraction`, so
// that the log of a long render fits in memory; the bound is scaled back by 1 / fraction.
class RayLog {
 public:
  enum Kind { camera, shadow, single_intersect, single_occluded, kinds };
  static const char* kind_name(int k);
  struct Ray {
    Eigen::Vector3f o, d;
    float tnear, tfar, time;  // time: Embree's [0, 1] of the scene's window
  };
  explicit RayLog(double fraction = 1.0);
  ~RayLog();
  double fraction() const { return fraction_; }
  // Every ray kind k of the batches kept, counted as traced (all batches) and as kept.
  long traced(int k) const;
  long kept(int k) const;
  // Called by RayScene (thread-safe: one buffer per thread).
  bool keep_batch();
  void add(int k, const Ray& r);
  void count(int k, long n);
  // Every kept ray of kind k, in the order each thread traced them, thread after thread.
  std::vector<Ray> rays(int k) const;

 private:
  struct Impl;
  double fraction_;
  std::unique_ptr<Impl> impl_;
};

// A mesh in its object frame and where the object is over time.
struct MovingMesh {
  mesh::TriangleMesh object_mesh;
  Trajectory world_from_object;
};

class RayScene {
 public:
  explicit RayScene(std::vector<mesh::TriangleMesh> world_meshes);
  // Geometry over the capture window [t0_s, t1_s] (Embree motion blur). A static object is one
  // world-space mesh, exactly as in the static constructor; a moving one gets vertex time steps
  // about every `step_s` (at most 129), with linear interpolation between them and the shading
  // normal rotated by the trajectory at the ray's time.
  RayScene(const std::vector<MovingMesh>& meshes, double t0_s, double t1_s, double step_s = 1e-3);
  ~RayScene();
  RayScene(const RayScene&) = delete;
  RayScene& operator=(const RayScene&) = delete;

  // Closest hit along o + t d, t in (tnear, tfar); d must be unit length.
  // time_s is ignored by static geometry.
  Hit intersect(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float tnear = 0,
                float tfar = 1e30f, double time_s = 0) const;
  bool occluded(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float tnear, float tfar,
                double time_s = 0) const;
  // n rays from one origin at one time (a camera row), t in (0, inf): the closest hit of each,
  // traced in packets of 16. Same hits as intersect() up to the packet kernels' rounding.
  void intersect_many(const Eigen::Vector3f& o, const Eigen::Vector3f* d, int n, double time_s, Hit* out) const;
  // n closest-hit queries with their own origins and intervals at one time, traced in packets
  // of 16 (give neighbouring queries neighbouring rays: one row's chain rays at one depth).
  // Same hits as intersect() up to the packet kernels' rounding.
  void intersect_rays(const ShadowRay* rays, int n, double time_s, Hit* out) const;
  // n occlusion queries at one time, traced in packets of 16 (give neighbouring queries
  // neighbouring places: shadow rays of one row toward one source): out[i] = 1 where ray i is
  // blocked. Same answers as occluded() up to the packet kernels' rounding.
  void occluded_many(const ShadowRay* rays, int n, double time_s, std::uint8_t* out) const;

  // Record every query into `log` (nullptr: stop); the log must outlive the queries.
  void set_log(RayLog* log) { log_ = log; }
  // The bare-packet time of rays of one kind (closest hit for camera and single_intersect,
  // occlusion for the others), traced again in their recorded order as coherent 16-wide
  // packets over `threads` worker threads (0: all): the median of `repeats` runs, in ms.
  double retrace_ms(const std::vector<RayLog::Ray>& rays, bool occlusion, int threads, int repeats) const;

  int mesh_count() const { return int(meshes_.size()); }
  bool moving(int i) const { return moving_[i] != 0; }
  // Interpolated unit shading normal at a hit, in the world frame at time_s.
  Eigen::Vector3f shading_normal(const Hit& h, double time_s = 0) const;
  Eigen::Vector3f geometric_normal(const Hit& h, double time_s = 0) const;

 private:
  struct Impl;
  void add_geometry(std::size_t i, const std::vector<std::vector<Eigen::Vector3f>>& steps);
  float ray_time(double time_s) const;
  // World-space meshes for static objects, object-frame meshes for moving ones.
  std::vector<mesh::TriangleMesh> meshes_;
  std::vector<Trajectory> traj_;
  std::vector<char> moving_;
  double t0_ = 0, t1_ = 1;
  std::unique_ptr<Impl> impl_;
  RayLog* log_ = nullptr;
};

// Reference: loops over every triangle (Moeller-Trumbore). For tests only.
Hit brute_force_intersect(const std::vector<mesh::TriangleMesh>& meshes, const Eigen::Vector3f& o,
                          const Eigen::Vector3f& d, float tnear = 0, float tfar = 1e30f);

}  // namespace sltwin::sim
