#include <catch2/catch.hpp>
#include <tbb/global_control.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <cstdio>
#include <set>
#include <vector>

#include "sltwin/core/rng.h"
#include "sltwin/mesh/mesh.h"
#include "sltwin/pose/icp.h"
#include "sltwin/pose/model.h"
#include "sltwin/pose/synthetic.h"
#include "sltwin/pose/track.h"
#include "sltwin/core/error.h"

using namespace sltwin;
using namespace sltwin::pose;

namespace {
constexpr double kNoise = 50e-6;  // 3D Gaussian point noise, m

Eigen::Vector3d random_unit(Rng& rng) {
  return rng.normal3().normalized();
}

// A random pose of an object at `distance` in front of the camera (scene origin, looking
// along +z) such that the camera sees it from the model-frame direction `view_dir`.
Pose pose_seen_from(const Eigen::Vector3d& view_dir, double distance, Rng& rng) {
  const Eigen::Vector2d u = rng.uniform2();
  const Eigen::Vector3d t(0.05 * (u.x() - 0.5), 0.05 * (u.y() - 0.5), distance);
  const Eigen::Vector3d to_cam = -t.normalized();
  Pose p = Pose::Identity();
  p.linear() = (Eigen::AngleAxisd(2 * M_PI * rng.uniform(), to_cam) *
                Eigen::Quaterniond::FromTwoVectors(view_dir.normalized(), to_cam))
                   .toRotationMatrix();
  p.translation() = t;
  return p;
}

// Scene points as a camera at the scene origin sees them: the visible surface, sampled
// independently of the model, with a density falling with distance (2 mrad between points),
// Gaussian noise, in the scene frame.
std::vector<Eigen::Vector3d> observe(const mesh::TriangleMesh& m, const Pose& scene_from_model,
                                     std::uint64_t seed) {
  return synthetic_scan(m, scene_from_model, 2e-3 * scene_from_model.translation().norm(), kNoise, seed);
}

// scene_from_model moved by exactly `t_m` and `r_rad` in random directions.
Pose perturbed(const Pose& p, double t_m, double r_rad, Rng& rng) {
  Pose d = Pose::Identity();
  d.linear() = Eigen::AngleAxisd(r_rad, random_unit(rng)).toRotationMatrix();
  d.translation() = t_m * random_unit(rng);
  return p * d;
}

// xi with truth = estimate * exp(xi), in the object's axes (icp.h).
Vector6d error_xi(const Pose& estimate, const Pose& truth) {
  const Pose e = estimate.inverse() * truth;
  const Eigen::AngleAxisd aa(e.linear());
  Vector6d xi;
  xi << aa.angle() * aa.axis(), e.translation();
  return xi;
}

const mesh::TriangleMesh& cube() {
  static const mesh::TriangleMesh m = mesh::make_box(Eigen::Vector3d::Constant(0.1));
  return m;
}
const ModelIndex& cube_index() {
  static const ModelIndex index(sample_mesh(cube(), 1.5e-3, 1));
  return index;
}
const Eigen::Vector3d kCorner = Eigen::Vector3d::Ones();

SceneOptions scene_options() {
  SceneOptions o;
  o.crop_margin_m = 0.01;
  o.voxel_m = 2.5e-3;
  return o;
}

IcpResult localize(const ModelIndex& index, const std::vector<Eigen::Vector3d>& raw,
                   const Pose& start, const IcpOptions& opt = {}) {
  const auto scene = prepare_scene(raw, {}, index.model(), start, scene_options());
  return refine_pose(index, scene, start, opt);
}
}  // namespace

TEST_CASE("sample_mesh is area weighted, deterministic, with outward normals") {
  const PointModel a = sample_mesh(cube(), 2e-3, 5), b = sample_mesh(cube(), 2e-3, 5);
  REQUIRE(a.points == b.points);
  CHECK(std::abs(double(a.points.size()) - cube().area() / 4e-6) < 0.02 * cube().area() / 4e-6);
  for (std::size_t i = 0; i < a.points.size(); ++i) {
    CHECK(a.points[i].cwiseAbs().maxCoeff() == Approx(0.05).margin(1e-6));  // on the surface
    CHECK(a.normals[i].dot(a.points[i]) > 0);                               // outward
  }
  CHECK(a.radius == Approx(0.05 * std::sqrt(3.0)).epsilon(0.02));
  // Three faces of six face a corner viewpoint.
  const PointModel v = visible_from(a, Eigen::Vector3d::Constant(1.0));
  CHECK(double(v.points.size()) / double(a.points.size()) == Approx(0.5).margin(0.02));
}

TEST_CASE("prepare_scene crops, rejects low scores and voxel-subsamples in a fixed order") {
  Rng rng(3);
  const Pose truth = pose_seen_from(kCorner, 0.9, rng);
  std::vector<Eigen::Vector3d> pts = observe(cube(), truth, 11);
  const std::size_t n_object = pts.size();
  for (int i = 0; i < 500; ++i) {  // a wall 0.3 m behind the object: outside the crop sphere
    const Eigen::Vector2d u = rng.uniform2();
    pts.push_back(Eigen::Vector3d(u.x() - 0.5, u.y() - 0.5, 1.2));
  }
  std::vector<float> scores(pts.size(), 0.9f);
  for (std::size_t i = 0; i < n_object; i += 2) scores[i] = 0.1f;

  SceneOptions o = scene_options();
  o.voxel_m = 0;
  o.min_score = 0.5f;
  const auto kept = prepare_scene(pts, scores, cube_index().model(), truth, o);
  CHECK(kept.size() == n_object / 2);

  o.voxel_m = 5e-3;
  o.min_score = 0;
  const auto voxels = prepare_scene(pts, {}, cube_index().model(), truth, o);
  std::vector<Eigen::Vector3d> reversed(pts.rbegin(), pts.rend());
  const auto voxels_rev = prepare_scene(reversed, {}, cube_index().model(), truth, o);
  CHECK(voxels.size() < n_object / 4);
  CHECK(voxels.size() == voxels_rev.size());
  double worst = 0;
  for (std::size_t i = 0; i < std::min(voxels.size(), voxels_rev.size()); ++i)
    worst = std::max(worst, (voxels[i] - voxels_rev[i]).norm());
  CHECK(worst < 1e-12);  // same voxels in the same order; centroids equal up to summation order
}

TEST_CASE("ICP recovers a random pose of a cube seen from a corner") {
  Rng rng(42);
  double worst_t = 0, worst_r = 0;
  for (double distance : {0.5, 0.9, 1.3})
    for (int trial = 0; trial < 3; ++trial) {
      const Pose truth = pose_seen_from(kCorner, distance, rng);
      const auto raw = observe(cube(), truth, hash_coords({std::uint64_t(distance * 10), std::uint64_t(trial)}));
      const Pose start = perturbed(truth, 5e-3, 3 * M_PI / 180, rng);
      const IcpResult r = localize(cube_index(), raw, start);
      INFO("distance " << distance << " trial " << trial << " iterations " << r.iterations);
      CHECK(r.converged);
      const Vector6d xi = error_xi(r.scene_from_model, truth);
      CHECK(xi.tail<3>().norm() < 1e-4);
      CHECK(xi.head<3>().norm() < 5e-4);
      CHECK(r.rmse_m == Approx(kNoise).epsilon(0.5));  // voxel centroids average a few points
      CHECK(r.weak_directions.empty());
      worst_t = std::max(worst_t, xi.tail<3>().norm());
      worst_r = std::max(worst_r, xi.head<3>().norm());
    }
  std::printf("[pose] cube recovery: worst translation %.2f um, rotation %.3f mrad\n",
              worst_t * 1e6, worst_r * 1e3);
}

TEST_CASE("the predicted covariance matches the spread over independent noise") {
  constexpr int kRepeats = 30;
  Rng rng(7);
  const Pose truth = pose_seen_from(kCorner, 0.9, rng);
  std::vector<Vector6d> errors;
  Vector6d predicted_var = Vector6d::Zero();
  for (int k = 0; k < kRepeats; ++k) {
    const auto raw = observe(cube(), truth, hash_coords({1000, std::uint64_t(k)}));
    const IcpResult r = localize(cube_index(), raw, perturbed(truth, 5e-3, 3 * M_PI / 180, rng));
    REQUIRE(r.converged);
    errors.push_back(error_xi(r.scene_from_model, truth));
    predicted_var += r.covariance.diagonal() / kRepeats;
  }
  Vector6d mean = Vector6d::Zero();
  for (const auto& e : errors) mean += e / kRepeats;
  Vector6d var = Vector6d::Zero();
  for (const auto& e : errors) var += (e - mean).cwiseAbs2() / (kRepeats - 1);
  // 99 % two-sided bounds of (n−1)s²/σ² ~ χ²(n−1), by the Wilson–Hilferty approximation.
  const double k = kRepeats - 1, z = 2.5758, h = std::sqrt(2 / (9 * k));
  const double lo = std::pow(1 - 2 / (9 * k) - z * h, 3), hi = std::pow(1 - 2 / (9 * k) + z * h, 3);
  std::printf("[pose] covariance: empirical/predicted std per DOF (99%% bounds %.3f..%.3f):",
              std::sqrt(lo), std::sqrt(hi));
  for (int i = 0; i < 6; ++i) {
    const double ratio = std::sqrt(var[i] / predicted_var[i]);
    std::printf(" %.3f", ratio);
    INFO("dof " << i << " predicted std " << std::sqrt(predicted_var[i]) << " empirical "
                << std::sqrt(var[i]));
    CHECK(ratio > std::sqrt(lo));
    CHECK(ratio < std::sqrt(hi));
  }
  std::printf("\n");
}

TEST_CASE("degeneracy: plane, ring and cube") {
  Rng rng(9);
  IcpOptions opt;
  auto names = [](const IcpResult& r) {
    std::multiset<std::string> s;
    for (const auto& w : r.weak_directions) s.insert(w.description);
    return s;
  };
  SECTION("a plane leaves its normal rotation and in-plane translations free") {
    const mesh::TriangleMesh plane = mesh::make_plane(0.2, 0.2);
    const ModelIndex index(sample_mesh(plane, 2e-3, 2));
    const Pose truth = pose_seen_from(Eigen::Vector3d(0.3, -0.2, -1), 0.8, rng);
    const IcpResult r = localize(index, observe(plane, truth, 21), perturbed(truth, 3e-3, 0.03, rng));
    CHECK(names(r) == std::multiset<std::string>{"rotation about object z",
                                                 "translation along object x",
                                                 "translation along object y"});
    for (const auto& w : r.weak_directions) {
      CHECK(std::abs(w.direction[0]) + std::abs(w.direction[1]) + std::abs(w.direction[5]) < 1e-6);
      CHECK(w.relative_eigenvalue < 1e-6);
    }
    // The constrained directions converge: distance to the plane and its tilt.
    const Vector6d xi = error_xi(r.scene_from_model, truth);
    CHECK(std::abs(xi[5]) < 1e-4);
    CHECK(xi.head<2>().norm() < 5e-4);
    // The covariance claims nothing along the free directions: the information matrix is
    // singular there, so their variances are unbounded and flagged, and only the tilt and the
    // distance keep finite ones (covariances with a free axis are undefined).
    CHECK_FALSE(r.covariance_bounded);
    for (const auto& w : r.weak_directions) CHECK(w.unbounded);
    for (int i : {2, 3, 4}) {
      CHECK(std::isinf(r.covariance(i, i)));
      CHECK(r.covariance(i, i) > 0);
    }
    for (int i : {0, 1, 5})
      for (int j : {0, 1, 5}) CHECK(std::isfinite(r.covariance(i, j)));
    for (int i : {0, 1, 5}) CHECK(r.covariance(i, i) > 0);
    for (int i : {0, 1, 5})
      for (int j : {2, 3, 4}) CHECK(std::isnan(r.covariance(i, j)));
  }
  SECTION("a ring leaves its roll free") {
    const mesh::TriangleMesh ring = mesh::make_ring(0.1, 0.08, 0.1, 64);
    const ModelIndex index(sample_mesh(ring, 2e-3, 3));
    const Pose truth = pose_seen_from(Eigen::Vector3d(1, 0.3, 1.5), 0.9, rng);
    const IcpResult r = localize(index, observe(ring, truth, 31), perturbed(truth, 3e-3, 0.03, rng));
    REQUIRE(r.weak_directions.size() == 1);
    const WeakDirection& w = r.weak_directions[0];
    CHECK(w.description == "rotation about object z");
    CHECK(std::abs(w.direction[2]) > 0.999);
    // Weak but not singular: the covariance is the full inverse sigma² kappa H⁻¹, so along the
    // weak eigenvector it holds sigma² kappa / lambda, large, where a truncated pseudo-inverse
    // held zero.
    CHECK_FALSE(w.unbounded);
    REQUIRE(r.covariance_bounded);
    const double f = r.sigma_m * r.sigma_m * r.correlation_inflation;
    const Matrix6d full = f * r.information.inverse();
    CHECK((r.covariance - full).cwiseAbs().maxCoeff() <= 1e-6 * full.cwiseAbs().maxCoeff());
    Vector6d u = w.direction;  // scaled coordinates [r·L, t] to xi's
    u.head<3>() *= r.rotation_scale_m;
    const double along = u.dot(r.covariance * u);
    CHECK(along == Approx(f / (w.relative_eigenvalue * r.eigenvalues[5])).epsilon(1e-6));
    const double best = f / r.eigenvalues[5];  // the variance along the stiffest direction
    std::printf("[pose] ring roll: relative eigenvalue %.2e; variance along it %.3g x the stiffest direction's\n",
                w.relative_eigenvalue, along / best);
  }
  SECTION("a cube seen from a corner is fully constrained") {
    const Pose truth = pose_seen_from(kCorner, 0.9, rng);
    const IcpResult r = localize(cube_index(), observe(cube(), truth, 41), perturbed(truth, 3e-3, 0.03, rng));
    CHECK(r.weak_directions.empty());
    std::printf("[pose] cube: smallest/largest scaled eigenvalue %.3f\n",
                r.eigenvalues[0] / r.eigenvalues[5]);
  }
}

TEST_CASE("a fit without correspondences bounds nothing") {
  Rng rng(11);
  const Pose truth = pose_seen_from(kCorner, 0.9, rng);
  const auto raw = observe(cube(), truth, 61);
  Pose far = truth;
  far.translation() += Eigen::Vector3d(0.5, 0, 0);  // every scene point beyond max_correspondence_m
  const IcpResult r = refine_pose(cube_index(), raw, far, {});
  CHECK_FALSE(r.converged);
  CHECK_FALSE(r.covariance_bounded);
  for (int i = 0; i < 6; ++i) CHECK(std::isinf(r.covariance(i, i)));
}

TEST_CASE("the result does not depend on the thread count") {
  Rng rng(13);
  // A dense scene (no voxel grid, ~30k points) so that two threads really share the work.
  const Pose truth = pose_seen_from(kCorner, 0.5, rng);
  const Pose start = perturbed(truth, 5e-3, 3 * M_PI / 180, rng);
  SceneOptions so = scene_options();
  so.voxel_m = 0;
  const auto scene = prepare_scene(observe(cube(), truth, 51), {}, cube_index().model(), start, so);
  auto run = [&](int threads) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
    return refine_pose(cube_index(), scene, start, {});
  };
  const IcpResult one = run(1);
  for (int k = 0; k < 3; ++k) {
    const IcpResult two = run(2);
    CHECK(one.scene_from_model.matrix() == two.scene_from_model.matrix());
    CHECK(one.covariance == two.covariance);
    CHECK(one.iterations == two.iterations);
  }
}

TEST_CASE("the robust kernel rejects 20 % outliers") {
  Rng rng(17);
  const Pose truth = pose_seen_from(kCorner, 0.9, rng);
  std::vector<Eigen::Vector3d> pts = observe(cube(), truth, 61);
  const std::size_t n_in = pts.size(), n_out = n_in / 4;  // 20 % of the total
  // Mixed pixels / multipath: points pulled 1–6 mm toward the camera along their ray, all on
  // one side, so a plain least-squares fit is biased.
  for (std::size_t i = 0; i < n_out; ++i) {
    const Eigen::Vector3d& p = pts[std::size_t(rng.uniform() * double(n_in))];
    pts.push_back(p - (1e-3 + 5e-3 * rng.uniform()) * p.normalized());
  }
  const Pose start = perturbed(truth, 5e-3, 3 * M_PI / 180, rng);
  SceneOptions so = scene_options();
  so.voxel_m = 0;  // keep outliers separate from the surface points they would average with
  const auto scene = prepare_scene(pts, {}, cube_index().model(), start, so);

  const IcpResult robust = refine_pose(cube_index(), scene, start, {});
  const Vector6d xi = error_xi(robust.scene_from_model, truth);
  CHECK(robust.converged);
  CHECK(xi.tail<3>().norm() < 1e-4);
  CHECK(xi.head<3>().norm() < 5e-4);
  CHECK(robust.inliers > int(0.97 * double(n_in)));
  CHECK(robust.inliers < int(double(n_in) + 0.05 * double(n_out)));

  IcpOptions plain;
  plain.kernel = RobustKernel::none;
  const Vector6d xi_plain = error_xi(refine_pose(cube_index(), scene, start, plain).scene_from_model, truth);
  std::printf("[pose] 20%% outliers: translation error %.2f um robust, %.2f um without kernel\n",
              xi.tail<3>().norm() * 1e6, xi_plain.tail<3>().norm() * 1e6);
  CHECK(xi_plain.tail<3>().norm() > 3e-4);  // the kernel is what removes the bias
}

TEST_CASE("tracking: an approach with constant velocity, a dropout, and re-initialization") {
  // The cube approaches from 1.3 m to 0.5 m at 0.2 m/s while turning at 0.05 rad/s, seen
  // every 0.25 s; frame 6 has no points (the object left the view), frame 7 is back.
  Rng rng(21);
  const Pose start = pose_seen_from(kCorner, 1.3, rng);
  const Eigen::Vector3d v(0.0, 0.0, -0.2), spin = 0.05 * Eigen::Vector3d(0.3, 1, 0.2).normalized();
  auto truth_at = [&](double t) {
    Pose p = start;
    p.translation() += v * t;
    p.linear() = Eigen::AngleAxisd(spin.norm() * t, spin.normalized()).toRotationMatrix() * start.linear();
    return p;
  };
  TrackOptions to;
  to.scene.voxel_m = 2e-3;
  Tracker hold(sample_mesh(cube(), 1.5e-3, 1), start, [&] {
    TrackOptions o = to;
    o.constant_velocity = false;
    return o;
  }());
  Tracker cv(sample_mesh(cube(), 1.5e-3, 1), start, to);
  const double dt = 0.25;
  int cv_tracked = 0, hold_first_attempt = 0;
  for (int k = 0; k < 16; ++k) {
    const double t = k * dt;
    const Pose truth = truth_at(t);
    const std::vector<Eigen::Vector3d> pts = k == 6 ? std::vector<Eigen::Vector3d>{} : observe(cube(), truth, 100 + k);
    const TrackFrame a = cv.update(pts, {}, t);
    const TrackFrame b = hold.update(pts, {}, t);
    INFO("frame " << k << ": " << to_string(a.status) << " " << a.reason);
    if (k == 6) {
      CHECK(a.status == TrackStatus::lost);
      CHECK(b.status == TrackStatus::lost);
      continue;
    }
    REQUIRE(a.status != TrackStatus::lost);
    cv_tracked += a.status == TrackStatus::tracked;
    hold_first_attempt += b.attempts == 1 && b.status != TrackStatus::lost;
    const Vector6d e = error_xi(a.scene_from_model, truth);
    CHECK(e.tail<3>().norm() < 20e-6);
    CHECK(e.head<3>().norm() < 0.5e-3);
    // With a velocity the prediction lands far closer than holding the last pose (50 mm per
    // step): from frame 2 on, and across the dropout, within 1 mm of the truth.
    if (k >= 2) CHECK((a.predicted.translation() - truth.translation()).norm() < 1e-3);
  }
  CHECK(cv_tracked >= 14);  // all but the dropout and frame 1 (no velocity yet: re-initialized)
  // Holding the pose, the 50 mm steps are beyond the 10 mm correspondence distance: the
  // prediction fails and the widened re-initialization has to catch it, or the frame is lost.
  CHECK(hold_first_attempt < 5);
  CHECK_THROWS_AS(cv.update({}, {}, 0.0), InputError);  // time going backwards
}

TEST_CASE("the bucket-grid search finds the k-d tree's nearest point") {
  Rng rng(8);
  const PointModel m = sample_mesh(cube(), 1.7e-3, 4);
  IndexOptions kd;
  kd.search = NeighbourSearch::kdtree;
  const ModelIndex grid(m), tree(m, kd);
  int differ = 0, queries = 0;
  double worst_excess = 0;
  // Queries near the surface (what ICP asks), far from it, outside the grid, and with a
  // random warm start.
  for (int i = 0; i < 20000; ++i) {
    const double r = i % 4 == 0 ? 0.2 : i % 4 == 1 ? 0.06 : 0.052;
    const Eigen::Vector3d q = r * (rng.uniform3().array() - 0.5).matrix() * 2;
    const auto a = tree.nearest(q);
    const auto b = i % 2 ? grid.nearest(q) : grid.nearest_from(q, std::size_t(rng.uniform() * double(m.points.size())));
    ++queries;
    // Indices refer to each index's own model order: compare the points.
    if ((tree.model().points[a.first] - grid.model().points[b.first]).norm() > 0) {
      ++differ;
      worst_excess = std::max(worst_excess, std::sqrt(b.second) - std::sqrt(a.second));
    }
  }
  std::printf("[pose] grid vs k-d tree: %d of %d nearest points differ (worst excess %.2e m)\n", differ, queries, worst_excess);
  // Only exact float ties may differ, and then by float rounding of the distance.
  CHECK(differ <= 2);
  CHECK(worst_excess < 1e-8);
}

TEST_CASE("the grid bounds every other model point's distance, so a small move keeps the match") {
  Rng rng(18);
  const PointModel m = sample_mesh(cube(), 1.7e-3, 4);
  const ModelIndex grid(m);
  const auto& pts = grid.model().points;
  int useful = 0, kept = 0, moved = 0;
  double worst_violation = -1;
  for (int i = 0; i < 4000; ++i) {
    // Near the surface, as ICP asks, with or without a warm start.
    const double r = 0.052;
    const Eigen::Vector3d q = r * (rng.uniform3().array() - 0.5).matrix() * 2;
    const std::size_t start = i % 2 ? std::size_t(-1) : grid.nearest(q).first;
    const ModelIndex::Nearest n = grid.nearest_bounded(q, start);
    double second = std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < pts.size(); ++k)
      if (k != n.index) second = std::min(second, (pts[k] - q).norm());
    worst_violation = std::max(worst_violation, n.others - second);
    const double d = std::sqrt(n.d2);
    if (n.others > d + 1e-6) {
      ++useful;
      // Any move below half the gap keeps the nearest point.
      const double delta = 0.499 * (n.others - d);
      const Eigen::Vector3d dir = rng.normal3().normalized();
      ++moved;
      kept += grid.nearest_exact(q + delta * dir).first == n.index;
    }
  }
  std::printf("[pose] bound: %d of 4000 queries with a gap, %d of %d moved by half the gap kept their match\n", useful, kept, moved);
  CHECK(worst_violation <= 1e-9);  // a lower bound of the true second-nearest distance
  CHECK(useful > 3000);            // and a useful one: ICP's shortcut needs a gap
  CHECK(kept == moved);
}

TEST_CASE("ICP gives the same pose with the grid and with the k-d tree") {
  Rng rng(19);
  const Pose truth = pose_seen_from(kCorner, 0.9, rng);
  const auto pts = observe(cube(), truth, 56);
  IndexOptions kd;
  kd.search = NeighbourSearch::kdtree;
  const ModelIndex tree(cube_index().model(), kd);
  for (int k = 0; k < 3; ++k) {
    const Pose init = perturbed(truth, 4e-3, 0.05, rng);
    const IcpResult a = refine_pose(cube_index(), pts, init, IcpOptions{});
    const IcpResult b = refine_pose(tree, pts, init, IcpOptions{});
    REQUIRE(a.converged);
    REQUIRE(b.converged);
    CHECK(a.iterations == b.iterations);
    CHECK((a.scene_from_model.translation() - b.scene_from_model.translation()).norm() < 1e-9);
    CHECK(Eigen::AngleAxisd((a.scene_from_model.inverse() * b.scene_from_model).linear()).angle() < 1e-8);
    CHECK(a.correlation_inflation == Approx(b.correlation_inflation).epsilon(1e-9));
  }
}

TEST_CASE("the coarse warm-up reaches the same optimum as iterating on every point") {
  Rng rng(9);
  const Pose truth = pose_seen_from(kCorner, 0.9, rng);
  const auto pts = observe(cube(), truth, 55);
  const Pose init = perturbed(truth, 4e-3, 0.05, rng);
  IcpOptions plain;
  plain.coarse_stride = 1;
  plain.kernel = RobustKernel::tukey;  // with stride 1 the warm-up still runs Huber first
  const IcpResult a = refine_pose(cube_index(), pts, init, plain);
  const IcpResult b = refine_pose(cube_index(), pts, init, IcpOptions{});
  REQUIRE(a.converged);
  REQUIRE(b.converged);
  CHECK((a.scene_from_model.translation() - b.scene_from_model.translation()).norm() < 1e-7);
  CHECK(Eigen::AngleAxisd((a.scene_from_model.inverse() * b.scene_from_model).linear()).angle() < 1e-6);
}
