// `sltwin study sweep`: any scene key (dotted path, camera-definition keys through
// rig.camera_overrides) over a list or a range, several keys crossed, each setting running
// another study's points; the other study's headline figures per setting, one plot per swept
// key and metric.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>

#include "study_core.h"
#include "sltwin/core/error.h"

namespace sltwin::app {

namespace {
using nlohmann::json;

struct SweptKey {
  std::string key, label;
  std::vector<YAML::Node> values;  // scalars
  bool numeric = true;
};

std::string scalar_text(const YAML::Node& n) { return n.as<std::string>(); }

// A value as a point-id fragment: letters, digits, '.', '-' (others become '-').
std::string id_fragment(const std::string& s) {
  std::string o;
  for (char c : s) o += (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-') ? c : '-';
  return o;
}

std::string last_component(const std::string& dotted) {
  const auto p = dotted.rfind('.');
  return p == std::string::npos ? dotted : dotted.substr(p + 1);
}

class SweepStudy final : public Study {
 public:
  bool reads_normalize() const override { return false; }  // in the settings of the study it runs
  std::string name() const override { return "sweep"; }
  std::string title() const override {
    return (inner_ ? "the " + inner_->name() + " study" : std::string("a study")) + " over " + keys_text();
  }
  std::string default_scene() const override { return inner_ ? inner_->default_scene() : "plane_600mm.yaml"; }

  std::string normalize() const override { return inner_ ? inner_->normalize() : normalize_; }
  void configure(const YamlReader& cfg, bool quick, bool full) override {
    Study::configure(cfg, quick, full);
    if (inner_name_.empty()) cfg.fail("study", "a sweep needs the study it runs at each setting ('study: precision')");
    if (inner_name_ == "sweep") cfg.fail("study", "a sweep cannot run a sweep; list several keys to cross them");
    inner_ = make_study(inner_name_);
    if (!inner_) cfg.fail("study", "unknown study '" + inner_name_ + "'");
    const YamlReader settings = settings_ ? *settings_ : YamlReader(YAML::Node(YAML::NodeType::Map), cfg.file(), "settings");
    inner_->configure(settings, quick, full);
    settings.finish();
    // The metrics must be headline figures of the inner study: its summary of no rows names them.
    std::vector<std::string> known;
    try {
      const StudySummary empty = inner_->summarize({});
      for (const auto& [k, v] : empty.values.items())
        if (v.is_number() || v.is_null()) known.push_back(k);
    } catch (const std::exception&) {
      known.clear();  // a study that cannot summarize nothing: the metrics are checked at the end
    }
    if (!known.empty())
      for (const std::string& m : metrics_)
        if (std::find(known.begin(), known.end(), m) == known.end()) {
          std::string list;
          for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
          cfg.fail("metrics", "'" + m + "' is not a headline figure of the " + inner_name_ + " study (" + list + ")");
        }
  }

  void read(const YamlReader& cfg) override {
    const bool top = !read_once_;
    read_once_ = true;
    if (!top && (cfg.has("study") || cfg.has("settings")))
      cfg.fail(cfg.has("study") ? "study" : "settings",
               "belongs at the top of the config (the inner study's own quick: section goes inside settings)");
    cfg.opt("study", inner_name_);
    if (top) settings_ = cfg.opt_child("settings");
    if (cfg.has("metrics")) metrics_ = cfg.get<std::vector<std::string>>("metrics");
    if (cfg.has("keys")) {
      keys_.clear();
      for (const YamlReader& k : cfg.seq("keys")) {
        SweptKey s;
        s.key = k.get<std::string>("key");
        s.label = s.key;
        k.opt("label", s.label);
        const bool has_values = k.has("values"), has_range = k.has("range");
        if (has_values == has_range) k.fail("values", "give either values: [..] or range: {from, to, steps}");
        if (has_values) {
          const YAML::Node v = k.node()["values"];
          if (!v.IsSequence() || v.size() == 0) k.fail("values", "expected a non-empty list of values");
          for (const YAML::Node& x : v) {
            if (!x.IsScalar()) k.fail("values", "every value must be a scalar (number, string or boolean)");
            s.values.push_back(YAML::Clone(x));
            double d;
            s.numeric = s.numeric && YAML::convert<double>::decode(x, d) && std::isfinite(d);
          }
        } else {
          const YamlReader r = k.child("range");
          const double from = r.get<double>("from"), to = r.get<double>("to");
          const int steps = r.get<int>("steps");
          bool log = false;
          r.opt("log", log);
          r.finish();
          if (!std::isfinite(from) || !std::isfinite(to)) r.fail("from", "from and to must be finite");
          if (steps < 2 || steps > 1000) r.fail("steps", "must be in [2, 1000]");
          if (log && !(from > 0 && to > 0)) r.fail("log", "a log range needs from, to > 0");
          for (int i = 0; i < steps; ++i) {
            const double u = double(i) / (steps - 1);
            // 12 significant digits: the ids and the scene text read 0.065, not 0.065000000000000002.
            char buf[32];
            std::snprintf(buf, sizeof buf, "%.12g", log ? from * std::pow(to / from, u) : from + u * (to - from));
            s.values.push_back(YAML::Node(std::string(buf)));
          }
        }
        k.finish();
        keys_.push_back(std::move(s));
      }
    }
  }

  void validate(const YamlReader& cfg) override {
    if (keys_.empty()) cfg.fail("keys", "a sweep needs at least one key: keys: [{key: DOTTED.KEY, values: [..]}]");
    if (keys_.size() > 4) cfg.fail("keys", "at most 4 keys are crossed");
    std::size_t n = 1;
    for (std::size_t i = 0; i < keys_.size(); ++i) {
      n *= keys_[i].values.size();
      if (keys_[i].key == "seed") cfg.fail("keys", "the seed is the study's own 'seed:', not a swept key");
      for (std::size_t j = 0; j < i; ++j)
        if (keys_[j].key == keys_[i].key) cfg.fail("keys", "'" + keys_[i].key + "' is listed twice");
    }
    if (n > 10000) cfg.fail("keys", "the crossed keys give " + std::to_string(n) + " settings (at most 10000)");
    if (metrics_.empty()) cfg.fail("metrics", "name at least one headline figure of the inner study to plot");
  }

  void quick_sizes() override {}  // the inner study takes its quick size; keys as configured

  void full_sizes() override {}  // likewise passed to the inner study

  std::unique_ptr<Study> clone() const override {
    auto c = std::make_unique<SweepStudy>();
    c->inner_name_ = inner_name_;
    c->keys_ = keys_;
    c->metrics_ = metrics_;
    c->read_once_ = read_once_;
    return c;
  }

  json resolved() const override {
    json keys = json::array();
    for (const SweptKey& k : keys_) {
      json v = json::array();
      for (const YAML::Node& x : k.values) v.push_back(value_json(x, k.numeric));
      keys.push_back({{"key", k.key}, {"label", k.label}, {"values", v}});
    }
    return {{"study", inner_name_}, {"settings", inner_->resolved()}, {"keys", keys}, {"metrics", metrics_}};
  }

  std::vector<StudyPoint> plan(const BaseScene& base, std::uint64_t seed) const override {
    std::vector<StudyPoint> pts;
    for (const Setting& s : settings()) {
      std::vector<std::pair<std::string, YAML::Node>> sets;
      json values = json::object();
      for (std::size_t i = 0; i < keys_.size(); ++i) {
        sets.push_back({keys_[i].key, keys_[i].values[s.index[i]]});
        values[keys_[i].key] = value_json(keys_[i].values[s.index[i]], keys_[i].numeric);
      }
      const BaseScene b = base.with(sets);
      for (StudyPoint& ip : inner_->plan(b, seed)) {
        if (ip.scene_text.empty())
          throw InputError("<study " + inner_name_ + ">", "keys", "its point " + ip.id + " has no scene, so it cannot be swept");
        pts.push_back({s.id + "__" + ip.id, {{"setting", s.id}, {"values", values}, {"inner_id", ip.id}, {"inner", ip.params}},
                       std::move(ip.scene_text)});
      }
    }
    return pts;
  }

  bool marks_code_window() const override { return true; }

  json compute(const StudyPoint& p, const BaseScene& base, int threads) const override {
    const StudyPoint ip{p.params["inner_id"].get<std::string>(), p.params["inner"], p.scene_text};
    // A setting whose window is longer than the code runs with gross-error detection, marked.
    const CodeWindowMark mark = code_window_mark(base.load(p.scene_text, p.id));
    json rows;
    {
      const AmbiguousWindowAllowed allow(mark.exceeded);
      rows = inner_->compute(ip, base, threads);
    }
    mark_rows(rows, mark);
    for (json& r : rows) {
      json out = {{"setting", p.params["setting"]}};
      for (const auto& [k, v] : p.params["values"].items()) out[k] = v;
      for (const auto& [k, v] : r.items()) out[k] = v;
      r = std::move(out);
    }
    return rows;
  }

  StudySummary summarize(const std::vector<json>& rows) const override {
    const std::vector<Setting> all = settings();
    std::map<std::string, std::vector<json>> by;
    // Rows of points whose window is longer than their code: listed, not summarized.
    std::map<std::string, long> beyond, total;
    for (const json& r : rows) {
      const std::string setting = r["setting"].get<std::string>();
      ++total[setting];
      if (r.value("code_window_exceeded", false)) {
        ++beyond[setting];
        continue;
      }
      json inner = r;
      inner.erase("setting");
      for (const SweptKey& k : keys_) inner.erase(k.key);
      for (const char* c : {"code_window_exceeded", "window_span_px", "code_unique_px"}) inner.erase(c);
      by[setting].push_back(std::move(inner));
    }
    // metric[m][setting]
    std::vector<std::vector<double>> metric(metrics_.size(), std::vector<double>(all.size(), std::nan("")));
    StudySummary out;
    Table table;
    table.title = "Headline figures of the " + inner_name_ + " study per setting";
    for (const SweptKey& k : keys_) table.header.push_back(k.label);
    for (const std::string& m : metrics_) table.header.push_back(m);
    table.header.push_back("code window");
    json settings_json = json::array();
    long beyond_all = 0;
    for (std::size_t s = 0; s < all.size(); ++s) {
      std::vector<std::string> row;
      json sj = json::object();
      for (std::size_t i = 0; i < keys_.size(); ++i) {
        row.push_back(scalar_text(keys_[i].values[all[s].index[i]]));
        sj[keys_[i].key] = value_json(keys_[i].values[all[s].index[i]], keys_[i].numeric);
      }
      const auto it = by.find(all[s].id);
      json vals = json::object();
      if (it != by.end()) vals = inner_->summarize(it->second).values;
      for (std::size_t m = 0; m < metrics_.size(); ++m) {
        if (it != by.end() && !vals.contains(metrics_[m]))
          throw InputError("<study sweep>", "metrics", "'" + metrics_[m] + "' is not a headline figure of the " + inner_name_ + " study");
        const json& v = vals.contains(metrics_[m]) ? vals[metrics_[m]] : json(nullptr);
        metric[m][s] = v.is_number() ? v.get<double>() : std::nan("");
        sj[metrics_[m]] = std::isfinite(metric[m][s]) ? json(metric[m][s]) : json(nullptr);
        row.push_back(format_number(metric[m][s], 4));
      }
      const long nb = beyond.count(all[s].id) ? beyond[all[s].id] : 0;
      beyond_all += nb;
      row.push_back(nb ? std::to_string(nb) + " of " + std::to_string(total[all[s].id]) +
                             " rows beyond the code's unique window, not summarized"
                       : "within");
      sj["rows_beyond_code_window"] = nb;
      table.rows.push_back(std::move(row));
      settings_json.push_back(std::move(sj));
    }
    out.tables.push_back(std::move(table));
    auto& v = out.values;
    v["inner_study"] = inner_name_;
    v["settings_count"] = all.size();
    v["settings"] = settings_json;
    v["rows_beyond_code_window"] = beyond_all;
    out.doc = {{"inner_study", "the study run at each setting"},
               {"settings_count", "number of settings (every combination of the swept keys' values)"},
               {"settings", "per setting: the swept keys' values, the inner study's metrics (null: not finite) and its rows "
                            "beyond the code's unique window"},
               {"rows_beyond_code_window",
                "data.csv rows of points whose disparity window is longer than their pattern code's unique window "
                "(code_window_exceeded = 1): computed with gross-error detection and left out of the metrics"}};
    for (std::size_t m = 0; m < metrics_.size(); ++m) {
      std::size_t lo = all.size(), hi = all.size();
      for (std::size_t s = 0; s < all.size(); ++s) {
        if (!std::isfinite(metric[m][s])) continue;
        if (lo == all.size() || metric[m][s] < metric[m][lo]) lo = s;
        if (hi == all.size() || metric[m][s] > metric[m][hi]) hi = s;
      }
      const std::string& name = metrics_[m];
      v[name + "_min"] = lo < all.size() ? json(metric[m][lo]) : json(nullptr);
      v[name + "_max"] = hi < all.size() ? json(metric[m][hi]) : json(nullptr);
      v[name + "_argmin"] = lo < all.size() ? all[lo].id : "";
      v[name + "_argmax"] = hi < all.size() ? all[hi].id : "";
      out.doc[name + "_min"] = "smallest " + name + " over the settings";
      out.doc[name + "_max"] = "largest " + name + " over the settings";
      out.doc[name + "_argmin"] = "the setting that gives " + name + "_min";
      out.doc[name + "_argmax"] = "the setting that gives " + name + "_max";
    }
    // One plot per swept key and metric: the metric against the key's value, one series per
    // combination of the other keys.
    for (std::size_t ki = 0; ki < keys_.size(); ++ki) {
      const SweptKey& key = keys_[ki];
      for (std::size_t m = 0; m < metrics_.size(); ++m) {
        Plot p{"sweep_" + id_fragment(last_component(key.key)) + "_" + metrics_[m] + ".png",
               metrics_[m] + " against " + key.label, key.label, metrics_[m], false, false, {}, {}, {}};
        if (!key.numeric) {
          p.xlabel += " (";
          for (std::size_t i = 0; i < key.values.size(); ++i)
            p.xlabel += (i ? ", " : "") + std::to_string(i) + ": " + scalar_text(key.values[i]);
          p.xlabel += ")";
        }
        std::map<std::string, PlotSeries> series;
        std::vector<std::string> order;
        for (std::size_t s = 0; s < all.size(); ++s) {
          std::string label;
          for (std::size_t j = 0; j < keys_.size(); ++j)
            if (j != ki) label += (label.empty() ? "" : ", ") + last_component(keys_[j].key) + " = " + scalar_text(keys_[j].values[all[s].index[j]]);
          if (label.empty()) label = "twin";
          if (!series.count(label)) order.push_back(label);
          PlotSeries& ser = series[label];
          ser.label = label;
          const std::size_t vi = all[s].index[ki];
          ser.x.push_back(key.numeric ? key.values[vi].as<double>() : double(vi));
          ser.y.push_back(metric[m][s]);
        }
        for (const std::string& l : order) p.series.push_back(series[l]);
        out.plots.push_back(std::move(p));
      }
    }
    out.notes_md =
        "- Each setting sets the swept scene keys on the base scene (after the config's overrides), then runs every point of "
        "the " + inner_name_ + " study on it; its headline figures come from that study's own summary of the setting's rows.\n"
        "- Settings: every combination of the keys' values (" + std::to_string(all.size()) + "). The per-row data of every "
        "setting is in data.csv, with the swept keys as columns.\n"
        "- The inner study's own plots and paper table are not drawn here; run it alone for those.\n"
        "- A point whose disparity window (its rig's true calibration over its working range) is longer than its pattern "
        "code's unique window would lock far pixels onto a side lobe of the code (docs/studies.md, \"The code's unique "
        "window\"). Such a point is computed with gross-error detection and marked in data.csv (code_window_exceeded = 1, "
        "with window_span_px and code_unique_px); its rows are left out of the setting's metrics, and the table says how "
        "many. `sltwin study patterns` finds a code for such a window; name its patterns.json as projector.patterns.";
    return out;
  }

 private:
  struct Setting {
    std::string id;
    std::vector<std::size_t> index;
  };

  static json value_json(const YAML::Node& n, bool numeric) {
    if (numeric) return n.as<double>();
    return n.as<std::string>();
  }

  std::string keys_text() const {
    std::string s;
    for (const SweptKey& k : keys_) s += (s.empty() ? "" : " x ") + k.key;
    return s.empty() ? "keys" : s;
  }

  // Every combination, the last key fastest.
  std::vector<Setting> settings() const {
    std::vector<Setting> out;
    std::vector<std::size_t> idx(keys_.size(), 0);
    while (true) {
      Setting s;
      s.index = idx;
      s.id = "s";
      for (std::size_t i = 0; i < keys_.size(); ++i)
        s.id += "_" + id_fragment(last_component(keys_[i].key)) + "-" + id_fragment(scalar_text(keys_[i].values[idx[i]]));
      out.push_back(std::move(s));
      std::size_t i = keys_.size();
      while (i > 0) {
        --i;
        if (++idx[i] < keys_[i].values.size()) break;
        idx[i] = 0;
        if (i == 0) return out;
      }
      if (keys_.empty()) return out;
    }
  }

  std::string inner_name_;
  std::optional<YamlReader> settings_;
  std::unique_ptr<Study> inner_;
  std::vector<SweptKey> keys_;
  std::vector<std::string> metrics_;
  bool read_once_ = false;
};
}  // namespace

std::unique_ptr<Study> make_sweep_study() { return std::make_unique<SweepStudy>(); }

}  // namespace sltwin::app
