#include "sltwin/sim/ray_scene.h"

#include <embree3/rtcore.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

namespace sltwin::sim {

struct RayScene::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

namespace {

RTCDevice new_device() {
  RTCDevice d = rtcNewDevice(nullptr);
  if (!d) throw std::runtime_error("Embree: cannot create device");
  return d;
}

}  // namespace

void RayScene::add_geometry(std::size_t i, const std::vector<std::vector<Eigen::Vector3f>>& steps) {
  const auto& m = meshes_[i];
  RTCGeometry g = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  if (steps.size() > 1) rtcSetGeometryTimeStepCount(g, unsigned(steps.size()));
  for (std::size_t s = 0; s < steps.size(); ++s) {
    auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, unsigned(s), RTC_FORMAT_FLOAT3,
                                                           3 * sizeof(float), steps[s].size()));
    for (std::size_t k = 0; k < steps[s].size(); ++k) std::memcpy(vb + 3 * k, steps[s][k].data(), 3 * sizeof(float));
  }
  auto* ib = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), m.triangles.size()));
  for (std::size_t k = 0; k < m.triangles.size(); ++k)
    for (int c = 0; c < 3; ++c) ib[3 * k + c] = unsigned(m.triangles[k][c]);
  rtcCommitGeometry(g);
  rtcAttachGeometryByID(impl_->scene, g, unsigned(i));
  rtcReleaseGeometry(g);
}

RayScene::RayScene(std::vector<mesh::TriangleMesh> world_meshes)
    : meshes_(std::move(world_meshes)), impl_(std::make_unique<Impl>()) {
  traj_.resize(meshes_.size());
  moving_.assign(meshes_.size(), 0);
  impl_->device = new_device();
  impl_->scene = rtcNewScene(impl_->device);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_HIGH);
  rtcSetSceneFlags(impl_->scene, RTC_SCENE_FLAG_ROBUST);
  for (std::size_t i = 0; i < meshes_.size(); ++i) add_geometry(i, {meshes_[i].positions});
  rtcCommitScene(impl_->scene);
  const RTCError err = rtcGetDeviceError(impl_->device);
  if (err != RTC_ERROR_NONE)
    throw std::runtime_error("Embree: scene build failed with error " + std::to_string(int(err)));
}

RayScene::RayScene(const std::vector<MovingMesh>& meshes, double t0_s, double t1_s, double step_s)
    : t0_(t0_s), t1_(t1_s > t0_s ? t1_s : t0_s + 1e-9), impl_(std::make_unique<Impl>()) {
  impl_->device = new_device();
  impl_->scene = rtcNewScene(impl_->device);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_HIGH);
  rtcSetSceneFlags(impl_->scene, RTC_SCENE_FLAG_ROBUST);
  const int steps = std::clamp(int(std::ceil((t1_ - t0_) / step_s)) + 1, 2, 129);
  for (std::size_t i = 0; i < meshes.size(); ++i) {
    const MovingMesh& mm = meshes[i];
    traj_.push_back(mm.world_from_object);
    moving_.push_back(mm.world_from_object.is_static() ? 0 : 1);
    mesh::TriangleMesh m = mm.object_mesh;
    if (!moving_[i]) {
      m.transform(mm.world_from_object.at(t0_));
      meshes_.push_back(std::move(m));
      add_geometry(i, {meshes_[i].positions});
      continue;
    }
    meshes_.push_back(std::move(m));
    std::vector<std::vector<Eigen::Vector3f>> v(steps);
    for (int s = 0; s < steps; ++s) {
      const Pose p = mm.world_from_object.at(t0_ + (t1_ - t0_) * s / (steps - 1));
      v[s].reserve(meshes_[i].positions.size());
      for (const auto& q : meshes_[i].positions) v[s].push_back((p * q.cast<double>()).cast<float>());
    }
    add_geometry(i, v);
  }
  rtcCommitScene(impl_->scene);
  const RTCError err = rtcGetDeviceError(impl_->device);
  if (err != RTC_ERROR_NONE)
    throw std::runtime_error("Embree: scene build failed with error " + std::to_string(int(err)));
}

float RayScene::ray_time(double time_s) const {
  return float(std::clamp((time_s - t0_) / (t1_ - t0_), 0.0, 1.0));
}

RayScene::~RayScene() = default;

// ------------------------------------------------------------------ the ray log

struct RayLog::Impl {
  struct Local {
    std::array<std::vector<Ray>, kinds> rays;
    std::array<long, kinds> traced{};
    std::uint64_t batches = 0, stream = 0;
  };
  std::atomic<std::uint64_t> streams{0};
  tbb::enumerable_thread_specific<Local> local;
  Local& mine() {
    bool fresh = false;
    Local& l = local.local(fresh);
    if (fresh) l.stream = streams++;
    return l;
  }
};

RayLog::RayLog(double fraction) : fraction_(std::clamp(fraction, 0.0, 1.0)), impl_(std::make_unique<Impl>()) {}
RayLog::~RayLog() = default;

const char* RayLog::kind_name(int k) {
  static const char* const names[kinds] = {"camera", "shadow", "single_intersect", "single_occluded"};
  return names[k];
}

bool RayLog::keep_batch() {
  if (fraction_ >= 1) return true;
  Impl::Local& l = impl_->mine();
  // A hashed draw per batch (splitmix64 of the thread's stream and batch number).
  std::uint64_t z = (l.stream << 40) + l.batches++ + 0x9e3779b97f4a7c15ull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  z ^= z >> 31;
  return double(z >> 11) * 0x1.0p-53 < fraction_;
}

void RayLog::add(int k, const Ray& r) { impl_->mine().rays[k].push_back(r); }
void RayLog::count(int k, long n) { impl_->mine().traced[k] += n; }

long RayLog::traced(int k) const {
  long n = 0;
  for (const auto& l : impl_->local) n += l.traced[k];
  return n;
}

long RayLog::kept(int k) const {
  long n = 0;
  for (const auto& l : impl_->local) n += long(l.rays[k].size());
  return n;
}

std::vector<RayLog::Ray> RayLog::rays(int k) const {
  std::vector<const Impl::Local*> ls;
  for (const auto& l : impl_->local) ls.push_back(&l);
  std::sort(ls.begin(), ls.end(), [](const Impl::Local* a, const Impl::Local* b) { return a->stream < b->stream; });
  std::vector<Ray> out;
  for (const Impl::Local* l : ls) out.insert(out.end(), l->rays[k].begin(), l->rays[k].end());
  return out;
}

Hit RayScene::intersect(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float tnear,
                        float tfar, double time_s) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh;
  rh.ray.org_x = o.x();
  rh.ray.org_y = o.y();
  rh.ray.org_z = o.z();
  rh.ray.dir_x = d.x();
  rh.ray.dir_y = d.y();
  rh.ray.dir_z = d.z();
  rh.ray.tnear = tnear;
  rh.ray.tfar = tfar;
  rh.ray.time = ray_time(time_s);
  rh.ray.mask = ~0u;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(impl_->scene, &ctx, &rh);
  if (log_) {
    log_->count(RayLog::single_intersect, 1);
    if (log_->keep_batch()) log_->add(RayLog::single_intersect, {o, d, tnear, tfar, rh.ray.time});
  }
  Hit h;
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return h;
  h.valid = true;
  h.t = rh.ray.tfar;
  h.mesh = int(rh.hit.geomID);
  h.prim = int(rh.hit.primID);
  h.u = rh.hit.u;
  h.v = rh.hit.v;
  return h;
}

namespace {

// Lane i of a 16-ray packet: a unit-direction ray at one time, with every mask bit set.
void set_lane(RTCRay16& r, int i, const Eigen::Vector3f& o, const Eigen::Vector3f& d, float tnear, float tfar,
              float time) {
  r.org_x[i] = o.x();
  r.org_y[i] = o.y();
  r.org_z[i] = o.z();
  r.dir_x[i] = d.x();
  r.dir_y[i] = d.y();
  r.dir_z[i] = d.z();
  r.tnear[i] = tnear;
  r.tfar[i] = tfar;
  r.time[i] = time;
  r.mask[i] = ~0u;
  r.id[i] = unsigned(i);
  r.flags[i] = 0;
}

// n closest-hit queries in 16-ray packets: lane(ray, i, k) sets lane i to query k.
template <class Lane>
void intersect_packets(RTCScene scene, int n, Hit* out, Lane&& lane) {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  alignas(64) RTCRayHit16 rh;
  alignas(64) int valid[16];
  for (int base = 0; base < n; base += 16) {
    const int m = std::min(16, n - base);
    for (int i = 0; i < 16; ++i) {
      valid[i] = i < m ? -1 : 0;
      lane(rh.ray, i, base + std::min(i, m - 1));
      rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
    }
    rtcIntersect16(valid, scene, &ctx, &rh);
    for (int i = 0; i < m; ++i) {
      Hit& h = out[base + i];
      h = Hit{};
      if (rh.hit.geomID[i] == RTC_INVALID_GEOMETRY_ID) continue;
      h.valid = true;
      h.t = rh.ray.tfar[i];
      h.mesh = int(rh.hit.geomID[i]);
      h.prim = int(rh.hit.primID[i]);
      h.u = rh.hit.u[i];
      h.v = rh.hit.v[i];
    }
  }
}

}  // namespace

void RayScene::intersect_many(const Eigen::Vector3f& o, const Eigen::Vector3f* d, int n, double time_s,
                              Hit* out) const {
  const float time = ray_time(time_s);
  if (log_) {
    log_->count(RayLog::camera, n);
    if (log_->keep_batch())
      for (int k = 0; k < n; ++k) log_->add(RayLog::camera, {o, d[k], 0.f, 1e30f, time});
  }
  intersect_packets(impl_->scene, n, out, [&](RTCRay16& r, int i, int k) { set_lane(r, i, o, d[k], 0.f, 1e30f, time); });
}

void RayScene::intersect_rays(const ShadowRay* rays, int n, double time_s, Hit* out) const {
  const float time = ray_time(time_s);
  if (log_) {
    log_->count(RayLog::single_intersect, n);
    if (log_->keep_batch())
      for (int k = 0; k < n; ++k)
        log_->add(RayLog::single_intersect, {rays[k].o, rays[k].d, rays[k].tnear, rays[k].tfar, time});
  }
  intersect_packets(impl_->scene, n, out, [&](RTCRay16& r, int i, int k) {
    set_lane(r, i, rays[k].o, rays[k].d, rays[k].tnear, rays[k].tfar, time);
  });
}

void RayScene::occluded_many(const ShadowRay* rays, int n, double time_s, std::uint8_t* out) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  const float time = ray_time(time_s);
  if (log_) {
    log_->count(RayLog::shadow, n);
    if (log_->keep_batch())
      for (int k = 0; k < n; ++k) log_->add(RayLog::shadow, {rays[k].o, rays[k].d, rays[k].tnear, rays[k].tfar, time});
  }
  alignas(64) RTCRay16 r;
  alignas(64) int valid[16];
  for (int base = 0; base < n; base += 16) {
    const int m = std::min(16, n - base);
    for (int i = 0; i < 16; ++i) {
      const ShadowRay& q = rays[base + std::min(i, m - 1)];
      valid[i] = i < m ? -1 : 0;
      set_lane(r, i, q.o, q.d, q.tnear, q.tfar, time);
    }
    rtcOccluded16(valid, impl_->scene, &ctx, &r);
    for (int i = 0; i < m; ++i) out[base + i] = r.tfar[i] < 0 ? 1 : 0;  // Embree sets tfar to -inf on a hit
  }
}

bool RayScene::occluded(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float tnear,
                        float tfar, double time_s) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRay r;
  r.org_x = o.x();
  r.org_y = o.y();
  r.org_z = o.z();
  r.dir_x = d.x();
  r.dir_y = d.y();
  r.dir_z = d.z();
  r.tnear = tnear;
  r.tfar = tfar;
  r.time = ray_time(time_s);
  r.mask = ~0u;
  r.id = 0;
  r.flags = 0;
  if (log_) {
    log_->count(RayLog::single_occluded, 1);
    if (log_->keep_batch()) log_->add(RayLog::single_occluded, {o, d, tnear, tfar, r.time});
  }
  rtcOccluded1(impl_->scene, &ctx, &r);
  return r.tfar < 0;  // Embree sets tfar to -inf on a hit
}

double RayScene::retrace_ms(const std::vector<RayLog::Ray>& rays, bool occlusion, int threads, int repeats) const {
  if (rays.empty()) return 0;
  constexpr std::size_t kChunk = 4096;  // rays per task, in recorded order
  const std::size_t chunks = (rays.size() + kChunk - 1) / kChunk;
  tbb::task_arena arena(threads > 0 ? threads : tbb::task_arena::automatic);
  std::vector<double> ms;
  std::atomic<long> hits{0};  // kept, so the traversal cannot be optimised away
  for (int rep = 0; rep < std::max(1, repeats); ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    arena.execute([&] {
      tbb::parallel_for(std::size_t(0), chunks, [&](std::size_t ci) {
        RTCIntersectContext ctx;
        rtcInitIntersectContext(&ctx);
        ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        alignas(64) RTCRayHit16 rh;
        alignas(64) int valid[16];
        long h = 0;
        const std::size_t end = std::min(rays.size(), (ci + 1) * kChunk);
        for (std::size_t base = ci * kChunk; base < end; base += 16) {
          const int m = int(std::min<std::size_t>(16, end - base));
          for (int i = 0; i < 16; ++i) {
            const RayLog::Ray& q = rays[base + std::size_t(std::min(i, m - 1))];
            valid[i] = i < m ? -1 : 0;
            set_lane(rh.ray, i, q.o, q.d, q.tnear, q.tfar, q.time);
            rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
            rh.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
          }
          if (occlusion) {
            rtcOccluded16(valid, impl_->scene, &ctx, &rh.ray);
            for (int i = 0; i < m; ++i) h += rh.ray.tfar[i] < 0;
          } else {
            rtcIntersect16(valid, impl_->scene, &ctx, &rh);
            for (int i = 0; i < m; ++i) h += rh.hit.geomID[i] != RTC_INVALID_GEOMETRY_ID;
          }
        }
        hits += h;
      });
    });
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::nth_element(ms.begin(), ms.begin() + std::ptrdiff_t(ms.size() / 2), ms.end());
  return ms[ms.size() / 2];
}

Eigen::Vector3f RayScene::shading_normal(const Hit& h, double time_s) const {
  const auto& m = meshes_[h.mesh];
  const auto& t = m.triangles[h.prim];
  const Eigen::Vector3f n =
      ((1 - h.u - h.v) * m.normals[t[0]] + h.u * m.normals[t[1]] + h.v * m.normals[t[2]]).normalized();
  if (!moving_[h.mesh]) return n;
  return (traj_[h.mesh].at(time_s).linear() * n.cast<double>()).cast<float>();
}

Eigen::Vector3f RayScene::geometric_normal(const Hit& h, double time_s) const {
  const auto& m = meshes_[h.mesh];
  const auto& t = m.triangles[h.prim];
  const Eigen::Vector3f n = (m.positions[t[1]] - m.positions[t[0]]).cross(m.positions[t[2]] - m.positions[t[0]]).normalized();
  if (!moving_[h.mesh]) return n;
  return (traj_[h.mesh].at(time_s).linear() * n.cast<double>()).cast<float>();
}

Hit brute_force_intersect(const std::vector<mesh::TriangleMesh>& meshes, const Eigen::Vector3f& o,
                          const Eigen::Vector3f& d, float tnear, float tfar) {
  Hit best;
  double best_t = tfar;
  const Eigen::Vector3d od = o.cast<double>(), dd = d.cast<double>();
  for (std::size_t mi = 0; mi < meshes.size(); ++mi) {
    const auto& m = meshes[mi];
    for (std::size_t ti = 0; ti < m.triangles.size(); ++ti) {
      const auto& tr = m.triangles[ti];
      const Eigen::Vector3d p0 = m.positions[tr[0]].cast<double>();
      const Eigen::Vector3d e1 = m.positions[tr[1]].cast<double>() - p0;
      const Eigen::Vector3d e2 = m.positions[tr[2]].cast<double>() - p0;
      const Eigen::Vector3d pv = dd.cross(e2);
      const double det = e1.dot(pv);
      if (std::abs(det) < 1e-18) continue;
      const Eigen::Vector3d tv = od - p0;
      const double u = tv.dot(pv) / det;
      if (u < 0 || u > 1) continue;
      const Eigen::Vector3d qv = tv.cross(e1);
      const double v = dd.dot(qv) / det;
      if (v < 0 || u + v > 1) continue;
      const double t = e2.dot(qv) / det;
      if (t > tnear && t < best_t) {
        best_t = t;
        best.valid = true;
        best.t = float(t);
        best.mesh = int(mi);
        best.prim = int(ti);
        best.u = float(u);
        best.v = float(v);
      }
    }
  }
  return best;
}

}  // namespace sltwin::sim
