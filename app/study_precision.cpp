// `sltwin study precision` (paper Fig. 3): per-pixel precision of a plane against distance,
// in the dark and in direct sunlight, with the closed-form prediction.
#include <algorithm>
#include <cmath>

#include "study_core.h"
#include "sltwin/core/error.h"
#include "sltwin/core/rng.h"
#include "sltwin/sim/expose.h"
#include "sltwin/sim/render.h"
#include "sltwin/sim/theory.h"

namespace sltwin::app {

namespace {
using nlohmann::json;

class PrecisionStudy final : public Study {
 public:
  std::string name() const override { return "precision"; }
  std::string title() const override { return "per-pixel precision against distance, dark and sunlit (paper Fig. 3)"; }
  std::string default_scene() const override { return "plane_600mm.yaml"; }

  // Config keys (Study::configure).
  void quick_sizes() override {
    dark_ = {0.45, 0.6, 1.0};
    sun_ = {0.6, 1.3};
    repeats_ = 3;
  }
  std::unique_ptr<Study> clone() const override { return std::make_unique<PrecisionStudy>(*this); }

  void validate(const YamlReader& cfg) override {
    auto check_z = [&](const char* key, const std::vector<double>& v) {
      if (v.empty()) cfg.fail(key, "needs at least one distance");
      for (double z : v)
        if (!(z >= 0.2 && z <= 5)) cfg.fail(key, "distances must lie in [0.2, 5] m");
    };
    check_z("distances_m", dark_);
    check_z("sun_distances_m", sun_);
    if (repeats_ < 2 || repeats_ > 200) cfg.fail("repeats", "must be in [2, 200] (a standard deviation needs two captures)");
    if (spectrum_ != "AM0" && spectrum_ != "AM1.5G") cfg.fail("sun_spectrum", "must be AM0 or AM1.5G");
    if (!(sun_dir_.norm() > 0)) cfg.fail("sun_direction_to_sun", "must be a non-zero vector");
    if (!(sun_range_ > *std::max_element(sun_.begin(), sun_.end())))
      cfg.fail("sun_range_m", "the widened working range must reach past the farthest sunlit distance");
    if (!(roi_ > 0 && roi_ <= 1)) cfg.fail("roi_fraction", "must be in (0, 1]");
    if (!(good_tol_ > 0 && good_tol_ < 0.2)) cfg.fail("good_fraction_of_distance", "must be in (0, 0.2)");
    if (!(max_sigma_um_ > 0)) cfg.fail("max_sigma_um_for_range", "must be > 0");
    if (!(min_coverage_ > 0 && min_coverage_ <= 1)) cfg.fail("min_coverage_for_range", "must be in (0, 1]");
    std::sort(dark_.begin(), dark_.end());
    std::sort(sun_.begin(), sun_.end());
  }

  void read(const YamlReader& cfg) override {
    cfg.opt("distances_m", dark_);
    cfg.opt("sun_distances_m", sun_);
    cfg.opt("repeats", repeats_);
    cfg.opt("speckle", speckle_);
    cfg.opt("sun_spectrum", spectrum_);
    if (cfg.has("sun_direction_to_sun")) sun_dir_ = cfg.vec3("sun_direction_to_sun");
    cfg.opt("sun_range_m", sun_range_);
    cfg.opt("roi_fraction", roi_);
    cfg.opt("good_fraction_of_distance", good_tol_);
    cfg.opt("max_sigma_um_for_range", max_sigma_um_);
    cfg.opt("min_coverage_for_range", min_coverage_);
  }

  json resolved() const override {
    return {{"distances_m", dark_},
            {"sun_distances_m", sun_},
            {"repeats", repeats_},
            {"speckle", speckle_},
            {"sun_spectrum", spectrum_},
            {"sun_direction_to_sun", {sun_dir_.x(), sun_dir_.y(), sun_dir_.z()}},
            {"sun_range_m", sun_range_},
            {"roi_fraction", roi_},
            {"good_fraction_of_distance", good_tol_},
            {"max_sigma_um_for_range", max_sigma_um_},
            {"min_coverage_for_range", min_coverage_}};
  }

  std::vector<StudyPoint> plan(const BaseScene& base, std::uint64_t seed) const override {
    std::vector<StudyPoint> pts;
    auto add = [&](const std::string& cond, double z) {
      // The plane fills both cameras' fields of view (15 deg, 0.1 m baseline) with margin.
      const double size = 0.4 * z + 0.2;
      std::vector<std::pair<std::string, YAML::Node>> sets = {
          {"seed", YAML::Node(seed)},
          {"objects.0.pose.position", yaml_vec({0, 0, z})},
          {"objects.0.size", yaml_vec({size, size})},
          {"render.speckle", YAML::Node(speckle_)}};
      if (cond == "sun") {
        sets.push_back({"sun.direction_to_sun", yaml_vec({sun_dir_.x(), sun_dir_.y(), sun_dir_.z()})});
        sets.push_back({"sun.spectrum", YAML::Node(spectrum_)});
        sets.push_back({"working_range_m", yaml_vec({0.45, sun_range_})});
      }
      pts.push_back({point_id(cond + "_z", z), {{"condition", cond}, {"z_m", z}, {"repeats", repeats_},
                                                 {"roi_fraction", roi_}, {"good_fraction_of_distance", good_tol_}},
                     base.text_with(sets)});
    };
    for (double z : dark_) add("dark", z);
    for (double z : sun_) add("sun", z);
    return pts;
  }

  json compute(const StudyPoint& p, const BaseScene& base, int threads) const override {
    const scenes::Scene scene = base.load(p.scene_text, p.id);
    const double z = p.params["z_m"].get<double>();
    const int repeats = p.params["repeats"].get<int>();
    const sim::RenderResult r = render_point(scene, threads, true);
    const recon::ReconOptions opt = recon_options(scene, threads);
    const recon::ReconPlan plan = recon::make_plan(r.calib, opt);

    // The region: the central roi fraction of the raw left image where the plane is seen.
    const int w = r.meta.width, h = r.meta.height;
    const double roi = p.params["roi_fraction"].get<double>();
    const auto [x0, x1, y0, y1] = central_roi(w, h, roi);
    const double tol = p.params["good_fraction_of_distance"].get<double>() * z;
    std::vector<int> n(std::size_t(w) * h, 0);
    std::vector<double> sum(n.size(), 0), sum2(n.size(), 0);
    long region = 0;
    const std::vector<unsigned char> seen = seen_by_both(r, roi, &region);
    double coverage_sum = 0, bias_sum = 0, plane_sum = 0;
    long bias_n = 0;
    for (int k = 0; k < repeats; ++k) {
      // Repeated captures of the static scene: the same signal (and frozen speckle), fresh
      // sensor noise.
      const Stack stack = sim::reexpose(scene, r, hash_coords({scene.seed, 0x50524543ull, std::uint64_t(k)}), threads);
      const recon::ReconResult rec = recon::reconstruct(stack, plan, opt);
      long good = 0;
      for (int y = y0; y < y1; ++y)
        for (int x = x0; x < x1; ++x) {
          const std::size_t i = std::size_t(y) * w + x;
          const float zt = r.truth[0].depth(x, y), zm = rec.depth(x, y);
          if (!seen[i] || !(zm > 0) || std::abs(zm - zt) > tol) continue;
          ++n[i];
          sum[i] += zm - zt;  // about the truth: the plane's own depth gradient drops out
          sum2[i] += double(zm - zt) * (zm - zt);
          bias_sum += zm - zt;
          ++bias_n;
          ++good;
        }
      coverage_sum += region > 0 ? double(good) / double(region) : 0;
      plane_sum += fit_plane(rec, roi).rms_m;
    }
    // Per pixel, the standard deviation over the captures where it was good in all of them.
    std::vector<double> sd;
    double var_sum = 0;
    for (std::size_t i = 0; i < n.size(); ++i)
      if (n[i] == repeats) {
        const double m = sum[i] / repeats, v = std::max(0.0, (sum2[i] - repeats * m * m) / (repeats - 1));
        sd.push_back(std::sqrt(v));
        var_sum += v;
      }
    double median = std::nan("");
    if (!sd.empty()) {
      std::nth_element(sd.begin(), sd.begin() + std::ptrdiff_t(sd.size() / 2), sd.end());
      median = sd[sd.size() / 2];
    }
    // Closed form (sim/theory.h) of the unfiltered subpixel disparity, through the bilinear
    // rectification's 4/9 noise factor, to depth: sigma_z = z^2 sigma_d / (f b).
    const double var_px = sim::code_disparity_variance_px2(scene, r, x0, x1, y0, y1, 10, sim::sensor_extra_variance_e2(scene, r));
    const double scale = plan.rect.fx() / r.calib.left.fx;
    const double sigma_d = std::sqrt(var_px * 4.0 / 9.0) * scale;
    const double sigma_theory = z * z * sigma_d / (plan.rect.fx() * r.calib.baseline_m());
    return json::array({{{"condition", p.params["condition"]},
                         {"z_m", z},
                         {"repeats", repeats},
                         {"exposure_ms", r.meta.exposure_s * 1e3},
                         {"coverage", coverage_sum / repeats},
                         {"sigma_um", sd.empty() ? std::nan("") : 1e6 * std::sqrt(var_sum / double(sd.size()))},
                         {"sigma_median_um", 1e6 * median},
                         {"sigma_theory_unfiltered_um", 1e6 * sigma_theory},
                         {"sigma_d_theory_unfiltered_px", sigma_d},
                         {"plane_rms_um", 1e6 * plane_sum / repeats},
                         {"bias_um", bias_n > 0 ? 1e6 * bias_sum / double(bias_n) : std::nan("")},
                         {"pixels_all_captures", long(sd.size())},
                         {"pixels_region", region}}});
  }

  StudySummary summarize(const std::vector<json>& rows) const override {
    struct Series {
      std::vector<double> z, sigma, theory, coverage, plane;
    } dark, sun;
    for (const json& r : rows) {
      Series& s = r["condition"] == "sun" ? sun : dark;
      s.z.push_back(r["z_m"].get<double>());
      auto num = [&](const char* k) { return r[k].is_number() ? r[k].get<double>() : std::nan(""); };
      s.sigma.push_back(num("sigma_um"));
      s.theory.push_back(num("sigma_theory_unfiltered_um"));
      s.coverage.push_back(num("coverage"));
      s.plane.push_back(num("plane_rms_um"));
    }
    StudySummary out;
    auto& v = out.values;
    v["sigma_um_dark_at_0p6m"] = loglog_interp(dark.z, dark.sigma, 0.6);
    v["sigma_um_sun_at_0p6m"] = loglog_interp(sun.z, sun.sigma, 0.6);
    v["plane_rms_um_dark_at_0p6m"] = loglog_interp(dark.z, dark.plane, 0.6);
    v["sigma_theory_unfiltered_um_dark_at_0p6m"] = loglog_interp(dark.z, dark.theory, 0.6);
    // The exponent over the distances the camera covers.
    std::vector<double> zf, sf;
    for (std::size_t i = 0; i < dark.z.size(); ++i)
      if (dark.coverage[i] >= min_coverage_ && std::isfinite(dark.sigma[i])) {
        zf.push_back(dark.z[i]);
        sf.push_back(dark.sigma[i]);
      }
    v["exponent_dark"] = loglog_fit(zf, sf).first;
    v["exponent_theory_dark"] = loglog_fit(dark.z, dark.theory).first;
    double max_range = std::nan("");
    for (std::size_t i = 0; i < sun.z.size(); ++i)
      if (sun.coverage[i] >= min_coverage_ && sun.sigma[i] <= max_sigma_um_) max_range = sun.z[i];
    v["max_range_m_sun"] = max_range;
    out.doc = {{"sigma_um_dark_at_0p6m", "per-pixel standard deviation over repeated captures, dark, at 0.6 m (um; log-log interpolated)"},
               {"sigma_um_sun_at_0p6m", "the same in direct sunlight (um)"},
               {"plane_rms_um_dark_at_0p6m", "RMS deviation of one capture from a fitted plane, dark, 0.6 m: temporal noise plus the frozen speckle (um)"},
               {"sigma_theory_unfiltered_um_dark_at_0p6m", "closed-form (Cramer-Rao) sigma_z of the unfiltered disparity at 0.6 m (um)"},
               {"exponent_dark", "log-log slope of sigma against distance, dark, over distances with coverage >= min_coverage_for_range"},
               {"exponent_theory_dark", "the same slope of the closed form"},
               {"max_range_m_sun", "farthest sunlit distance with coverage >= min_coverage_for_range and sigma <= max_sigma_um_for_range (m)"}};
    Plot p1{"precision.png", "Per-pixel precision against distance (paper Fig. 3)", "distance to the plane (m)",
            "per-pixel standard deviation (um)", true, true, {}, {}, {}};
    p1.series.push_back({"twin, dark", dark.z, dark.sigma, {}, "o-"});
    p1.series.push_back({"twin, direct sunlight", sun.z, sun.sigma, {}, "s-"});
    p1.series.push_back({"closed form, dark (unfiltered disparity)", dark.z, dark.theory, {}, "--"});
    p1.series.push_back({"closed form, sunlight (unfiltered disparity)", sun.z, sun.theory, {}, ":"});
    p1.series.push_back({"paper: < 100 um at 0.6 m, dark", {0.6}, {100}, {}, "kv"});
    Plot p2{"coverage.png", "Coverage of the plane against distance", "distance to the plane (m)",
            "fraction of pixels within the error bound", false, false, {}, {{min_coverage_, "range threshold"}}, {}};
    p2.series.push_back({"dark", dark.z, dark.coverage, {}, "o-"});
    p2.series.push_back({"direct sunlight", sun.z, sun.coverage, {}, "s-"});
    out.plots = {p1, p2};
    const double s06 = v["sigma_um_dark_at_0p6m"].get<double>();
    const double p06 = v["plane_rms_um_dark_at_0p6m"].get<double>();
    out.paper = {{"per-pixel precision, dark, 0.6 m (Fig. 3, Table III)", "< 100 um (0.1 mm)", number_um(s06), s06 / 100},
                 {"scaling with distance, dark (Fig. 3)", "z^2 (exponent 2)", format_number(v["exponent_dark"].get<double>()),
                  v["exponent_dark"].get<double>() / 2},
                 {"total 3D noise per pixel, 0.6 m (abstract)", "0.3 mm", number_um(p06), p06 / 300},
                 {"reconstruction in direct sunlight (Sec. IV.A)", "up to 1.3 m",
                  std::isfinite(max_range) ? format_number(max_range) + " m" : "none", max_range / 1.3}};
    out.notes_md =
        "- Plane: the base scene's first object, moved to each distance and sized 0.4 z + 0.2 m to fill both fields of view; " +
        std::to_string(repeats_) +
        " captures per distance re-expose one render (the same signal and frozen speckle, fresh sensor noise), "
        "so the per-pixel standard deviation is the temporal noise the paper measures by repeated 3D images.\n"
        "- A pixel counts when its depth lies within good_fraction_of_distance of the truth; its standard deviation "
        "uses the captures where it counted in every one. sigma_um is the RMS over those pixels of the central roi_fraction.\n"
        "- In sunlight the working range (the disparity window) is widened to sun_range_m.\n"
        "- The closed form is the Cramer-Rao limit of temporal-code matching for the unfiltered subpixel disparity "
        "(PHYSICS.md), with shot, read, dark and quantisation noise; the reconstruction's 1D median lowers the measured "
        "sigma below it, by less than the sqrt(pi/(2n)) of independent samples.\n"
        "- plane_rms_um is one capture's deviation from a fitted plane: temporal noise plus the static speckle error, "
        "which repeated captures of a static scene cannot see.";
    return out;
  }

 private:
  static std::string number_um(double v) { return std::isfinite(v) ? format_number(v) + " um" : "n/a"; }
  std::vector<double> dark_{0.45, 0.5, 0.6, 0.7, 0.8, 1.0, 1.2, 1.5};
  std::vector<double> sun_{0.45, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0};
  int repeats_ = 5;
  bool speckle_ = true;
  std::string spectrum_ = "AM0";
  Eigen::Vector3d sun_dir_ = Eigen::Vector3d(0.3, -0.4, -1.0);
  double sun_range_ = 2.1;
  double roi_ = 0.8;
  double good_tol_ = 0.01;
  double max_sigma_um_ = 1000;
  double min_coverage_ = 0.9;
};
}  // namespace

std::unique_ptr<Study> make_precision_study() { return std::make_unique<PrecisionStudy>(); }

}  // namespace sltwin::app
