#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>

#include "sltwin/core/error.h"
#include "sltwin/core/rng.h"
#include "sltwin/pose/model.h"
#include "sltwin/pose/synthetic.h"

namespace sltwin::pose {

namespace {
void update_bounds(PointModel& m) {
  if (m.points.empty()) {
    m.center.setZero();
    m.radius = 0;
    return;
  }
  Eigen::Vector3d lo = m.points.front(), hi = lo;
  for (const auto& p : m.points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  m.center = 0.5 * (lo + hi);
  m.radius = 0;
  for (const auto& p : m.points) m.radius = std::max(m.radius, (p - m.center).norm());
}
}  // namespace

PointModel sample_mesh(const mesh::TriangleMesh& m, double spacing_m, std::uint64_t seed) {
  if (!(spacing_m > 0)) throw_input("<options>", "spacing_m", "must be > 0");
  const bool smooth = m.normals.size() == m.positions.size();
  const double per_area = 1.0 / (spacing_m * spacing_m);
  Rng rng(seed);
  PointModel out;
  for (const auto& t : m.triangles) {
    const Eigen::Vector3d a = m.positions[t[0]].cast<double>();
    const Eigen::Vector3d b = m.positions[t[1]].cast<double>();
    const Eigen::Vector3d c = m.positions[t[2]].cast<double>();
    const Eigen::Vector3d cr = (b - a).cross(c - a);
    const double area = 0.5 * cr.norm();
    if (!(area > 0)) continue;
    const Eigen::Vector3d face_n = cr.normalized();
    const int count = int(std::floor(area * per_area + rng.uniform()));
    for (int k = 0; k < count; ++k) {
      // Uniform on the triangle: barycentrics (1 - √u, √u(1 - v), √u·v).
      const double su = std::sqrt(rng.uniform()), v = rng.uniform();
      const double w0 = 1 - su, w1 = su * (1 - v), w2 = su * v;
      out.points.push_back(w0 * a + w1 * b + w2 * c);
      Eigen::Vector3d n = face_n;
      if (smooth) {
        const Eigen::Vector3d s = w0 * m.normals[t[0]].cast<double>() +
                                  w1 * m.normals[t[1]].cast<double>() +
                                  w2 * m.normals[t[2]].cast<double>();
        if (s.norm() > 1e-6) n = s.normalized();
      }
      out.normals.push_back(n);
    }
  }
  update_bounds(out);
  return out;
}

PointModel visible_from(const PointModel& model, const Eigen::Vector3d& viewpoint) {
  PointModel out;
  for (std::size_t i = 0; i < model.points.size(); ++i)
    if (model.normals[i].dot(viewpoint - model.points[i]) > 0) {
      out.points.push_back(model.points[i]);
      out.normals.push_back(model.normals[i]);
    }
  update_bounds(out);
  return out;
}

void SceneOptions::check() const {
  auto bad = [](const char* f, const char* m) { throw_input("<options>", f, m); };
  if (!(crop_margin_m >= 0)) bad("crop_margin_m", "must be >= 0");
  if (!(voxel_m >= 0)) bad("voxel_m", "must be >= 0");
}

std::vector<Eigen::Vector3d> prepare_scene(std::span<const Eigen::Vector3d> points,
                                           std::span<const float> scores, const PointModel& model,
                                           const Pose& scene_from_model,
                                           const SceneOptions& opt) {
  opt.check();
  if (!scores.empty() && scores.size() != points.size())
    throw_input("<options>", "scores", "expected one score per point, or none");
  const Eigen::Vector3d center = scene_from_model * model.center;
  const double r2 = std::pow(model.radius + opt.crop_margin_m, 2);
  std::vector<Eigen::Vector3d> kept;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d& p = points[i];
    if (!p.allFinite() || (p - center).squaredNorm() > r2) continue;
    if (!scores.empty() && !(scores[i] >= opt.min_score)) continue;
    kept.push_back(p);
  }
  if (opt.voxel_m == 0) return kept;

  using Key = std::array<std::int64_t, 3>;
  std::vector<std::pair<Key, std::size_t>> keyed(kept.size());
  for (std::size_t i = 0; i < kept.size(); ++i) {
    const Eigen::Vector3d v = (kept[i] / opt.voxel_m).array().floor();
    keyed[i] = {Key{std::int64_t(v.x()), std::int64_t(v.y()), std::int64_t(v.z())}, i};
  }
  // Ties in the key are ordered by input index, so each centroid sums in a fixed order.
  std::sort(keyed.begin(), keyed.end());
  std::vector<Eigen::Vector3d> out;
  for (std::size_t i = 0; i < keyed.size();) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    std::size_t j = i;
    for (; j < keyed.size() && keyed[j].first == keyed[i].first; ++j) sum += kept[keyed[j].second];
    out.push_back(sum / double(j - i));
    i = j;
  }
  return out;
}

}  // namespace sltwin::pose

namespace sltwin::pose {

std::vector<Eigen::Vector3d> synthetic_scan(const mesh::TriangleMesh& m, const Pose& scene_from_model,
                                            double spacing_m, double noise_m, std::uint64_t seed) {
  const PointModel surface =
      visible_from(sample_mesh(m, spacing_m, seed), scene_from_model.inverse() * Eigen::Vector3d::Zero());
  Rng rng(hash_coords({seed, 77}));
  std::vector<Eigen::Vector3d> out;
  out.reserve(surface.points.size());
  for (const auto& p : surface.points)
    out.push_back(scene_from_model * p + noise_m * rng.normal3());
  return out;
}

}  // namespace sltwin::pose
