// The study framework (`sltwin study NAME CONFIG --out DIR`): a study plans independent
// points, each keyed by a hash of its resolved configuration; the runner computes the points
// that are not already on disk (resumable: finished points are skipped, each written
// atomically), then the study summarizes the rows into headline figures, plots and a
// paper-versus-twin table, and the runner writes data.csv, summary.json, the plots (PNG, by
// scripts/plot_study.py and matplotlib), report.md and a self-contained report.html.
#pragma once
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "sltwin/core/yaml.h"
#include "sltwin/recon/recon.h"
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"

namespace sltwin::app {

// The base scene of a study with the config's global overrides applied; each point derives its
// scene from it with its own overrides.
class BaseScene {
 public:
  BaseScene() = default;
  // origin: the study config, named in errors of the scenes derived from it.
  BaseScene(std::string path, YAML::Node root, std::string origin)
      : path_(std::move(path)), root_(std::move(root)), origin_(std::move(origin)) {}
  const std::string& path() const { return path_; }
  const std::string& origin() const { return origin_; }  // the study config
  // Sets a dotted key (`objects.0.pose.position`, `sun.scale`; integers index sequences).
  // Throws InputError naming `origin` and the key when the path runs through a scalar.
  void set(const std::string& dotted, const YAML::Node& value, const std::string& origin);
  // The scene YAML with these overrides on top.
  std::string text_with(const std::vector<std::pair<std::string, YAML::Node>>& sets) const;
  // A copy with these keys set (the original is unchanged); errors name this scene's origin.
  BaseScene with(const std::vector<std::pair<std::string, YAML::Node>>& sets) const;
  // Loads a point's scene text; relative paths resolve against the base scene's file.
  scenes::Scene load(const std::string& text, const std::string& point_id) const;
  // How errors name a point's scene: "SCENE with the settings of CONFIG [study point ID]".
  std::string point_label(const std::string& point_id) const;

 private:
  std::string path_;
  YAML::Node root_;
  std::string origin_;
};

struct StudyPoint {
  std::string id;          // unique within the study, safe as a file name
  nlohmann::json params;   // what compute() needs besides the scene
  std::string scene_text;  // the point's resolved scene YAML ("" when it has none)
};

struct PlotSeries {
  std::string label;
  std::vector<double> x, y, yerr;  // yerr empty: no error bars
  std::string style = "o-";        // matplotlib format string
};

// An image plot: rows top to bottom, NaN where there is no value (drawn blank), a colour map
// over [vmin, vmax] with a colour bar labelled `label`; pixel_step: image pixels per value.
struct PlotImage {
  std::vector<std::vector<double>> rows;
  std::string cmap = "turbo", label;
  double vmin = 0, vmax = 1;
  int pixel_step = 1;
};

struct Plot {
  std::string file;  // PNG name inside the output directory
  std::string title, xlabel, ylabel;
  bool logx = false, logy = false;
  std::vector<PlotSeries> series;
  std::vector<std::pair<double, std::string>> hlines;  // horizontal reference lines
  PlotImage image;  // when it has rows, the plot is this image (series and hlines unused)
};

// One row of the paper-versus-twin table.
struct PaperRow {
  std::string figure, paper, twin;
  double ratio = std::nan("");  // twin / paper where both are numbers
};

// A table for the reports (Markdown and HTML), cells already formatted.
struct Table {
  std::string title;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
};

struct StudySummary {
  nlohmann::json values = nlohmann::json::object();  // the headline figures (summary.json)
  nlohmann::json doc = nlohmann::json::object();     // key -> meaning and unit
  std::vector<Plot> plots;
  std::vector<PaperRow> paper;
  std::vector<Table> tables;
  std::string notes_md;  // method and caveats, Markdown (paragraphs and lists)
};

class Study {
 public:
  virtual ~Study() = default;
  virtual std::string name() const = 0;
  virtual std::string title() const = 0;
  virtual std::string default_scene() const = 0;  // relative to scenes_dir()
  // Reads the study's own keys of the config (unread keys are errors afterwards), then for
  // --quick the quick sizes and the config's `quick:` section, each validated where it was
  // read; an unused `quick:` section is checked too.
  // full: the study's full size (--full), where it has one; InputError otherwise.
  virtual void configure(const YamlReader& cfg, bool quick, bool full = false);
  virtual nlohmann::json resolved() const = 0;
  virtual std::vector<StudyPoint> plan(const BaseScene& base, std::uint64_t seed) const = 0;
  // The point's data.csv rows: an array of flat objects (numbers and strings).
  virtual nlohmann::json compute(const StudyPoint& p, const BaseScene& base, int threads) const = 0;
  virtual StudySummary summarize(const std::vector<nlohmann::json>& rows) const = 0;
  // Files a study writes besides the standard ones (written atomically), after summarize.
  virtual void write_outputs(const std::filesystem::path& out, const std::vector<nlohmann::json>& rows) const {
    (void)out;
    (void)rows;
  }
  // A point whose disparity window is longer than its pattern code's unique window: false (the
  // default), the study refuses it before any work (exit 2); true, the study computes it with
  // gross-error detection (AmbiguousWindowAllowed) and marks its rows (the sweep, the patterns
  // study's comparison).
  virtual bool marks_code_window() const { return false; }
  // The reconstruction's temporal normalisation for every point (recon::ReconOptions::normalize):
  // the config's `normalize: stack | group` (default stack). A study that runs another (sweep,
  // patterns) has it in that study's settings and returns that one's.
  virtual std::string normalize() const { return normalize_; }

 protected:
  // True where the config's top level takes `normalize` (false for sweep and patterns).
  virtual bool reads_normalize() const { return true; }
  std::string normalize_ = "stack";
  virtual void read(const YamlReader& cfg) = 0;      // the keys present
  virtual void validate(const YamlReader& cfg) = 0;  // fails naming cfg's file and the key
  virtual void quick_sizes() = 0;                    // the built-in --quick size
  virtual void full_sizes();                         // --full: throws InputError unless overridden
  virtual std::unique_ptr<Study> clone() const = 0;
};

std::unique_ptr<Study> make_precision_study();
std::unique_ptr<Study> make_motion_study();
std::unique_ptr<Study> make_materials_study();
std::unique_ptr<Study> make_trajectory_study();
std::unique_ptr<Study> make_mockup_study();
std::unique_ptr<Study> make_sweep_study();
std::unique_ptr<Study> make_patterns_study();
// A study by name (study_names()); null when there is none.
std::unique_ptr<Study> make_study(const std::string& name);

// Helpers for studies.
YAML::Node yaml_value(double v);
YAML::Node yaml_vec(const std::vector<double>& v);
std::string point_id(const std::string& prefix, double value, int decimals = 3);
// A plane through the reconstructed points (rectified X, Y, Z) in the central `roi` fraction of
// the rectified grid, robustly: a first fit, rejection beyond 5 x 1.4826 MAD of the distances,
// a refit. Truth-free, so it works on hardware clouds too.
struct PlaneFit {
  double rms_m = std::nan("");     // RMS orthogonal distance of the kept points
  double mean_abs_m = std::nan("");  // their mean absolute distance
  double mean_z_m = std::nan("");  // mean z of the kept points (left-camera frame)
  long points = 0, rejected = 0;
};
PlaneFit fit_plane(const recon::ReconResult& r, double roi = 0.8);
// The central `fraction` of a w x h image: columns [x0, x1), rows [y0, y1).
struct Roi {
  int x0, x1, y0, y1;
};
Roi central_roi(int w, int h, double fraction);
// Draws the plots as PNG files in `out` (plots.json, then scripts/plot_study.py with matplotlib);
// throws naming the command when it fails.
void draw_plots(const std::filesystem::path& out, const std::vector<Plot>& plots);
// A PNG file as a data: URI, for self-contained HTML.
std::string png_data_uri(const std::filesystem::path& png);
// Text for HTML (&, <, >, " escaped) and one CSV cell (quoted when it needs to be).
std::string html_escape(const std::string& s);
std::string csv_cell(const nlohmann::json& v);
// A number with `prec` significant digits ("n/a" when not finite), for reports.
std::string format_number(double v, int prec = 3);
// A point's render (no progress bar) and the reconstruction options for its scene (the
// scene's working range sets the disparity window).
sim::RenderResult render_point(const scenes::Scene& scene, int threads, bool keep_signal = false);
// sim::speckle_grid_warning on stderr, each distinct message once per process (a study or a
// dataset renders many points from one configuration). render_point calls it.
void warn_speckle_grid(const scenes::Scene& scene);
// The options carry the scene's code (its projector's per-frame frequencies), and allow a
// window longer than it while an AmbiguousWindowAllowed lives on this thread.
recon::ReconOptions recon_options(const scenes::Scene& scene, int threads);
// While one lives (on this thread), recon_options gives points this temporal normalisation
// (the study's normalize()); the study driver sets it around each point's compute.
class ReconNormalization {
 public:
  explicit ReconNormalization(const std::string& mode);
  ~ReconNormalization();
  ReconNormalization(const ReconNormalization&) = delete;
  ReconNormalization& operator=(const ReconNormalization&) = delete;

 private:
  std::string before_;
};
// The scene's pattern code: one fringe frequency per frame, cycles per radian.
std::vector<double> scene_code(const scenes::Scene& scene);
// The scene's disparity window (its rig's true calibration over its working range) against its
// code's unique window. Engine limits throw InputError as render_point does.
struct CodeWindowMark {
  bool exceeded = false;
  double window_span_px = 0, code_unique_px = 0;  // code_unique_px: infinite when nothing repeats
  std::string problem;                            // the refusal's message when exceeded
};
// `name`: the file named in the messages (default: the scene's file).
CodeWindowMark code_window_mark(const scenes::Scene& scene, const std::string& name = "");
// While one lives (on this thread), render_point and recon_options take a window longer than the
// code: the reconstruction runs gross-error detection. Scoped, for a study that marks such points.
class AmbiguousWindowAllowed {
 public:
  explicit AmbiguousWindowAllowed(bool allow = true);
  ~AmbiguousWindowAllowed();
  AmbiguousWindowAllowed(const AmbiguousWindowAllowed&) = delete;
  AmbiguousWindowAllowed& operator=(const AmbiguousWindowAllowed&) = delete;

 private:
  bool before_;
};
// The columns a marking study adds to each row of a point: code_window_exceeded (bool),
// window_span_px and code_unique_px (null when nothing repeats).
void mark_rows(nlohmann::json& rows, const CodeWindowMark& m);
// Pixels of the central `roi` fraction of the raw left image whose surface point both cameras
// see (from the left truth depth, 8 px inside the right image), as a row-major mask; `count`
// receives how many.
std::vector<unsigned char> seen_by_both(const sim::RenderResult& r, double roi, long* count);
// Least-squares slope and intercept of log(y) against log(x) (points with x, y > 0).
std::pair<double, double> loglog_fit(const std::vector<double>& x, const std::vector<double>& y);
// y at x by linear interpolation in log-log between the two nearest samples (x sorted).
double loglog_interp(const std::vector<double>& x, const std::vector<double>& y, double at);

}  // namespace sltwin::app
