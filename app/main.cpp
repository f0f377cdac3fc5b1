// sltwin: the command line. Parsing and orchestration only; the work lives in the libraries.
#include <CLI/CLI.hpp>
#include <malloc.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

#include "sltwin/calib/stereo.h"
#include "bench.h"
#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
#include "sltwin/core/progress.h"
#include "sltwin/core/stack.h"
#include "sltwin/eval/eval.h"
#include "sltwin/recon/recon.h"
#ifdef SLTWIN_HAVE_SIM
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"
#endif

namespace fs = std::filesystem;
using namespace sltwin;

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

struct ReconArgs {
  std::string stack, out, calib, subpixel = "parabola";
  std::vector<double> range;
  int threads = 0;
  recon::ReconOptions opt;
};

void add_recon_options(CLI::App* c, ReconArgs& a) {
  c->add_option("--range", a.range, "working range NEAR FAR in metres (sets the disparity window)")
      ->expected(2);
  c->add_option("--min-score", a.opt.min_score, "reject matches with a lower ZNCC")->capture_default_str();
  c->add_option("--min-modulation", a.opt.min_modulation_dn, "temporal std (DN) below which a pixel is invalid")
      ->capture_default_str();
  c->add_option("--median", a.opt.median_taps, "1D median taps (odd; 1 disables)")->capture_default_str();
  c->add_option("--lr-tolerance", a.opt.lr_max_diff_px, "left-right check tolerance (px)")->capture_default_str();
  c->add_option("--subpixel", a.subpixel, "peak refinement: parabola | equiangular | cosine")->capture_default_str();
  c->add_option("--engine", a.opt.engine, "ZNCC engine: fast | reference")->capture_default_str();
  c->add_option("--isa", a.opt.isa, "fast engine ISA: auto | avx512 | avx2 | portable")->capture_default_str();
  c->add_flag("--no-fuse{false}", a.opt.fuse,
              "fast engine: rectify into a full normalised stack first instead of row by row inside the search");
  c->add_option("--rectify-alpha", a.opt.rectify.alpha, "cv::stereoRectify free scaling (0..1)")
      ->capture_default_str();
}

#ifdef SLTWIN_HAVE_SIM
// "object: material" for the report.
std::string materials_line(const scenes::Scene& scene) {
  std::string out;
  for (const auto& o : scene.objects) out += (out.empty() ? "" : ", ") + o.name + ": " + o.material;
  return out;
}
#endif

void finish_recon_options(ReconArgs& a) {
  if (!a.range.empty()) {
    a.opt.z_min_m = a.range[0];
    a.opt.z_max_m = a.range[1];
  }
  a.opt.threads = a.threads;
  a.opt.subpixel = recon::parse_subpixel(a.subpixel);
  a.opt.check();
}

struct ReconRun {
  recon::ReconResult result;
  calib::StereoCalibration calib;
  double seconds = 0;
};

ReconRun run_recon(const fs::path& stack_dir, const std::string& calib_file, const recon::ReconOptions& opt) {
  const fs::path cal = calib_file.empty() ? stack_dir / "calib.yaml" : fs::path(calib_file);
  ReconRun r;
  r.calib = calib::read_calibration(cal);
  const Stack stack = read_stack(stack_dir);
  const auto t0 = std::chrono::steady_clock::now();
  r.result = recon::reconstruct(stack, r.calib, opt);
  r.seconds = seconds_since(t0);
  return r;
}

nlohmann::json provenance(const fs::path& stack_dir, const std::string& calib_file) {
  return {{"stack", fs::absolute(stack_dir).string()},
          {"calib", calib_file.empty() ? fs::absolute(stack_dir / "calib.yaml").string() : calib_file}};
}

void print_eval_table(const nlohmann::json& e) {
  auto num = [&](const char* k, const char* unit) {
    if (!e.contains(k)) return;
    std::printf("  %-26s %12.4f %s\n", k, e[k].get<double>(), unit);
  };
  num("coverage", "");
  num("depth_bias_mm", "mm");
  num("depth_rmse_mm", "mm");
  num("depth_error_std_mm", "mm");
  num("plane_fit_rms_mm", "mm");
  num("outlier_fraction", "");
  num("disparity_bias_px", "px");
  num("disparity_rms_px", "px");
  std::printf("  %-26s %12.4f px\n", "pixel_locking_max", e["pixel_locking"]["max_abs_bin_mean_px"].get<double>());
}

#ifdef SLTWIN_HAVE_SIM
std::string fmt(double v, int prec = 4) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(prec);
  s << v;
  return s.str();
}
#endif

}  // namespace

int main(int argc, char** argv) {
  // Keep freed buffers in the heap instead of returning them to the kernel: the pipeline
  // reallocates the same sizes for every stack, and first-touch page faults of fresh memory
  // cost more than the reconstruction itself on some virtual machines (45 ms per 16 MB seen).
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  CLI::App app{"sltwin: digital twin of a compact interferometric active-stereo 3D camera"};
  app.require_subcommand(1);
  app.fallthrough();
  bool quiet = false;
  app.add_flag("-q,--quiet", quiet, "no progress output");

#ifdef SLTWIN_HAVE_SIM
  std::string scene_file, render_out;
  std::uint64_t seed = 0;
  int render_threads = 0;
  auto* render = app.add_subcommand("render", "render a scene into a Stack directory");
  render->add_option("scene", scene_file, "scene YAML")->required();
  render->add_option("--out", render_out, "output Stack directory")->required();
  auto* seed_opt = render->add_option("--seed", seed, "capture seed (overrides the scene's)");
  render->add_option("--threads", render_threads, "worker threads (0 = all); output does not depend on it");
#endif

  ReconArgs ra;
  auto* rec = app.add_subcommand("reconstruct", "reconstruct a Stack into a point cloud and depth map");
  rec->add_option("stack", ra.stack, "Stack directory")->required();
  rec->add_option("--out", ra.out, "output directory")->required();
  rec->add_option("--calib", ra.calib, "calibration (OpenCV YAML); default STACK/calib.yaml");
  rec->add_option("--threads", ra.threads, "worker threads (0 = all)");
  add_recon_options(rec, ra);

  std::string eval_recon, eval_truth;
  bool eval_json = false;
  auto* ev = app.add_subcommand("eval", "compare a reconstruction with a simulated stack's ground truth");
  ev->add_option("recon", eval_recon, "reconstruction directory")->required();
  ev->add_option("--truth", eval_truth, "Stack directory holding truth/")->required();
  ev->add_flag("--json", eval_json, "print one JSON object");

  ReconArgs ba;
  int bench_repeats = 15;
  bool bench_json = false;
  auto* bench = app.add_subcommand("bench", "benchmarks (JSON output)");
  auto* bench_recon = bench->add_subcommand("recon", "time the reconstruction pipeline on a stack");
  bench->require_subcommand(1);
  bench_recon->add_option("--stack", ba.stack, "Stack directory (default: render scenes/plane_600mm.yaml)");
  bench_recon->add_option("--repeats", bench_repeats, "timed runs after 2 warm-up runs")->capture_default_str();
  bench_recon->add_option("--threads", ba.threads, "worker threads (0 = all)");
  bench_recon->add_option("--isa", ba.opt.isa, "auto | avx512 | avx2 | portable")->capture_default_str();
  bench_recon->add_flag("--json", bench_json, "print JSON only");
  auto* bench_scale = bench->add_subcommand("scaling", "ZNCC time against resolution, disparities and frames");
  bench_scale->add_option("--isa", ba.opt.isa, "auto | avx512 | avx2 | portable")->capture_default_str();
  bench_scale->add_option("--threads", ba.threads, "worker threads (0 = all)");
  bench_scale->add_option("--repeats", bench_repeats, "timed runs per case")->capture_default_str();
  bench_scale->add_flag("--json", bench_json, "print JSON only");
  auto* bench_sub = bench->add_subcommand("subpixel", "compare subpixel methods on rendered ground truth");
  bench_sub->add_flag("--json", bench_json, "print JSON only");
#ifdef SLTWIN_HAVE_SIM
  std::string bench_scene;
  int render_repeats = 3;
  auto* bench_rend = bench->add_subcommand("render", "render time of a stack with each effect switched on");
  bench_rend->add_option("--scene", bench_scene, "scene (default: scenes/satellite_mockup.yaml)");
  bench_rend->add_option("--repeats", render_repeats, "renders per variant")->capture_default_str();
  bench_rend->add_option("--threads", ba.threads, "worker threads (0 = all)");
  bench_rend->add_flag("--json", bench_json, "print JSON only");
#endif

#ifdef SLTWIN_HAVE_SIM
  std::string demo_out = "results/demo", demo_scene;
  ReconArgs da;
  auto* demo = app.add_subcommand("demo", "render the default scene, reconstruct, evaluate, report");
  demo->add_option("--out", demo_out, "output directory")->capture_default_str();
  demo->add_option("--scene", demo_scene, "scene (default: scenes/satellite_mockup.yaml)");
  demo->add_option("--threads", da.threads, "worker threads (0 = all)");
#endif

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  }
  set_progress_enabled(!quiet);

  try {
#ifdef SLTWIN_HAVE_SIM
    if (render->parsed()) {
      scenes::Scene scene = scenes::load_scene(scene_file);
      if (*seed_opt) scene.seed = seed;
      const auto t0 = std::chrono::steady_clock::now();
      sim::RenderOptions ro;
      ro.threads = render_threads;
      const sim::RenderResult r = sim::render(scene, ro);
      sim::write_stack(render_out, scene, r);
      std::fprintf(stderr, "rendered %zu frame pairs, exposure %.3f ms, in %.2f s -> %s\n", r.left.size(),
                   r.meta.exposure_s * 1e3, seconds_since(t0), render_out.c_str());
      return 0;
    }
    if (demo->parsed()) {
      if (demo_scene.empty()) demo_scene = scenes::scenes_dir() + "/satellite_mockup.yaml";
      finish_recon_options(da);
      const scenes::Scene scene = scenes::load_scene(demo_scene);
      OutputDir out(demo_out);
      auto t0 = std::chrono::steady_clock::now();
      sim::RenderOptions ro;
      ro.threads = da.threads;
      const sim::RenderResult r = sim::render(scene, ro);
      sim::write_stack(out / "stack", scene, r);
      const double t_render = seconds_since(t0);
      const ReconRun rr = run_recon(out / "stack", "", da.opt);
      recon::write_recon_files(out.tmp(), rr.result, rr.calib, da.opt, provenance(demo_out + "/stack", ""));
      const nlohmann::json e = eval::evaluate(out.tmp(), out / "stack");
      write_json(out / "eval.json", e);
      // Quick looks for a report: a raw frame, the depth map and the signed depth error.
      write_preview_png(out / "preview_left_000.png", r.left[0], (1 << r.meta.bit_depth) - 1);
      const ImageF& depth = rr.result.depth;
      float zlo = 1e9f, zhi = 0.f;
      for (float z : depth.data)
        if (z > 0) zlo = std::min(zlo, z), zhi = std::max(zhi, z);
      write_colormap_png(out / "preview_depth.png", depth, zlo, zhi);
      ImageF err(depth.width, depth.height, std::nanf(""));
      for (std::size_t i = 0; i < err.size(); ++i)
        if (depth.data[i] > 0 && r.truth[0].valid.data[i]) err.data[i] = 1e3f * (depth.data[i] - r.truth[0].depth.data[i]);
      write_colormap_png(out / "preview_error_pm0.5mm.png", err, -0.5f, 0.5f, std::nanf(""));
      std::ostringstream md;
      md << "# sltwin demo\n\n"
         << "Scene: `" << demo_scene << "` (" << scene.objects.size() << " objects, seed " << scene.seed << ")\n\n"
         << "| what | value |\n|---|---|\n"
         << "| frames | " << r.left.size() << " pairs, " << r.meta.width << "x" << r.meta.height << " px, "
         << r.meta.bit_depth << " bit |\n"
         << "| materials | " << materials_line(scene) << " |\n"
         << "| effects | speckle " << (scene.render.speckle ? "on" : "off") << ", sun "
         << (scene.sun.enabled ? scene.sun.spectrum : std::string("off")) << ", "
         << (scene.rig.telecentric ? "telecentric" : "non-telecentric") << " lens, laser "
         << fmt(r.meta.wavelength_m * 1e9, 2) << " nm |\n"
         << "| exposure (auto) | " << fmt(r.meta.exposure_s * 1e3, 3) << " ms, frame period "
         << fmt(r.meta.frame_period_s * 1e3, 1) << " ms |\n"
         << "| render wall time | " << fmt(t_render, 2) << " s |\n"
         << "| reconstruct wall time | " << fmt(rr.seconds, 2) << " s (" << rr.result.engine << ", "
         << rr.result.counts["n_disp"].get<int>() << " disparities) |\n"
         << "| coverage | " << fmt(e["coverage"].get<double>()) << " |\n"
         << "| depth bias | " << fmt(e["depth_bias_mm"].get<double>()) << " mm |\n"
         << "| depth RMSE | " << fmt(e["depth_rmse_mm"].get<double>()) << " mm |\n"
         << "| outliers (> " << e["outlier_threshold_mm"].get<double>() << " mm) | "
         << fmt(100 * e["outlier_fraction"].get<double>(), 3) << " % |\n"
         << "| disparity error | bias " << fmt(e["disparity_bias_px"].get<double>()) << " px, RMS "
         << fmt(e["disparity_rms_px"].get<double>()) << " px |\n"
         << "| pixel-locking (worst bin mean) | " << fmt(e["pixel_locking"]["max_abs_bin_mean_px"].get<double>())
         << " px |\n\n"
         << "Files: `stack/` (the Stack: stack.json, calib.yaml, left/, right/, truth/), `cloud.ply` "
            "(organized, left-camera frame, m), `depth.exr` (z on the raw left grid, m), `disparity.exr`, "
            "`score.exr`, `recon.json` (timings, counts, rectification), `eval.json`; previews "
            "`preview_left_000.png`, `preview_depth.png` (turbo, near to far), `preview_error_pm0.5mm.png` "
            "(depth error, turbo over -0.5..+0.5 mm; black: not covered or no single true depth).\n";
      write_text_atomic(out / "report.md", md.str());
      out.commit();
      std::printf("%s", md.str().c_str());
      std::fprintf(stderr, "wrote %s\n", demo_out.c_str());
      return 0;
    }
#endif
    if (rec->parsed()) {
      finish_recon_options(ra);
      const ReconRun r = run_recon(ra.stack, ra.calib, ra.opt);
      recon::write_recon(ra.out, r.result, r.calib, ra.opt, provenance(ra.stack, ra.calib));
      std::fprintf(stderr, "reconstructed %ld points in %.2f s -> %s\n", r.result.counts["points"].get<long>(),
                   r.seconds, ra.out.c_str());
      return 0;
    }
    if (bench_recon->parsed()) {
      finish_recon_options(ba);
      if (bench_repeats < 1) throw InputError("<options>", "repeats", "must be >= 1");
      Stack stack;
      calib::StereoCalibration cal;
      if (!ba.stack.empty()) {
        cal = calib::read_calibration(fs::path(ba.stack) / "calib.yaml");
        stack = read_stack(ba.stack);
      } else {
#ifdef SLTWIN_HAVE_SIM
        const scenes::Scene scene = scenes::load_scene(scenes::scenes_dir() + "/plane_600mm.yaml");
        sim::RenderOptions ro;
        ro.progress = false;
        sim::RenderResult r = sim::render(scene, ro);
        stack.meta = r.meta;
        stack.left = std::move(r.left);
        stack.right = std::move(r.right);
        cal = r.calib;
        r = sim::RenderResult{};
        malloc_trim(0);  // the renderer's freed memory back to the system: peak RSS measures the pipeline
#else
        throw InputError("<options>", "stack", "built without the simulator: give --stack DIR");
#endif
      }
      const nlohmann::json j = app::bench_recon(stack, cal, ba.opt, bench_repeats);
      std::printf("%s\n", j.dump(bench_json ? -1 : 2).c_str());
      return 0;
    }
    if (bench_scale->parsed()) {
      if (bench_repeats < 1) throw InputError("<options>", "repeats", "must be >= 1");
      std::printf("%s\n", app::bench_scaling(ba.opt.isa, ba.threads, bench_repeats).dump(bench_json ? -1 : 2).c_str());
      return 0;
    }
#ifdef SLTWIN_HAVE_SIM
#ifdef SLTWIN_HAVE_SIM
    if (bench_rend->parsed()) {
      if (render_repeats < 1) throw InputError("<options>", "repeats", "must be >= 1");
      if (bench_scene.empty()) bench_scene = scenes::scenes_dir() + "/satellite_mockup.yaml";
      std::printf("%s\n", app::bench_render(bench_scene, ba.threads, render_repeats).dump(bench_json ? -1 : 2).c_str());
      return 0;
    }
#endif
    if (bench_sub->parsed()) {
      std::printf("%s\n", app::bench_subpixel().dump(bench_json ? -1 : 2).c_str());
      return 0;
    }
#endif
    if (ev->parsed()) {
      const nlohmann::json e = eval::evaluate(eval_recon, eval_truth);
      if (eval_json) {
        std::printf("%s\n", e.dump(2).c_str());
      } else {
        std::printf("%s vs %s\n", eval_recon.c_str(), eval_truth.c_str());
        print_eval_table(e);
      }
      return 0;
    }
  } catch (const InputError& e) {
    std::fprintf(stderr, "sltwin: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "sltwin: internal error: %s\n", e.what());
    return 1;
  }
  return 2;
}
