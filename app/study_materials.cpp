// `sltwin study materials` (paper Table II): every material of the library on a plane tilted
// away from the camera axis; coverage, noise and bias per material and angle, and a compliance
// class per material from thresholds stated in the report.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "study_core.h"
#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
#include "sltwin/sim/render.h"

namespace sltwin::app {

namespace {
using nlohmann::json;
namespace fs = std::filesystem;

// The paper's class of each library material (Table II), where the paper names it.
std::string paper_class(const std::string& m) {
  static const std::map<std::string, std::string> c = {
      {"brushed_aluminium", "tolerant at all angles"}, {"white_plastic", "tolerant at all angles"},
      {"grey_plastic", "tolerant at all angles"},      {"composite", "tolerant at all angles"},
      {"white_panel", "tolerant at all angles"},       {"mli", "tolerant above 10 deg"},
      {"polished_metal", "tolerant above 10 deg"},     {"glossy_white_paint", "tolerant above 10 deg"},
      {"glossy_black_paint", "tolerant above 10 deg"}, {"solar_panel", "limited (best above 10 deg)"},
      {"osr", "non-compliant"}};
  const auto it = c.find(m);
  return it == c.end() ? "not in Table II" : it->second;
}

class MaterialsStudy final : public Study {
 public:
  std::string name() const override { return "materials"; }
  std::string title() const override { return "flight-material compliance against tilt (paper Table II)"; }
  std::string default_scene() const override { return "plane_600mm.yaml"; }

  void quick_sizes() override {
    materials_ = {"white_plastic", "mli", "osr"};
    angles_ = {0, 20};
  }
  std::unique_ptr<Study> clone() const override { return std::make_unique<MaterialsStudy>(*this); }

  void read(const YamlReader& cfg) override {
    cfg.opt("materials", materials_);
    cfg.opt("angles_deg", angles_);
    cfg.opt("distance_m", z_);
    cfg.opt("speckle", speckle_);
    cfg.opt("roi_fraction", roi_);
    cfg.opt("good_fraction_of_distance", good_tol_);
    cfg.opt("min_coverage_good", good_cov_);
    cfg.opt("min_coverage_limited", limited_cov_);
  }

  void validate(const YamlReader& cfg) override {
    if (materials_.empty()) cfg.fail("materials", "needs at least one material");
    for (const auto& m : materials_)
      if (!path_exists(std::string(SLTWIN_DATA_DIR) + "/materials/" + m + ".yaml"))
        cfg.fail("materials", "no material '" + m + "' in materials/");
    if (angles_.empty()) cfg.fail("angles_deg", "needs at least one angle");
    for (double a : angles_)
      if (!(a >= 0 && a <= 75)) cfg.fail("angles_deg", "angles must lie in [0, 75] deg");
    if (!(z_ >= 0.45 && z_ <= 1.5)) cfg.fail("distance_m", "must lie in the working range [0.45, 1.5] m");
    if (!(roi_ > 0 && roi_ <= 1)) cfg.fail("roi_fraction", "must be in (0, 1]");
    if (!(good_tol_ > 0 && good_tol_ < 0.2)) cfg.fail("good_fraction_of_distance", "must be in (0, 0.2)");
    if (!(good_cov_ > 0 && good_cov_ <= 1)) cfg.fail("min_coverage_good", "must be in (0, 1]");
    if (!(limited_cov_ > 0 && limited_cov_ < good_cov_)) cfg.fail("min_coverage_limited", "must be in (0, min_coverage_good)");
    std::sort(angles_.begin(), angles_.end());
  }

  json resolved() const override {
    return {{"materials", materials_},         {"angles_deg", angles_}, {"speckle", speckle_},
            {"distance_m", z_},                {"roi_fraction", roi_},
            {"good_fraction_of_distance", good_tol_}, {"min_coverage_good", good_cov_},
            {"min_coverage_limited", limited_cov_}};
  }

  std::vector<StudyPoint> plan(const BaseScene& base, std::uint64_t seed) const override {
    std::vector<StudyPoint> pts;
    for (const auto& m : materials_)
      for (double a : angles_) {
        // Tilted about the vertical axis: the normal turns a from the device's z-axis. The
        // plane grows by 1/cos(a) along the tilt to keep filling the field of view.
        const double size = 0.4 * z_ + 0.2;
        const std::vector<std::pair<std::string, YAML::Node>> sets = {
            {"seed", YAML::Node(seed)},
            {"objects.0.pose.position", yaml_vec({0, 0, z_})},
            {"objects.0.pose.rotation_deg", yaml_vec({0, a, 0})},
            {"objects.0.size", yaml_vec({size / std::cos(a * M_PI / 180), size})},
            {"objects.0.material", YAML::Node(m)},
            {"render.speckle", YAML::Node(speckle_)}};
        pts.push_back({point_id(m + "_tilt", a, 1),
                       {{"material", m}, {"angle_deg", a}, {"roi_fraction", roi_}, {"good_fraction_of_distance", good_tol_}},
                       base.text_with(sets)});
      }
    return pts;
  }

  json compute(const StudyPoint& p, const BaseScene& base, int threads) const override {
    const scenes::Scene scene = base.load(p.scene_text, p.id);
    sim::RenderResult r = render_point(scene, threads);
    const recon::ReconOptions opt = recon_options(scene, threads);
    const double roi = p.params["roi_fraction"].get<double>();
    long region = 0;
    const std::vector<unsigned char> seen = seen_by_both(r, roi, &region);
    const recon::ReconResult rec = recon::reconstruct(sim::take_stack(r), r.calib, opt);  // moves the frames only
    const ImageF& truth = r.truth[0].depth;
    long good = 0, valid = 0;
    double bias = 0;
    for (std::size_t i = 0; i < seen.size(); ++i) {
      if (!seen[i]) continue;
      const float zm = rec.depth.data[i], zt = truth.data[i];
      if (!(zm > 0)) continue;
      ++valid;
      if (std::abs(zm - zt) > p.params["good_fraction_of_distance"].get<double>() * zt) continue;
      ++good;
      bias += zm - zt;
    }
    const PlaneFit f = fit_plane(rec, roi);
    return json::array({{{"material", p.params["material"]},
                         {"angle_deg", p.params["angle_deg"]},
                         {"exposure_ms", r.meta.exposure_s * 1e3},
                         {"coverage", region > 0 ? double(good) / double(region) : 0.0},
                         {"valid_fraction", region > 0 ? double(valid) / double(region) : 0.0},
                         {"noise_um", 1e6 * f.rms_m},
                         {"bias_um", good > 0 ? 1e6 * bias / double(good) : std::nan("")},
                         {"pixels_region", region}}});
  }

  StudySummary summarize(const std::vector<json>& rows) const override {
    StudySummary out;
    Plot cov{"coverage.png", "Coverage against tilt, per material (paper Table II)", "surface normal from the camera axis (deg)",
             "coverage (fraction within the error bound)", false, false, {}, {{good_cov_, "good"}, {limited_cov_, "limited"}}, {}};
    Plot noise{"noise.png", "Noise against tilt, per material", "surface normal from the camera axis (deg)",
               "RMS deviation from the fitted plane (um)", false, true, {}, {}, {}};
    json classes = json::object();
    int agree = 0, compared = 0;
    for (const auto& m : materials_) {
      std::vector<double> a, c, n;
      for (const json& r : rows)
        if (r["material"] == m) {
          a.push_back(r["angle_deg"].get<double>());
          c.push_back(r["coverage"].get<double>());
          n.push_back(r["noise_um"].is_number() ? r["noise_um"].get<double>() : std::nan(""));
        }
      cov.series.push_back({m, a, c, {}, "o-"});
      noise.series.push_back({m, a, n, {}, "o-"});
      // The class: good (coverage >= min_coverage_good) at every angle; good from some angle on;
      // limited (best coverage >= min_coverage_limited); otherwise non-compliant.
      std::string cls;
      std::size_t from = a.size();
      while (from > 0 && c[from - 1] >= good_cov_) --from;
      const double best = c.empty() ? 0 : *std::max_element(c.begin(), c.end());
      char buf[64];
      if (from == 0) cls = "tolerant at all angles";
      else if (from < a.size()) {
        std::snprintf(buf, sizeof buf, "tolerant from %g deg", a[from]);
        cls = buf;
      } else if (best >= limited_cov_) cls = "limited";
      else cls = "non-compliant";
      classes[m] = cls;
      const std::string paper = paper_class(m);
      std::snprintf(buf, sizeof buf, "best coverage %.2f", best);
      out.paper.push_back({"Table II: " + m, paper, cls + " (" + buf + ")", std::nan("")});
      if (paper != "not in Table II") {
        ++compared;
        const bool all = paper == "tolerant at all angles", above = paper.rfind("tolerant above", 0) == 0;
        const bool twin_all = from == 0, twin_from = from > 0 && from < a.size();
        agree += (all && twin_all) || (above && twin_from) || (paper.rfind("limited", 0) == 0 && cls == "limited") ||
                 (paper == "non-compliant" && cls == "non-compliant");
      }
    }
    out.values["classes"] = classes;
    out.values["agreement_with_table_ii"] = compared > 0 ? double(agree) / compared : std::nan("");
    out.doc = {{"classes", "compliance class of each material (thresholds in the report)"},
               {"agreement_with_table_ii", "fraction of the materials Table II names whose twin class matches the paper's"}};
    out.plots = {cov, noise};
    char th[256];
    std::snprintf(th, sizeof th,
                  "- Classes: good at an angle when coverage >= %.2f; tolerant at all angles when good at every angle; "
                  "tolerant from X deg when good at X and every larger angle; limited when the best coverage is >= %.2f; "
                  "non-compliant otherwise.\n",
                  good_cov_, limited_cov_);
    out.notes_md = std::string(th) +
                   "- A plane of each material at distance_m, turned about the vertical axis by each angle (the cameras "
                   "converge, so at 0 deg the normal is still 3.6 deg off each camera's axis); one capture, auto-exposed. "
                   "Coverage counts pixels that both cameras see whose depth lies within good_fraction_of_distance of the "
                   "truth. Noise: RMS deviation from a robustly fitted plane (frozen speckle included). Bias: the mean "
                   "depth error of the counted pixels.\n"
                   "- Agreement counts a match of the class kind (all angles, from some angle, limited, non-compliant); "
                   "the paper's 10 deg threshold is not compared to the twin's angle.";
    return out;
  }

 private:
  std::vector<std::string> materials_{"brushed_aluminium", "white_plastic",      "grey_plastic", "composite",
                                      "white_panel",       "mli",                "polished_metal", "glossy_white_paint",
                                      "glossy_black_paint", "solar_panel",       "osr",          "black_paint"};
  std::vector<double> angles_{0, 5, 10, 20, 30, 45, 60};
  double z_ = 0.6;
  bool speckle_ = true;
  double roi_ = 0.8;
  double good_tol_ = 0.01;
  double good_cov_ = 0.8;
  double limited_cov_ = 0.3;
};
}  // namespace

std::unique_ptr<Study> make_materials_study() { return std::make_unique<MaterialsStudy>(); }

}  // namespace sltwin::app
