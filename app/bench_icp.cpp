// `sltwin bench icp`: point-to-plane ICP on 20k scene points against a 20k-point model, from
// a 2 mm / 1 deg initial error, against PCL's IterativeClosestPointWithNormals on the same
// data in the same run.
#include <tbb/global_control.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <thread>
#include <tuple>

#include "bench.h"
#include "sltwin/core/rng.h"
#include "sltwin/mesh/mesh.h"
#include "sltwin/pose/icp.h"
#include "sltwin/pose/pcl_icp.h"
#include "sltwin/pose/synthetic.h"

namespace sltwin::app {

namespace {
using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

double median_of(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

struct Errors {
  double t_um, r_mrad;
};
Errors pose_error(const Pose& est, const Pose& truth) {
  const Pose d = truth.inverse() * est;
  return {d.translation().norm() * 1e6, Eigen::AngleAxisd(d.linear()).angle() * 1e3};
}

// A sample count of the cube's surface close to `target` points: spacing from the area.
double spacing_for(double area_m2, double target) { return std::sqrt(area_m2 / target); }
}  // namespace

nlohmann::json bench_icp(int threads, int repeats) {
  if (repeats < 1) repeats = 1;
  const int nthreads = threads > 0 ? threads : int(std::thread::hardware_concurrency());
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(nthreads));
  // The paper's 100 mm cube at 0.9 m, seen from a corner, 50 um point noise.
  const double edge = 0.1;
  const mesh::TriangleMesh cube = mesh::make_box(Eigen::Vector3d::Constant(edge));
  Pose truth = Pose::Identity();
  truth.linear() = (Eigen::AngleAxisd(0.6, Eigen::Vector3d::UnitX()) * Eigen::AngleAxisd(0.75, Eigen::Vector3d::UnitY()) *
                    Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ()))
                       .toRotationMatrix();
  truth.translation() = Eigen::Vector3d(0.01, -0.02, 0.9);
  const pose::PointModel model = pose::sample_mesh(cube, spacing_for(6 * edge * edge, 20000), 1);
  const std::vector<Eigen::Vector3d> scene = pose::synthetic_scan(cube, truth, spacing_for(3 * edge * edge, 20000), 50e-6, 2);

  auto t0 = Clock::now();
  const pose::ModelIndex grid(model);
  const double grid_build_ms = ms_since(t0);
  pose::IndexOptions kd_opt;
  kd_opt.search = pose::NeighbourSearch::kdtree;
  t0 = Clock::now();
  const pose::ModelIndex kdtree(model, kd_opt);
  const double kd_build_ms = ms_since(t0);
  t0 = Clock::now();
  const pose::PclIcp pcl_icp(model);
  const double pcl_build_ms = ms_since(t0);

  // Starts exactly 2 mm and 1 deg off, in seeded random directions, the same for every method.
  Rng rng(99);
  auto unit = [&] { return rng.normal3().normalized(); };
  std::vector<Pose> starts;
  for (int i = 0; i < repeats; ++i) {
    Pose d = Pose::Identity();
    d.linear() = Eigen::AngleAxisd(M_PI / 180, unit()).toRotationMatrix();
    d.translation() = 2e-3 * unit();
    starts.push_back(truth * d);
  }
  // The same increment thresholds for every method (PCL's criteria have no finer floor in
  // float coordinates).
  pose::IcpOptions io;
  io.converge_translation_m = 1e-6;
  io.converge_rotation_rad = 1e-6;
  pose::PclIcpOptions po;
  po.max_correspondence_m = io.max_correspondence_m;
  po.max_iterations = io.max_iterations;
  po.converge_translation_m = io.converge_translation_m;
  po.converge_rotation_rad = io.converge_rotation_rad;

  struct Runs {
    std::vector<double> ms, t_um, r_mrad, iterations;
    int converged = 0;
    nlohmann::json summary() const {
      return {{"ms_median", median_of(ms)},
              {"ms_min", *std::min_element(ms.begin(), ms.end())},
              {"error_translation_um_median", median_of(t_um)},
              {"error_translation_um_max", *std::max_element(t_um.begin(), t_um.end())},
              {"error_rotation_mrad_median", median_of(r_mrad)},
              {"error_rotation_mrad_max", *std::max_element(r_mrad.begin(), r_mrad.end())},
              {"iterations_median", median_of(iterations)},
              {"converged", converged},
              {"runs", int(ms.size())}};
    }
  };
  // Times `fit(start)` from every start after one warm-up; fit returns {pose, iterations, converged}.
  auto time_runs = [&](auto fit) {
    fit(starts[0]);
    Runs r;
    for (const Pose& s : starts) {
      const auto t = Clock::now();
      const auto [pose, iterations, converged] = fit(s);
      r.ms.push_back(ms_since(t));
      const Errors e = pose_error(pose, truth);
      r.t_um.push_back(e.t_um);
      r.r_mrad.push_back(e.r_mrad);
      r.iterations.push_back(iterations);
      r.converged += converged;
    }
    return r;
  };
  auto run_ours = [&](const pose::ModelIndex& index, pose::RobustKernel kernel, bool correlation = true) {
    pose::IcpOptions o = io;
    o.kernel = kernel;
    o.correlated_residuals = correlation;
    return time_runs([&](const Pose& s) {
      const pose::IcpResult res = pose::refine_pose(index, scene, s, o);
      return std::tuple{res.scene_from_model, res.iterations, res.converged};
    });
  };
  // Warm-up, untimed: the first fits of a process pay for thread start-up and for growing the
  // allocator's heap.
  run_ours(grid, pose::RobustKernel::tukey);
  const Runs ours = run_ours(grid, pose::RobustKernel::tukey);
  const Runs ours_plain = run_ours(grid, pose::RobustKernel::none);
  const Runs ours_nocorr = run_ours(grid, pose::RobustKernel::tukey, false);
  const Runs ours_kd = run_ours(kdtree, pose::RobustKernel::tukey);
  const Runs pcl = time_runs([&](const Pose& s) {
    const pose::PclIcpResult res = pcl_icp.refine(scene, s, po);
    return std::tuple{res.scene_from_model, res.iterations, res.converged};
  });
  nlohmann::json j;
  j["benchmark"] = "icp";
  j["threads"] = nthreads;
  j["model_points"] = model.points.size();
  j["scene_points"] = scene.size();
  j["setup"] = "100 mm cube at 0.9 m seen from a corner, 50 um Gaussian point noise; starts 2 mm and 1 deg off "
               "in random directions; increments converge below 1 um and 1 urad for both";
  j["precompute_ms"] = {{"grid", grid_build_ms}, {"kdtree", kd_build_ms}, {"pcl_kdtree", pcl_build_ms}, {"grid_cell_mm", grid.cell_m() * 1e3}};
  j["icp_ms_median"] = median_of(ours.ms);
  j["pcl_icp_ms_median"] = median_of(pcl.ms);
  j["speedup_vs_pcl"] = median_of(pcl.ms) / median_of(ours.ms);
  j["sltwin"] = ours.summary();
  j["sltwin_no_kernel"] = ours_plain.summary();
  j["sltwin_without_correlation_inflation"] = ours_nocorr.summary();
  j["sltwin_kdtree"] = ours_kd.summary();
  j["pcl"] = pcl.summary();
  j["note"] = "ms exclude the per-model precomputation (precompute_ms: our grid or k-d tree, PCL's target cloud and "
              "k-d tree, passed to it with setSearchMethodTarget) and include every iteration and, for sltwin, "
              "the final covariance (with its residual-correlation inflation, whose cost the "
              "sltwin_without_correlation_inflation run shows) and degeneracy analysis";
  return j;
}

}  // namespace sltwin::app
