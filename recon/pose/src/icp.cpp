#include "sltwin/pose/icp.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <nanoflann.hpp>

#include "sltwin/core/error.h"

namespace sltwin::pose {

namespace {
// nanoflann's dataset interface over the model points.
struct Cloud {
  const std::vector<Eigen::Vector3d>* points;
  std::size_t kdtree_get_point_count() const { return points->size(); }
  double kdtree_get_pt(std::size_t i, std::size_t d) const { return (*points)[i][int(d)]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const { return false; }
};
using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Cloud>,
                                                 Cloud, 3, std::uint32_t>;
}  // namespace

struct ModelIndex::Impl {
  PointModel model;
  Cloud cloud{&model.points};
  Tree tree{3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10)};
  explicit Impl(PointModel m) : model(std::move(m)) {}
};

ModelIndex::ModelIndex(PointModel model) {
  if (model.points.empty() || model.normals.size() != model.points.size())
    throw_input("<model>", "points", "expected a non-empty model with one normal per point");
  impl_ = std::make_unique<Impl>(std::move(model));
}
ModelIndex::~ModelIndex() = default;
ModelIndex::ModelIndex(ModelIndex&&) noexcept = default;
ModelIndex& ModelIndex::operator=(ModelIndex&&) noexcept = default;

const PointModel& ModelIndex::model() const { return impl_->model; }

std::pair<std::size_t, double> ModelIndex::nearest(const Eigen::Vector3d& p) const {
  std::uint32_t index = 0;
  double d2 = 0;
  impl_->tree.knnSearch(p.data(), 1, &index, &d2);
  return {index, d2};
}

void IcpOptions::check() const {
  auto bad = [](const char* f, const char* m) { throw_input("<options>", f, m); };
  if (max_iterations < 1) bad("max_iterations", "must be >= 1");
  if (!(max_correspondence_m > 0)) bad("max_correspondence_m", "must be > 0");
  if (!(huber_k > 0)) bad("huber_k", "must be > 0");
  if (!(tukey_c > 0)) bad("tukey_c", "must be > 0");
  if (!(min_scale_m > 0)) bad("min_scale_m", "must be > 0");
  if (!(converge_translation_m > 0)) bad("converge_translation_m", "must be > 0");
  if (!(converge_rotation_rad > 0)) bad("converge_rotation_rad", "must be > 0");
  if (!(degenerate_ratio > 0 && degenerate_ratio < 1)) bad("degenerate_ratio", "must be in (0, 1)");
  if (min_correspondences < 6) bad("min_correspondences", "must be >= 6");
}

namespace {
// Fixed work units: each chunk is reduced serially and chunks are summed in index order, so
// floating-point sums do not depend on how TBB schedules them.
constexpr std::size_t kChunk = 256;

struct Pair {
  Vector6d J;  // d residual / d delta, delta = [omega, t] left increment of model_from_scene
  double r = 0;
  bool valid = false;
};

struct Sums {
  Matrix6d H = Matrix6d::Zero();
  Vector6d g = Vector6d::Zero();
  double w = 0, psi2 = 0, dpsi = 0, inlier_r2 = 0;  // Σw, Σψ², Σψ' with ψ(r) = w(r)·r
  int pairs = 0, inliers = 0;
  void add(const Sums& o) {
    H += o.H;
    g += o.g;
    w += o.w;
    psi2 += o.psi2;
    dpsi += o.dpsi;
    inlier_r2 += o.inlier_r2;
    pairs += o.pairs;
    inliers += o.inliers;
  }
};

struct Evaluation {
  Sums sums;
  double scale = 0;  // robust residual scale 1.4826·MAD
};

class Solver {
 public:
  Solver(const ModelIndex& index, std::span<const Eigen::Vector3d> scene, const IcpOptions& o)
      : index_(index), scene_(scene), opt_(o), pairs_(scene.size()),
        chunks_((scene.size() + kChunk - 1) / kChunk), sums_(chunks_) {}

  Evaluation evaluate(const Pose& model_from_scene) {
    match(model_from_scene);
    Evaluation ev;
    ev.scale = robust_scale();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, chunks_), [&](const auto& range) {
      for (std::size_t c = range.begin(); c != range.end(); ++c) sums_[c] = reduce(c, ev.scale);
    });
    for (const Sums& s : sums_) ev.sums.add(s);
    return ev;
  }

 private:
  void match(const Pose& T) {
    const PointModel& m = index_.model();
    const double max_d2 = opt_.max_correspondence_m * opt_.max_correspondence_m;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, chunks_), [&](const auto& range) {
      for (std::size_t c = range.begin(); c != range.end(); ++c)
        for (std::size_t i = c * kChunk; i < std::min(scene_.size(), (c + 1) * kChunk); ++i) {
          const Eigen::Vector3d q = T * scene_[i];
          const auto [j, d2] = index_.nearest(q);
          Pair& p = pairs_[i];
          p.valid = d2 <= max_d2;
          if (!p.valid) continue;
          const Eigen::Vector3d& n = m.normals[j];
          // r = n·(q − m); under q → q + ω×q + t: dr = (q×n)·ω + n·t.
          p.r = n.dot(q - m.points[j]);
          p.J << q.cross(n), n;
        }
    });
  }

  double robust_scale() {
    abs_r_.clear();
    for (const Pair& p : pairs_)
      if (p.valid) abs_r_.push_back(std::abs(p.r));
    if (abs_r_.empty()) return opt_.min_scale_m;
    auto mid = abs_r_.begin() + std::ptrdiff_t(abs_r_.size() / 2);
    std::nth_element(abs_r_.begin(), mid, abs_r_.end());
    return std::max(1.4826 * *mid, opt_.min_scale_m);
  }

  // IRLS weight w = ψ(r)/r and the slope ψ'(r), which the covariance needs.
  std::pair<double, double> weight(double r, double scale) const {
    const double a = std::abs(r);
    switch (opt_.kernel) {
      case RobustKernel::none: return {1, 1};
      case RobustKernel::huber: {
        const double k = opt_.huber_k * scale;
        return a <= k ? std::pair{1.0, 1.0} : std::pair{k / a, 0.0};
      }
      case RobustKernel::tukey: {
        const double c = opt_.tukey_c * scale;
        if (a >= c) return {0, 0};
        const double u = (r / c) * (r / c);
        return {(1 - u) * (1 - u), (1 - u) * (1 - 5 * u)};
      }
    }
    return {1, 1};
  }

  Sums reduce(std::size_t c, double scale) const {
    Sums s;
    for (std::size_t i = c * kChunk; i < std::min(scene_.size(), (c + 1) * kChunk); ++i) {
      const Pair& p = pairs_[i];
      if (!p.valid) continue;
      const auto [w, dpsi] = weight(p.r, scale);
      ++s.pairs;
      if (std::abs(p.r) <= 3 * scale) {
        ++s.inliers;
        s.inlier_r2 += p.r * p.r;
      }
      s.dpsi += dpsi;
      if (w == 0) continue;
      s.H.selfadjointView<Eigen::Lower>().rankUpdate(p.J, w);
      s.g += (w * p.r) * p.J;
      s.w += w;
      s.psi2 += w * w * p.r * p.r;
    }
    s.H = s.H.selfadjointView<Eigen::Lower>();
    return s;
  }

  const ModelIndex& index_;
  std::span<const Eigen::Vector3d> scene_;
  const IcpOptions& opt_;
  std::vector<Pair> pairs_;
  std::size_t chunks_;
  std::vector<Sums> sums_;
  std::vector<double> abs_r_;
};

// Rotations are scaled by L so that the eigenvalues of all six directions share a unit
// (an angle ω moves the model's far points by about L·ω).
struct Scaled {
  Vector6d d;  // diag(1/L,1/L,1/L,1,1,1)
  Eigen::SelfAdjointEigenSolver<Matrix6d> eig;
  double lambda_max = 0;
  Scaled(const Matrix6d& H, double L) {
    d << Eigen::Vector3d::Constant(1 / L), Eigen::Vector3d::Ones();
    eig.compute(d.asDiagonal() * H * d.asDiagonal());
    lambda_max = std::max(eig.eigenvalues()[5], 0.0);
  }
  bool strong(int i, double ratio) const {
    return lambda_max > 0 && eig.eigenvalues()[i] > ratio * lambda_max;
  }
  // Σ over well-constrained directions of v vᵀ / λ, mapped back to xi's units.
  Matrix6d pseudo_inverse(double ratio) const {
    Matrix6d P = Matrix6d::Zero();
    for (int i = 0; i < 6; ++i)
      if (strong(i, ratio)) {
        const Vector6d v = eig.eigenvectors().col(i);
        P += v * v.transpose() / eig.eigenvalues()[i];
      }
    return d.asDiagonal() * P * d.asDiagonal();
  }
};

std::string describe(int axis) {
  static const char* names[6] = {"rotation about object x",    "rotation about object y",
                                 "rotation about object z",    "translation along object x",
                                 "translation along object y", "translation along object z"};
  return names[axis];
}

// The weak subspace is reported in a basis aligned with the object's axes where it can be:
// with several (near-)zero eigenvalues the eigenvectors are an arbitrary basis of it (a plane's
// x/y translations come out mixed), so repeatedly take the axis that lies most inside the
// subspace, project it in, and remove it. With one weak direction this is its eigenvector.
std::vector<WeakDirection> weak_directions(const Scaled& s, double ratio) {
  Matrix6d P = Matrix6d::Zero();
  int k = 0;
  for (int i = 0; i < 6; ++i)
    if (!s.strong(i, ratio)) {
      P += s.eig.eigenvectors().col(i) * s.eig.eigenvectors().col(i).transpose();
      ++k;
    }
  const Matrix6d Hs = s.eig.eigenvectors() * s.eig.eigenvalues().asDiagonal() *
                      s.eig.eigenvectors().transpose();
  std::vector<WeakDirection> out;
  for (; k > 0; --k) {
    int axis = 0;
    P.diagonal().maxCoeff(&axis);
    const Vector6d v = P.col(axis) / std::sqrt(P(axis, axis));
    P -= v * v.transpose();
    int dominant = 0;
    v.cwiseAbs().maxCoeff(&dominant);
    const double rel = s.lambda_max > 0 ? v.dot(Hs * v) / s.lambda_max : 0;
    out.push_back({describe(dominant), v, rel});
  }
  return out;
}
}  // namespace

IcpResult refine_pose(const ModelIndex& index, std::span<const Eigen::Vector3d> scene,
                      const Pose& scene_from_model_initial, const IcpOptions& opt) {
  opt.check();
  const double L = index.model().radius > 0 ? index.model().radius : 1.0;
  Solver solver(index, scene, opt);
  Pose model_from_scene = scene_from_model_initial.inverse();
  IcpResult res;
  for (int it = 0; it < opt.max_iterations; ++it) {
    const Evaluation ev = solver.evaluate(model_from_scene);
    if (ev.sums.pairs < opt.min_correspondences) {
      res.scene_from_model = model_from_scene.inverse();
      return res;
    }
    // Gauss-Newton: H δ = −g, solved only in the well-constrained subspace so that a
    // degenerate geometry leaves its free directions at the initial guess.
    const Scaled s(ev.sums.H, L);
    const Vector6d delta = -s.pseudo_inverse(opt.degenerate_ratio) * ev.sums.g;
    const Eigen::Vector3d w = delta.head<3>(), t = delta.tail<3>();
    Pose step = Pose::Identity();
    if (w.norm() > 0) step.linear() = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
    step.translation() = t;
    model_from_scene = step * model_from_scene;
    res.iterations = it + 1;
    if (t.norm() < opt.converge_translation_m && w.norm() < opt.converge_rotation_rad) {
      res.converged = true;
      break;
    }
  }
  res.scene_from_model = model_from_scene.inverse();

  // Statistics, covariance and degeneracy at the returned pose.
  const Evaluation ev = solver.evaluate(model_from_scene);
  res.correspondences = ev.sums.pairs;
  res.inliers = ev.sums.inliers;
  res.rmse_m = ev.sums.inliers > 0 ? std::sqrt(ev.sums.inlier_r2 / ev.sums.inliers) : 0;
  // M-estimator covariance (Huber 1981, §7.6): [Σψ²/(n−6)] / mean(ψ')² · (JᵀJ)⁻¹. With the
  // IRLS information H = Σ w J Jᵀ ≈ mean(w)·JᵀJ this is sigma²·H⁻¹ with the sigma below; for
  // least squares (w = ψ' = 1) it is the usual Σr²/(n−6).
  const double n = ev.sums.pairs;
  if (n > 6 && ev.sums.dpsi > 0)
    res.sigma_m = std::sqrt(ev.sums.psi2 / (n - 6) * (ev.sums.w / n) / std::pow(ev.sums.dpsi / n, 2));
  res.information = ev.sums.H;
  const Scaled s(ev.sums.H, L);
  res.rotation_scale_m = L;
  res.eigenvalues = s.eig.eigenvalues();
  res.covariance = res.sigma_m * res.sigma_m * s.pseudo_inverse(opt.degenerate_ratio);
  res.weak_directions = weak_directions(s, opt.degenerate_ratio);
  if (ev.sums.pairs < opt.min_correspondences) res.converged = false;
  return res;
}

}  // namespace sltwin::pose
