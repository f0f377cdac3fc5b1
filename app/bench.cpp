// `sltwin bench recon`: times the reconstruction pipeline on one stack, with ratios against
// the scalar reference and the FMA peak measured in the same run.
#include "bench.h"

#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <map>
#include <string>
#include <vector>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <thread>
#include <sys/wait.h>
#include <unistd.h>

#include "sltwin/calib/stereo.h"
#include "sltwin/core/error.h"
#include "sltwin/core/input_file.h"
#include "sltwin/core/io.h"
#include "sltwin/core/limits.h"
#include "sltwin/eval/eval.h"
#include "sltwin/recon/zncc.h"
#ifdef SLTWIN_HAVE_SIM
#include "sltwin/pose/model.h"
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"
#include "localize.h"
#endif

namespace sltwin::app {

namespace {
// A field of /proc/self/status in KiB (VmHWM: peak resident set, VmRSS: current); -1 if absent.
double status_kb(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(key, 0) == 0) return std::stod(line.substr(std::strlen(key)));
  return -1;
}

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
  recon::ReconWorkspace ws;                                  // buffers reused stack to stack
  // Reset the peak resident set, so what follows measures the pipeline and the stack it reads.
  { std::ofstream("/proc/self/clear_refs") << "5"; }
  const double rss_before_mb = status_kb("VmRSS:") / 1024.0;
  // Timed runs of one configuration: total wall times and the median of each stage timing.
  struct Runs {
    std::vector<double> total;
    nlohmann::json stage_ms;
    recon::ReconResult last;
  };
  auto time_runs = [&](const recon::ReconOptions& o, int n) {
    Runs r;
    std::map<std::string, std::vector<double>> stages;
    for (int i = -2; i < n; ++i) {  // two warm-up runs
      const auto t0 = std::chrono::steady_clock::now();
      r.last = recon::reconstruct(stack, plan, o, &ws);
      const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (i < 0) continue;
      r.total.push_back(ms);
      for (auto it = r.last.timings_ms.begin(); it != r.last.timings_ms.end(); ++it)
        stages[it.key()].push_back(it.value().get<double>());
    }
    for (auto& [k, v] : stages) r.stage_ms[k] = median(v);
    return r;
  };
  recon::ReconOptions unfused_opt = opt;
  unfused_opt.fuse = false;
  const Runs fused = time_runs(opt, repeats);
  const double peak_rss_mb = status_kb("VmHWM:") / 1024.0;  // the default (fused) pipeline only
  const Runs unfused = time_runs(unfused_opt, repeats);
  const double peak_rss_unfused_mb = status_kb("VmHWM:") / 1024.0;
  const recon::ReconResult& last = fused.last;
  recon::ReconOptions ref = opt;
  ref.engine = "reference";
  std::vector<double> ref_ms;
  double ref_zncc = 0;
  for (int i = 0; i < 3; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto rr = recon::reconstruct(stack, plan, ref, &ws);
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
  auto gflops = [&](double ms) { return flop / (ms * 1e-3) * 1e-9; };
  const nlohmann::json& fs = fused.stage_ms;
  const bool is_fused = fs.contains("fused_rows");
  // The fused pass runs rectification, search, subpixel+LR, median and points row by row on
  // every thread; those stages are CPU times summed over the threads, divided here by the
  // thread count. The depth map on the raw grid runs after it (wall).
  nlohmann::json stage_ms;
  auto per_thread = [&](const char* k) { return fs[k].get<double>() / threads; };
  if (is_fused) {
    stage_ms["rectify_normalize"] = per_thread("rectify_normalize_cpu");
    stage_ms["zncc"] = per_thread("zncc_search_cpu");
    stage_ms["subpixel_lr"] = per_thread("subpixel_lr_cpu");
    stage_ms["median"] = per_thread("median_cpu");
    stage_ms["reproject"] = per_thread("points_cpu") + fs["depth_map"].get<double>();
    stage_ms["fused_rows_wall"] = fs["fused_rows"];
    stage_ms["depth_map_wall"] = fs["depth_map"];
  } else {
    stage_ms = fs;
  }
  // ZNCC throughput from a measured wall time: the unfused pipeline's search stage (search,
  // subpixel and LR check), which runs alone.
  const double zncc_wall = unfused.stage_ms["zncc_subpixel_lr"].get<double>();
  nlohmann::json j;
  j["benchmark"] = "recon";
  j["image_size"] = {stack.meta.width, stack.meta.height};
  j["frames"] = stack.frame_count();
  j["n_disp"] = n_disp;
  j["repeats"] = repeats;
  j["isa"] = recon::isa_name(isa);
  j["threads"] = threads;
  j["engine"] = last.engine;
  j["recon_ms_median"] = median(fused.total);
  j["recon_ms_min"] = *std::min_element(fused.total.begin(), fused.total.end());
  j["stage_ms"] = stage_ms;
  j["unfused"] = {{"recon_ms_median", median(unfused.total)},
                  {"recon_ms_min", *std::min_element(unfused.total.begin(), unfused.total.end())},
                  {"stage_ms", unfused.stage_ms}};
  j["zncc_gflops"] = gflops(zncc_wall);
  j["peak_gflops"] = peak;
  j["zncc_efficiency"] = gflops(zncc_wall) / peak;
  if (is_fused) {
    const double cpu = (fs["zncc_search_cpu"].get<double>() + fs["subpixel_lr_cpu"].get<double>()) / threads;
    j["zncc_gflops_fused"] = gflops(cpu);
    j["zncc_efficiency_fused"] = gflops(cpu) / peak;
  }
  j["reference_ms"] = median(ref_ms);
  j["reference_zncc_ms"] = ref_zncc;
  j["speedup_vs_reference"] = median(ref_ms) / median(fused.total);
  j["zncc_speedup_vs_reference"] = ref_zncc / zncc_wall;
  j["peak_rss_mb"] = peak_rss_mb;                  // whole process, default pipeline, after the reset above
  j["peak_rss_unfused_mb"] = peak_rss_unfused_mb;  // after the unfused runs too (normalised stacks)
  j["rss_before_mb"] = rss_before_mb;              // libraries, the stack in memory, the plan
  j["pipeline_peak_mb"] = peak_rss_mb - rss_before_mb;
  j["note"] =
      "recon_ms_*: fused pipeline (raw 16-bit frames to cloud and depth map). stage_ms: rectify_normalize, zncc, "
      "subpixel_lr, median and the points part of reproject run fused row by row, so they are CPU ms summed over "
      "threads / threads; fused_rows_wall is their wall time; reproject adds the raw-grid depth map (wall). zncc_gflops: 2*16*n_disp*pixels FLOP over the unfused pipeline's measured ZNCC stage "
      "(search + subpixel + LR, wall); zncc_gflops_fused: the same FLOP over the fused pass's search + subpixel CPU "
      "time / threads. unfused: full normalised stacks first, each stage timed on its own (wall).";
  return j;
}

namespace {
// A normalised stack of random unit vectors (every pixel valid), as the ZNCC stage sees it.
recon::NormalizedStack random_stack(int w, int h, int frames, std::uint64_t seed) {
  recon::NormalizedStack s;
  s.width = w;
  s.height = h;
  s.frames = frames;
  s.stride = frames <= 8 ? 8 : (frames + 15) / 16 * 16;
  s.data.assign((std::size_t(w) * h + 16) * s.stride, 0.f);
  s.valid.assign(std::size_t(w) * h, 1);
  std::uint64_t st = seed;
  for (std::size_t i = 0; i < std::size_t(w) * h; ++i) {
    float* v = s.data.data() + i * s.stride;
    double mean = 0, ss = 0;
    for (int t = 0; t < frames; ++t) {
      st = st * 6364136223846793005ull + 1442695040888963407ull;
      v[t] = float(double(st >> 11) * 0x1.0p-53 - 0.5);
      mean += v[t];
    }
    mean /= frames;
    for (int t = 0; t < frames; ++t) ss += (v[t] - mean) * (v[t] - mean);
    for (int t = 0; t < frames; ++t) v[t] = float((v[t] - mean) / std::sqrt(ss));
  }
  return s;
}
}  // namespace

nlohmann::json bench_scaling(const std::string& isa_name, int threads, int repeats) {
  const recon::Isa isa = recon::parse_isa(isa_name);
  if (threads <= 0) threads = int(std::thread::hardware_concurrency());
  tbb::task_arena arena(threads);
  recon::ReconOptions opt;
  nlohmann::json rows = nlohmann::json::array();
  struct Case {
    const char* vary;
    int side, n_disp, frames;
  };
  const std::vector<Case> cases = {
      {"resolution", 250, 256, 15}, {"resolution", 500, 256, 15}, {"resolution", 1000, 256, 15},
      {"disparities", 500, 64, 15}, {"disparities", 500, 128, 15}, {"disparities", 500, 256, 15},
      {"disparities", 500, 512, 15}, {"frames", 500, 256, 6},     {"frames", 500, 256, 9},
      {"frames", 500, 256, 15},     {"frames", 500, 256, 30}};
  double base_ns = 0;
  for (const Case& c : cases) {
    const int n_disp = std::min(c.n_disp, c.side);
    const recon::NormalizedStack L = random_stack(c.side, c.side, c.frames, 1), R = random_stack(c.side, c.side, c.frames, 2);
    const int d_min = -n_disp / 2, d_max = d_min + n_disp - 1;
    std::vector<double> ms;
    arena.execute([&] {
      for (int i = -1; i < repeats; ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        const auto m = recon::match_fast(L, R, d_min, d_max, opt, isa);
        const double dt = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        if (i >= 0) ms.push_back(dt);
      }
    });
    const double med = median(ms);
    const double work = double(c.side) * c.side * n_disp * L.stride;  // pixels x disparities x padded frames
    const double ns = med * 1e6 / work;
    if (c.side == 500 && n_disp == 256 && c.frames == 15) base_ns = ns;
    rows.push_back({{"vary", c.vary}, {"resolution", c.side}, {"n_disp", n_disp}, {"frames", c.frames},
                    {"padded_frames", L.stride}, {"ms_median", med},
                    {"ns_per_pixel_disparity_frame", ns},
                    {"gflops", 2.0 * work / (med * 1e-3) * 1e-9}});
  }
  for (auto& r : rows) r["relative_to_500_256_15"] = r["ns_per_pixel_disparity_frame"].get<double>() / base_ns;
  return {{"benchmark", "zncc-scaling"}, {"isa", recon::isa_name(isa)}, {"threads", threads},
          {"repeats", repeats}, {"stage", "match_fast: ZNCC, subpixel and LR check, random codes, all valid"},
          {"rows", rows}};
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

#ifdef SLTWIN_HAVE_SIM
nlohmann::json bench_render(const std::string& scene_file, int threads, int repeats, const std::vector<int>& only) {
  const scenes::Scene base = scenes::load_scene(scene_file);
  struct Variant {
    std::string name;
    bool speckle, sun;
    int interreflection_depth;
    bool motion;
  };
  // The two targets are the third row (static, speckle, sun, shadows) and the last
  // (motion blur and interreflection depth 3 on top).
  const std::vector<Variant> variants = {{"incoherent, projector shadows", false, false, 0, false},
                                         {"+ speckle", true, false, 0, false},
                                         {"+ speckle + sun (shadowed)", true, true, 0, false},
                                         {"+ speckle + sun + interreflection depth 3", true, true, 3, false},
                                         {"+ speckle + sun + interreflection 3 + motion blur", true, true, 3, true}};
  for (int i : only)
    if (i < 0 || i >= int(variants.size()))
      throw InputError("<options>", "variants", "index " + std::to_string(i) + " is not in 0.." + std::to_string(variants.size() - 1));
  nlohmann::json rows = nlohmann::json::array();
  double base_ms = 0;
  for (std::size_t vi = 0; vi < variants.size(); ++vi) {
    const Variant& v = variants[vi];
    if (!only.empty() && std::find(only.begin(), only.end(), int(vi)) == only.end()) continue;
    scenes::Scene sc = base;
    sc.render.speckle = v.speckle;
    sc.render.interreflection_depth = v.interreflection_depth;
    if (v.sun && !sc.sun.enabled) {
      sc.sun.enabled = true;
      sc.sun.direction_to_sun = Eigen::Vector3d(0.4, -0.6, -1.0).normalized();
    }
    if (!v.sun) sc.sun.enabled = false;
    // Motion: the rig approaching at 40 mm/s (the paper's Fig. 4 speed), unless the scene
    // already moves.
    if (v.motion && !sc.has_motion()) sc.device_motion = Trajectory::constant_velocity(sc.world_from_device, {0, 0, 0.04}, {0, 0, 0});
    if (!v.motion && sc.has_motion()) {
      sc.device_motion = Trajectory::fixed(sc.world_from_device);
      for (auto& o : sc.objects) o.motion = Trajectory::fixed(o.world_from_object);
    }
    sim::RenderOptions ro;
    ro.threads = threads;
    ro.progress = false;
    // Each render alternates with one that records its rays and traces them again as bare
    // 16-wide packets (the ray-only bound, RenderOptions::ray_bound), so that both see the same
    // machine state. Batches are kept with a probability that holds the log near 8 M rays.
    std::vector<double> ms, bound_ms;
    sim::RenderResult last, recorded;
    double peak_rss_mb = 0;
    for (int i = 0; i < repeats; ++i) {
      { std::ofstream("/proc/self/clear_refs") << "5"; }  // the peak resident set from here on
      const auto t0 = std::chrono::steady_clock::now();
      last = sim::render(sc, ro);
      ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      peak_rss_mb = std::max(peak_rss_mb, status_kb("VmHWM:") / 1024.0);
      sim::RenderOptions rb = ro;
      rb.ray_bound = true;
      rb.ray_bound_fraction = std::min(1.0, 8e6 / double(std::max(1L, last.rays)));
      recorded = sim::render(sc, rb);
      bound_ms.push_back(recorded.ray_bound.value("bound_ms", 0.0));
    }
    const double med = median(ms), bound = median(bound_ms);
    if (rows.empty()) base_ms = med;
    const double trace_ms = last.timings_ms.value("trace", 0.0) + last.timings_ms.value("trace_motion", 0.0);
    rows.push_back({{"variant", v.name},
                    {"index", int(vi)},
                    {"speckle", v.speckle},
                    {"sun", v.sun},
                    {"interreflection_depth", v.interreflection_depth},
                    {"motion_blur", v.motion},
                    // the instants per frame the render used (auto resolved), and the blur it resolved
                    {"motion_samples", last.meta.extra.value("motion_samples", 1)},
                    {"max_blur_px", last.meta.extra.value("max_blur_px", 0.0)},
                    {"render_stack_ms_median", med},
                    {"relative_to_first", med / base_ms},
                    {"rays", last.rays},
                    {"mrays_per_s_trace", double(last.rays) / (trace_ms * 1e-3) * 1e-6},
                    {"ray_bound_ms", bound},
                    {"ratio_to_ray_bound", bound > 0 ? med / bound : 0.0},
                    {"traced_rays", recorded.ray_bound.value("rays", 0L)},
                    {"ray_bound_record_fraction", std::min(1.0, 8e6 / double(std::max(1L, last.rays)))},
                    {"ray_bound_passes", recorded.ray_bound.value("passes", nlohmann::json::array())},
                    {"peak_rss_mb", peak_rss_mb},
                    {"stage_ms", last.timings_ms}});
  }
  nlohmann::json j;
  j["benchmark"] = "render";
  j["scene"] = scene_file;
  j["threads"] = threads > 0 ? threads : int(std::thread::hardware_concurrency());
  j["repeats"] = repeats;
  j["frames"] = int(base.rig.projector.patterns.size());
  j["image_size"] = {base.rig.left.width, base.rig.left.height};
  j["supersampling"] = base.render.supersampling;
  j["variants"] = rows;
  j["targets_ms"] = {{"static speckle sun shadows", 600}, {"interreflection 3", 1000}, {"motion blur + interreflection 3", 4000}};
  j["targets_ratio_to_ray_bound"] = {{"static speckle sun shadows", 4}, {"motion blur + interreflection 3", 4}};
  j["note"] = "render_stack_ms: render() of the whole stack (both cameras, all frames, truth), not writing it; "
              "mrays_per_s_trace: camera, shadow, visibility and interreflection rays over the geometry passes' wall time "
              "(metering and motion instants together); motion_samples: the instants per frame the render used "
              "(auto resolved), max_blur_px: the largest image motion during one exposure; ray_bound_ms: the very rays "
              "the render traced (every query of every geometry pass: camera rows, shadow rays, chain and truth "
              "rays, each batch kept with probability ray_bound_record_fraction and the time scaled back), traced "
              "again as bare coherent 16-wide packets in their recorded order on the same threads, the median of 5 "
              "runs, median over the repeats; each recorded render alternates with a timed one; traced_rays: the "
              "queries counted by the recording render; peak_rss_mb: the timed renders' peak resident set";
  return j;
}

nlohmann::json bench_twin_loop(const std::string& scene_file, int threads, int stacks) {
  if (stacks < 1) throw InputError("<options>", "stacks", "must be >= 1");
  const scenes::Scene base = scenes::load_scene(scene_file);
  // The object localized: the cube when there is one (the paper's object), else the first mesh.
  const auto obj = std::find_if(base.objects.begin(), base.objects.end(), [](const auto& o) { return o.name == "cube"; });
  const scenes::SceneObject& target = obj != base.objects.end() ? *obj : base.objects.front();
  const calib::StereoCalibration cal = calib::calibration_from_rig(base.rig);
  const LocalizeArgs la;  // `sltwin localize`'s defaults
  const pose::PointModel model = pose::sample_mesh(target.mesh, la.spacing_mm * 1e-3, 1);
  nlohmann::json rows = nlohmann::json::array();
  for (const int depth : {base.render.interreflection_depth, 0}) {
    if (!rows.empty() && depth == base.render.interreflection_depth) continue;
    scenes::Scene sc = base;
    sc.render.interreflection_depth = depth;
    recon::ReconOptions ro;
    ro.threads = threads;
    ro.z_min_m = sc.rig.z_min_m;
    ro.z_max_m = sc.rig.z_max_m;
    sim::RenderOptions rop;
    rop.threads = threads;
    rop.progress = false;
    std::vector<double> render_ms, recon_ms, loc_ms, total_ms, err_um;
    for (int i = 0; i <= stacks; ++i) {  // stack 0 warms up
      sc.seed = base.seed + std::uint64_t(i);
      const auto t0 = std::chrono::steady_clock::now();
      sim::RenderResult r = sim::render(sc, rop);
      const Stack st = sim::take_stack(r);
      const auto t1 = std::chrono::steady_clock::now();
      const recon::ReconResult rec = recon::reconstruct(st, cal, ro);
      const auto t2 = std::chrono::steady_clock::now();
      // From 3 mm and 2 deg off the true pose, as the demo starts.
      const Pose truth = sc.world_from_left().inverse() * target.motion.at(st.meta.frames[st.meta.frames.size() / 2].timestamp_s);
      Pose off = Pose::Identity();
      off.linear() = Eigen::AngleAxisd(2 * M_PI / 180, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
      off.translation() = Eigen::Vector3d(3e-3, -1e-3, 1e-3).normalized() * 3e-3;
      const ObjectFit of = fit_object(cloud_of(rec), model, truth * off, la);
      const auto t3 = std::chrono::steady_clock::now();
      if (i == 0) continue;
      auto ms = [](auto a, auto b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
      render_ms.push_back(ms(t0, t1));
      recon_ms.push_back(ms(t1, t2));
      loc_ms.push_back(ms(t2, t3));
      total_ms.push_back(ms(t0, t3));
      err_um.push_back((truth.inverse() * of.fit.scene_from_model).translation().norm() * 1e6);
    }
    const double total = median(total_ms);
    rows.push_back({{"interreflection_depth", depth},
                    {"stacks", stacks},
                    {"stacks_per_s", 1e3 / total},
                    {"total_ms_median", total},
                    {"render_ms_median", median(render_ms)},
                    {"reconstruct_ms_median", median(recon_ms)},
                    {"localize_ms_median", median(loc_ms)},
                    {"localize_error_um_median", median(err_um)}});
  }
  nlohmann::json j;
  j["benchmark"] = "twin-loop";
  j["scene"] = scene_file;
  j["object"] = target.name;
  j["threads"] = threads > 0 ? threads : int(std::thread::hardware_concurrency());
  j["variants"] = rows;
  j["targets_stacks_per_s"] = {{"as shipped", 0.9}, {"interreflection_depth 0", 1.5}};
  j["note"] = "per stack, in memory, nothing written: render (both cameras, all frames, truth), reconstruct with the "
              "true calibration over the scene's working range, localize the object by point-to-plane ICP (sltwin "
              "localize's defaults) from 3 mm and 2 deg off its true pose; medians over the stacks after one warm-up stack";
  return j;
}

namespace {
// A scene of n small planes in a grid at 1 m, each with its own name and pose, over four
// library materials.
std::string many_planes_scene(int n) {
  static const char* const mats[] = {"white_plastic", "black_paint", "grey_plastic", "composite"};
  std::string s = "seed: 1\nrig: {camera: " + std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml}\nobjects:\n";
  s.reserve(std::size_t(n) * 140 + s.size());
  const int side = int(std::ceil(std::sqrt(double(n))));
  char line[256];
  for (int i = 0; i < n; ++i) {
    std::snprintf(line, sizeof line,
                  "  - {name: p%07d, type: plane, size: [0.002, 0.002], pose: {position: [%.4f, %.4f, 1.0]}, "
                  "material: %s}\n",
                  i, 0.003 * (i % side - side / 2), 0.003 * (i / side - side / 2), mats[i % 4]);
    s += line;
  }
  return s;
}

// Loads the scene in a child process, so that each measurement has its own peak resident set;
// load_scene's InputError comes back as one.
nlohmann::json time_scene_load(const std::string& file) {
  int fds[2];
  if (::pipe(fds) != 0) throw std::runtime_error("bench scene: pipe failed");
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("bench scene: fork failed");
  if (pid == 0) {
    ::close(fds[0]);
    nlohmann::json r;
    try {
      { std::ofstream("/proc/self/clear_refs") << "5"; }  // the peak from here on
      const double rss0 = status_kb("VmRSS:");
      const auto t0 = std::chrono::steady_clock::now();
      const scenes::Scene scene = scenes::load_scene(file);
      const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      r = {{"objects", scene.objects.size()},
           {"materials", scene.materials.size()},
           {"load_s", sec},
           {"objects_per_s", double(scene.objects.size()) / sec},
           {"peak_rss_mb", status_kb("VmHWM:") / 1024.0},
           {"rss_before_mb", rss0 / 1024.0}};
    } catch (const InputError& e) {
      // The message without the "file:line: field 'x': " that InputError puts before it.
      const std::string prefix = InputError(e.file(), e.field(), "", e.line()).what();
      r = {{"input_error", std::string(e.what()).substr(prefix.size())}, {"file", e.file()}, {"field", e.field()},
           {"line", e.line()}};
    } catch (const std::exception& e) {
      r = {{"error", e.what()}};
    }
    const std::string t = r.dump();
    for (std::size_t at = 0; at < t.size();) {
      const ssize_t k = ::write(fds[1], t.data() + at, t.size() - at);
      if (k <= 0) break;
      at += std::size_t(k);
    }
    ::_exit(0);
  }
  ::close(fds[1]);
  std::string text;
  char buf[4096];
  for (ssize_t k; (k = ::read(fds[0], buf, sizeof buf)) > 0;) text.append(buf, std::size_t(k));
  ::close(fds[0]);
  int status = 0;
  ::waitpid(pid, &status, 0);
  if (text.empty()) throw std::runtime_error("bench scene: the loading process died (status " + std::to_string(status) + ")");
  nlohmann::json r = nlohmann::json::parse(text);
  if (r.contains("input_error"))
    throw InputError(r["file"].get<std::string>(), r["field"].get<std::string>(), r["input_error"].get<std::string>(),
                     r["line"].get<int>());
  if (r.contains("error")) throw std::runtime_error(r["error"].get<std::string>());
  return r;
}
}  // namespace

nlohmann::json bench_scene(int objects) {
  namespace fs = std::filesystem;
  if (objects < 10 || objects > limits::kMaxSceneObjects)
    throw InputError("<options>", "objects",
                     "must be 10.." + std::to_string(limits::kMaxSceneObjects) + " (the scene object limit, docs/limits.md)");
  const fs::path tmp = fs::temp_directory_path() / ("sltwin-bench-scene-" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  nlohmann::json j;
  try {
    // Both files first: one beyond the scene file limit is refused before any is loaded.
    auto write = [&](int n) {
      const fs::path f = tmp / ("planes_" + std::to_string(n) + ".yaml");
      const std::string text = many_planes_scene(n);
      if (std::int64_t(text.size()) > file_size_limit(FileKind::yaml))
        throw InputError("<options>", "objects",
                         std::to_string(n) + " generated objects take " + std::to_string(text.size() >> 20) +
                             " MiB of YAML, beyond the scene file limit of " +
                             std::to_string(file_size_limit(FileKind::yaml) >> 20) + " MiB (docs/limits.md); about " +
                             std::to_string(std::int64_t(double(n) * double(file_size_limit(FileKind::yaml)) / double(text.size()))) +
                             " fit");
      std::ofstream(f, std::ios::binary) << text;
      return std::pair<fs::path, double>{f, double(text.size()) / (1 << 20)};
    };
    const auto full_file = write(objects), base_file = write(objects / 10);
    auto run = [&](const std::pair<fs::path, double>& f) {
      nlohmann::json r = time_scene_load(f.first.string());
      r["file_mb"] = f.second;
      return r;
    };
    const nlohmann::json base = run(base_file), full = run(full_file);
    j["benchmark"] = "scene";
    j["objects"] = objects;
    j["load"] = full;
    j["baseline"] = base;
    // 1 for a loader linear in the object count, 10 for a quadratic one.
    j["time_per_object_ratio"] = (full["load_s"].get<double>() / objects) / (base["load_s"].get<double>() / (objects / 10));
    j["targets"] = {{"objects", 100000}, {"load_s", 10}, {"peak_rss_mb", 1024}};
    j["note"] = "load_scene() of a generated scene of small planes (unique names and poses, four library materials) in a "
                "fresh process each; baseline: the same at a tenth of the objects; time_per_object_ratio: load time per "
                "object against the baseline's (1 when loading is linear in the object count)";
  } catch (...) {
    fs::remove_all(tmp);
    throw;
  }
  fs::remove_all(tmp);
  return j;
}
#endif

}  // namespace sltwin::app
