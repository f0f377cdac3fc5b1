#include "sltwin/pose/icp.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <tuple>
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
  // NeighbourSearch::grid: a uniform bucket grid over the model's bounding box plus a margin.
  // The model points are stored sorted by cell (compressed rows: cell c holds the points
  // [first[c], first[c + 1])), with float copies of their coordinates (model frame, so
  // |p| is at most the object's size) packed per point; each cell also keeps a seed, the
  // model point nearest to its centre.
  std::vector<Eigen::Vector4f> pf, nf;  // points and normals (x, y, z, 0) in float, model order
  std::vector<std::uint32_t> first, seed;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  double cell = 0, inv_cell = 0;
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();
  bool grid = false;
  // Declared after the grid: bucket() fills the grid while `model` is initialised.
  PointModel model;
  Cloud cloud{&model.points};
  Tree tree{3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10)};
  static constexpr std::uint32_t npos = std::numeric_limits<std::uint32_t>::max();

  Impl(PointModel m, const IndexOptions& o) : model(o.search == NeighbourSearch::grid ? bucket(std::move(m), o) : std::move(m)) {
    if (grid) build_seeds();
    pf.resize(model.points.size());
    nf.resize(model.points.size());
    for (std::size_t i = 0; i < model.points.size(); ++i) {
      pf[i] << model.points[i].cast<float>(), 0.f;
      nf[i] << model.normals[i].cast<float>(), 0.f;
    }
  }

  std::pair<std::size_t, double> exact(const Eigen::Vector3d& p) const {
    std::uint32_t index = 0;
    double d2 = 0;
    tree.knnSearch(p.data(), 1, &index, &d2);
    return {index, d2};
  }

  std::size_t cell_of(int x, int y, int z) const { return (std::size_t(z) * dims.y() + std::size_t(y)) * dims.x() + std::size_t(x); }

  // Sizes the grid and sorts the model by cell; runs before the k-d tree is built on the
  // sorted points, so both index the same order.
  PointModel bucket(PointModel m, const IndexOptions& o) {
    const std::size_t n = m.points.size();
    Eigen::Vector3d lo = m.points.front(), hi = lo;
    for (const auto& p : m.points) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    // Mean spacing of an area-sampled surface: sqrt(area / n), with the area taken from the
    // bounding box's faces as an upper bound (a box's exactly).
    const Eigen::Vector3d ext = (hi - lo).cwiseMax(1e-9);
    const double area = 2 * (ext.x() * ext.y() + ext.y() * ext.z() + ext.x() * ext.z());
    lo.array() -= o.grid_margin_m;
    hi.array() += o.grid_margin_m;
    cell = o.cell_m > 0 ? o.cell_m : 1.5 * std::sqrt(area / double(n));
    auto extent = [&](double h) -> Eigen::Vector3d { return ((hi - lo) / h).array().ceil().max(1.0); };
    while (extent(cell).prod() > double(o.max_cells)) cell *= 1.25;
    const Eigen::Vector3d e = extent(cell);
    dims = Eigen::Vector3i(int(e.x()), int(e.y()), int(e.z()));
    origin = lo;
    inv_cell = 1 / cell;
    std::vector<std::pair<std::size_t, std::uint32_t>> key(n);
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3i g = clamp_cell((m.points[i] - origin) * inv_cell);
      key[i] = {cell_of(g.x(), g.y(), g.z()), std::uint32_t(i)};
    }
    std::sort(key.begin(), key.end());  // ties by original index: deterministic
    PointModel out;
    out.center = m.center;
    out.radius = m.radius;
    out.points.reserve(n);
    out.normals.reserve(n);
    const std::size_t cells = std::size_t(dims.x()) * dims.y() * dims.z();
    first.assign(cells + 1, 0);
    for (const auto& [c, i] : key) {
      out.points.push_back(m.points[i]);
      out.normals.push_back(m.normals[i]);
      ++first[c + 1];
    }
    for (std::size_t c = 0; c < cells; ++c) first[c + 1] += first[c];
    grid = true;
    return out;
  }

  // Truncation equals floor for g >= 0, and anything below 0 clamps to cell 0 either way.
  Eigen::Vector3i clamp_cell(const Eigen::Vector3d& g) const {
    auto c = [](double v, int n) { return v <= 0 ? 0 : std::min(int(v), n - 1); };
    return Eigen::Vector3i(c(g.x(), dims.x()), c(g.y(), dims.y()), c(g.z(), dims.z()));
  }

  void build_seeds() {
    seed.assign(first.size() - 1, 0);
    tbb::parallel_for(tbb::blocked_range<int>(0, dims.z()), [&](const auto& r) {
      for (int z = r.begin(); z != r.end(); ++z)
        for (int y = 0; y < dims.y(); ++y)
          for (int x = 0; x < dims.x(); ++x) {
            const Eigen::Vector3d c = origin + cell * Eigen::Vector3d(x + 0.5, y + 0.5, z + 0.5);
            seed[cell_of(x, y, z)] = std::uint32_t(exact(c).first);
          }
    });
  }

  float d2f(std::uint32_t i, const Eigen::Vector4f& q) const { return (pf[i] - q).squaredNorm(); }

  // Exact nearest point (up to float rounding of the distances): a candidate (the cell's seed
  // or the given start, whichever is nearer) bounds the distance, and every cell that the
  // ball of that radius overlaps is scanned. Of exactly equal distances the candidate wins.
  // `others`, when given, receives a lower bound on the distance to every other model point:
  // the second-nearest scanned, or the distance from p to the scanned box's outside.
  std::pair<std::size_t, double> search(const Eigen::Vector3d& p, std::uint32_t start, double* others = nullptr) const {
    const Eigen::Vector3d g = (p - origin) * inv_cell;
    if (!(g.x() >= 0 && g.y() >= 0 && g.z() >= 0 && g.x() < dims.x() && g.y() < dims.y() && g.z() < dims.z())) {
      if (others) *others = 0;
      return exact(p);
    }
    const Eigen::Vector4f q(float(p.x()), float(p.y()), float(p.z()), 0.f);
    // Any candidate bounds the search; the result does not depend on which.
    const int cx = int(g.x()), cy = int(g.y()), cz = int(g.z());
    const std::size_t own = cell_of(cx, cy, cz);
    const std::uint32_t s = seed[own];
    float bd = d2f(s, q);
    std::uint32_t cand = s;
    if (start != npos && start != s) {
      const float ds = d2f(start, q);
      if (ds <= bd) {
        cand = start;
        bd = ds;
      }
    }
    std::uint32_t best = cand;
    float second = std::numeric_limits<float>::infinity();
    auto scan = [&](std::uint32_t b, std::uint32_t e) {
      for (std::uint32_t i = b; i < e; ++i) {
        if (i == cand) continue;
        const float d = d2f(i, q);
        second = std::min(second, std::max(d, bd));
        best = d < bd ? i : best;  // strict: of equal distances the candidate or the first scanned stays
        bd = std::min(d, bd);
      }
    };
    // The query's own cell first: its points often shrink the ball before the box is sized.
    scan(first[own], first[own + 1]);
    // The ball's radius, padded for float rounding.
    const double r = std::sqrt(double(bd)) * (1 + 1e-6) + 1e-9;
    const Eigen::Vector3i lo = clamp_cell(g.array() - r * inv_cell), hi = clamp_cell(g.array() + r * inv_cell);
    for (int z = lo.z(); z <= hi.z(); ++z)
      for (int y = lo.y(); y <= hi.y(); ++y) {
        const std::size_t row = cell_of(0, y, z);
        const std::uint32_t b = first[row + std::size_t(lo.x())], e = first[row + std::size_t(hi.x()) + 1];
        if (y == cy && z == cz) {
          scan(b, first[own]);
          scan(first[own + 1], e);
        } else {
          scan(b, e);
        }
      }
    if (others) {
      // Cells beyond the grid's edge hold nothing (clamping sends every point inside).
      double edge = std::numeric_limits<double>::infinity();
      for (int a = 0; a < 3; ++a) {
        if (lo[a] > 0) edge = std::min(edge, (g[a] - lo[a]) * cell);
        if (hi[a] < dims[a] - 1) edge = std::min(edge, (hi[a] + 1 - g[a]) * cell);
      }
      // Float distances: shrink the bound by a rounding margin.
      *others = std::max(0.0, std::min(std::sqrt(double(second)), edge) * (1 - 1e-5) - 1e-8);
    }
    return {best, double(bd)};
  }

};

void IndexOptions::check() const {
  auto bad = [](const char* f, const char* m) { throw_input("<options>", f, m); };
  if (!(grid_margin_m >= 0)) bad("grid_margin_m", "must be >= 0");
  if (!(cell_m >= 0)) bad("cell_m", "must be >= 0 (0 = automatic)");
  if (max_cells < 1) bad("max_cells", "must be >= 1");
}

ModelIndex::ModelIndex(PointModel model, const IndexOptions& options) {
  if (model.points.empty() || model.normals.size() != model.points.size())
    throw_input("<model>", "points", "expected a non-empty model with one normal per point");
  options.check();
  impl_ = std::make_unique<Impl>(std::move(model), options);
}
ModelIndex::~ModelIndex() = default;
ModelIndex::ModelIndex(ModelIndex&&) noexcept = default;
ModelIndex& ModelIndex::operator=(ModelIndex&&) noexcept = default;

const PointModel& ModelIndex::model() const { return impl_->model; }
std::span<const Eigen::Vector4f> ModelIndex::packed_points() const { return impl_->pf; }
std::span<const Eigen::Vector4f> ModelIndex::packed_normals() const { return impl_->nf; }
double ModelIndex::cell_m() const { return impl_->cell; }

std::pair<std::size_t, double> ModelIndex::nearest(const Eigen::Vector3d& p) const {
  return nearest_from(p, std::numeric_limits<std::size_t>::max());
}

std::pair<std::size_t, double> ModelIndex::nearest_from(const Eigen::Vector3d& p, std::size_t start) const {
  const Impl& m = *impl_;
  if (!m.grid) return m.exact(p);
  return m.search(p, start < m.model.points.size() ? std::uint32_t(start) : Impl::npos);
}

std::pair<std::size_t, double> ModelIndex::nearest_exact(const Eigen::Vector3d& p) const { return impl_->exact(p); }

ModelIndex::Nearest ModelIndex::nearest_bounded(const Eigen::Vector3d& p, std::size_t start) const {
  const Impl& m = *impl_;
  if (!m.grid) {
    const auto [i, d2] = m.exact(p);
    return {i, d2, 0.0};
  }
  Nearest n;
  std::tie(n.index, n.d2) = m.search(p, start < m.model.points.size() ? std::uint32_t(start) : Impl::npos, &n.others);
  return n;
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
  if (!(singular_ratio > 0 && singular_ratio <= degenerate_ratio)) bad("singular_ratio", "must be in (0, degenerate_ratio]");
  if (min_correspondences < 6) bad("min_correspondences", "must be >= 6");
  if (coarse_stride < 1) bad("coarse_stride", "must be >= 1 (1 = no coarse phase)");
  if (!(coarse_until_m > 0)) bad("coarse_until_m", "must be > 0");
}

namespace {
// Fixed work units: each chunk is reduced serially and chunks are summed in index order, so
// floating-point sums do not depend on how TBB schedules them.
constexpr std::size_t kChunk = 256;

// A spatial hash of points (cell edge h, buckets by a hash of the cell), rebuilt per query
// set in O(n) by a counting sort; within a bucket points keep their input order. Each point
// keeps its cell, so that a bucket shared by two scanned cells is not counted twice.
class PointHash {
 public:
  PointHash(std::span<const Eigen::Vector3d> pts, std::span<const std::uint32_t> ids, double h)
      : pts_(pts), inv_h_(1 / h) {
    std::size_t buckets = 1024;
    while (buckets < ids.size()) buckets *= 2;
    mask_ = buckets - 1;
    first_.assign(buckets + 1, 0);
    std::vector<Eigen::Vector3i> cell_of(ids.size());
    std::vector<std::uint32_t> bucket(ids.size());
    for (std::size_t k = 0; k < ids.size(); ++k) {
      cell_of[k] = cell(pts[ids[k]]);
      ++first_[(bucket[k] = hash(cell_of[k])) + 1];
    }
    for (std::size_t b = 0; b < buckets; ++b) first_[b + 1] += first_[b];
    std::vector<std::uint32_t> fill(first_.begin(), first_.end() - 1);
    order_.resize(ids.size());
    cells_.resize(ids.size());
    for (std::size_t k = 0; k < ids.size(); ++k) {
      const std::uint32_t at = fill[bucket[k]]++;
      order_[at] = ids[k];
      cells_[at] = cell_of[k];
    }
  }
  // f(id, squared distance) for every point within rho of x, bucket by bucket in a fixed order.
  template <class F>
  void near(const Eigen::Vector3d& x, double rho, F&& f) const {
    const Eigen::Vector3i lo = cell(x.array() - rho), hi = cell(x.array() + rho);
    for (int z = lo.z(); z <= hi.z(); ++z)
      for (int y = lo.y(); y <= hi.y(); ++y)
        for (int xx = lo.x(); xx <= hi.x(); ++xx) {
          const Eigen::Vector3i c(xx, y, z);
          const std::uint32_t b = hash(c);
          for (std::uint32_t k = first_[b]; k < first_[b + 1]; ++k) {
            if (cells_[k] != c) continue;
            const double d2 = (pts_[order_[k]] - x).squaredNorm();
            if (d2 <= rho * rho) f(order_[k], d2);
          }
        }
  }

 private:
  Eigen::Vector3i cell(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d g = (p * inv_h_).array().floor();
    return g.cast<int>();
  }
  std::uint32_t hash(const Eigen::Vector3i& c) const {
    return std::uint32_t((std::uint32_t(c.x()) * 73856093u) ^ (std::uint32_t(c.y()) * 19349663u) ^
                         (std::uint32_t(c.z()) * 83492791u)) & std::uint32_t(mask_);
  }
  std::span<const Eigen::Vector3d> pts_;
  double inv_h_;
  std::size_t mask_ = 0;
  std::vector<std::uint32_t> first_, order_;
  std::vector<Eigen::Vector3i> cells_;
};

struct Pair {
  static constexpr std::uint32_t none = std::numeric_limits<std::uint32_t>::max();
  double r = 0;                // point-to-plane residual n·(T p − m)
  std::uint32_t match = none;  // the last nearest model point
  // Where the last full search ran (model frame, float as the search computes), the distance
  // to the match there, and the bound on every other model point's distance there.
  Eigen::Vector3f anchor = Eigen::Vector3f::Zero();
  float anchor_dist = 0, anchor_others = 0;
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

  // scale_floor_m: the robust scale is held at least this large (see refine_pose).
  Evaluation evaluate(const Pose& model_from_scene, double scale_floor_m = 0) {
    match(model_from_scene);
    Evaluation ev;
    ev.scale = std::max(robust_scale(), scale_floor_m);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, chunks_), [&](const auto& range) {
      for (std::size_t c = range.begin(); c != range.end(); ++c) sums_[c] = reduce(c, ev.scale, model_from_scene);
    });
    for (const Sums& s : sums_) ev.sums.add(s);
    return ev;
  }

  // Variance inflation for residuals correlated between neighbouring scene points (a
  // spatial HAC estimate, truncated at radius R): kappa = 1 + sum_c sum_{j in N(c)} psi_c psi_j
  // / sum_c psi_c^2, psi = w r, over at most kMaxCentres centres (every k-th point with a
  // nonzero weight) and their neighbours among all weighted points. With the Jacobian nearly
  // constant over R (R is a few point spacings, the object much larger), Var(g) grows by kappa
  // and so does the covariance. R <= 0: auto, 1.5 x the centres' median nearest-neighbour
  // distance. Held at >= 1 (conservative); deterministic.
  std::pair<double, double> correlation_inflation(double R, double scale) const {
    constexpr std::size_t kMaxCentres = 1000;
    std::vector<std::uint32_t> weighted;
    std::vector<double> psi(scene_.size(), 0.0);
    for (std::size_t i = 0; i < scene_.size(); ++i) {
      const Pair& p = pairs_[i];
      if (!p.valid) continue;
      const double w = weight(p.r, scale).first;
      if (w == 0) continue;
      weighted.push_back(std::uint32_t(i));
      psi[i] = w * p.r;
    }
    if (weighted.size() < 16) return {1.0, 0.0};
    const std::size_t step = std::max<std::size_t>(1, weighted.size() / kMaxCentres);
    std::vector<std::uint32_t> centres;
    for (std::size_t i = 0; i < weighted.size(); i += step) centres.push_back(weighted[i]);
    // One pass over a hash of the weighted points collects each centre's neighbours within h,
    // about twice the mean point spacing (from the model's size); the hash's cells are 2h, so
    // the 8 cells around a centre hold that ball. R then picks among the neighbours. The pass
    // repeats with h doubled while h cannot resolve the median nearest-neighbour distance or
    // does not hold R. It runs serially: a few hundred microseconds of latency-bound lookups,
    // which threads only slow down here.
    const double L = index_.model().radius > 0 ? index_.model().radius : 1.0;
    struct Near {
      float d2;
      double psi;
    };
    // The centres' neighbours back to back, and where each centre's end.
    std::vector<Near> found;
    std::vector<std::uint32_t> ends(centres.size());
    std::vector<double> nn(centres.size());
    // A given R is used as it is (h = R); the automatic one is searched for up to 8 L.
    for (double h = R > 0 ? R : std::max(2 * L / std::sqrt(double(weighted.size())), 1e-9);; h *= 2) {
      if (!(R > 0) && h > 8 * L) return {1.0, 0.0};
      const PointHash hash(scene_, weighted, 2 * h);
      found.clear();
      for (std::size_t ci = 0; ci < centres.size(); ++ci) {
        const std::uint32_t c = centres[ci];
        double best = std::numeric_limits<double>::infinity();
        hash.near(scene_[c], h, [&](std::uint32_t j, double d2) {
          if (j == c) return;
          best = std::min(best, d2);
          found.push_back({float(d2), psi[j]});
        });
        nn[ci] = std::sqrt(best);
        ends[ci] = std::uint32_t(found.size());
      }
      if (R > 0) break;
      // The median nearest-neighbour distance (+inf beyond h): exact once more than half lie
      // within h.
      std::vector<double> sorted = nn;
      std::nth_element(sorted.begin(), sorted.begin() + std::ptrdiff_t(sorted.size() / 2), sorted.end());
      const double median = sorted[sorted.size() / 2];
      if (std::isfinite(median) && 1.5 * median <= h) {
        R = 1.5 * median;
        break;
      }
    }
    // Sums over centres in order, neighbours in the hash's fixed order: deterministic.
    const float R2 = float(R * R);
    double cross = 0, self = 0;
    for (std::size_t ci = 0; ci < centres.size(); ++ci) {
      const double pc = psi[centres[ci]];
      for (std::uint32_t e = ci ? ends[ci - 1] : 0; e < ends[ci]; ++e)
        if (found[e].d2 <= R2) cross += pc * found[e].psi;
      self += pc * pc;
    }
    return {self > 0 ? std::max(1.0, 1.0 + cross / self) : 1.0, R};
  }

  // Starts from the matches of a solver over every stride-th of these scene points: each
  // point takes its subset neighbour's match as the first candidate (scan-order neighbours lie
  // close), and the shared points keep their whole state. Search results do not depend on it.
  void inherit(const Solver& from, std::size_t stride) {
    for (std::size_t i = 0; i < pairs_.size(); ++i) {
      const Pair& p = from.pairs_[std::min(i / stride, from.pairs_.size() - 1)];
      if (i % stride == 0) pairs_[i] = p;
      else pairs_[i].match = p.match;
    }
  }

 private:
  void match(const Pose& T) {
    const std::span<const Eigen::Vector4f> mp = index_.packed_points(), mn = index_.packed_normals();
    const double max_d2 = opt_.max_correspondence_m * opt_.max_correspondence_m;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, chunks_), [&](const auto& range) {
      for (std::size_t c = range.begin(); c != range.end(); ++c)
        for (std::size_t i = c * kChunk; i < std::min(scene_.size(), (c + 1) * kChunk); ++i) {
          const Eigen::Vector3d q = T * scene_[i];
          Pair& p = pairs_[i];
          // The match found at the anchor stays the nearest while the point has moved by less
          // than half the gap to every other model point (ModelIndex::nearest_bounded).
          const Eigen::Vector3f qf = q.cast<float>();
          std::uint32_t j = p.match;
          double d2 = 0;
          const double moved = (qf - p.anchor).cast<double>().norm();
          if (j != Pair::none && double(p.anchor_dist) + 2 * moved < double(p.anchor_others)) {
            d2 = double((mp[j].head<3>() - qf).squaredNorm());
          } else {
            // A point without a match of its own here takes its scan-order predecessor's, if
            // nearer, as the first candidate (neighbours in a scan lie close).
            if (i > c * kChunk && p.anchor_others == 0) {
              const std::uint32_t prev = pairs_[i - 1].match;
              if (j == Pair::none || (mp[prev].head<3>() - qf).squaredNorm() < (mp[j].head<3>() - qf).squaredNorm()) j = prev;
            }
            const ModelIndex::Nearest n = index_.nearest_bounded(q, j);
            j = std::uint32_t(n.index);
            d2 = n.d2;
            p.anchor = qf;
            p.anchor_dist = float(std::sqrt(n.d2));
            p.anchor_others = float(n.others);
          }
          p.match = j;
          p.valid = d2 <= max_d2;
          if (!p.valid) continue;
          // The model in float (model frame: ~1e-8 m at 0.1 m), the arithmetic in double.
          p.r = mn[j].head<3>().cast<double>().dot(q - mp[j].head<3>().cast<double>());
        }
    });
  }

  double robust_scale() {
    // 1.4826 MAD over every k-th scene point, k chosen for about kScaleSamples of them: the
    // scale's relative standard error is then about 2 %, and it only sets the kernel's width.
    constexpr std::size_t kScaleSamples = 4096;
    const std::size_t k = std::max<std::size_t>(1, pairs_.size() / kScaleSamples);
    abs_r_.clear();
    for (std::size_t i = 0; i < pairs_.size(); i += k)
      if (pairs_[i].valid) abs_r_.push_back(float(std::abs(pairs_[i].r)));
    if (abs_r_.empty()) return opt_.min_scale_m;
    auto mid = abs_r_.begin() + std::ptrdiff_t(abs_r_.size() / 2);
    std::nth_element(abs_r_.begin(), mid, abs_r_.end());
    return std::max(1.4826 * double(*mid), opt_.min_scale_m);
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

  Sums reduce(std::size_t c, double scale, const Pose& T) const {
    const std::span<const Eigen::Vector4f> mn = index_.packed_normals();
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
      // r = n·(q − m); under q → q + ω×q + t: dr = (q×n)·ω + n·t.
      const Eigen::Vector3d q = T * scene_[i], n = mn[p.match].head<3>().cast<double>();
      Vector6d J;
      J << q.cross(n), n;
      // The lower triangle of w J Jᵀ, column by column (fixed order, unrolled by the compiler).
      for (int b = 0; b < 6; ++b) {
        const double wj = w * J[b];
        for (int a = b; a < 6; ++a) s.H(a, b) += wj * J[a];
      }
      s.g += (w * p.r) * J;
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
  std::vector<float> abs_r_;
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
  // The projector onto the directions where H is singular (scaled coordinates).
  Matrix6d singular_projector(double ratio) const {
    Matrix6d N = Matrix6d::Zero();
    for (int i = 0; i < 6; ++i)
      if (!strong(i, ratio)) N += eig.eigenvectors().col(i) * eig.eigenvectors().col(i).transpose();
    return N;
  }
  // H⁻¹ in xi's units: over the non-singular directions, with every axis that a singular one
  // moves unbounded (+inf variance, NaN covariances). An axis orthogonal to the singular
  // subspace is estimable, and its entries of the inverse over the rest are exact. A projector
  // diagonal of at most 1e-12 (a component of 1e-6) is rounding: the computed singular
  // subspace is off by about 1e-16 λmax / (the gap to the next eigenvalue).
  Matrix6d inverse(double singular_ratio, bool& bounded) const {
    Matrix6d C = pseudo_inverse(singular_ratio);
    const Matrix6d N = singular_projector(singular_ratio);
    bounded = true;
    for (int i = 0; i < 6; ++i) {
      if (!(N(i, i) > 1e-12)) continue;
      bounded = false;
      C.row(i).setConstant(std::numeric_limits<double>::quiet_NaN());
      C.col(i).setConstant(std::numeric_limits<double>::quiet_NaN());
    }
    for (int i = 0; i < 6; ++i)
      if (std::isnan(C(i, i))) C(i, i) = std::numeric_limits<double>::infinity();
    return C;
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
std::vector<WeakDirection> weak_directions(const Scaled& s, double ratio, double singular_ratio) {
  const Matrix6d N = s.singular_projector(singular_ratio);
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
    out.push_back({describe(dominant), v, rel, v.dot(N * v) > 1e-12});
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
  // Warm-up while the increments are large: on every coarse_stride-th point when the scene is
  // large enough, and with Huber's kernel in place of Tukey's. A redescending kernel started
  // millimetres off can drop a whole face whose residuals are still large and stall in a
  // sliding direction; Huber's keeps every point pulling. The fine phase uses the chosen
  // kernel on all points and alone declares convergence.
  IcpOptions warm_opt = opt;
  if (warm_opt.kernel == RobustKernel::tukey) warm_opt.kernel = RobustKernel::huber;
  std::vector<Eigen::Vector3d> coarse_points;
  if (opt.coarse_stride > 1 && scene.size() >= std::size_t(opt.coarse_stride) * std::size_t(opt.min_correspondences) * 4)
    for (std::size_t i = 0; i < scene.size(); i += std::size_t(opt.coarse_stride)) coarse_points.push_back(scene[i]);
  std::optional<Solver> warm;
  if (!coarse_points.empty()) warm.emplace(index, coarse_points, warm_opt);
  else if (warm_opt.kernel != opt.kernel) warm.emplace(index, scene, warm_opt);
  const std::size_t stride = coarse_points.empty() ? 1 : std::size_t(opt.coarse_stride);
  auto end_warm_up = [&] {
    solver.inherit(*warm, stride);
    warm.reset();
  };
  std::optional<Evaluation> last;  // the last fine-phase evaluation
  Vector6d last_step = Vector6d::Zero();  // the previous fine-phase step, rotations times L
  double trust = std::numeric_limits<double>::infinity();  // bound on the fine-phase steps (m)
  for (int it = 0; it < opt.max_iterations; ++it) {
    const Evaluation ev = (warm ? *warm : solver).evaluate(model_from_scene);
    if (!warm) last = ev;
    if (ev.sums.pairs < opt.min_correspondences) {
      if (warm) {  // too few pairs in the subset: go on with every point
        end_warm_up();
        --it;
        continue;
      }
      res.scene_from_model = model_from_scene.inverse();
      return res;
    }
    // Gauss-Newton: H δ = −g, solved only in the well-constrained subspace so that a
    // degenerate geometry leaves its free directions at the initial guess.
    const Scaled s(ev.sums.H, L);
    Vector6d delta = -s.pseudo_inverse(opt.degenerate_ratio) * ev.sums.g;
    if (!warm) {
      // A step that turns back on the previous one (cosine below -1/2, rotations weighted by
      // L) is an overshoot: where a few correspondences or weights flip, the gradient jumps
      // and the fine phase can oscillate about the optimum without decaying. Each reversal
      // halves a trust radius that bounds the steps from then on, so they close in on it.
      Vector6d scaled = delta;
      scaled.head<3>() *= L;
      // A bounded step that keeps its direction doubles the radius again, so a genuine slide
      // (a weakly constrained direction) is not held back and cannot pass for convergence.
      const bool reversed = scaled.dot(last_step) < -0.5 * scaled.norm() * last_step.norm();
      if (reversed) trust = 0.5 * std::min(trust, last_step.norm());
      if (scaled.norm() > trust) {
        delta *= trust / scaled.norm();
        scaled *= trust / scaled.norm();
        if (!reversed) trust *= 2;
      }
      last_step = scaled;
    }
    const Eigen::Vector3d w = delta.head<3>(), t = delta.tail<3>();
    Pose step = Pose::Identity();
    if (w.norm() > 0) step.linear() = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
    step.translation() = t;
    model_from_scene = step * model_from_scene;
    res.iterations = it + 1;
    if (warm) {
      if ((t.norm() < opt.coarse_until_m && w.norm() * L < opt.coarse_until_m) || 3 * (it + 1) >= opt.max_iterations)
        end_warm_up();
      continue;
    }
    if (t.norm() < opt.converge_translation_m && w.norm() < opt.converge_rotation_rad) {
      res.converged = true;
      break;
    }
  }
  res.scene_from_model = model_from_scene.inverse();

  // Statistics, covariance and degeneracy. After convergence, those of the last evaluation,
  // whose pose is one increment below the convergence thresholds from the returned one (the
  // difference is far below the pose's own sigma); otherwise evaluated at the returned pose.
  const Evaluation ev = res.converged && last ? *last : solver.evaluate(model_from_scene);
  res.correspondences = ev.sums.pairs;
  res.inliers = ev.sums.inliers;
  res.rmse_m = ev.sums.inliers > 0 ? std::sqrt(ev.sums.inlier_r2 / ev.sums.inliers) : 0;
  // M-estimator covariance (Huber 1981, §7.6): [Σψ²/(n−6)] / mean(ψ')² · (JᵀJ)⁻¹. With the
  // IRLS information H = Σ w J Jᵀ ≈ mean(w)·JᵀJ this is sigma²·H⁻¹ with the sigma below; for
  // least squares (w = ψ' = 1) it is the usual Σr²/(n−6).
  const double n = ev.sums.pairs;
  const bool have_sigma = n > 6 && ev.sums.dpsi > 0;
  if (have_sigma)
    res.sigma_m = std::sqrt(ev.sums.psi2 / (n - 6) * (ev.sums.w / n) / std::pow(ev.sums.dpsi / n, 2));
  res.information = ev.sums.H;
  const Scaled s(ev.sums.H, L);
  res.rotation_scale_m = L;
  res.eigenvalues = s.eig.eigenvalues();
  if (opt.correlated_residuals) {
    const auto [kappa, R] = solver.correlation_inflation(opt.correlation_radius_m, ev.scale);
    res.correlation_inflation = kappa;
    res.correlation_radius_m = R;
  }
  // The full inverse: a weak direction keeps its large variance (a truncated pseudo-inverse
  // would report zero there, certainty where the data say least); a singular one is unbounded.
  if (have_sigma) {
    const double f = res.sigma_m * res.sigma_m * res.correlation_inflation;
    // Unbounded entries stay +inf / NaN, also for a noise-free fit (sigma 0).
    res.covariance = s.inverse(opt.singular_ratio, res.covariance_bounded).unaryExpr([f](double v) {
      return std::isfinite(v) ? f * v : v;
    });
  }
  res.weak_directions = weak_directions(s, opt.degenerate_ratio, opt.singular_ratio);
  if (ev.sums.pairs < opt.min_correspondences) res.converged = false;
  return res;
}

}  // namespace sltwin::pose
