#include "live.h"

#include <chrono>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <thread>

#include "sltwin/calib/rig.h"
#include "sltwin/calib/stereo.h"
#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
#include "sltwin/live/projector.h"
#include "sltwin/mesh/mesh.h"
#include "sltwin/pose/model.h"
#include "localize.h"
#include "signals.h"

#ifdef SLTWIN_HAVE_SIM
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"
#endif

namespace sltwin::app {

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

std::atomic<bool> g_stop{false};

// The first SIGINT or SIGTERM ends the loop after the current stack; a second one ends the
// process (app/signals.h).
struct GracefulStop {
  GracefulStop() {
    g_stop = false;
    set_interrupt_handler([] { g_stop = true; });
  }
  ~GracefulStop() { set_interrupt_handler(nullptr); }
};

// What a source spec reads: the replayed directories, the rendered scene (its other files are
// noted by the loaders) or nothing for cameras.
std::vector<fs::path> source_inputs(const std::string& spec);

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::size_t at = 0;
  for (std::size_t k; (k = s.find(sep, at)) != std::string::npos; at = k + 1) out.push_back(s.substr(at, k - at));
  out.push_back(s.substr(at));
  return out;
}

#ifdef SLTWIN_HAVE_SIM
// The renderer as a frame source: one capture per call, each with the next capture seed (the
// speckle stays, the sensor noise is new, as with a camera looking at a still scene).
class SimSource final : public live::FrameSource {
 public:
  SimSource(const std::string& scene_file, int threads) : scene_(scenes::load_scene(scene_file)), threads_(threads) {}
  std::string describe() const override { return "sim:" + scene_.file; }
  std::optional<Stack> next() override {
    sim::RenderOptions ro;
    ro.threads = threads_;
    ro.progress = false;
    scenes::Scene sc = scene_;
    sc.seed = scene_.seed + captures_++;
    sim::RenderResult r = sim::render(sc, ro);
    calib_ = r.calib;
    return sim::take_stack(r);
  }
  std::optional<calib::StereoCalibration> calibration() const override { return calib_; }

 private:
  scenes::Scene scene_;
  int threads_;
  std::uint64_t captures_ = 0;
  std::optional<calib::StereoCalibration> calib_;
};
#endif

}  // namespace

namespace {
std::vector<fs::path> source_inputs(const std::string& spec) {
  const auto [kind, rest] = source_kind(spec);
  std::vector<fs::path> v;
  if (kind == "replay")
    for (const auto& d : split(rest, ',')) v.emplace_back(d);
  if (kind == "sim") v.emplace_back(rest);
  return v;
}
}  // namespace

// The kind of a source spec (genicam, replay or sim) and what follows it; InputError otherwise.
std::pair<std::string, std::string> source_kind(const std::string& spec) {
  const std::size_t colon = spec.find(':');
  const std::string kind = spec.substr(0, colon), rest = colon == std::string::npos ? "" : spec.substr(colon + 1);
  if (colon == std::string::npos || rest.empty() || (kind != "genicam" && kind != "replay" && kind != "sim"))
    throw InputError("<options>", "source", "expected genicam:ADDR_LEFT,ADDR_RIGHT, replay:DIR[,DIR...] or sim:SCENE.yaml, got '" + spec + "'");
  return {kind, rest};
}

std::unique_ptr<live::FrameSource> make_source(SourceArgs& a, std::unique_ptr<live::Projector>& projector) {
  const auto [kind, rest] = source_kind(a.source);
  if (kind == "replay") {
    std::vector<fs::path> dirs;
    for (const auto& d : split(rest, ',')) dirs.emplace_back(d);
    return std::make_unique<live::ReplaySource>(dirs);
  }
  if (kind == "sim") {
#ifdef SLTWIN_HAVE_SIM
    if (a.projector != "sim") throw InputError("<options>", "projector", "the sim source renders its own projector: use --projector sim");
    return std::make_unique<SimSource>(rest, a.threads);
#else
    throw InputError("<options>", "source", "this build has no simulator (SLTWIN_WITH_SIM=OFF)");
#endif
  }
  if (kind == "genicam") {
    const std::vector<std::string> addr = split(rest, ',');
    if (addr.size() != 2) throw InputError("<options>", "source", "genicam needs two addresses: genicam:ADDR_LEFT,ADDR_RIGHT");
    live::GenicamOptions& g = a.genicam;
    g.left = addr[0];
    g.right = addr[1];
    g.exposure_s = a.exposure_us * 1e-6;
    g.frame_timeout_s = a.frame_timeout_ms * 1e-3;
    g.pair_tolerance_s = a.pair_tolerance_ms * 1e-3;
    const calib::RigDefinition rig = calib::load_rig(a.rig.empty() ? std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml" : a.rig);
    const auto& proj = rig.projector;
    g.patterns.clear();
    for (const auto& p : proj.patterns) {
      ProjectorState s;
      s.tilt_rad = p.tilt_rad;
      s.piston_m = proj.piston_for_phase(p.phase_rad);
      s.frequency_cycles_per_rad = proj.frequency_cycles_per_rad(p.tilt_rad);
      s.phase_rad = p.phase_rad;
      g.patterns.push_back(s);
    }
    g.wavelength_m = proj.wavelength_m;
    g.width = rig.left.width;  // the calibrated image size
    g.height = rig.left.height;
    live::check(g);  // before anything connects
    projector = live::make_projector(a.projector);
    return std::make_unique<live::GenicamSource>(g, *projector);
  }
  throw std::logic_error("source kind " + kind);
}

nlohmann::json run_capture(SourceArgs& a, const std::string& out, const std::string& calib) {
  if (!calib.empty() && !path_exists(calib)) throw InputError(calib, "", "calibration file is missing");
  // Read (and so validated) before any capture.
  std::optional<calib::StereoCalibration> given;
  if (!calib.empty()) given = calib::read_calibration(calib);
  std::unique_ptr<live::Projector> projector;
  std::unique_ptr<live::FrameSource> src = make_source(a, projector);
  std::vector<fs::path> ins = source_inputs(a.source);
  ins.insert(ins.end(), {calib, a.rig});
  check_output(out, output_kinds::capture(), ins);
  const auto t0 = Clock::now();
  std::optional<Stack> s = src->next();
  if (!s) throw InputError("<options>", "source", src->describe() + " has no stack to give");
  const double ms = ms_since(t0);
  s->meta.extra["capture_ms"] = ms;
  // The given calibration, or the renderer's true one for a sim capture (as `sltwin render`
  // writes it), goes with the stack.
  std::optional<calib::StereoCalibration> cal = src->calibration();
  if (given) {
    cal = given;
    if (cal->left.width != s->meta.width || cal->left.height != s->meta.height)
      throw InputError(calib, "image_size",
                       std::to_string(cal->left.width) + "x" + std::to_string(cal->left.height) + " but the cameras deliver " +
                           std::to_string(s->meta.width) + "x" + std::to_string(s->meta.height) + "; nothing written");
  }
  live::write_stack_dir(out, *s, cal ? &*cal : nullptr);
  return {{"source", src->describe()}, {"frames", s->frame_count()}, {"width", s->meta.width}, {"height", s->meta.height},
          {"bit_depth", s->meta.bit_depth}, {"capture_ms", ms}, {"out", out}};
}

nlohmann::json run_live(SourceArgs& a, const LiveArgs& l, const recon::ReconOptions& opt, const TrackArgs& track) {
  if (l.every < 0) throw InputError("<options>", "every", "must be >= 0");
  if (l.count < 0) throw InputError("<options>", "count", "must be >= 0");
  if (l.every > 0 && l.out.empty()) throw InputError("<options>", "out", "--every needs --out");
  std::optional<calib::StereoCalibration> fixed;
  if (!l.calib.empty()) fixed = calib::read_calibration(l.calib);
  if (!fixed && source_kind(a.source).first == "genicam")
    throw InputError("<options>", "calib", "live from cameras needs --calib");
  if (l.model.empty() != l.init.empty()) throw InputError("<options>", l.model.empty() ? "model" : "init", "--model and --init go together");
  std::unique_ptr<pose::Tracker> tracker;
  if (!l.model.empty()) {
    if (!path_exists(l.model)) throw InputError(l.model, "model", "file does not exist");
    const mesh::TriangleMesh model = mesh::load_gltf(l.model);
    check_model_samples(model, track.spacing_mm, l.model);
    tracker = std::make_unique<pose::Tracker>(pose::sample_mesh(model, track.spacing_mm * 1e-3, 1), read_initial_pose(l.init),
                                              track_options(track));
  }
  // Cameras with a given calibration: the window against the projector's code before anything
  // connects (replayed and rendered stacks are checked as each one arrives).
  if (fixed && source_kind(a.source).first == "genicam") {
    const calib::RigDefinition rig = calib::load_rig(a.rig.empty() ? std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml" : a.rig);
    recon::ReconOptions o = opt;
    for (const auto& p : rig.projector.patterns) o.code_cycles_per_rad.push_back(rig.projector.frequency_cycles_per_rad(p.tilt_rad));
    recon::check_window(*fixed, o, l.calib);
  }
  std::unique_ptr<live::Projector> projector;
  std::unique_ptr<live::FrameSource> src = make_source(a, projector);
  // Replayed stacks without --calib each need their own calib.yaml: all checked before the first.
  if (const auto* rs = dynamic_cast<const live::ReplaySource*>(src.get()); rs && !fixed)
    for (const auto& d : rs->inputs())
      if (!path_exists(d / "calib.yaml")) throw InputError((d / "calib.yaml").string(), "calib", "missing: give --calib");
  if (!l.out.empty()) {
    std::vector<fs::path> ins = source_inputs(a.source);
    ins.insert(ins.end(), {l.calib, a.rig, l.model, l.init});
    check_output(l.out, output_kinds::live(), ins);
  }
  const GracefulStop graceful;
  long n = 0, written = 0;
  double sum_capture = 0, sum_recon = 0, sum_localize = 0;
  long tracked = 0, lost = 0;
  const auto t_start = Clock::now();
  {
    while (!g_stop && (l.count == 0 || n < l.count)) {
      auto t0 = Clock::now();
      std::optional<Stack> s = src->next();
      if (!s) break;
      const double t_capture = ms_since(t0);
      calib::StereoCalibration cal;
      std::string cal_file = l.calib;
      if (fixed) {
        cal = *fixed;
      } else if (const auto known = src->calibration()) {
        cal = *known;
      } else if (!s->dir.empty() && path_exists(s->dir / "calib.yaml")) {
        cal_file = (s->dir / "calib.yaml").string();
        cal = calib::read_calibration(cal_file);
      } else {
        throw InputError("<options>", "calib", "the stack carries no calib.yaml: give --calib");
      }
      t0 = Clock::now();
      const recon::ReconResult r = recon::reconstruct(*s, cal, opt);
      const double t_recon = ms_since(t0);
      sum_capture += t_capture;
      sum_recon += t_recon;
      std::string loc;
      nlohmann::json pose_json;
      if (tracker) {
        t0 = Clock::now();
        const SceneCloud cloud = cloud_of(r);
        const pose::TrackFrame fr = tracker->update(cloud.points, cloud.scores, mid_exposure_s(s->meta));
        const double t_loc = ms_since(t0);
        sum_localize += t_loc;
        (fr.status == pose::TrackStatus::lost ? lost : tracked)++;
        const Eigen::Vector3d tr = fr.scene_from_model.translation();
        char b[200];
        std::snprintf(b, sizeof b, ", localize %.1f ms (%s, t = %.2f %.2f %.2f mm, rmse %.0f um)", t_loc, pose::to_string(fr.status).c_str(),
                      1e3 * tr.x(), 1e3 * tr.y(), 1e3 * tr.z(), 1e6 * fr.fit.rmse_m);
        loc = b;
        pose_json = {{"status", pose::to_string(fr.status)}, {"scene_from_model", pose_to_json(fr.scene_from_model)},
                     {"time_s", mid_exposure_s(s->meta)}, {"rmse_m", fr.fit.rmse_m}, {"inliers", fr.fit.inliers}};
      }
      const double wall = ms_since(t_start) * 1e-3;
      std::fprintf(stderr, "stack %ld: capture %.1f ms, reconstruct %.1f ms, %ld points%s; %.2f stacks/s overall\n", n, t_capture,
                   t_recon, r.counts["points"].get<long>(), loc.c_str(), double(n + 1) / wall);
      if (const std::string note = recon::ambiguity_note(r); !note.empty()) std::fprintf(stderr, "  %s\n", note.c_str());
      if (l.every > 0 && n % l.every == 0) {
        char name[24];
        std::snprintf(name, sizeof name, "%06ld", n);
        const nlohmann::json prov = {{"stack", s->dir.empty() ? src->describe() : fs::absolute(s->dir).string()},
                                     {"calib", cal_file.empty() ? "" : (fixed ? cal_file : fs::absolute(cal_file).string())}};
        recon::write_recon(fs::path(l.out) / name, r, cal, opt, prov);
        if (tracker) write_json(fs::path(l.out) / (std::string(name) + "_pose.json"), pose_json);  // into our own directory
        ++written;
      }
      ++n;
    }
  }
  return {{"source", src->describe()},
          {"stacks", n},
          {"written", written},
          {"interrupted", bool(g_stop)},
          {"capture_ms_mean", n ? sum_capture / double(n) : 0.0},
          {"reconstruct_ms_mean", n ? sum_recon / double(n) : 0.0},
          {"localize_ms_mean", n && tracker ? sum_localize / double(n) : 0.0},
          // Each stage's rate were it alone (1 / its mean latency), and the pipeline's.
          {"rates_hz", {{"capture", n && sum_capture > 0 ? 1e3 * double(n) / sum_capture : 0.0},
                        {"reconstruct", n && sum_recon > 0 ? 1e3 * double(n) / sum_recon : 0.0},
                        {"localize", n && sum_localize > 0 ? 1e3 * double(n) / sum_localize : 0.0},
                        {"overall", n ? double(n) / (ms_since(t_start) * 1e-3) : 0.0}}},
          {"tracked", tracked},
          {"lost", lost}};
}

int run_mems_emulator(int port, double settle_ms) {
  if (port < 0 || port > 65535) throw InputError("<options>", "port", "must be in 0..65535");
  if (!(settle_ms >= 0 && settle_ms <= 1000)) throw InputError("<options>", "settle-ms", "must be in [0, 1000]");
  live::EmulatorOptions o;
  o.port = port;
  o.settle_s = settle_ms * 1e-3;
  live::MemsEmulator emu(o);
  const GracefulStop graceful;
  std::printf("mems emulator on 127.0.0.1:%d (protocol 1, docs/hardware.md); Ctrl-C stops it\n", emu.port());
  std::fflush(stdout);
  while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  std::fprintf(stderr, "mems emulator: %ld requests served\n", emu.requests());
  return 0;
}

}  // namespace sltwin::app
