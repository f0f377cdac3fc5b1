// `sltwin study motion` (paper Fig. 4): the camera moving toward a plane along its optical axis
// (or along its baseline, across the line of sight); mean distance and deviation from planarity
// per capture, against velocity.
#include <algorithm>
#include <cmath>

#include "study_core.h"
#include "sltwin/calib/camera.h"
#include "sltwin/core/error.h"
#include "sltwin/sim/render.h"

namespace sltwin::app {

namespace {
using nlohmann::json;

class MotionStudy final : public Study {
 public:
  std::string name() const override { return "motion"; }
  std::string title() const override { return "plane deviation with the camera moving (paper Fig. 4)"; }
  std::string default_scene() const override { return "plane_600mm.yaml"; }

  // Config keys (Study::configure).
  void quick_sizes() override {
    velocities_ = {0, 0.08};
    captures_ = 1;
  }
  std::unique_ptr<Study> clone() const override { return std::make_unique<MotionStudy>(*this); }

  void validate(const YamlReader& cfg) override {
    if (velocities_.empty()) cfg.fail("velocities_cm_s", "needs at least one velocity");
    if (captures_ < 1 || captures_ > 100) cfg.fail("captures_per_velocity", "must be in [1, 100]");
    if (!(z0_ >= 0.3 && z0_ <= 3)) cfg.fail("start_distance_m", "must be in [0.3, 3] m");
    if (!(interval_ > 0 && interval_ <= 10)) cfg.fail("capture_interval_s", "must be in (0, 10] s");
    if (!(roi_ > 0 && roi_ <= 1)) cfg.fail("roi_fraction", "must be in (0, 1]");
    if (direction_ != "axial" && direction_ != "lateral") cfg.fail("direction", "must be axial or lateral");
    // The approach must stay in front of the working range's near end (a lateral pass is checked
    // against the cameras' fields in plan(), where the rig is known).
    if (direction_ == "axial" && z0_ - travel() < 0.45)
      cfg.fail("captures_per_velocity", "the fastest approach would come nearer than 0.45 m");
    std::sort(velocities_.begin(), velocities_.end());
  }

  void read(const YamlReader& cfg) override {
    if (cfg.has("velocities_cm_s")) {
      velocities_.clear();
      for (double x : cfg.get<std::vector<double>>("velocities_cm_s")) {
        if (!(x >= 0 && x <= 100)) cfg.fail("velocities_cm_s", "velocities must lie in [0, 100] cm/s");
        velocities_.push_back(x / 100);
      }
    }
    cfg.opt("captures_per_velocity", captures_);
    cfg.opt("start_distance_m", z0_);
    cfg.opt("capture_interval_s", interval_);
    cfg.opt("speckle", speckle_);
    cfg.opt("roi_fraction", roi_);
    cfg.opt("direction", direction_);
  }

  json resolved() const override {
    std::vector<double> cm;
    for (double v : velocities_) cm.push_back(v * 100);
    return {{"velocities_cm_s", cm}, {"captures_per_velocity", captures_}, {"start_distance_m", z0_},
            {"capture_interval_s", interval_}, {"speckle", speckle_}, {"roi_fraction", roi_},
            {"direction", direction_}};
  }

  std::vector<StudyPoint> plan(const BaseScene& base, std::uint64_t seed) const override {
    std::vector<StudyPoint> pts;
    for (double v : velocities_)
      for (int k = 0; k < captures_; ++k) {
        const double t = k * interval_;
        std::vector<std::pair<std::string, YAML::Node>> sets = {
            {"seed", YAML::Node(seed + std::uint64_t(k))},
            {"objects.0.pose.position", yaml_vec({0, 0, z0_})},
            {"objects.0.size", yaml_vec({0.4 * z0_ + 0.2, 0.4 * z0_ + 0.2})},
            {"render.speckle", YAML::Node(speckle_)},
            {"capture_start_s", YAML::Node(t)}};
        if (v > 0) {
          // The rig moves along its optical axis toward the plane, or along its baseline (x) across
          // the line of sight; the capture starts t into it.
          YAML::Node m(YAML::NodeType::Map);
          m["velocity_m_s"] = direction_ == "axial" ? yaml_vec({0, 0, v}) : yaml_vec({v, 0, 0});
          sets.push_back({"rig.motion", m});
        }
        const std::string id = point_id("v", v * 100, 1) + "cm_s_capture" + std::to_string(k) +
                               (direction_ == "axial" ? "" : "_lateral");
        pts.push_back({id, {{"velocity_m_s", v}, {"capture", k}, {"roi_fraction", roi_}}, base.text_with(sets)});
      }
    if (direction_ == "lateral" && !pts.empty()) {
      // The plane (0.4 z0 + 0.2 m wide) must fill both cameras' fields over the whole pass: the
      // farthest reach of any image corner's ray on the plane's depth, plus the travel, within
      // its half width (5 % spare for the plane's tilt).
      const scenes::Scene sc = base.load(pts.back().scene_text, pts.back().id);
      double reach = 0;
      for (int c = 0; c < 2; ++c) {
        const calib::CameraIntrinsics& K = c == 0 ? sc.rig.left : sc.rig.right;
        const Pose& P = c == 0 ? sc.rig.device_from_left : sc.rig.device_from_right;
        for (double u : {-0.5, K.width - 0.5})
          for (double w : {-0.5, K.height - 0.5}) {
            const Eigen::Vector3d d = P.linear() * calib::unproject(K, Eigen::Vector2d(u, w));
            const Eigen::Vector3d o = P.translation();
            reach = std::max(reach, d.z() > 0 ? std::abs(o.x() + (z0_ - o.z()) / d.z() * d.x()) : 1e9);
          }
      }
      if (1.05 * reach + travel() > 0.2 * z0_ + 0.1)
        throw_input(base.origin(), "captures_per_velocity",
                    "the fastest lateral pass would bring the plane's edge into view (the cameras see " +
                        format_number(reach, 3) + " m to the side at " + format_number(z0_, 3) + " m, the rig travels " +
                        format_number(travel(), 3) + " m, the plane's half width is " + format_number(0.2 * z0_ + 0.1, 3) +
                        " m)");
    }
    return pts;
  }

  json compute(const StudyPoint& p, const BaseScene& base, int threads) const override {
    const scenes::Scene scene = base.load(p.scene_text, p.id);
    sim::RenderResult r = render_point(scene, threads);
    const recon::ReconOptions opt = recon_options(scene, threads);
    const calib::StereoCalibration cal = r.calib;
    const double exposure = r.meta.exposure_s, period = r.meta.frame_period_s;
    const int frames = int(r.left.size());
    // The true distance at the truth instant (mid-exposure of the middle frame), over the
    // central region of the raw left image.
    const int w = r.meta.width, h = r.meta.height;
    const double roi = p.params["roi_fraction"].get<double>();
    const auto [x0, x1, y0, y1] = central_roi(w, h, roi);
    double zt = 0;
    long nt = 0;
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x)
        if (r.truth[0].depth(x, y) > 0) zt += r.truth[0].depth(x, y), ++nt;
    const recon::ReconResult rec = recon::reconstruct(sim::take_stack(r), cal, opt);
    const PlaneFit f = fit_plane(rec, roi);
    long valid = 0, region = 0;
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) {
        region += 1;
        valid += rec.depth(x, y) > 0;
      }
    const double v = p.params["velocity_m_s"].get<double>();
    return json::array({{{"velocity_cm_s", 100 * v},
                         {"capture", p.params["capture"]},
                         {"capture_start_s", scene.capture_start_s},
                         {"exposure_ms", exposure * 1e3},
                         {"capture_duration_ms", 1e3 * ((frames - 1) * period + exposure)},
                         {"travel_during_capture_mm", 1e3 * v * ((frames - 1) * period + exposure)},
                         {"mean_distance_m", f.mean_z_m},
                         {"true_distance_m", nt > 0 ? zt / double(nt) : std::nan("")},
                         {"deviation_rms_um", 1e6 * f.rms_m},
                         {"deviation_mean_abs_um", 1e6 * f.mean_abs_m},
                         {"rejected_fraction", f.points + f.rejected > 0 ? double(f.rejected) / double(f.points + f.rejected) : 0.0},
                         {"coverage", region > 0 ? double(valid) / double(region) : 0.0}}});
  }

  StudySummary summarize(const std::vector<json>& rows) const override {
    // Mean over the captures of each velocity.
    std::vector<double> vs, dev, dev_sd, cov;
    for (double v : velocities_) {
      std::vector<double> d;
      double c = 0;
      for (const json& r : rows)
        if (std::abs(r["velocity_cm_s"].get<double>() - 100 * v) < 1e-9) {
          d.push_back(r["deviation_rms_um"].is_number() ? r["deviation_rms_um"].get<double>() : std::nan(""));
          c += r["coverage"].get<double>();
        }
      double m = 0, s2 = 0;
      for (double x : d) m += x;
      m /= double(d.size());
      for (double x : d) s2 += (x - m) * (x - m);
      vs.push_back(100 * v);
      dev.push_back(m);
      dev_sd.push_back(d.size() > 1 ? std::sqrt(s2 / double(d.size() - 1)) : 0.0);
      cov.push_back(c / double(d.size()));
    }
    auto at = [&](double cm) {
      for (std::size_t i = 0; i < vs.size(); ++i)
        if (std::abs(vs[i] - cm) < 1e-9) return dev[i];
      return std::nan("");
    };
    StudySummary out;
    out.values["deviation_um_at_0"] = at(0);
    out.values["deviation_um_at_4cm_s"] = at(4);
    out.values["deviation_um_at_8cm_s"] = at(8);
    out.values["direction"] = direction_;
    out.doc = {{"deviation_um_at_0", "RMS deviation of the reconstructed plane from a fitted plane, camera at rest (um; mean over captures)"},
               {"deviation_um_at_4cm_s", "the same with the camera moving at 4 cm/s (um), toward the plane (direction axial) or along the baseline (lateral)"},
               {"direction", "axial: the rig moves along its optical axis toward the plane; lateral: along its baseline"},
               {"deviation_um_at_8cm_s", "the same at 8 cm/s (um)"}};
    Plot p1{"deviation.png", "Deviation from the plane against velocity (paper Fig. 4)", "camera velocity (cm/s)",
            "RMS deviation from the fitted plane (um)", false, false, {}, {}, {}};
    p1.series.push_back({"twin (mean and std over captures)", vs, dev, dev_sd, "o-"});
    p1.series.push_back({"paper", {0, 4, 8}, {400, 450, 1500}, {}, "kv"});
    std::vector<double> t, zm, ztr;
    for (const json& r : rows)
      if (std::abs(r["velocity_cm_s"].get<double>() - vs.back()) < 1e-9) {
        t.push_back(r["capture"].get<double>());
        zm.push_back(r["mean_distance_m"].is_number() ? r["mean_distance_m"].get<double>() : std::nan(""));
        ztr.push_back(r["true_distance_m"].is_number() ? r["true_distance_m"].get<double>() : std::nan(""));
      }
    Plot p2{"distance.png", "Mean distance per capture at the fastest velocity", "3D image index", "mean distance (m)", false, false, {}, {}, {}};
    p2.series.push_back({"reconstructed", t, zm, {}, "o-"});
    p2.series.push_back({"truth (mid-exposure of the middle frame)", t, ztr, {}, "x--"});
    out.plots = {p1, p2};
    auto row = [&](const char* fig, const char* paper, double twin, double ref) {
      char b[64];
      std::snprintf(b, sizeof b, std::isfinite(twin) ? "%.0f um" : "n/a", twin);
      out.paper.push_back({fig, paper, b, twin / ref});
    };
    const std::string across = direction_ == "lateral" ? ", twin moving across the line of sight" : "";
    row("plane deviation at rest (Fig. 4, Sec. IV.B)", "about 400 um", at(0), 400);
    row(("plane deviation at 4 cm/s (Fig. 4" + across + ")").c_str(), "about 450 um", at(4), 450);
    row(("plane deviation at 8 cm/s (Sec. IV.B" + across + ")").c_str(), "> 1500 um", at(8), 1500);
    out.notes_md =
        "- The rig moves along its optical axis toward the plane (the base scene's first object) at each velocity (direction "
        "axial), or along its baseline across the line of sight (lateral); capture k "
        "starts k x capture_interval_s into the approach. At 0 cm/s the scene has no motion section (a static render, equal "
        "bit for bit to a zero-velocity one).\n"
        "- Deviation: a plane fitted to the reconstructed points of the central roi_fraction of the rectified grid, gross "
        "outliers (beyond 5 x 1.4826 MAD) rejected, then the RMS orthogonal distance; data.csv also holds the mean absolute "
        "distance. The paper does not define its average deviation exactly.\n"
        "- The frame period is max(10 ms, exposure + 2 ms) (DESIGN.md), so a 15-frame capture lasts about 150 ms.";
    return out;
  }

 private:
  std::vector<double> velocities_{0, 0.02, 0.04, 0.06, 0.08};
  int captures_ = 3;
  double z0_ = 0.6;
  double interval_ = 0.3;
  // On by default: the speckle's decorrelation between the frames of a moving rig is what the
  // plane deviation of the paper's Fig. 4 is made of (docs/studies.md).
  bool speckle_ = true;
  double roi_ = 0.8;
  std::string direction_ = "axial";
  // The rig's travel from the start of the first capture to the end of the last, with 0.5 s spare.
  double travel() const {
    return *std::max_element(velocities_.begin(), velocities_.end()) * (interval_ * captures_ + 0.5);
  }
};
}  // namespace

std::unique_ptr<Study> make_motion_study() { return std::make_unique<MotionStudy>(); }

}  // namespace sltwin::app
