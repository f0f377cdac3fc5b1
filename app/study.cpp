// The study runner: config, resumable points, data.csv, summary.json, plots and reports.
#include "study.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>
#include <thread>

#include "executor.h"
#include "study_core.h"
#include "sltwin/calib/camera.h"
#include "sltwin/core/error.h"
#include "sltwin/core/input_file.h"
#include "sltwin/core/io.h"
#include "sltwin/core/progress.h"

#ifndef SLTWIN_PROJECT_VERSION
#define SLTWIN_PROJECT_VERSION "unknown"
#endif
#ifndef SLTWIN_BUILD_ID
#define SLTWIN_BUILD_ID "unknown"
#endif

namespace sltwin::app {

namespace fs = std::filesystem;
using nlohmann::json;

// ---------------------------------------------------------------------------------------
// Base scene and helpers

void BaseScene::set(const std::string& dotted, const YAML::Node& value, const std::string& origin) {
  std::vector<std::string> keys;
  std::stringstream ss(dotted);
  for (std::string k; std::getline(ss, k, '.');) {
    if (k.empty()) throw_input(origin, dotted, "empty component in a dotted key");
    keys.push_back(k);
  }
  if (keys.empty()) throw_input(origin, dotted, "empty key");
  // yaml-cpp nodes are handles: walk by reassigning a handle into the tree.
  std::vector<YAML::Node> path{root_};
  for (std::size_t i = 0; i + 1 < keys.size(); ++i) {
    YAML::Node cur = path.back();
    const std::string& k = keys[i];
    if (cur.IsSequence()) {
      char* end = nullptr;
      const long idx = std::strtol(k.c_str(), &end, 10);
      if (*end || idx < 0 || std::size_t(idx) >= cur.size())
        throw_input(origin, dotted, "'" + k + "' is not an index of the sequence (size " + std::to_string(cur.size()) + ")");
      path.push_back(cur[std::size_t(idx)]);
    } else if (cur.IsMap() || cur.IsNull()) {
      if (!cur[k]) cur[k] = YAML::Node(YAML::NodeType::Map);
      path.push_back(cur[k]);
    } else {
      throw_input(origin, dotted, "'" + keys[i - (i > 0)] + "' is a scalar, it has no key '" + k + "'");
    }
  }
  YAML::Node last = path.back();
  if (last.IsSequence()) {
    char* end = nullptr;
    const long idx = std::strtol(keys.back().c_str(), &end, 10);
    if (*end || idx < 0 || std::size_t(idx) >= last.size())
      throw_input(origin, dotted, "'" + keys.back() + "' is not an index of the sequence");
    last[std::size_t(idx)] = value;
  } else if (last.IsMap() || last.IsNull()) {
    last[keys.back()] = value;
  } else {
    throw_input(origin, dotted, "the key's parent is a scalar");
  }
}

std::string BaseScene::text_with(const std::vector<std::pair<std::string, YAML::Node>>& sets) const {
  BaseScene copy(path_, YAML::Clone(root_), origin_);
  for (const auto& [k, v] : sets) copy.set(k, v, path_);
  YAML::Emitter e;
  e << copy.root_;
  return std::string(e.c_str()) + "\n";
}

BaseScene BaseScene::with(const std::vector<std::pair<std::string, YAML::Node>>& sets) const {
  BaseScene copy(path_, YAML::Clone(root_), origin_);
  for (const auto& [k, v] : sets) copy.set(k, v, origin_);
  return copy;
}

scenes::Scene BaseScene::load(const std::string& text, const std::string& point_id) const {
  return scenes::load_scene_text(text, path_, point_label(point_id));
}

std::string BaseScene::point_label(const std::string& point_id) const {
  return path_ + " with the settings of " + origin_ + " [study point " + point_id + "]";
}

YAML::Node yaml_value(double v) { return YAML::Node(v); }

YAML::Node yaml_vec(const std::vector<double>& v) {
  YAML::Node n(YAML::NodeType::Sequence);
  for (double x : v) n.push_back(x);
  n.SetStyle(YAML::EmitterStyle::Flow);
  return n;
}

std::string point_id(const std::string& prefix, double value, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%s_%.*f", prefix.c_str(), decimals, value);
  return buf;
}

std::pair<double, double> loglog_fit(const std::vector<double>& x, const std::vector<double>& y) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int n = 0;
  for (std::size_t i = 0; i < x.size() && i < y.size(); ++i) {
    if (!(x[i] > 0 && y[i] > 0)) continue;
    const double lx = std::log(x[i]), ly = std::log(y[i]);
    sx += lx;
    sy += ly;
    sxx += lx * lx;
    sxy += lx * ly;
    ++n;
  }
  if (n < 2) return {std::nan(""), std::nan("")};
  const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
  return {slope, (sy - slope * sx) / n};
}

double loglog_interp(const std::vector<double>& x, const std::vector<double>& y, double at) {
  for (std::size_t i = 0; i < x.size(); ++i)
    if (x[i] == at) return y[i];
  for (std::size_t i = 0; i + 1 < x.size(); ++i)
    if (x[i] < at && at < x[i + 1] && y[i] > 0 && y[i + 1] > 0) {
      const double u = std::log(at / x[i]) / std::log(x[i + 1] / x[i]);
      return std::exp(std::log(y[i]) + u * std::log(y[i + 1] / y[i]));
    }
  return std::nan("");
}

void Study::full_sizes() {
  throw InputError("<options>", "full", "the " + name() + " study has no --full size (only trajectory has)");
}

void Study::configure(const YamlReader& cfg, bool quick, bool full) {
  if (quick && full) throw InputError("<options>", "full", "--quick and --full exclude each other");
  if (reads_normalize()) {
    cfg.opt("normalize", normalize_);
    if (normalize_ != "stack" && normalize_ != "group")
      cfg.fail("normalize", "must be 'stack' (one temporal mean and norm per pixel) or 'group' (per commanded fringe "
                            "frequency)");
  }
  read(cfg);
  if (full) full_sizes();
  validate(cfg);
  const std::optional<YamlReader> q = cfg.opt_child("quick");
  if (quick) {
    quick_sizes();
    if (q) {
      read(*q);
      q->finish();
      validate(*q);
    }
  } else if (q) {
    const std::unique_ptr<Study> scratch = clone();
    scratch->quick_sizes();
    scratch->read(*q);
    q->finish();
    scratch->validate(*q);
  }
}

Roi central_roi(int w, int h, double fraction) {
  const int x0 = int(w * (1 - fraction) / 2), y0 = int(h * (1 - fraction) / 2);
  return {x0, w - x0, y0, h - y0};
}

std::string format_number(double v, int prec) {
  if (!std::isfinite(v)) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", prec, v);
  return buf;
}

void warn_speckle_grid(const scenes::Scene& scene) {
  const std::string w = sim::speckle_grid_warning(scene);
  if (w.empty()) return;
  static std::mutex m;
  static std::set<std::string> said;
  const std::lock_guard<std::mutex> lock(m);
  if (said.insert(w).second) std::fprintf(stderr, "%s\n", w.c_str());
}

namespace {
// Set by AmbiguousWindowAllowed: the points computed on this thread take a window longer than
// their code.
thread_local bool t_allow_ambiguous = false;
thread_local std::string t_normalize = "stack";
}  // namespace

ReconNormalization::ReconNormalization(const std::string& mode) : before_(t_normalize) { t_normalize = mode; }
ReconNormalization::~ReconNormalization() { t_normalize = before_; }

AmbiguousWindowAllowed::AmbiguousWindowAllowed(bool allow) : before_(t_allow_ambiguous) { t_allow_ambiguous = allow; }
AmbiguousWindowAllowed::~AmbiguousWindowAllowed() { t_allow_ambiguous = before_; }

std::vector<double> scene_code(const scenes::Scene& scene) {
  std::vector<double> f;
  for (const calib::PatternStep& st : scene.rig.projector.patterns)
    f.push_back(scene.rig.projector.frequency_cycles_per_rad(st.tilt_rad));
  return f;
}

sim::RenderResult render_point(const scenes::Scene& scene, int threads, bool keep_signal) {
  warn_speckle_grid(scene);
  sim::RenderOptions ro;
  ro.threads = threads;
  ro.keep_signal = keep_signal;
  ro.progress = false;
  recon::check_scene_window(calib::calibration_from_rig(scene.rig), scene.rig.z_min_m, scene.rig.z_max_m, scene.file,
                            "working_range_m", scene_code(scene), t_allow_ambiguous);
  return sim::render(scene, ro);
}

recon::ReconOptions recon_options(const scenes::Scene& scene, int threads) {
  recon::ReconOptions opt;
  opt.threads = threads;
  opt.z_min_m = scene.rig.z_min_m;
  opt.z_max_m = scene.rig.z_max_m;
  opt.range_file = scene.file;
  opt.range_field = "working_range_m";
  opt.code_cycles_per_rad = scene_code(scene);
  opt.allow_ambiguous = t_allow_ambiguous;
  opt.normalize = t_normalize;
  return opt;
}

CodeWindowMark code_window_mark(const scenes::Scene& scene, const std::string& name) {
  // The engine's limits throw; the code's are reported.
  const recon::CodeCheck k = recon::check_scene_window(calib::calibration_from_rig(scene.rig), scene.rig.z_min_m, scene.rig.z_max_m,
                                                       name.empty() ? scene.file : name, "working_range_m", scene_code(scene), true);
  CodeWindowMark m;
  m.exceeded = k.exceeded;
  m.window_span_px = k.window.d_max - k.window.d_min;
  m.code_unique_px = k.code.known ? k.code.unique_px : std::numeric_limits<double>::infinity();
  m.problem = k.problem;
  return m;
}

void mark_rows(nlohmann::json& rows, const CodeWindowMark& m) {
  for (json& r : rows) {
    r["code_window_exceeded"] = m.exceeded;
    r["window_span_px"] = m.window_span_px;
    r["code_unique_px"] = std::isfinite(m.code_unique_px) ? json(m.code_unique_px) : json(nullptr);
  }
}

std::vector<unsigned char> seen_by_both(const sim::RenderResult& r, double roi, long* count) {
  const int w = r.meta.width, h = r.meta.height;
  const auto [x0, x1, y0, y1] = central_roi(w, h, roi);
  std::vector<unsigned char> seen(std::size_t(w) * h, 0);
  long n = 0;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) {
      const float zt = r.truth[0].depth(x, y);
      if (!(zt > 0)) continue;
      const Eigen::Vector3d q = r.calib.R * (calib::unproject(r.calib.left, Eigen::Vector2d(x, y)) * zt) + r.calib.T;
      if (!(q.z() > 0)) continue;
      const Eigen::Vector2d u = calib::project<double>(r.calib.right, q);
      if (u.x() < 8 || u.y() < 8 || u.x() > w - 9 || u.y() > h - 9) continue;
      seen[std::size_t(y) * w + x] = 1;
      ++n;
    }
  if (count) *count = n;
  return seen;
}

PlaneFit fit_plane(const recon::ReconResult& r, double roi) {
  const auto [x0, x1, y0, y1] = central_roi(r.Z.width, r.Z.height, roi);
  std::vector<Eigen::Vector3d> pts;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x)
      if (std::isfinite(r.Z(x, y))) pts.emplace_back(r.X(x, y), r.Y(x, y), r.Z(x, y));
  PlaneFit f;
  if (pts.size() < 3) return f;
  auto fit = [](const std::vector<Eigen::Vector3d>& p, Eigen::Vector3d& c, Eigen::Vector3d& n) {
    c.setZero();
    for (const auto& q : p) c += q;
    c /= double(p.size());
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    for (const auto& q : p) C += (q - c) * (q - c).transpose();
    n = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(C).eigenvectors().col(0);
  };
  Eigen::Vector3d c, n;
  fit(pts, c, n);
  std::vector<double> d(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) d[i] = std::abs((pts[i] - c).dot(n));
  std::vector<double> s = d;
  std::nth_element(s.begin(), s.begin() + std::ptrdiff_t(s.size() / 2), s.end());
  const double cut = 5 * 1.4826 * s[s.size() / 2];
  std::vector<Eigen::Vector3d> kept;
  for (std::size_t i = 0; i < pts.size(); ++i)
    if (d[i] <= cut) kept.push_back(pts[i]);
  if (kept.size() < 3) return f;
  fit(kept, c, n);
  double ss = 0, sa = 0, z = 0;
  for (const auto& q : kept) {
    const double e = (q - c).dot(n);
    ss += e * e;
    sa += std::abs(e);
    z += q.z();
  }
  f.rms_m = std::sqrt(ss / double(kept.size()));
  f.mean_abs_m = sa / double(kept.size());
  f.mean_z_m = z / double(kept.size());
  f.points = long(kept.size());
  f.rejected = long(pts.size() - kept.size());
  return f;
}

std::string html_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '&': o += "&amp;"; break;
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '"': o += "&quot;"; break;
      default: o += c;
    }
  }
  return o;
}

std::string csv_cell(const json& v) {
  if (v.is_null()) return "";
  if (v.is_string()) {
    const std::string s = v.get<std::string>();
    if (s.find_first_of(",\"\n") == std::string::npos) return s;
    std::string q = "\"";
    for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    return q + "\"";
  }
  if (v.is_boolean()) return v.get<bool>() ? "1" : "0";
  if (v.is_number_integer()) return std::to_string(v.get<long long>());
  if (v.is_number()) {
    const double d = v.get<double>();
    if (!std::isfinite(d)) return "nan";
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.9g", d);
    return buf;
  }
  return v.dump();
}

namespace {

// ---------------------------------------------------------------------------------------
// Point cache

std::uint64_t fnv1a(const std::string& s, std::uint64_t h = 1469598103934665603ull) {
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

std::string hex64(std::uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

// Bump when the meaning of a point's result changes: every cached point is then recomputed.
constexpr int kPointFormat = 1;

// resolved: the point's scene as loaded, with every default and every value from the files it
// names (camera definition, materials) filled in: editing those files changes the key too.
std::string point_hash(const Study& s, const StudyPoint& p, const std::string& resolved) {
  std::uint64_t h = fnv1a(s.name());
  h = fnv1a(p.id, h);
  h = fnv1a(p.params.dump(), h);
  h = fnv1a(p.scene_text, h);
  h = fnv1a(resolved, h);
  if (s.normalize() != "stack") h = fnv1a("normalize " + s.normalize(), h);  // earlier plans' points stay valid
  h = fnv1a(std::to_string(kPointFormat) + " " + SLTWIN_PROJECT_VERSION + " " + SLTWIN_BUILD_ID, h);
  return hex64(h);
}

// A finished point's rows, or null when it must be computed.
json cached_rows(const fs::path& file, const std::string& hash) {
  const json j = read_result_file(file);
  if (!j.is_object()) return nullptr;
  try {
    if (j.value("hash", "") == hash && j.value("status", "") == "done" && j.contains("rows") && j["rows"].is_array())
      return j["rows"];
  } catch (const std::exception&) {
  }
  return nullptr;  // unreadable or stale: recompute
}

// ---------------------------------------------------------------------------------------
// Outputs


std::string to_csv(const std::vector<json>& rows) {
  std::vector<std::string> cols;
  std::set<std::string> seen;
  // Array fields (a study's images) stay in points/*.json; data.csv holds the scalars.
  for (const json& r : rows)
    for (const auto& [k, v] : r.items())
      if (!v.is_structured() && seen.insert(k).second) cols.push_back(k);
  std::ostringstream o;
  for (std::size_t i = 0; i < cols.size(); ++i) o << (i ? "," : "") << cols[i];
  o << "\n";
  for (const json& r : rows) {
    for (std::size_t i = 0; i < cols.size(); ++i) o << (i ? "," : "") << (r.contains(cols[i]) ? csv_cell(r[cols[i]]) : "");
    o << "\n";
  }
  return o.str();
}

json plot_json(const Plot& p) {
  json s = json::array();
  for (const PlotSeries& ser : p.series) {
    auto clean = [](const std::vector<double>& v) {
      json a = json::array();
      for (double d : v) a.push_back(std::isfinite(d) ? json(d) : json(nullptr));
      return a;
    };
    s.push_back({{"label", ser.label}, {"x", clean(ser.x)}, {"y", clean(ser.y)}, {"yerr", clean(ser.yerr)}, {"style", ser.style}});
  }
  json h = json::array();
  for (const auto& [y, label] : p.hlines) h.push_back({{"y", y}, {"label", label}});
  json j = {{"file", p.file}, {"title", p.title}, {"xlabel", p.xlabel}, {"ylabel", p.ylabel},
            {"logx", p.logx}, {"logy", p.logy}, {"series", s}, {"hlines", h}};
  if (!p.image.rows.empty()) {
    json rows = json::array();
    for (const auto& r : p.image.rows) {
      json a = json::array();
      for (double d : r) a.push_back(std::isfinite(d) ? json(d) : json(nullptr));
      rows.push_back(a);
    }
    j["image"] = {{"rows", rows}, {"cmap", p.image.cmap}, {"vmin", p.image.vmin}, {"vmax", p.image.vmax}, {"label", p.image.label},
                  {"pixel_step", p.image.pixel_step}};
  }
  return j;
}

std::string base64(const std::string& in) {
  static const char* t = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const unsigned v = (unsigned char)in[i] << 16 | (unsigned char)in[i + 1] << 8 | (unsigned char)in[i + 2];
    out += t[v >> 18 & 63];
    out += t[v >> 12 & 63];
    out += t[v >> 6 & 63];
    out += t[v & 63];
  }
  if (i + 1 == in.size()) {
    const unsigned v = (unsigned char)in[i] << 16;
    out += t[v >> 18 & 63];
    out += t[v >> 12 & 63];
    out += "==";
  } else if (i + 2 == in.size()) {
    const unsigned v = (unsigned char)in[i] << 16 | (unsigned char)in[i + 1] << 8;
    out += t[v >> 18 & 63];
    out += t[v >> 12 & 63];
    out += t[v >> 6 & 63];
    out += '=';
  }
  return out;
}


std::string read_file(const fs::path& p) { return read_input_file(p, FileKind::png); }


std::string summary_value(const json& v) {
  if (v.is_number()) return format_number(v.get<double>(), 5);
  if (v.is_string()) return v.get<std::string>();
  if (v.is_structured()) {
    std::string t = "(";
    t += std::to_string(v.size());
    t += " entries: summary.json)";
    return t;
  }
  return v.dump();
}

// Markdown's paragraphs and "- " lists as HTML (the notes use nothing else).
std::string notes_html(const std::string& md) {
  std::ostringstream o;
  std::istringstream in(md);
  bool list = false;
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("- ", 0) == 0) {
      if (!list) o << "<ul>\n";
      list = true;
      o << "<li>" << html_escape(line.substr(2)) << "</li>\n";
      continue;
    }
    if (list) o << "</ul>\n";
    list = false;
    if (!line.empty()) o << "<p>" << html_escape(line) << "</p>\n";
  }
  if (list) o << "</ul>\n";
  return o.str();
}

void write_reports(const fs::path& out, const Study& study, const StudySummary& sum, const json& resolved,
                   std::size_t n_rows, bool plots) {
  const std::string title = "sltwin study " + study.name() + ": " + study.title();
  std::ostringstream md, html;
  md << "# " << title << "\n\n";
  html << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" << html_escape(title)
       << "</title>\n<style>body{font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em;color:#222}"
          "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:.3em .6em;text-align:left}"
          "th{background:#eee}img{max-width:100%;border:1px solid #ddd}pre{background:#f6f6f6;padding:1em;"
          "overflow-x:auto;font-size:85%}</style></head><body>\n<h1>"
       << html_escape(title) << "</h1>\n";
  const std::string meta = "sltwin " + std::string(SLTWIN_PROJECT_VERSION) + ", seed " +
                           std::to_string(resolved["seed"].get<std::uint64_t>()) + (resolved["quick"].get<bool>() ? ", quick size" : "") +
                           ", " + std::to_string(n_rows) + " rows in data.csv";
  md << meta << "\n\n";
  html << "<p>" << html_escape(meta) << "</p>\n";

  if (!sum.paper.empty()) {
    md << "## Paper against twin\n\n| figure | paper | twin | twin / paper |\n|---|---|---|---|\n";
    html << "<h2>Paper against twin</h2>\n<table><tr><th>figure</th><th>paper</th><th>twin</th><th>twin / paper</th></tr>\n";
    for (const PaperRow& r : sum.paper) {
      const std::string ratio = std::isfinite(r.ratio) ? format_number(r.ratio, 3) : "";
      md << "| " << r.figure << " | " << r.paper << " | " << r.twin << " | " << ratio << " |\n";
      html << "<tr><td>" << html_escape(r.figure) << "</td><td>" << html_escape(r.paper) << "</td><td>" << html_escape(r.twin)
           << "</td><td>" << ratio << "</td></tr>\n";
    }
    md << "\n";
    html << "</table>\n";
  }
  for (const Table& t : sum.tables) {
    md << "## " << t.title << "\n\n|";
    html << "<h2>" << html_escape(t.title) << "</h2>\n<table><tr>";
    for (const std::string& h : t.header) {
      md << " " << h << " |";
      html << "<th>" << html_escape(h) << "</th>";
    }
    md << "\n|";
    for (std::size_t i = 0; i < t.header.size(); ++i) md << "---|";
    md << "\n";
    html << "</tr>\n";
    for (const auto& row : t.rows) {
      md << "|";
      html << "<tr>";
      for (const std::string& c : row) {
        md << " " << c << " |";
        html << "<td>" << html_escape(c) << "</td>";
      }
      md << "\n";
      html << "</tr>\n";
    }
    md << "\n";
    html << "</table>\n";
  }
  md << "## Headline figures (summary.json)\n\n| key | value | meaning |\n|---|---|---|\n";
  html << "<h2>Headline figures (summary.json)</h2>\n<table><tr><th>key</th><th>value</th><th>meaning</th></tr>\n";
  for (const auto& [k, v] : sum.values.items()) {
    const std::string doc = sum.doc.contains(k) ? sum.doc[k].get<std::string>() : "";
    md << "| `" << k << "` | " << summary_value(v) << " | " << doc << " |\n";
    html << "<tr><td><code>" << html_escape(k) << "</code></td><td>" << html_escape(summary_value(v)) << "</td><td>"
         << html_escape(doc) << "</td></tr>\n";
  }
  md << "\n";
  html << "</table>\n";
  if (plots) {
    md << "## Plots\n\n";
    html << "<h2>Plots</h2>\n";
    for (const Plot& p : sum.plots) {
      md << "![" << p.title << "](" << p.file << ")\n\n";
      html << "<figure><img alt=\"" << html_escape(p.title) << "\" src=\"data:image/png;base64,"
           << base64(read_file(out / p.file)) << "\"><figcaption>" << html_escape(p.title) << "</figcaption></figure>\n";
    }
  }
  if (!sum.notes_md.empty()) {
    md << "## Method and caveats\n\n" << sum.notes_md << "\n";
    html << "<h2>Method and caveats</h2>\n" << notes_html(sum.notes_md);
  }
  md << "## Resolved configuration\n\n```json\n" << resolved.dump(2) << "\n```\n";
  html << "<h2>Resolved configuration</h2>\n<pre>" << html_escape(resolved.dump(2)) << "</pre>\n</body></html>\n";
  write_text_atomic(out / "report.md", md.str());
  write_text_atomic(out / "report.html", html.str());
}

}  // namespace

void draw_plots(const fs::path& out, const std::vector<Plot>& plots) {
  json pj = json::array();
  for (const Plot& p : plots) pj.push_back(plot_json(p));
  write_json(out / "plots.json", pj);
  const std::string script = std::string(SLTWIN_DATA_DIR) + "/scripts/plot_study.py";
  auto quote = [](const std::string& v) {  // single-quoted for sh, with ' as '\''
    std::string q = "'";
    for (char c : v) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return q + "'";
  };
  const std::string cmd = "/usr/bin/python3 " + quote(script) + " " + quote((out / "plots.json").string()) + " " + quote(out.string());
  if (std::system(cmd.c_str()) != 0)
    throw std::runtime_error("plotting failed (" + cmd +
                             "): it needs /usr/bin/python3 with python3-matplotlib (scripts/setup-deps); "
                             "--no-plots writes the data and summary without plots");
}

std::string png_data_uri(const fs::path& png) { return "data:image/png;base64," + base64(read_file(png)); }

std::unique_ptr<Study> make_study(const std::string& name) {
  if (name == "precision") return make_precision_study();
  if (name == "motion") return make_motion_study();
  if (name == "materials") return make_materials_study();
  if (name == "trajectory") return make_trajectory_study();
  if (name == "mockup") return make_mockup_study();
  if (name == "patterns") return make_patterns_study();
  if (name == "sweep") return make_sweep_study();
  return nullptr;
}

std::vector<std::string> study_names() { return {"precision", "motion", "materials", "trajectory", "mockup", "patterns", "sweep"}; }

namespace {

// A configured study with its points and their hashes (the plan), before anything is written.
struct Prepared {
  std::unique_ptr<Study> study;
  BaseScene base;
  std::vector<StudyPoint> points;
  std::vector<std::string> hashes;  // "" for the points not hashed (prepare's `only`)
  json resolved;                    // config_resolved.json
};

// only >= 0: hash that point alone (a worker computing one point of a large plan).
Prepared prepare(const StudyArgs& args, long only = -1) {
  // The config by its absolute path: the scene paths derived from it are part of each point's
  // hash, so a worker reloading the plan's (absolute) config must see the same ones.
  StudyArgs a = args;
  if (!a.config.empty()) a.config = fs::absolute(a.config).lexically_normal().string();
  Prepared p;
  p.study = make_study(a.name);
  if (!p.study) {
    std::string names;
    for (const auto& n : study_names()) names += (names.empty() ? "" : ", ") + n;
    throw_input("<args>", "NAME", "unknown study '" + a.name + "' (" + names + ")");
  }
  if (a.config.empty()) throw_input("<args>", "CONFIG", "a study config is required");
  const YamlReader cfg = YamlReader::load_file(a.config);
  // The study's keys first: a sweep's default scene is that of the study it runs.
  p.study->configure(cfg, a.quick, a.full);
  std::string scene_path = scenes::scenes_dir() + "/" + p.study->default_scene();
  if (cfg.has("scene")) {
    scene_path = resolve_relative(a.config, cfg.get<std::string>("scene")).string();
    if (!path_exists(scene_path)) cfg.fail("scene", "scene file '" + scene_path + "' does not exist");
  }
  YAML::Node root;
  try {
    root = YamlReader::load_file(scene_path).node();  // duplicate keys, a second document: refused
  } catch (const YAML::Exception& e) {
    throw_input(scene_path, "", "malformed YAML: " + e.msg, e.mark.line >= 0 ? e.mark.line + 1 : -1);
  }
  if (!root.IsMap()) throw_input(scene_path, "", "a scene is a YAML map");
  p.base = BaseScene(scene_path, root, a.config);
  std::uint64_t seed = 1;
  cfg.opt("seed", seed);
  json overrides = json::object();
  if (auto ov = cfg.opt_child("overrides")) {
    if (!ov->node().IsMap()) cfg.fail("overrides", "expected a map of dotted scene keys to values");
    for (const auto& kv : ov->node()) {
      if (!kv.first.IsScalar()) cfg.fail("overrides", "a key must be a dotted scene key, not a list or map");
      const std::string k = kv.first.as<std::string>();
      ov->has(k);  // marks it read
      p.base.set(k, kv.second, a.config + " (overrides)");
      YAML::Emitter e;
      e << YAML::Flow << kv.second;
      overrides[k] = e.c_str();
    }
  }
  cfg.finish();

  p.points = p.study->plan(p.base, seed);
  {
    std::set<std::string> ids;
    for (const StudyPoint& q : p.points)
      if (!ids.insert(q.id).second)
        throw_input(a.config, "points", "two points share the id '" + q.id +
                                            "': repeated values, or values closer than the id's precision");
  }
  // Each point's scene must load before anything runs (a bad override fails fast, exit 2); its
  // resolved form keys the point. Its disparity window must fit the engine and, unless the
  // study marks such points, its pattern code's unique window.
  for (std::size_t k = 0; k < p.points.size(); ++k) {
    const StudyPoint& q = p.points[k];
    if (only >= 0 && long(k) != only) {
      p.hashes.emplace_back();
      continue;
    }
    std::string resolved;
    if (!q.scene_text.empty()) {
      const scenes::Scene sc = p.base.load(q.scene_text, q.id);
      resolved = scenes::resolved_yaml(sc);
      const std::string label = p.base.point_label(q.id);
      const CodeWindowMark m = code_window_mark(sc, label);
      if (m.exceeded && !p.study->marks_code_window()) throw_input(label, "working_range_m", m.problem);
    }
    p.hashes.push_back(point_hash(*p.study, q, resolved));
  }
  p.resolved = {{"study", p.study->name()}, {"version", SLTWIN_PROJECT_VERSION}, {"seed", seed},
                {"quick", a.quick}, {"full", a.full}, {"config", fs::absolute(a.config).string()},
                {"scene", scene_path}, {"overrides", overrides},
                {"parameters", p.study->resolved()}, {"normalize", p.study->normalize()}, {"points", p.points.size()}};
  return p;
}

void write_plan(const Prepared& p, const StudyArgs& a, const fs::path& out) {
  fs::create_directories(out / "points");
  write_json(out / "config_resolved.json", p.resolved);
  json pts = json::array();
  for (std::size_t k = 0; k < p.points.size(); ++k) pts.push_back({{"index", k}, {"id", p.points[k].id}, {"hash", p.hashes[k]}});
  write_json(out / "plan.json", {{"kind", "study"}, {"study", p.study->name()}, {"config", fs::absolute(a.config).string()},
                                 {"quick", a.quick}, {"full", a.full}, {"plots", a.plots}, {"version", SLTWIN_PROJECT_VERSION},
                                 {"build", SLTWIN_BUILD_ID}, {"points", pts}});
}

// Computes point k and writes its result file, "done" or (rethrowing) "failed".
json compute_point(const Prepared& p, std::size_t k, const fs::path& out, int threads, double* seconds) {
  const StudyPoint& q = p.points[k];
  const fs::path file = out / "points" / (q.id + ".json");
  try {
    if (failing_on_purpose(q.id)) throw std::runtime_error("point " + q.id + " fails on purpose ($SLTWIN_FAIL_POINTS)");
    const auto t0 = std::chrono::steady_clock::now();
    // Through JSON text, as a reused point comes back (NaN becomes null): a resumed run and
    // an uninterrupted one then write the same data.csv.
    const ReconNormalization norm(p.study->normalize());
    json rows = json::parse(p.study->compute(q, p.base, threads).dump());
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (seconds) *seconds = s;
    write_json(file, {{"id", q.id}, {"hash", p.hashes[k]}, {"status", "done"}, {"params", q.params}, {"seconds", s}, {"rows", rows}});
    if (!q.scene_text.empty()) write_text_atomic(out / "points" / (q.id + ".scene.yaml"), q.scene_text);
    return rows;
  } catch (const std::exception& e) {
    write_failed(file, q.id, p.hashes[k], e.what());
    throw;
  }
}

// The outputs from the finished points: refuses, listing them, when points are missing or
// failed, unless allow_partial.
json merge(const Prepared& p, const StudyArgs& a, const fs::path& out, bool allow_partial) {
  std::vector<json> results;
  std::vector<std::string> missing;
  for (std::size_t k = 0; k < p.points.size(); ++k) {
    const fs::path file = out / "points" / (p.points[k].id + ".json");
    results.push_back(cached_rows(file, p.hashes[k]));
    if (results.back().is_null()) {
      std::string why = "pending";
      const json j = read_result_file(file);
      if (j.is_object() && j.value("hash", "") == p.hashes[k] && j.value("status", "") == "failed") why = "failed: " + j.value("error", "");
      missing.push_back(p.points[k].id + " (" + why + ")");
    }
  }
  if (!missing.empty() && !allow_partial) {
    std::string list;
    for (std::size_t i = 0; i < missing.size() && i < 20; ++i) list += "\n  " + missing[i];
    if (missing.size() > 20) list += "\n  ... and " + std::to_string(missing.size() - 20) + " more";
    throw InputError(out.string(), "points", std::to_string(missing.size()) + " of " + std::to_string(p.points.size()) +
                                                 " points are not done (--allow-partial merges the others):" + list);
  }
  std::vector<json> rows;
  for (const json& r : results)
    if (!r.is_null())
      for (const json& row : r) rows.push_back(row);
  write_text_atomic(out / "data.csv", to_csv(rows));
  StudySummary sum = p.study->summarize(rows);
  p.study->write_outputs(out, rows);
  json summary = sum.values;
  summary["study"] = p.study->name();
  summary["quick"] = a.quick;
  summary["full"] = a.full;
  summary["normalize"] = p.study->normalize();  // the reconstruction's temporal normalisation
  summary["keys"] = sum.doc;
  // The paper-against-twin rows, for `sltwin fidelity`.
  json paper = json::array();
  for (const PaperRow& r : sum.paper)
    paper.push_back({{"figure", r.figure}, {"paper", r.paper}, {"twin", r.twin}, {"ratio", std::isfinite(r.ratio) ? json(r.ratio) : json(nullptr)}});
  summary["paper"] = paper;
  if (!missing.empty()) summary["partial_missing_points"] = missing.size();
  write_json(out / "summary.json", summary);
  if (a.plots) draw_plots(out, sum.plots);
  write_reports(out, *p.study, sum, p.resolved, rows.size(), a.plots);
  return summary;
}

// The study's arguments as planned in DIR (its name must match).
StudyArgs planned_args(const StudyArgs& a, const json& plan, const fs::path& dir) {
  const std::string f = (dir / "plan.json").string();
  if (plan.value("kind", "") != "study" || !plan.contains("study") || !plan["study"].is_string())
    throw_input(f, "kind", "not a study plan");
  if (plan["study"].get<std::string>() != a.name)
    throw_input(f, "study", "the plan is of the " + plan["study"].get<std::string>() + " study, not " + a.name);
  StudyArgs b = a;
  b.config = plan.value("config", "");
  b.quick = plan.value("quick", false);
  b.full = plan.value("full", false);
  b.plots = a.plots && plan.value("plots", true);  // a plan made with --no-plots merges without them
  return b;
}

void check_same_plan(const Prepared& p, const json& plan, const fs::path& dir, long only = -1) {
  const std::string f = (dir / "plan.json").string();
  if (plan["points"].size() != p.points.size())
    throw_input(f, "points", "the config now gives " + std::to_string(p.points.size()) + " points, the plan " +
                                 std::to_string(plan["points"].size()) + ": the config or the build changed since; plan again");
  for (std::size_t k = 0; k < p.points.size(); ++k) {
    if (only >= 0 && long(k) != only) continue;
    if (plan["points"][k]["id"] != p.points[k].id || plan["points"][k]["hash"] != p.hashes[k])
      throw_input(f, "points[" + std::to_string(k) + "]", "point " + p.points[k].id +
                                                             " is not the one planned: the config, a file it names or the build changed since; plan again");
  }
}

std::vector<long> not_done(const fs::path& dir, const json& plan) { return plan_status(dir, plan, "points").not_done(); }

json submit(const StudyArgs& a, const fs::path& dir, const std::vector<long>& indices) {
  const json jobs = submit_slurm({"study", a.name}, dir, indices, a.exec.slurm);
  const std::string ids = array_job_ids(jobs);
  std::fprintf(stderr, "study %s: submitted array job %s (%zu tasks: points %s) and merge job %s (after it succeeds); "
               "progress: sltwin study %s --status %s\n",
               a.name.c_str(), ids.c_str(), indices.size(), jobs["points"].get<std::string>().c_str(),
               jobs["merge_job"].get<std::string>().c_str(), a.name.c_str(), dir.string().c_str());
  return jobs;
}

}  // namespace

json run_study(const StudyArgs& a) {
  a.exec.check();
  // A planned directory's own stale temporaries (a worker or merge killed on this host) go first.
  if (a.mode == StudyMode::run_point || a.mode == StudyMode::merge || a.mode == StudyMode::resubmit)
    if (path_exists(fs::path(a.dir) / "plan.json")) sweep_stale_temporaries(a.dir, true);
  switch (a.mode) {
    case StudyMode::plan: {
      if (a.dir.empty()) throw_input("<args>", "--plan", "a plan directory is required");
      const Prepared p = prepare(a);
      check_output(a.dir, output_kinds::study(a.name), {a.config, p.resolved["scene"].get<std::string>()}, "--plan");
      write_plan(p, a, a.dir);
      std::fprintf(stderr, "study %s: %zu points planned in %s\n", a.name.c_str(), p.points.size(), a.dir.c_str());
      return {{"points", p.points.size()}};
    }
    case StudyMode::run_point: {
      const json plan = read_plan(a.dir);
      const StudyArgs b = planned_args(a, plan, a.dir);
      if (a.point < 0 || a.point >= long(plan["points"].size()))
        throw_input("<args>", "--run-point", "point " + std::to_string(a.point) + " is not in the plan (0 to " +
                                                 std::to_string(long(plan["points"].size()) - 1) + ")");
      const Prepared p = prepare(b, a.point);
      check_same_plan(p, plan, a.dir, a.point);
      const std::size_t k = std::size_t(a.point);
      if (!cached_rows(fs::path(a.dir) / "points" / (p.points[k].id + ".json"), p.hashes[k]).is_null()) {
        std::fprintf(stderr, "study %s: point %ld (%s) is already done\n", a.name.c_str(), a.point, p.points[k].id.c_str());
        return {{"point", a.point}, {"computed", false}};
      }
      double s = 0;
      compute_point(p, k, a.dir, a.threads, &s);
      std::fprintf(stderr, "study %s: point %ld (%s) computed (%.1f s)\n", a.name.c_str(), a.point, p.points[k].id.c_str(), s);
      return {{"point", a.point}, {"computed", true}, {"seconds", s}};
    }
    case StudyMode::merge: {
      const json plan = read_plan(a.dir);
      const StudyArgs b = planned_args(a, plan, a.dir);
      const Prepared p = prepare(b);
      check_same_plan(p, plan, a.dir);
      return merge(p, b, a.dir, a.allow_partial);
    }
    case StudyMode::status: {
      const json plan = read_plan(a.dir);
      planned_args(a, plan, a.dir);
      const json st = plan_status(a.dir, plan, "points").to_json(plan);
      std::fprintf(stderr, "study %s: %zu points: %zu done, %zu failed, %zu pending\n", a.name.c_str(), st["points"].get<std::size_t>(),
                   st["done"].get<std::size_t>(), st["failed"].get<std::size_t>(), st["pending"].get<std::size_t>());
      for (const json& f : st["failed_points"])
        std::fprintf(stderr, "  failed: %s: %s\n", f["id"].get<std::string>().c_str(), f["error"].get<std::string>().c_str());
      return st;
    }
    case StudyMode::resubmit: {
      const json plan = read_plan(a.dir);
      const StudyArgs b = planned_args(a, plan, a.dir);
      const std::vector<long> todo = not_done(a.dir, plan);
      if (todo.empty()) {
        std::fprintf(stderr, "study %s: every point is done; nothing to resubmit\n", a.name.c_str());
        return {{"resubmitted", 0}};
      }
      if (a.exec.kind == "slurm") return submit(b, a.dir, todo);
      const int per = threads_per_worker(a.threads, a.exec.jobs);
      const std::vector<long> failed = run_local_pool({"study", a.name}, a.dir, todo, a.exec.jobs, per);
      if (!failed.empty()) throw std::runtime_error(std::to_string(failed.size()) + " points failed again (sltwin study " + a.name + " --status " + a.dir + ")");
      const Prepared p = prepare(b);
      return merge(p, b, a.dir, false);
    }
    case StudyMode::run:
      break;
  }
  if (a.out.empty()) throw_input("<args>", "--out", "an output directory is required");
  const Prepared p = prepare(a);
  check_output(a.out, output_kinds::study(a.name), {a.config, p.resolved["scene"].get<std::string>()});
  const fs::path out(a.out);
  write_plan(p, a, out);
  // Finished points first, so that the progress bar and its ETA count only the work left.
  std::vector<long> todo;
  for (std::size_t k = 0; k < p.points.size(); ++k)
    if (cached_rows(out / "points" / (p.points[k].id + ".json"), p.hashes[k]).is_null()) todo.push_back(long(k));
  const int reused = int(p.points.size() - todo.size());
  if (a.exec.kind == "slurm") {
    if (todo.empty()) return merge(p, a, out, false);
    return submit(a, out, todo);
  }
  double compute_s = 0;
  if (!todo.empty() && a.exec.jobs > 1) {
    const auto t0 = std::chrono::steady_clock::now();
    const int per = threads_per_worker(a.threads, a.exec.jobs);
    const std::vector<long> failed = run_local_pool({"study", a.name}, out, todo, a.exec.jobs, per);
    compute_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!failed.empty())
      throw std::runtime_error(std::to_string(failed.size()) + " of " + std::to_string(todo.size()) + " points failed (sltwin study " + a.name +
                               " --status " + a.out + " lists them; rerun to retry them)");
  } else if (!todo.empty()) {
    Progress bar("study " + p.study->name(), long(todo.size()));
    for (long k : todo) {
      double s = 0;
      compute_point(p, std::size_t(k), out, a.threads, &s);
      compute_s += s;
      bar.add();
    }
  }
  std::fprintf(stderr, "study %s: %zu points computed (%.1f s), %d reused from %s\n", p.study->name().c_str(), todo.size(), compute_s,
               reused, (out / "points").string().c_str());
  return merge(p, a, out, false);
}

}  // namespace sltwin::app
