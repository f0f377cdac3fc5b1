// sltwin: the command line. Parsing and orchestration only; the work lives in the libraries.
#include <CLI/CLI.hpp>
#include <Eigen/Geometry>
#include <malloc.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>

#include "sltwin/calib/stereo.h"
#include "bench.h"
#include "calibrate.h"
#include "localize.h"
#ifdef SLTWIN_HAVE_SIM
#include "dataset.h"
#include "fidelity.h"
#include "study.h"
#include "study_core.h"
#endif
#include "track.h"
#include "live.h"
#include "cli_values.h"
#include "signals.h"
#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
#include "sltwin/core/progress.h"
#include "sltwin/core/rng.h"
#include "sltwin/mesh/mesh.h"
#include "sltwin/pose/icp.h"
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
  CLI::Option* margin_opt = nullptr;
};

void add_recon_options(CLI::App* c, ReconArgs& a) {
  c->add_option("--range", a.range, "working range NEAR FAR in metres (sets the disparity window)")
      ->expected(2)
      ->check(app::cli::number(0, 1e6, true, false));
  c->add_option("--min-score", a.opt.min_score, "reject matches with a lower ZNCC")
      ->capture_default_str()
      ->check(app::cli::number(-1, 1, true, true));
  c->add_option("--min-modulation", a.opt.min_modulation_dn, "temporal std (DN) below which a pixel is invalid")
      ->capture_default_str()
      ->check(app::cli::number(0, 65535));
  c->add_option("--median", a.opt.median_taps, "1D median taps (odd; 1 disables)")
      ->capture_default_str()
      ->transform(app::cli::integer(1, 63, "odd"));
  c->add_option("--lr-tolerance", a.opt.lr_max_diff_px, "left-right check tolerance (px)")
      ->capture_default_str()
      ->transform(app::cli::integer(0, 16384));
  c->add_option("--subpixel", a.subpixel, "peak refinement: parabola | equiangular | cosine")->capture_default_str();
  c->add_option("--engine", a.opt.engine, "ZNCC engine: fast | reference")->capture_default_str();
  c->add_option("--isa", a.opt.isa, "fast engine ISA: auto | avx512 | avx2 | portable")->capture_default_str();
  c->add_flag("--no-fuse{false}", a.opt.fuse,
              "fast engine: rectify into a full normalised stack first instead of row by row inside the search");
  c->add_option("--rectify-alpha", a.opt.rectify.alpha, "cv::stereoRectify free scaling (0..1; -1: OpenCV's default)")
      ->capture_default_str()
      ->check(app::cli::rectify_alpha());
  c->add_option("--normalize", a.opt.normalize,
                "temporal normalisation per pixel: stack (one mean and norm over all frames) or group (per commanded "
                "fringe frequency, each group on its own; docs/limits.md)")
      ->capture_default_str();
  c->add_flag("--allow-ambiguous", a.opt.allow_ambiguous,
              "accept a disparity window longer than the pattern code's unique window, rejecting matches whose second "
              "ZNCC peak comes within --ambiguity-margin of the first (docs/limits.md)");
  a.margin_opt = c->add_option("--ambiguity-margin", a.opt.ambiguity_margin,
                               "with --allow-ambiguous: reject a match whose second peak scores above best - this")
                     ->capture_default_str()
                     ->check(app::cli::number(0, 1, true, false));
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
    if (!(a.range[1] > a.range[0]))
      throw InputError("<options>", "--range", "expected NEAR FAR with 0 < NEAR < FAR (metres)");
    a.opt.z_min_m = a.range[0];
    a.opt.z_max_m = a.range[1];
  }
  // What the window check names: the range option and the calibration file.
  a.opt.range_file = "<options>";
  a.opt.range_field = "--range";
  a.opt.calib_file = !a.calib.empty() ? a.calib : !a.stack.empty() ? (fs::path(a.stack) / "calib.yaml").string() : "calib.yaml";
  if (!a.stack.empty()) a.opt.stack_file = (fs::path(a.stack) / "stack.json").string();
  a.opt.threads = a.threads;
  a.opt.subpixel = recon::parse_subpixel(a.subpixel);
  if (a.margin_opt && *a.margin_opt && !a.opt.allow_ambiguous)
    throw InputError("<options>", "--ambiguity-margin", "applies only with --allow-ambiguous (gross-error detection)");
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
  if (r.calib.left.width != stack.meta.width || r.calib.left.height != stack.meta.height)
    throw_input(cal.string(), "image_size",
                "the calibration is for " + std::to_string(r.calib.left.width) + "x" +
                    std::to_string(r.calib.left.height) + " px but the stack " + stack_dir.string() + " holds " +
                    std::to_string(stack.meta.width) + "x" + std::to_string(stack.meta.height) + " px images");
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

// A sigma of the pose JSON, which holds null where the covariance is unbounded.
std::string sigma_text(const nlohmann::json& v, int prec) {
  if (!v.is_number()) return "unbounded";
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(prec);
  s << v.get<double>();
  return s.str();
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

#ifdef SLTWIN_HAVE_SIM
// The plan/point/merge options shared by `study` and `dataset` (docs/cluster.md).
struct WorkFlags {
  std::string plan, merge, status, resubmit;
  std::vector<std::string> run_point;
  void add(CLI::App* c, const std::string& what, const std::string& outputs) {
    c->add_option("--plan", plan, "write the plan (DIR/plan.json) and stop");
    c->add_option("--run-point", run_point, "DIR K: compute " + what + " K of the plan in DIR (a finished one is left alone)")->expected(2);
    c->add_option("--merge", merge, "write " + outputs + " from the plan's finished " + what + "s");
    c->add_option("--status", status, "done, failed and pending counts of the plan in DIR, from its " + what + " files");
    c->add_option("--resubmit-failed", resubmit, "run the failed and missing " + what + "s of the plan in DIR again");
  }
  app::WorkMode mode(std::string* dir, long* point) const {
    const int n = !plan.empty() + !run_point.empty() + !merge.empty() + !status.empty() + !resubmit.empty();
    if (n > 1) throw InputError("<args>", "--plan", "--plan, --run-point, --merge, --status and --resubmit-failed exclude each other");
    if (!run_point.empty()) {
      *dir = run_point[0];
      char* end = nullptr;
      *point = std::strtol(run_point[1].c_str(), &end, 10);
      if (run_point[1].empty() || *end) throw InputError("<args>", "--run-point", "K must be an index, not '" + run_point[1] + "'");
      return app::WorkMode::run_point;
    }
    const std::pair<const std::string*, app::WorkMode> modes[] = {
        {&plan, app::WorkMode::plan}, {&merge, app::WorkMode::merge}, {&status, app::WorkMode::status}, {&resubmit, app::WorkMode::resubmit}};
    for (const auto& [d, m] : modes)
      if (!d->empty()) {
        *dir = *d;
        return m;
      }
    return app::WorkMode::run;
  }
};
#endif

int run_cli(int argc, char** argv) {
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
  auto* seed_opt = render->add_option("--seed", seed, "capture seed (overrides the scene's)")->transform(app::cli::seed());
  render->add_option("--threads", render_threads, "worker threads (0 = all); output does not depend on it")
      ->transform(app::cli::threads());
#endif

  ReconArgs ra;
  auto* rec = app.add_subcommand("reconstruct", "reconstruct a Stack into a point cloud and depth map");
  rec->add_option("stack", ra.stack, "Stack directory")->required();
  rec->add_option("--out", ra.out, "output directory")->required();
  rec->add_option("--calib", ra.calib, "calibration (OpenCV YAML); default STACK/calib.yaml")->check(app::cli::input_file(FileKind::calibration));
  rec->add_option("--threads", ra.threads, "worker threads (0 = all)")->transform(app::cli::threads());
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
  app::CalibrateArgs ca;
  auto* calib_cmd = app.add_subcommand("calibrate", "Zhang stereo calibration from board images (real or rendered)");
  calib_cmd->add_option("images", ca.images, "IMAGES_DIR with left/*.png and right/*.png (same names)");
  calib_cmd->add_option("--board", ca.board, "board YAML (calib/boards/)")->check(app::cli::input_file(FileKind::yaml))->required();
  calib_cmd->add_option("--out", ca.out, "calibration to write (OpenCV YAML); calib_report.json goes beside it")->required();
  calib_cmd->add_option("--render", ca.render_rig, "render the views from this camera definition first");
  calib_cmd->add_option("--truth", ca.truth, "true calibration to compare with (default with --render: the rig's)")->check(app::cli::input_file(FileKind::calibration));
  calib_cmd->add_option("--views", ca.views, "rendered views")->capture_default_str()->transform(app::cli::integer(5, 500));
  calib_cmd->add_option("--seed", ca.seed, "pose set and capture seed")->capture_default_str()->transform(app::cli::seed());
  calib_cmd->add_option("--range", ca.range, "board depths NEAR FAR for rendered views (m)")
      ->expected(2)
      ->check(app::cli::number(0, 1e3, true, false));
  calib_cmd->add_option("--max-tilt", ca.max_tilt_deg, "largest board tilt of rendered views (deg)")
      ->capture_default_str()
      ->check(app::cli::number(0, 80, false, true));
  calib_cmd->add_flag("--zero-k3", ca.zero_k3, "hold k3 at 0");
  calib_cmd->add_flag("--zero-tangential", ca.zero_tangential, "hold p1, p2 at 0");
  calib_cmd->add_option("--threads", ca.threads, "worker threads (0 = all)")->transform(app::cli::threads());

  // The ICP options localize and track share.
  auto add_icp_options = [](CLI::App* c, auto& a) {
    c->add_option("--spacing-mm", a.spacing_mm, "model sampling spacing")->capture_default_str()->check(app::cli::number(0.1, 100));
    c->add_option("--voxel-mm", a.voxel_mm, "scene voxel size (0 keeps every point)")->capture_default_str()->check(app::cli::number(0, 1000));
    c->add_option("--margin-mm", a.crop_margin_mm, "crop margin beyond the model's bounding sphere")
        ->capture_default_str()
        ->check(app::cli::number(0, 1e4));
    c->add_option("--max-distance-mm", a.max_distance_mm, "largest correspondence distance")
        ->capture_default_str()
        ->check(app::cli::number(0, 1000, true, false));
  };
  app::LocalizeArgs la;
  auto* loc = app.add_subcommand("localize", "6DOF pose of a known object in a reconstruction (point-to-plane ICP)");
  loc->add_option("recon", la.recon, "reconstruction directory (cloud.ply)")->required();
  loc->add_option("--model", la.model, "object mesh, glTF 2.0 in metres")->check(app::cli::input_file(FileKind::gltf))->required();
  loc->add_option("--init", la.init, "initial scene_from_model (JSON 4x4, left-camera frame)")->check(app::cli::input_file(FileKind::json))->required();
  loc->add_option("--out", la.out, "pose.json to write")->required();
  add_icp_options(loc, la);
  loc->add_option("--min-score", la.min_score, "drop points with a lower ZNCC score")->capture_default_str()->check(app::cli::number(-1, 1));
  loc->add_option("--kernel", la.kernel, "robust kernel: tukey | huber | none")->capture_default_str();
  loc->add_option("--threads", la.threads, "worker threads (0 = all); the result does not depend on it")
      ->transform(app::cli::threads());

  app::TrackArgs ta;
  auto* trk = app.add_subcommand("track", "follow a known object through a sequence of stacks or reconstructions");
  trk->add_option("inputs", ta.inputs, "Stack directories (reconstructed on the fly) or reconstruction directories, in time order")
      ->required();
  trk->add_option("--model", ta.model, "object mesh, glTF 2.0 in metres")->check(app::cli::input_file(FileKind::gltf))->required();
  trk->add_option("--init", ta.init, "initial scene_from_model of the first frame (JSON 4x4, left-camera frame)")->check(app::cli::input_file(FileKind::json))->required();
  trk->add_option("--out", ta.out, "track.csv to write (track.json, the summary, goes beside it)")->required();
  trk->add_option("--calib", ta.calib, "calibration for stacks (default STACK/calib.yaml)")->check(app::cli::input_file(FileKind::calibration));
  trk->add_option("--truth-object", ta.truth_object, "object name in rendered truth to compare with (default: the first)");
  trk->add_flag("--constant-velocity,!--hold", ta.constant_velocity, "predict with the last velocity (default) or hold the last pose");
  add_icp_options(trk, ta);
  trk->add_option("--max-rmse-mm", ta.max_rmse_mm, "gate: largest accepted point-to-plane RMSE")
      ->capture_default_str()
      ->check(app::cli::number(0, 1000, true, false));
  trk->add_option("--min-inliers", ta.min_inliers, "gate: fewest accepted inliers")
      ->capture_default_str()
      ->transform(app::cli::integer(6, 100000000));
  trk->add_option("--min-inlier-fraction", ta.min_inlier_fraction, "gate: fewest inliers per cropped scene point")
      ->capture_default_str()
      ->check(app::cli::number(0, 1));
  trk->add_option("--min-score", ta.min_score, "drop points with a lower ZNCC score")->capture_default_str()->check(app::cli::number(-1, 1));
  trk->add_option("--kernel", ta.kernel, "robust kernel: tukey | huber | none")->capture_default_str();
  trk->add_option("--threads", ta.threads, "worker threads (0 = all); the result does not depend on it")
      ->transform(app::cli::threads());

  // The hardware path: capture one stack, or capture and reconstruct continuously.
  app::SourceArgs src_args;
  auto add_source_options = [&](CLI::App* c) {
    c->add_option("--source", src_args.source, "genicam:ADDR_LEFT,ADDR_RIGHT | replay:DIR[,DIR...] | sim:SCENE.yaml")->required();
    c->add_option("--projector", src_args.projector, "sim | mems:HOST:PORT (genicam only)")->capture_default_str();
    c->add_option("--rig", src_args.rig, "rig file with the pattern sequence and wavelength (default calib/prototype.yaml)");
    c->add_option("--pixel-format", src_args.genicam.pixel_format, "Mono8 | Mono12 | Mono16")->capture_default_str();
    c->add_option("--exposure-us", src_args.exposure_us, "exposure per frame (us)")->capture_default_str()->check(app::cli::number(1, 1e6));
    c->add_option("--gain", src_args.genicam.gain, "camera gain feature value")->capture_default_str()->check(app::cli::number(0, 48));
    c->add_option("--trigger", src_args.genicam.trigger, "software | line (the projector drives Line0)")->capture_default_str();
    c->add_option("--frame-timeout-ms", src_args.frame_timeout_ms, "wait for a frame after its trigger")
        ->capture_default_str()
        ->check(app::cli::number(0, 60000, true, false));
    c->add_option("--pair-tolerance-ms", src_args.pair_tolerance_ms, "largest arrival difference within a pair")
        ->capture_default_str()
        ->check(app::cli::number(0, 1000, true, false));
    c->add_option("--frame-retries", src_args.genicam.frame_retries, "re-triggers of a failed frame")
        ->capture_default_str()
        ->transform(app::cli::integer(0, 10));
    c->add_option("--reconnect-tries", src_args.genicam.reconnect_tries, "reopenings of a camera that stopped answering")
        ->capture_default_str()
        ->transform(app::cli::integer(0, 10));
    c->add_option("--packet-size", src_args.genicam.packet_size, "GVSP packet size in bytes (0: negotiated)")
        ->capture_default_str()
        ->transform(app::cli::integer(0, 9000, "0: negotiated, else at least 576"));
    c->add_option("--threads", src_args.threads, "worker threads for sim (0 = all)")->transform(app::cli::threads());
  };
  std::string capture_out, capture_calib;
  auto* cap = app.add_subcommand("capture", "capture one Stack from cameras (or replay, or the renderer), written as the renderer writes one");
  add_source_options(cap);
  cap->add_option("--out", capture_out, "Stack directory to write (atomically)")->required();
  cap->add_option("--calib", capture_calib, "calibration to store with the stack as calib.yaml")->check(app::cli::input_file(FileKind::calibration));
  app::LiveArgs live_args;
  ReconArgs lra;
  auto* live_cmd = app.add_subcommand("live", "capture and reconstruct continuously; prints each stage's rate and latency");
  add_source_options(live_cmd);
  live_cmd->add_option("--calib", live_args.calib, "calibration (default: each replayed stack's calib.yaml)")->check(app::cli::input_file(FileKind::calibration));
  live_cmd->add_option("--out", live_args.out, "directory for the written results (OUT/NNNNNN/)");
  live_cmd->add_option("--every", live_args.every, "write every Nth reconstruction (0: none)")
      ->capture_default_str()
      ->transform(app::cli::integer(0, std::numeric_limits<int>::max()));
  live_cmd->add_option("--count", live_args.count, "stop after this many stacks (0: until the source ends or Ctrl-C)")
      ->capture_default_str()
      ->transform(app::cli::integer(0, std::numeric_limits<int>::max()));
  live_cmd->add_option("--model", live_args.model, "localize and track this object (glTF 2.0, metres), with `sltwin track`'s defaults")->check(app::cli::input_file(FileKind::gltf));
  live_cmd->add_option("--init", live_args.init, "its initial scene_from_model (JSON 4x4, left-camera frame)")->check(app::cli::input_file(FileKind::json));
  add_recon_options(live_cmd, lra);
  int emu_port = 0;
  double emu_settle_ms = 2;
  auto* emu = app.add_subcommand("mems-emulator", "serve the mems projector protocol on 127.0.0.1 (for trying capture without hardware)");
  emu->add_option("--port", emu_port, "TCP port (0: any free one, printed)")->capture_default_str()->transform(app::cli::integer(0, 65535));
  emu->add_option("--settle-ms", emu_settle_ms, "the mirror's settle time per move")->capture_default_str()->check(app::cli::number(0, 1000));

  auto* bench = app.add_subcommand("bench", "benchmarks (JSON output)");
  auto* bench_recon = bench->add_subcommand("recon", "time the reconstruction pipeline on a stack");
  bench->require_subcommand(1);
  bench_recon->add_option("--stack", ba.stack, "Stack directory (default: render scenes/plane_600mm.yaml)");
  bench_recon->add_option("--repeats", bench_repeats, "timed runs after 2 warm-up runs")
      ->capture_default_str()
      ->transform(app::cli::integer(1, 10000));
  bench_recon->add_option("--threads", ba.threads, "worker threads (0 = all)")->transform(app::cli::threads());
  bench_recon->add_option("--isa", ba.opt.isa, "auto | avx512 | avx2 | portable")->capture_default_str();
  bench_recon->add_flag("--json", bench_json, "print JSON only");
  auto* bench_scale = bench->add_subcommand("scaling", "ZNCC time against resolution, disparities and frames");
  bench_scale->add_option("--isa", ba.opt.isa, "auto | avx512 | avx2 | portable")->capture_default_str();
  bench_scale->add_option("--threads", ba.threads, "worker threads (0 = all)")->transform(app::cli::threads());
  bench_scale->add_option("--repeats", bench_repeats, "timed runs per case")->capture_default_str()->transform(app::cli::integer(1, 10000));
  bench_scale->add_flag("--json", bench_json, "print JSON only");
  auto* bench_sub = bench->add_subcommand("subpixel", "compare subpixel methods on rendered ground truth");
  bench_sub->add_flag("--json", bench_json, "print JSON only");
  int icp_repeats = 21;
  auto* bench_icp_cmd = bench->add_subcommand("icp", "point-to-plane ICP against PCL on 20k points");
  bench_icp_cmd->add_option("--repeats", icp_repeats, "random starts timed per method")
      ->capture_default_str()
      ->transform(app::cli::integer(1, 10000));
  bench_icp_cmd->add_option("--threads", ba.threads, "worker threads (0 = all)")->transform(app::cli::threads());
  bench_icp_cmd->add_flag("--json", bench_json, "print JSON only");
#ifdef SLTWIN_HAVE_SIM
  std::string bench_scene;
  int render_repeats = 3;
  std::vector<int> render_variants;
  auto* bench_rend = bench->add_subcommand("render", "render time of a stack with each effect switched on");
  bench_rend->add_option("--scene", bench_scene, "scene (default: scenes/satellite_mockup.yaml)");
  bench_rend->add_option("--repeats", render_repeats, "renders per variant")->capture_default_str()->transform(app::cli::integer(1, 1000));
  bench_rend->add_option("--threads", ba.threads, "worker threads (0 = all)")->transform(app::cli::threads());
  bench_rend->add_option("--variants", render_variants, "variant indices to run, 0-4 (default: all)")
      ->delimiter(',')
      ->transform(app::cli::integer(0, 4));
  int scene_objects = 100000;
  auto* bench_scn = bench->add_subcommand("scene", "scene loading time and peak memory against the object count");
  bench_scn->add_option("--objects", scene_objects, "objects in the generated scene (the baseline has a tenth)")
      ->transform(app::cli::integer(10, 1000000))
      ->capture_default_str();
  bench_scn->add_flag("--json", bench_json, "print JSON only");
  bench_rend->add_flag("--json", bench_json, "print JSON only");
  std::string loop_scene;
  int loop_stacks = 5;
  auto* bench_loop = bench->add_subcommand("twin-loop", "render + reconstruct + localize per stack, in memory: stacks per second");
  bench_loop->add_option("--scene", loop_scene, "scene (default: scenes/satellite_mockup.yaml)")->check(app::cli::input_file(FileKind::yaml));
  bench_loop->add_option("--stacks", loop_stacks, "timed stacks per variant, after one warm-up")
      ->capture_default_str()
      ->transform(app::cli::integer(1, 1000));
  bench_loop->add_option("--threads", ba.threads, "worker threads (0 = all)")->transform(app::cli::threads());
  bench_loop->add_flag("--json", bench_json, "print JSON only");
#endif

#ifdef SLTWIN_HAVE_SIM
  std::string demo_out = "results/demo", demo_scene;
  ReconArgs da;
  app::StudyArgs sa;
  auto* study_cmd = app.add_subcommand(
      "study", "run a study (precision, motion, materials, trajectory, mockup, patterns, sweep): data.csv, summary.json, plots, report.html");
  study_cmd->add_option("NAME", sa.name, "study name: precision | motion | materials | trajectory | mockup | patterns | sweep")->required();
  study_cmd->add_option("CONFIG", sa.config, "study config YAML (scenes/studies/NAME.yaml holds the defaults)");
  study_cmd->add_option("--out", sa.out, "output directory (finished points in it are reused)");
  study_cmd->add_flag("--quick", sa.quick, "the small CI size (about a minute)");
  study_cmd->add_flag("--full", sa.full, "the full size where a study has one (trajectory: every capture, not one per 20 mm)");
  study_cmd->add_flag("--plots,!--no-plots", sa.plots, "draw the plots with /usr/bin/python3 and matplotlib (default on)");
  study_cmd->add_option("--threads", sa.threads, "worker threads (0 = all)")->transform(app::cli::threads());
  WorkFlags study_work;
  study_work.add(study_cmd, "point", "summary.json, the plots and the reports");
  study_cmd->add_flag("--allow-partial", sa.allow_partial, "--merge with points missing or failed");
  auto add_executor = [](CLI::App* c, app::ExecutorOptions& e) {
    c->add_option("--executor", e.kind, "local (a process pool here) | slurm (an sbatch array and a merge job)")->capture_default_str();
    c->add_option("--jobs", e.jobs, "local: worker processes (1: in this process)")->capture_default_str()->transform(app::cli::integer(1, 256));
    c->add_option("--partition", e.slurm.partition, "slurm: partition");
    c->add_option("--time", e.slurm.time, "slurm: time limit per task (sbatch --time)");
    c->add_option("--mem", e.slurm.mem, "slurm: memory per task (sbatch --mem)");
    c->add_option("--cpus-per-task", e.slurm.cpus_per_task, "slurm: CPUs per task (and its --threads)")
        ->capture_default_str()
        ->transform(app::cli::integer(1, 256));
    c->add_option("--max-parallel", e.slurm.max_parallel, "slurm: at most this many tasks at once (the %P of --array; 0: no limit)")
        ->transform(app::cli::integer(0, 1000000));
  };
  add_executor(study_cmd, sa.exec);
  app::DatasetArgs dsa;
  auto* dataset_cmd = app.add_subcommand("dataset", "render randomized scenes into Stack directories with truth and a manifest.jsonl");
  dataset_cmd->add_option("CONFIG", dsa.config, "dataset config YAML (scenes/datasets/default.yaml)");
  dataset_cmd->add_option("--out", dsa.out, "output directory (finished samples in it are kept)");
  dataset_cmd->add_option("--count", dsa.count, "number of samples")->transform(app::cli::integer(1, 1000000));
  dataset_cmd->add_flag("--quick", dsa.quick, "apply the config's quick: section (the CI size)");
  dataset_cmd->add_option("--threads", dsa.threads, "worker threads (0 = all)")->transform(app::cli::threads());
  WorkFlags dataset_work;
  dataset_work.add(dataset_cmd, "sample", "manifest.jsonl");
  add_executor(dataset_cmd, dsa.exec);
  app::FidelityArgs fa;
  auto* fidelity_cmd = app.add_subcommand("fidelity", "the twin against the paper: one row per paper figure from study outputs");
  fidelity_cmd->add_option("STUDY_DIR", fa.studies, "study output directories (with summary.json)")->required();
  fidelity_cmd->add_option("--out", fa.out, "output directory (report.html, report.md, fidelity.csv, fidelity.json)")->required();
  fidelity_cmd->add_option("--camera", fa.camera, "camera definition whose calibration is listed (default: calib/prototype.yaml)");
  auto* demo = app.add_subcommand("demo", "render the default scene, reconstruct, evaluate, report");
  demo->add_option("--out", demo_out, "output directory")->capture_default_str();
  demo->add_option("--scene", demo_scene, "scene (default: scenes/satellite_mockup.yaml)");
  demo->add_option("--threads", da.threads, "worker threads (0 = all)")->transform(app::cli::threads());
  bool demo_calibrate = true;
  demo->add_flag("--calibrate,!--no-calibrate", demo_calibrate,
                 "calibrate from rendered boards and reconstruct with the estimate (default on)");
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
      // A stack this build's reconstruction could not read is refused before it is rendered.
      recon::check_scene_window(calib::calibration_from_rig(scene.rig), scene.rig.z_min_m, scene.rig.z_max_m, scene_file);
      check_output(render_out, output_kinds::stack(), {scene_file});
      const auto t0 = std::chrono::steady_clock::now();
      app::warn_speckle_grid(scene);
      sim::RenderOptions ro;
      ro.threads = render_threads;
      const sim::RenderResult r = sim::render(scene, ro);
      sim::write_stack(render_out, scene, r);
      std::fprintf(stderr, "rendered %zu frame pairs, exposure %.3f ms, in %.2f s -> %s\n", r.left.size(),
                   r.meta.exposure_s * 1e3, seconds_since(t0), render_out.c_str());
      std::string stages;
      for (const auto& [k, v] : r.timings_ms.items()) stages += " " + k + " " + std::to_string(std::lround(v.get<double>()));
      std::fprintf(stderr, "stage ms:%s; %ld rays\n", stages.c_str(), r.rays);
      return 0;
    }
    if (study_cmd->parsed()) {
      sa.mode = study_work.mode(&sa.dir, &sa.point);
      if (sa.mode != app::StudyMode::run && sa.mode != app::StudyMode::plan && !sa.config.empty())
        throw InputError("<args>", "CONFIG", "the plan in " + sa.dir + " names its config; give none");
      if (sa.mode == app::StudyMode::status) {
        std::printf("%s\n", app::run_study(sa).dump(2).c_str());
        return 0;
      }
      if (sa.mode == app::StudyMode::run && sa.exec.kind == "slurm") {
        std::printf("%s\n", app::run_study(sa).dump().c_str());
        return 0;
      }
      if (sa.mode == app::StudyMode::plan || sa.mode == app::StudyMode::run_point ||
          (sa.mode == app::StudyMode::resubmit && sa.exec.kind == "slurm")) {
        std::printf("%s\n", app::run_study(sa).dump().c_str());
        return 0;
      }
      const nlohmann::json sum = app::run_study(sa);
      for (const auto& [k, v] : sum.items())
        if (v.is_number()) std::printf("%-44s %s\n", k.c_str(), v.dump().c_str());
      std::fprintf(stderr, "wrote %s (data.csv, summary.json, report.html, report.md)\n", (sa.out.empty() ? sa.dir : sa.out).c_str());
      return 0;
    }
    if (fidelity_cmd->parsed()) {
      const nlohmann::json f = app::run_fidelity(fa);
      std::fprintf(stderr, "wrote %s (report.html, report.md, fidelity.csv, fidelity.json): %zu rows from %zu studies\n", fa.out.c_str(),
                   f["rows"].size(), f["studies"].size());
      return 0;
    }
    if (dataset_cmd->parsed()) {
      dsa.mode = dataset_work.mode(&dsa.dir, &dsa.point);
      const bool planned = dsa.mode != app::WorkMode::run && dsa.mode != app::WorkMode::plan;
      if (planned && (!dsa.config.empty() || dsa.count != 0))
        throw InputError("<args>", "CONFIG", "the plan in " + dsa.dir + " names its config and count; give neither");
      const nlohmann::json sum = app::run_dataset(dsa);
      std::printf("%s\n", sum.dump().c_str());
      return 0;
    }
    if (demo->parsed()) {
      if (demo_scene.empty()) demo_scene = scenes::scenes_dir() + "/satellite_mockup.yaml";
      finish_recon_options(da);
      const scenes::Scene scene = scenes::load_scene(demo_scene);
      recon::check_scene_window(calib::calibration_from_rig(scene.rig), scene.rig.z_min_m, scene.rig.z_max_m, demo_scene);
      recon::check_window(calib::calibration_from_rig(scene.rig), da.opt, demo_scene);
      const std::string demo_board = std::string(SLTWIN_DATA_DIR) + "/calib/boards/checker_9x7_10mm.yaml";
      check_output(demo_out, output_kinds::demo(), {demo_scene, demo_board});
      OutputDir out(demo_out, output_kinds::demo());
      auto t0 = std::chrono::steady_clock::now();
      app::warn_speckle_grid(scene);
      sim::RenderOptions ro;
      ro.threads = da.threads;
      const sim::RenderResult r = sim::render(scene, ro);
      sim::write_stack(out / "stack", scene, r);
      const double t_render = seconds_since(t0);
      // The hardware path: calibrate the rig from rendered board views, reconstruct with the
      // estimate; the reconstruction with the true calibration is kept for comparison.
      std::optional<app::CalibrateResult> cr;
      std::string calib_file;
      double t_calib = 0;
      if (demo_calibrate) {
        const auto tc = std::chrono::steady_clock::now();
        app::CalibrateArgs ca_demo;
        ca_demo.board = demo_board;
        ca_demo.out = (out / "calibration/calib.yaml").string();
        ca_demo.rig = &scene.rig;
        ca_demo.views = 32;
        ca_demo.max_tilt_deg = 60;
        ca_demo.zero_k3 = true;
        ca_demo.seed = scene.seed;
        ca_demo.threads = da.threads;
        cr = app::run_calibrate(ca_demo);
        calib_file = ca_demo.out;
        t_calib = seconds_since(tc);
      }
      const ReconRun rr = run_recon(out / "stack", calib_file, da.opt);
      recon::write_recon_files(out.tmp(), rr.result, rr.calib, da.opt, provenance(demo_out + "/stack", calib_file));
      const nlohmann::json e = eval::evaluate(out.tmp(), out / "stack");
      write_json(out / "eval.json", e);
      nlohmann::json e_true;
      std::optional<ReconRun> rt;
      if (cr) {
        rt = run_recon(out / "stack", "", da.opt);
        const fs::path dir = out / "recon_true_calibration";
        fs::create_directories(dir);
        recon::write_recon_files(dir, rt->result, rt->calib, da.opt, provenance(demo_out + "/stack", ""));
        e_true = eval::evaluate(dir, out / "stack");
        write_json(dir / "eval.json", e_true);
      }
      // 6DOF localization of the brushed-aluminium cube, the paper's object, in the
      // reconstruction. The first pose is given "by hand" as in the paper: here the truth moved
      // by 3 mm and 2 deg in seeded directions.
      nlohmann::json cube_fit;
      const auto cube = std::find_if(scene.objects.begin(), scene.objects.end(), [](const auto& o) { return o.name == "cube"; });
      if (cube != scene.objects.end() && !scene.has_motion()) {
        const Pose truth = scene.world_from_left().inverse() * cube->world_from_object;
        Rng rng(hash_coords({scene.seed, 0x4c4f43ull}));  // "LOC"
        auto unit = [&] { return rng.normal3().normalized(); };
        Pose d = Pose::Identity();
        d.linear() = Eigen::AngleAxisd(2 * M_PI / 180, unit()).toRotationMatrix();
        d.translation() = 3e-3 * unit();
        const Pose init = truth * d;
        const app::LocalizeArgs la_demo;  // the `sltwin localize` defaults
        const pose::PointModel full = pose::sample_mesh(cube->mesh, la_demo.spacing_mm * 1e-3, 1);
        auto run = [&](const recon::ReconResult& result) {
          const app::ObjectFit of = app::fit_object(app::cloud_of(result), full, init, la_demo);
          const Pose err = truth.inverse() * of.fit.scene_from_model;
          nlohmann::json j = {{"scene_from_model", pose_to_json(of.fit.scene_from_model)},
                              {"converged", of.fit.converged},
                              {"error_translation_um", err.translation().norm() * 1e6},
                              {"error_rotation_mrad", Eigen::AngleAxisd(err.linear()).angle() * 1e3},
                              {"scene_points", of.scene_points},
                              {"inliers", of.fit.inliers},
                              {"rmse_um", of.fit.rmse_m * 1e6}};
          j.update(app::covariance_json(of.fit));
          return j;
        };
        cube_fit = {{"object", "cube"},
               {"truth_scene_from_model", pose_to_json(truth)},
               {"init_offset", {{"translation_mm", 3}, {"rotation_deg", 2}}},
               {"fit", run(rr.result)}};
        if (rt) cube_fit["fit_true_calibration"] = run(rt->result);
        write_json(out / "localize.json", cube_fit);
      }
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
         << " px |\n";
      if (cr) {
        const auto& rep = cr->report;
        const auto& t = rep["truth_comparison"];
        md << "| calibration | " << rep["views_used"].get<int>() << " of " << rep["views_total"].get<int>()
           << " rendered board views, stereo RMS " << fmt(rep["rms_px"]["stereo"].get<double>()) << " px, "
           << fmt(t_calib, 1) << " s |\n"
           << "| calibration errors | fx " << fmt(t["left"]["fx_error_percent"].get<double>()) << " % / "
           << fmt(t["right"]["fx_error_percent"].get<double>()) << " %, baseline "
           << fmt(t["baseline_error_percent"].get<double>()) << " %, relative rotation "
           << fmt(t["relative_rotation_error_mrad"].get<double>()) << " mrad (yaw "
           << fmt(t["relative_yaw_error_mrad"].get<double>()) << "), effective yaw (parallax, from the trueness planes) "
           << fmt(t["effective_relative_yaw_error_mrad"].get<double>()) << " mrad |\n"
           << "| trueness with the estimate (% of distance, triangulated) | ";
        std::string sep;
        for (const auto& p : t["trueness"]) {
          md << sep << fmt(p["z_m"].get<double>(), 2) << " m: " << fmt(p["bias_percent"].get<double>());
          sep = "; ";
        }
        md << " |\n"
           << "| rendered planes reconstructed with the estimate (% of distance) | ";
        sep.clear();
        for (const auto& p : t["trueness_via_recon"]) {
          md << sep << fmt(p["z_m"].get<double>(), 2) << " m: " << fmt(p["estimated_calibration"]["bias_percent"].get<double>())
             << " (true calibration " << fmt(p["true_calibration"]["bias_percent"].get<double>()) << ")";
          sep = "; ";
        }
        md << " |\n"
           << "| with the true calibration | depth bias " << fmt(e_true["depth_bias_mm"].get<double>()) << " mm, RMSE "
           << fmt(e_true["depth_rmse_mm"].get<double>()) << " mm, coverage " << fmt(e_true["coverage"].get<double>())
           << " |\n";
      }
      if (!cube_fit.is_null()) {
        auto row = [&](const char* what, const nlohmann::json& f) {
          md << "| " << what << " | error " << fmt(f["error_translation_um"].get<double>(), 1) << " um, "
             << fmt(f["error_rotation_mrad"].get<double>(), 3) << " mrad; predicted sigma t "
             << sigma_text(f["sigma_translation_um"][0], 1) << "/" << sigma_text(f["sigma_translation_um"][1], 1)
             << "/" << sigma_text(f["sigma_translation_um"][2], 1) << " um, r "
             << sigma_text(f["sigma_rotation_mrad"][0], 3) << "/" << sigma_text(f["sigma_rotation_mrad"][1], 3)
             << "/" << sigma_text(f["sigma_rotation_mrad"][2], 3) << " mrad; rmse " << fmt(f["rmse_um"].get<double>(), 1)
             << " um, " << f["inliers"].get<int>() << " inliers" << (f["converged"].get<bool>() ? "" : ", NOT converged")
             << (f["weak_directions"].empty() ? "" : ", weak directions") << " |\n";
        };
        row("cube pose (ICP from 3 mm / 2 deg off)", cube_fit["fit"]);
        if (cube_fit.contains("fit_true_calibration")) row("cube pose, true calibration", cube_fit["fit_true_calibration"]);
      }
      md << "\n"
         << "The reconstruction above uses " << (cr ? "the calibration estimated from rendered boards (`calibration/`: calib.yaml, calib_report.json, calib_images/)" : "the true calibration") << ".\n\n"
         << "Files: `stack/` (the Stack: stack.json, calib.yaml, left/, right/, truth/), `cloud.ply` "
            "(organized, left-camera frame, m), `depth.exr` (z on the raw left grid, m), `disparity.exr`, "
            "`score.exr`, `recon.json` (counts, rectification, options), `timings.json` (stage times), `eval.json`, `localize.json` (the cube's "
            "pose, errors and covariance); previews "
            "`preview_left_000.png`, `preview_depth.png` (turbo, near to far), `preview_error_pm0.5mm.png` "
            "(depth error, turbo over -0.5..+0.5 mm; black: not covered or no single true depth).\n";
      write_text_atomic(out / "report.md", md.str());
      out.commit();
      std::printf("%s", md.str().c_str());
      std::fprintf(stderr, "wrote %s\n", demo_out.c_str());
      return 0;
    }
#endif
    if (calib_cmd->parsed()) {
      const app::CalibrateResult r = app::run_calibrate(ca);
      const auto& rms = r.report["rms_px"];
      std::fprintf(stderr, "calibrated from %d of %d views: RMS left %.4f, right %.4f, stereo %.4f px, baseline %.5f m -> %s\n",
                   r.report["views_used"].get<int>(), r.report["views_total"].get<int>(), rms["left"].get<double>(),
                   rms["right"].get<double>(), rms["stereo"].get<double>(), r.calibration.T.norm(), ca.out.c_str());
      if (r.report.contains("truth_comparison")) {
        const auto& t = r.report["truth_comparison"];
        std::fprintf(stderr,
                     "vs truth: fx %+.4f %% / %+.4f %%, baseline %+.4f %%, rotation %.3f mrad (yaw %+.3f); "
                     "effective yaw %+.4f mrad, pitch %+.4f mrad, depth scale %+.4f %%\n",
                     t["left"]["fx_error_percent"].get<double>(), t["right"]["fx_error_percent"].get<double>(),
                     t["baseline_error_percent"].get<double>(), t["relative_rotation_error_mrad"].get<double>(),
                     t["relative_yaw_error_mrad"].get<double>(), t["effective_relative_yaw_error_mrad"].get<double>(),
                     t["effective_relative_pitch_error_mrad"].get<double>(),
                     t["depth_scale_error_percent"].get<double>());
        for (const auto& p : t["trueness"])
          std::fprintf(stderr, "  trueness at %.2f m: %+.4f %% of distance (spread %.4f %%)\n", p["z_m"].get<double>(),
                       p["bias_percent"].get<double>(), p["spread_percent"].get<double>());
        if (t.contains("trueness_via_recon"))
          for (const auto& p : t["trueness_via_recon"])
            std::fprintf(stderr, "  rendered plane at %.2f m, reconstructed: %+.4f %% (true calibration %+.4f %%)\n",
                         p["z_m"].get<double>(), p["estimated_calibration"]["bias_percent"].get<double>(),
                         p["true_calibration"]["bias_percent"].get<double>());
      }
      return 0;
    }
    if (trk->parsed()) {
      const nlohmann::json r = app::run_track(ta);
      std::fprintf(stderr, "tracked %d, reinitialized %d, lost %d of %zu frames -> %s\n", r["tracked"].get<int>(),
                   r["reinitialized"].get<int>(), r["lost"].get<int>(), r["frames"].get<std::size_t>(), ta.out.c_str());
      if (r.contains("error_vs_truth"))
        std::fprintf(stderr, "  against the rendered truth: rms %.1f um, %.3f mrad (max %.1f um, %.3f mrad)\n",
                     r["error_vs_truth"]["rms_translation_um"].get<double>(), r["error_vs_truth"]["rms_rotation_mrad"].get<double>(),
                     r["error_vs_truth"]["max_translation_um"].get<double>(), r["error_vs_truth"]["max_rotation_mrad"].get<double>());
      return r["lost"].get<int>() > 0 ? 3 : 0;
    }
    if (loc->parsed()) {
      const nlohmann::json r = app::run_localize(la);
      std::fprintf(stderr, "%s after %d iterations: %d inliers of %zu points, rmse %.1f um, sigma t %s/%s/%s um -> %s\n",
                   r["converged"].get<bool>() ? "converged" : "NOT converged", r["iterations"].get<int>(),
                   r["inliers"].get<int>(), r["scene_points"].get<std::size_t>(), 1e6 * r["rmse_m"].get<double>(),
                   sigma_text(r["sigma_translation_um"][0], 1).c_str(), sigma_text(r["sigma_translation_um"][1], 1).c_str(),
                   sigma_text(r["sigma_translation_um"][2], 1).c_str(), la.out.c_str());
      for (const auto& w : r["weak_directions"])
        std::fprintf(stderr, "  poorly constrained: %s%s\n", w["description"].get<std::string>().c_str(),
                     w["unbounded"].get<bool>() ? " (unbounded)" : "");
      return r["converged"].get<bool>() ? 0 : 3;
    }
    if (cap->parsed()) {
      const nlohmann::json r = app::run_capture(src_args, capture_out, capture_calib);
      std::fprintf(stderr, "captured %d frame pairs (%dx%d, %d bit) from %s in %.0f ms -> %s\n", r["frames"].get<int>(),
                   r["width"].get<int>(), r["height"].get<int>(), r["bit_depth"].get<int>(), r["source"].get<std::string>().c_str(),
                   r["capture_ms"].get<double>(), capture_out.c_str());
      return 0;
    }
    if (live_cmd->parsed()) {
      lra.threads = src_args.threads;
      finish_recon_options(lra);
      const nlohmann::json r = app::run_live(src_args, live_args, lra.opt);
      std::printf("%s\n", r.dump(2).c_str());
      return 0;
    }
    if (emu->parsed()) return app::run_mems_emulator(emu_port, emu_settle_ms);
    if (rec->parsed()) {
      finish_recon_options(ra);
      check_output(ra.out, output_kinds::recon(), {ra.stack, ra.calib});
      const ReconRun r = run_recon(ra.stack, ra.calib, ra.opt);
      recon::write_recon(ra.out, r.result, r.calib, ra.opt, provenance(ra.stack, ra.calib));
      std::fprintf(stderr, "reconstructed %ld points in %.2f s -> %s\n", r.result.counts["points"].get<long>(),
                   r.seconds, ra.out.c_str());
      if (const std::string note = recon::ambiguity_note(r.result); !note.empty()) std::fprintf(stderr, "%s\n", note.c_str());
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
        stack = sim::take_stack(r);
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
    if (bench_icp_cmd->parsed()) {
      if (icp_repeats < 1) throw InputError("<options>", "repeats", "must be >= 1");
      std::printf("%s\n", app::bench_icp(ba.threads, icp_repeats).dump(bench_json ? -1 : 2).c_str());
      return 0;
    }
#ifdef SLTWIN_HAVE_SIM
#ifdef SLTWIN_HAVE_SIM
    if (bench_rend->parsed()) {
      if (render_repeats < 1) throw InputError("<options>", "repeats", "must be >= 1");
      if (bench_scene.empty()) bench_scene = scenes::scenes_dir() + "/satellite_mockup.yaml";
      std::printf("%s\n", app::bench_render(bench_scene, ba.threads, render_repeats, render_variants).dump(bench_json ? -1 : 2).c_str());
      return 0;
    }
    if (bench_loop->parsed()) {
      if (loop_scene.empty()) loop_scene = scenes::scenes_dir() + "/satellite_mockup.yaml";
      std::printf("%s\n", app::bench_twin_loop(loop_scene, ba.threads, loop_stacks).dump(bench_json ? -1 : 2).c_str());
      return 0;
    }
    if (bench_scn->parsed()) {
      std::printf("%s\n", app::bench_scene(scene_objects).dump(bench_json ? -1 : 2).c_str());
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
    app::hold_if_stopping();
    std::fprintf(stderr, "sltwin: error: %s\n", e.what());
    return 2;
  } catch (const live::HardwareError& e) {
    app::hold_if_stopping();
    std::fprintf(stderr, "sltwin: hardware error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    app::hold_if_stopping();
    std::fprintf(stderr, "sltwin: internal error: %s\n", e.what());
    return 1;
  }
  return 2;
}

int main(int argc, char** argv) {
  // A worker of a study or dataset dies with its parent; every process removes its own
  // temporaries on SIGINT, SIGTERM and SIGHUP (app/signals.h).
  app::follow_parent();
  app::install_signal_watcher();
  const int rc = run_cli(argc, argv);
  app::hold_if_stopping();  // a signal being handled decides the exit status
  return rc;
}
