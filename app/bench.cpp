// `sltwin bench recon`: times the reconstruction pipeline on one stack, with ratios against
// the scalar reference and the FMA peak measured in the same run.
#include "bench.h"

#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <string>
#include <vector>
#include <filesystem>
#include <thread>
#include <unistd.h>

#include "sltwin/calib/stereo.h"
#include "sltwin/core/io.h"
#include "sltwin/eval/eval.h"
#include "sltwin/recon/zncc.h"
#ifdef SLTWIN_HAVE_SIM
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"
#endif

namespace sltwin::app {

namespace {
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
}  // namespace

nlohmann::json bench_recon(const Stack& stack, const calib::StereoCalibration& cal, recon::ReconOptions opt,
                           int repeats) {
  const int threads = opt.threads > 0 ? opt.threads : int(std::thread::hardware_concurrency());
  opt.threads = threads;
  const recon::Isa isa = recon::parse_isa(opt.isa);
  opt.isa = recon::isa_name(isa);
  opt.engine = "fast";
  const recon::ReconPlan plan = recon::make_plan(cal, opt);  // per calibration, not per stack
  std::vector<double> total;
  std::map<std::string, std::vector<double>> stages;
  recon::ReconResult last;
  for (int i = -2; i < repeats; ++i) {  // two warm-up runs
    const auto t0 = std::chrono::steady_clock::now();
    last = recon::reconstruct(stack, plan, opt);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (i < 0) continue;
    total.push_back(ms);
    for (auto it = last.timings_ms.begin(); it != last.timings_ms.end(); ++it)
      stages[it.key()].push_back(it.value().get<double>());
  }
  recon::ReconOptions ref = opt;
  ref.engine = "reference";
  std::vector<double> ref_ms;
  double ref_zncc = 0;
  for (int i = 0; i < 3; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto rr = recon::reconstruct(stack, plan, ref);
    ref_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    ref_zncc = rr.timings_ms["zncc_subpixel_lr"].get<double>();
  }
  double peak = 0;
  {
    tbb::task_arena arena(threads);
    peak = recon::measure_peak_gflops(isa, threads);
  }
  const long n_disp = last.counts["n_disp"].get<long>();
  const double n_pix = double(last.rect.width) * last.rect.height;
  const double flop = 2.0 * 16.0 * double(n_disp) * n_pix;  // one direction, 16 padded frames
  nlohmann::json stage_ms;
  for (auto& [k, v] : stages) stage_ms[k] = median(v);
  const double zncc_ms = stage_ms["zncc_subpixel_lr"].get<double>();
  const double gflops = flop / (zncc_ms * 1e-3) * 1e-9;
  nlohmann::json j;
  j["benchmark"] = "recon";
  j["image_size"] = {stack.meta.width, stack.meta.height};
  j["frames"] = stack.frame_count();
  j["n_disp"] = n_disp;
  j["repeats"] = repeats;
  j["isa"] = recon::isa_name(isa);
  j["threads"] = threads;
  j["recon_ms_median"] = median(total);
  j["recon_ms_min"] = *std::min_element(total.begin(), total.end());
  j["stage_ms"] = stage_ms;
  j["zncc_gflops"] = gflops;
  j["peak_gflops"] = peak;
  j["zncc_efficiency"] = gflops / peak;
  j["reference_ms"] = median(ref_ms);
  j["reference_zncc_ms"] = ref_zncc;
  j["speedup_vs_reference"] = median(ref_ms) / median(total);
  j["zncc_speedup_vs_reference"] = ref_zncc / zncc_ms;
  j["note"] = "zncc stage includes subpixel and LR check; FLOP counted as 2*16*n_disp*pixels";
  return j;
}

#ifdef SLTWIN_HAVE_SIM
nlohmann::json bench_subpixel() {
  namespace fs = std::filesystem;
  const fs::path tmp = fs::temp_directory_path() / ("sltwin-subpixel-" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  nlohmann::json out = nlohmann::json::array();
  try {
    for (const char* name : {"plane_tilted_30deg_900mm", "plane_600mm"})
      for (bool noise : {false, true}) {
        scenes::Scene scene = scenes::load_scene(scenes::scenes_dir() + "/" + name + ".yaml");
        scene.rig.sensor.shot_noise = scene.rig.sensor.read_noise = noise;
        sim::RenderOptions ro;
        ro.progress = false;
        const sim::RenderResult r = sim::render(scene, ro);
        const fs::path sdir = tmp / "stack";
        sim::write_stack(sdir, scene, r);
        const Stack stack = read_stack(sdir);
        for (recon::Subpixel m : {recon::Subpixel::Parabola, recon::Subpixel::Equiangular, recon::Subpixel::Cosine}) {
          recon::ReconOptions opt;
          opt.subpixel = m;
          const auto rr = recon::reconstruct(stack, r.calib, opt);
          recon::write_recon(tmp / "recon", rr, r.calib, opt, {});
          const nlohmann::json e = eval::evaluate(tmp / "recon", sdir);
          nlohmann::json bins = nlohmann::json::array();
          for (const auto& b : e["pixel_locking"]["bins"]) bins.push_back(b["mean_error_px"]);
          out.push_back({{"scene", name},
                         {"noise", noise ? "shot+read" : "none"},
                         {"method", recon::subpixel_name(m)},
                         {"pixel_locking_max_px", e["pixel_locking"]["max_abs_bin_mean_px"]},
                         {"pixel_locking_bins_px", bins},
                         {"disparity_bias_px", e["disparity_bias_px"]},
                         {"disparity_rms_px", e["disparity_rms_px"]},
                         {"depth_rmse_mm", e["depth_rmse_mm"]},
                         {"plane_fit_rms_mm", e.value("plane_fit_rms_mm", -1.0)},
                         {"coverage", e["coverage"]}});
        }
      }
  } catch (...) {
    fs::remove_all(tmp);
    throw;
  }
  fs::remove_all(tmp);
  return {{"benchmark", "subpixel"}, {"results", out}};
}
#endif

}  // namespace sltwin::app
