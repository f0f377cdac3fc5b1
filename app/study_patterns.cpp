// `sltwin study patterns` (paper Sec. III.A): exhaustive search of the fringe frequency set
// under the projector's limits (the highest frequency always in, 3 phases, the best ratio of
// main lobe to side lobe of the code's ZNCC over the working range's disparity window), the
// pattern file it writes, and the precision study run with the optimized set, the camera
// definition's set and a naive one.
#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <sstream>

#include "study_core.h"
#include "sltwin/calib/pattern_search.h"
#include "sltwin/core/error.h"

namespace sltwin::app {

namespace {
using nlohmann::json;

std::string freq_text(const std::vector<double>& f) {
  std::string s;
  for (double x : f) {
    if (!s.empty()) s += ' ';
    s += format_number(x, 4);
  }
  return s;
}

json set_json(const calib::PatternSet& s) {
  return {{"cycles_per_px", s.cycles_per_px},
          {"side_lobe", s.side_lobe},
          {"side_lobe_at_px", s.side_lobe_at_px},
          {"main_lobe_half_width_px", s.main_lobe_half_width_px},
          {"rms_cycles_per_px", s.rms_cycles_per_px}};
}

class PatternsStudy final : public Study {
 public:
  bool reads_normalize() const override { return false; }  // in the settings of the study it runs
  std::string name() const override { return "patterns"; }
  std::string title() const override { return "frequency-set selection for the fringe code (paper Sec. III.A)"; }
  std::string default_scene() const override { return "plane_600mm.yaml"; }

  std::string normalize() const override { return precision_ ? precision_->normalize() : normalize_; }
  void configure(const YamlReader& cfg, bool quick, bool full) override {
    Study::configure(cfg, quick, full);
    precision_ = make_precision_study();
    const YamlReader settings =
        settings_ ? *settings_
                  : YamlReader(YAML::Load("{distances_m: [0.5, 0.8, 1.2], sun_distances_m: [1.0], repeats: 3, "
                                          "quick: {distances_m: [0.6, 1.2], sun_distances_m: [1.0], repeats: 3}}"),
                               cfg.file(), "precision");
    precision_->configure(settings, quick, full);
    settings.finish();
  }

  void read(const YamlReader& cfg) override {
    const bool top = !read_once_;
    read_once_ = true;
    cfg.opt("frequencies", o_.frequencies);
    cfg.opt("phases", o_.phases);
    cfg.opt("min_cycles_per_px", o_.min_cycles_per_px);
    cfg.opt("grid_cycles_per_px", o_.grid_cycles_per_px);
    cfg.opt("step_px", o_.step_px);
    cfg.opt("tie_tolerance", o_.tie_tolerance);
    cfg.opt("window_margin_px", margin_px_);
    cfg.opt("top", top_);
    cfg.opt("compare", compare_);
    if (cfg.has("naive_cycles_per_px")) naive_ = cfg.get<std::vector<double>>("naive_cycles_per_px");
    if (cfg.has("precision")) {
      if (!top) cfg.fail("precision", "belongs at the top of the config (its own quick: section goes inside it)");
      settings_ = cfg.child("precision");
    }
  }

  void validate(const YamlReader& cfg) override {
    try {
      calib::PatternSearchOptions t = o_;
      t.max_cycles_per_px = std::max(0.01, 2 * o_.min_cycles_per_px);  // the projector's value comes with the scene
      t.grid_cycles_per_px = std::min(o_.grid_cycles_per_px, t.max_cycles_per_px - o_.min_cycles_per_px);
      t.check();
    } catch (const std::invalid_argument& e) {
      const std::string m = e.what();
      cfg.fail(m.substr(0, m.find(':')), m);
    }
    if (!(margin_px_ >= 0 && margin_px_ <= 1000)) cfg.fail("window_margin_px", "must be in [0, 1000] px");
    if (top_ < 1 || top_ > 1000) cfg.fail("top", "must be in [1, 1000]");
    if (!naive_.empty() && int(naive_.size()) != o_.frequencies)
      cfg.fail("naive_cycles_per_px", "needs as many frequencies as 'frequencies' (" + std::to_string(o_.frequencies) + ")");
    for (double f : naive_)
      if (!(f > 0 && f < 0.5)) cfg.fail("naive_cycles_per_px", "frequencies must be in (0, 0.5) cycles/px");
  }

  void quick_sizes() override { o_.grid_cycles_per_px = 0.001; }

  std::unique_ptr<Study> clone() const override {
    auto c = std::make_unique<PatternsStudy>();
    c->o_ = o_;
    c->margin_px_ = margin_px_;
    c->top_ = top_;
    c->compare_ = compare_;
    c->naive_ = naive_;
    c->read_once_ = read_once_;
    return c;
  }

  json resolved() const override {
    return {{"frequencies", o_.frequencies},
            {"phases", o_.phases},
            {"min_cycles_per_px", o_.min_cycles_per_px},
            {"grid_cycles_per_px", o_.grid_cycles_per_px},
            {"step_px", o_.step_px},
            {"tie_tolerance", o_.tie_tolerance},
            {"window_margin_px", margin_px_},
            {"top", top_},
            {"compare", compare_},
            {"naive_cycles_per_px", naive_.empty() ? json("auto: the highest times 1, 7/8, 3/4, ...") : json(naive_)},
            {"precision", precision_->resolved()}};
  }

  std::vector<StudyPoint> plan(const BaseScene& base, std::uint64_t seed) const override {
    const scenes::Scene scene = base.load(base.text_with({}), "search");
    const calib::RigDefinition& rig = scene.rig;
    const double fx = rig.left.fx;
    calib::PatternSearchOptions o = o_;
    o.max_cycles_per_px = calib::cycles_per_px(rig.projector, rig.projector.max_tilt_mrad * 1e-3, fx);
    // The disparity window the reconstruction searches for this rig and working range (the
    // rig's true calibration, the margin included), in pixels of the raw focal length, the
    // search's unit: an offset of w rectified pixels is w fx / f_rect of them.
    const recon::CodeCheck cc = recon::check_scene_window(calib::calibration_from_rig(rig), rig.z_min_m, rig.z_max_m,
                                                          scene.file, "working_range_m", scene_code(scene), true);
    const double f_rect = cc.window.rect.fx(), span_px = cc.window.d_max - cc.window.d_min;
    o.window_px = span_px * fx / f_rect + margin_px_;
    // A set's unique window as the reconstruction computes it (rectified pixels).
    auto unique_px = [&](const std::vector<double>& f) {
      std::vector<double> rect;
      for (double x : f) rect.push_back(x * fx / f_rect);
      const double u = calib::code_uniqueness(rect, {}, cc.window.rect.width).unique_px;
      return std::isfinite(u) ? json(u) : json(nullptr);
    };
    calib::PatternSearchResult res;
    try {
      res = calib::search_patterns(o, top_);
    } catch (const std::invalid_argument& e) {
      const std::string m = e.what();
      throw InputError(base.origin(), m.substr(0, m.find(':')),
                       "the search cannot run with the projector and working range of " + base.path() + ": " + m);
    }
    // The camera definition's own set and a naive one (equal steps down from the highest).
    std::vector<double> proto;
    for (const calib::PatternStep& s : rig.projector.patterns) {
      const double f = calib::cycles_per_px(rig.projector, s.tilt_rad, fx);
      if (std::find_if(proto.begin(), proto.end(), [&](double g) { return std::abs(g - f) < 1e-9; }) == proto.end()) proto.push_back(f);
    }
    std::vector<double> naive = naive_;
    if (naive.empty())
      for (int k = 0; k < o.frequencies; ++k) naive.push_back(o.max_cycles_per_px * (1 - 0.125 * k));
    json top = json::array();
    for (const calib::PatternSet& s : res.top) top.push_back(set_json(s));
    auto frames_json = [&](const std::vector<double>& f, int phases) {
      json a = json::array();
      for (const calib::PatternStep& s : calib::pattern_steps(f, phases, rig.projector, fx))
        a.push_back({{"tilt_mrad", s.tilt_rad * 1e3}, {"phase_deg", s.phase_rad * 180.0 / M_PI}});
      return a;
    };
    const int proto_phases = int(rig.projector.patterns.size() / std::max<std::size_t>(1, proto.size()));
    json search = {{"options",
                    {{"max_cycles_per_px", o.max_cycles_per_px},
                     {"window_px", o.window_px},
                     {"recon_window_span_px", span_px},
                     {"f_rect_px", f_rect},
                     {"fx_px", fx},
                     {"evaluated", res.evaluated},
                     {"candidates", res.candidates}}},
                   {"sets",
                    {{"optimized", set_json(res.best)},
                     {"prototype", set_json(calib::evaluate_pattern_set(proto, o))},
                     {"naive", set_json(calib::evaluate_pattern_set(naive, o))}}},
                   {"unique_px",
                    {{"optimized", unique_px(res.best.cycles_per_px)}, {"prototype", unique_px(proto)}, {"naive", unique_px(naive)}}},
                   {"frames",
                    {{"optimized", frames_json(res.best.cycles_per_px, o.phases)},
                     {"prototype", frames_json(calib::evaluate_pattern_set(proto, o).cycles_per_px, proto_phases)},
                     {"naive", frames_json(calib::evaluate_pattern_set(naive, o).cycles_per_px, o.phases)}}},
                   {"top", top}};
    std::vector<StudyPoint> pts;
    pts.push_back({"search", search, ""});
    if (!compare_) return pts;
    for (const char* set : {"optimized", "prototype", "naive"}) {
      // The set inline in the scene (projector.patterns), so each point's scene is complete.
      YAML::Node frames(YAML::NodeType::Sequence);
      for (const json& s : search["frames"][set]) {
        YAML::Node fr;
        fr["tilt_mrad"] = s["tilt_mrad"].get<double>();
        fr["phase_deg"] = s["phase_deg"].get<double>();
        fr.SetStyle(YAML::EmitterStyle::Flow);
        frames.push_back(fr);
      }
      YAML::Node pat;
      pat["name"] = std::string(set);
      pat["frames"] = frames;
      const BaseScene b = base.with({{"projector.patterns", pat}});
      for (StudyPoint& ip : precision_->plan(b, seed))
        pts.push_back({std::string(set) + "__" + ip.id, {{"set", set}, {"inner_id", ip.id}, {"inner", ip.params}}, std::move(ip.scene_text)});
    }
    return pts;
  }

  json compute(const StudyPoint& p, const BaseScene& base, int threads) const override {
    if (p.id == "search") {
      json rows = json::array();
      for (const char* set : {"optimized", "prototype", "naive"}) {
        const json& s = p.params["sets"][set];
        rows.push_back({{"kind", "set"}, {"set", set}, {"rank", 0}, {"cycles_per_px", freq_text(s["cycles_per_px"].get<std::vector<double>>())},
                        {"side_lobe", s["side_lobe"]}, {"side_lobe_at_px", s["side_lobe_at_px"]},
                        {"main_lobe_half_width_px", s["main_lobe_half_width_px"]}, {"rms_cycles_per_px", s["rms_cycles_per_px"]},
                        {"window_px", p.params["options"]["window_px"]}, {"sets_searched", p.params["options"]["evaluated"]},
                        {"unique_px", p.params["unique_px"][set]}, {"recon_window_span_px", p.params["options"]["recon_window_span_px"]},
                        {"f", s["cycles_per_px"]}, {"frames", p.params["frames"][set]}});
      }
      int rank = 1;
      for (const json& s : p.params["top"])
        rows.push_back({{"kind", "top"}, {"set", "top"}, {"rank", rank++}, {"cycles_per_px", freq_text(s["cycles_per_px"].get<std::vector<double>>())},
                        {"side_lobe", s["side_lobe"]}, {"side_lobe_at_px", s["side_lobe_at_px"]},
                        {"main_lobe_half_width_px", s["main_lobe_half_width_px"]}, {"rms_cycles_per_px", s["rms_cycles_per_px"]}});
      // The search itself is recorded in full in the point's params; keep them for the outputs.
      rows[0]["fx_px"] = p.params["options"]["fx_px"];
      rows[0]["max_cycles_per_px"] = p.params["options"]["max_cycles_per_px"];
      return rows;
    }
    const StudyPoint ip{p.params["inner_id"].get<std::string>(), p.params["inner"], p.scene_text};
    // A set that repeats inside the window is reconstructed with gross-error detection, marked.
    const CodeWindowMark mark = code_window_mark(base.load(p.scene_text, p.id));
    json rows;
    {
      const AmbiguousWindowAllowed allow(mark.exceeded);
      rows = precision_->compute(ip, base, threads);
    }
    mark_rows(rows, mark);
    for (json& r : rows) {
      json out = {{"kind", "precision"}, {"set", p.params["set"]}};
      for (const auto& [k, v] : r.items()) out[k] = v;
      r = std::move(out);
    }
    return rows;
  }

  bool marks_code_window() const override { return true; }

  StudySummary summarize(const std::vector<json>& rows) const override {
    StudySummary out;
    auto& v = out.values;
    std::map<std::string, json> sets;
    std::map<std::string, std::vector<json>> prec;
    double window = std::nan(""), span = std::nan("");
    long searched = 0;
    for (const json& r : rows) {
      if (r["kind"] == "set") {
        sets[r["set"].get<std::string>()] = r;
        if (r.contains("window_px")) window = r["window_px"].get<double>();
        if (r.contains("sets_searched")) searched = r["sets_searched"].get<long>();
        if (r.contains("recon_window_span_px")) span = r["recon_window_span_px"].get<double>();
      } else if (r["kind"] == "precision") {
        json inner = r;
        inner.erase("kind");
        inner.erase("set");
        prec[r["set"].get<std::string>()].push_back(std::move(inner));
      }
    }
    auto num = [](const json& j, const char* k) { return j.contains(k) && j[k].is_number() ? j[k].get<double>() : std::nan(""); };
    v["window_px"] = window;
    v["recon_window_span_px"] = span;
    v["sets_searched"] = searched;
    v["frequencies_optimized"] = sets.count("optimized") ? sets["optimized"]["cycles_per_px"] : json("");
    out.doc = {{"window_px", "the span the search makes the code unique over: the reconstruction's window plus the margin, in "
                             "pixels of the raw focal length (px)"},
               {"recon_window_span_px", "d_max - d_min of the disparity window sltwin reconstruct searches for the scene's "
                                        "rig and working range (rectified px)"},
               {"sets_searched", "frequency sets evaluated by the exhaustive search"},
               {"frequencies_optimized", "the optimized set, cycles per pixel at the image centre, highest first"}};
    for (const char* s : {"optimized", "prototype", "naive"}) {
      const json j = sets.count(s) ? sets[s] : json::object();
      const std::string n = s;
      v["side_lobe_" + n] = num(j, "side_lobe");
      v["main_to_side_lobe_ratio_" + n] = 1 / num(j, "side_lobe");
      v["rms_cycles_per_px_" + n] = num(j, "rms_cycles_per_px");
      out.doc["side_lobe_" + n] = "highest ZNCC side lobe of the " + n + " set within the window (main lobe = 1)";
      out.doc["main_to_side_lobe_ratio_" + n] = "main lobe / side lobe of the " + n + " set";
      out.doc["rms_cycles_per_px_" + n] = "RMS frequency of the " + n + " set (disparity precision goes as its inverse)";
      // Unique window: null (no repeat within the rectified width) reads as unbounded.
      const bool has_u = j.contains("unique_px");
      const double u = has_u && j["unique_px"].is_number() ? j["unique_px"].get<double>() : has_u ? INFINITY : std::nan("");
      v["unique_px_" + n] = std::isfinite(u) ? json(u) : has_u ? json("unbounded") : json(nullptr);
      v["unique_over_window_" + n] = has_u && std::isfinite(span) ? json(!(u < span)) : json(nullptr);
      out.doc["unique_px_" + n] = "the " + n + " set's unique window: the offset at which its ZNCC side lobes reach 0.5 "
                                  "(rectified px, as sltwin reconstruct checks it)";
      out.doc["unique_over_window_" + n] = "the reconstruction's window fits the " + n + " set's unique window";
    }
    // The precision comparison.
    struct Curve {
      std::vector<double> z, sigma, coverage;
    };
    std::map<std::string, Curve> dark;
    for (const auto& [set, rs] : prec) {
      const json sum = precision_->summarize(rs).values;
      v["sigma_um_dark_at_0p6m_" + set] = sum["sigma_um_dark_at_0p6m"];
      v["max_range_m_sun_" + set] = sum["max_range_m_sun"];
      double cov = 0;
      int nc = 0;
      for (const json& r : rs)
        if (r["condition"] == "dark") {
          dark[set].z.push_back(num(r, "z_m"));
          dark[set].sigma.push_back(num(r, "sigma_um"));
          dark[set].coverage.push_back(num(r, "coverage"));
          cov += num(r, "coverage");
          ++nc;
        }
      v["coverage_dark_mean_" + set] = nc ? cov / nc : std::nan("");
      long beyond = 0;
      for (const json& r : rs) beyond += r.value("code_window_exceeded", false);
      v["rows_beyond_code_window_" + set] = beyond;
      out.doc["rows_beyond_code_window_" + set] =
          "precision rows of the " + set + " set whose window is longer than the set's unique window: reconstructed with "
          "gross-error detection (their rejected matches count as lost coverage)";
      out.doc["sigma_um_dark_at_0p6m_" + set] = "precision study with the " + set + " set: per-pixel sigma, dark, 0.6 m (um)";
      out.doc["max_range_m_sun_" + set] = "precision study with the " + set + " set: sunlit range (m)";
      out.doc["coverage_dark_mean_" + set] = "precision study with the " + set + " set: mean coverage over the dark distances";
    }
    if (prec.count("optimized") && prec.count("naive")) {
      const double co = v["coverage_dark_mean_optimized"].get<double>(), cn = v["coverage_dark_mean_naive"].get<double>();
      v["optimized_beats_naive"] = co > cn;
      out.doc["optimized_beats_naive"] = "the optimized set's mean dark coverage (pixels within 1 % of distance) exceeds the naive set's";
    }
    // Plots: the code's ZNCC against the disparity offset, then the precision comparison.
    if (std::isfinite(window)) {
      Plot p{"zncc.png", "Code ZNCC against disparity offset", "disparity offset (px)", "ZNCC of the code", false, false, {}, {}, {}};
      const char* style[] = {"-", "--", ":"};
      int i = 0;
      for (const char* s : {"optimized", "prototype", "naive"}) {
        if (!sets.count(s)) continue;
        const std::vector<double> f = sets[s]["f"].get<std::vector<double>>();
        PlotSeries ser{std::string(s) + " (" + sets[s]["cycles_per_px"].get<std::string>() + ")", {}, {}, {}, style[i++]};
        for (double d = 0; d <= window; d += 0.5) {
          ser.x.push_back(d);
          ser.y.push_back(calib::code_zncc(f, d));
        }
        p.series.push_back(std::move(ser));
      }
      if (sets.count("optimized")) p.hlines.push_back({num(sets["optimized"], "side_lobe"), "optimized side lobe"});
      out.plots.push_back(std::move(p));
    }
    if (!dark.empty()) {
      Plot ps{"precision_by_set.png", "Per-pixel precision, dark, by pattern set", "distance to the plane (m)",
              "per-pixel standard deviation (um)", true, true, {}, {}, {}};
      Plot pc{"coverage_by_set.png", "Coverage, dark, by pattern set", "distance to the plane (m)", "fraction of pixels within 1 % of distance",
              false, false, {}, {}, {}};
      for (const auto& [set, c] : dark) {
        ps.series.push_back({set, c.z, c.sigma, {}, "o-"});
        pc.series.push_back({set, c.z, c.coverage, {}, "o-"});
      }
      out.plots.push_back(std::move(ps));
      out.plots.push_back(std::move(pc));
    }
    Table t;
    t.title = "Pattern sets";
    t.header = {"set", "cycles/px (highest first)", "side lobe", "main/side", "side lobe at (px)", "main lobe half-width (px)", "RMS cycles/px"};
    for (const json& r : rows)
      if (r["kind"] == "set" || r["kind"] == "top")
        t.rows.push_back({r["kind"] == "top" ? "top " + std::to_string(r["rank"].get<int>()) : r["set"].get<std::string>(),
                          r["cycles_per_px"].get<std::string>(), format_number(num(r, "side_lobe"), 4),
                          format_number(1 / num(r, "side_lobe"), 4), format_number(num(r, "side_lobe_at_px"), 4),
                          format_number(num(r, "main_lobe_half_width_px"), 3), format_number(num(r, "rms_cycles_per_px"), 4)});
    out.tables.push_back(std::move(t));
    out.paper = {{"pattern rules (Sec. III.A): highest frequency, 3 phases, best main/side lobe ratio over the working range",
                  "rules only (no figure)",
                  sets.count("optimized") ? sets["optimized"]["cycles_per_px"].get<std::string>() + " cycles/px, main/side " +
                                                format_number(1 / num(sets["optimized"], "side_lobe"), 3)
                                          : "n/a",
                  std::nan("")}};
    out.notes_md =
        "- ZNCC of the code: with N >= 3 equally spaced phases per frequency, rho(d) = (1/K) sum_k cos(2 pi f_k d) exactly "
        "(tests/unit/test_calib.cpp checks it against the codes themselves). The main lobe falls from 1 to rho's first "
        "minimum or zero; the side lobe is the largest rho beyond it, out to the window.\n"
        "- The window is the span d_max - d_min of the disparity window sltwin reconstruct searches for the scene's rig and "
        "working range (its true calibration, rectified, the margin included; about f b (1/z_near - 1/z_far)), in pixels "
        "of the raw focal length, plus window_margin_px; frequencies are in cycles per pixel at the image centre (the "
        "fringe period varies slightly across the field).\n"
        "- Unique window (unique_px_*): the offset at which a set's ZNCC side lobes reach 0.5, in rectified pixels, as "
        "sltwin reconstruct checks it (docs/studies.md, \"The code's unique window\"); a window longer than it is refused "
        "there. Name patterns.json as projector.patterns in a scene (or its camera definition) to use the optimized set.\n"
        "- Search: every set of K-1 grid frequencies from min_cycles_per_px up, with the projector's highest; among sets "
        "within tie_tolerance of the lowest side lobe, the highest RMS frequency wins. patterns.json holds the winner's frames.\n"
        "- Comparison: the precision study (its own settings under 'precision:') with each set inline in the scene: the "
        "optimized set, the camera definition's set, and a naive set (equal steps down from the highest, or naive_cycles_per_px). "
        "A set whose code repeats inside the window would mismatch pixels by a period: its points run with gross-error "
        "detection (rows_beyond_code_window_*), and the matches it rejects show as lost coverage.";
    return out;
  }

  void write_outputs(const std::filesystem::path& out, const std::vector<json>& rows) const override {
    for (const json& r : rows)
      if (r["kind"] == "set" && r["set"] == "optimized" && r.contains("frames")) {
        std::vector<calib::PatternStep> steps;
        for (const json& f : r["frames"]) steps.push_back({f["tilt_mrad"].get<double>() * 1e-3, f["phase_deg"].get<double>() * M_PI / 180.0});
        calib::write_patterns((out / "patterns.json").string(), steps, "optimized",
                              "sltwin study patterns: " + std::to_string(r["f"].size()) + " frequencies (" + r["cycles_per_px"].get<std::string>() +
                                  " cycles/px at the image centre) x " + std::to_string(steps.size() / std::max<std::size_t>(1, r["f"].size())) +
                                  " phases; ZNCC side lobe " + format_number(r["side_lobe"].get<double>(), 4) + " over " +
                                  format_number(r["window_px"].get<double>(), 4) + " px");
      }
  }

 private:
  calib::PatternSearchOptions o_;
  double margin_px_ = 10;
  int top_ = 10;
  bool compare_ = true;
  std::vector<double> naive_;
  std::optional<YamlReader> settings_;
  std::unique_ptr<Study> precision_;
  bool read_once_ = false;
};
}  // namespace

std::unique_ptr<Study> make_patterns_study() { return std::make_unique<PatternsStudy>(); }

}  // namespace sltwin::app
