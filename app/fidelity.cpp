#include "fidelity.h"

#include <cmath>
#include <filesystem>
#include <sstream>

#include "study_core.h"
#include "sltwin/calib/rig.h"
#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
#include "sltwin/scenes/scene.h"

#ifndef SLTWIN_PROJECT_VERSION
#define SLTWIN_PROJECT_VERSION "unknown"
#endif

namespace sltwin::app {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {
std::string size_of(const json& s) {
  if (s.value("full", false)) return "full";
  return s.value("quick", false) ? "quick" : "default";
}
}  // namespace

json run_fidelity(const FidelityArgs& a) {
  if (a.studies.empty()) throw_input("<args>", "STUDY_DIR", "name at least one study output directory");
  if (a.out.empty()) throw_input("<args>", "--out", "an output directory is required");
  // Everything is read and checked before anything is written.
  json rows = json::array(), studies = json::array();
  for (const std::string& d : a.studies) {
    const fs::path file = fs::path(d) / "summary.json";
    if (!path_exists(file)) throw_input(file.string(), "", "no summary.json: run the study first (sltwin study NAME CONFIG --out " + d + ")");
    const json s = read_json(file);  // malformed JSON: InputError naming the file
    if (!s.is_object() || !s.contains("study") || !s["study"].is_string()) throw_input(file.string(), "study", "not a study summary");
    if (!s.contains("paper") || !s["paper"].is_array())
      throw_input(file.string(), "paper", "no paper rows: the summary comes from an older sltwin; rerun the study");
    std::uint64_t seed = 0;
    const fs::path cfg = fs::path(d) / "config_resolved.json";
    if (path_exists(cfg)) {
      const json c = read_json(cfg);
      if (c.contains("seed") && c["seed"].is_number_unsigned()) seed = c["seed"].get<std::uint64_t>();
    }
    // A study reconstructed with group normalisation is its own row set, named so.
    const std::string mode = s.contains("normalize") && s["normalize"].is_string() ? s["normalize"].get<std::string>() : "stack";
    const std::string name = s["study"].get<std::string>() + (mode == "stack" ? "" : " (--normalize " + mode + ")");
    fs::path dir_path = fs::absolute(d).lexically_normal();
    if (!dir_path.has_filename()) dir_path = dir_path.parent_path();  // "results/precision/"
    std::string where = dir_path.string();
    const std::string root = fs::absolute(SLTWIN_DATA_DIR).lexically_normal().string() + "/";
    if (where.rfind(root, 0) == 0) where = where.substr(root.size());  // inside the project: relative to it
    studies.push_back({{"study", name}, {"dir", where}, {"size", size_of(s)}, {"seed", seed}});
    for (std::size_t i = 0; i < s["paper"].size(); ++i) {
      const json& r = s["paper"][i];
      for (const char* k : {"figure", "paper", "twin"})
        if (!r.contains(k) || !r[k].is_string()) throw_input(file.string(), "paper[" + std::to_string(i) + "]." + k, "expected a string");
      rows.push_back({{"study", name}, {"size", size_of(s)}, {"figure", r["figure"]}, {"paper", r["paper"]}, {"twin", r["twin"]},
                      {"ratio", r.contains("ratio") && r["ratio"].is_number() ? r["ratio"] : json(nullptr)}});
    }
  }
  // The twin's calibration: the camera-definition values the paper does not give.
  const std::string cam = a.camera.empty() ? std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml" : a.camera;
  const calib::RigDefinition rig = calib::load_rig(cam);
  const scenes::RenderSettings rs;
  // Inside the project, the camera definition is named relative to it (the report is committed).
  std::string cam_name = fs::absolute(cam).lexically_normal().string();
  const std::string root = fs::absolute(SLTWIN_DATA_DIR).lexically_normal().string() + "/";
  if (cam_name.rfind(root, 0) == 0) cam_name = cam_name.substr(root.size());
  std::string patterns = rig.projector.patterns_file;
  if (patterns.rfind(root, 0) == 0) patterns = patterns.substr(root.size());
  const json calib = {
      {"camera", cam_name},
      {"baseline_m", rig.baseline_m},
      {"convergence_m", rig.convergence_m},
      {"pixel_pitch_um", rig.sensor.pitch_um},
      {"quantum_efficiency", rig.sensor.qe},
      {"full_well_e", rig.sensor.full_well_e},
      {"read_noise_e", rig.sensor.read_noise_e},
      {"dark_current_e_per_s", rig.sensor.dark_current_e_per_s},
      {"projector_efficiency", rig.projector.efficiency},
      {"lens_transmission", rig.transmission},
      {"patterns", patterns},
      {"speckle_cell_um", rs.speckle_cell_um},
      {"speckle_height_range_um", rs.speckle_height_range_um}};
  const json out_json = {{"version", SLTWIN_PROJECT_VERSION}, {"studies", studies}, {"rows", rows}, {"twin_calibration", calib}};

  // Written under a temporary name: a study directory or anything else at --out is refused.
  std::vector<fs::path> inputs(a.studies.begin(), a.studies.end());
  inputs.push_back(cam);
  check_output(a.out, output_kinds::fidelity(), inputs);
  OutputDir dir(a.out, output_kinds::fidelity());
  const fs::path out = dir.tmp();
  write_json(out / "fidelity.json", out_json);
  // twin / paper of the numeric rows against their row number in the table.
  Plot p{"ratios.png", "Twin against paper, per figure (row numbers as in the table)", "row", "twin / paper", false, true, {}, {{1.0, "paper"}}, {}};
  PlotSeries ser{"twin / paper", {}, {}, {}, "o"};
  for (std::size_t i = 0; i < rows.size(); ++i)
    if (rows[i]["ratio"].is_number() && rows[i]["ratio"].get<double>() > 0) {
      ser.x.push_back(double(i + 1));
      ser.y.push_back(rows[i]["ratio"].get<double>());
    }
  p.series.push_back(ser);
  const bool plotted = !ser.x.empty();
  if (plotted) draw_plots(out, {p});
  std::ostringstream csv, md, html;
  csv << "study,size,figure,paper,twin,twin_over_paper\n";
  for (const json& r : rows)
    csv << csv_cell(r["study"]) << "," << csv_cell(r["size"]) << "," << csv_cell(r["figure"]) << "," << csv_cell(r["paper"]) << ","
        << csv_cell(r["twin"]) << "," << csv_cell(r["ratio"]) << "\n";
  write_text_atomic(out / "fidelity.csv", csv.str());

  const std::string title = "sltwin fidelity: the twin against the paper";
  md << "# " << title << "\n\nsltwin " << SLTWIN_PROJECT_VERSION << ". One row per figure of Thielemann et al., "
     << "\"Compact high-resolution 3D real-time imaging for robotic vision with sub-mm accuracy\", from the studies' "
     << "summary.json files; the ratio is twin / paper where both are numbers (for a bound such as \"< 100 um\", the "
     << "ratio to the bound: below 1 meets it).\n\n";
  html << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" << html_escape(title)
       << "</title>\n<style>body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em;color:#222}"
          "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:.3em .6em;text-align:left;"
          "vertical-align:top}th{background:#eee}td.num{text-align:right}</style></head><body>\n<h1>"
       << html_escape(title) << "</h1>\n<p>sltwin " << html_escape(SLTWIN_PROJECT_VERSION)
       << ". One row per figure of Thielemann et al., &ldquo;Compact high-resolution 3D real-time imaging for robotic "
          "vision with sub-mm accuracy&rdquo;, gathered from the studies' <code>summary.json</code> files. The ratio is "
          "twin / paper where both are numbers; for a bound such as &ldquo;&lt; 100 um&rdquo; it is the ratio to the "
          "bound, so below 1 meets it.</p>\n";
  md << "## Paper against twin\n\n| # | study | size | figure | paper | twin | twin / paper |\n|---|---|---|---|---|---|---|\n";
  html << "<h2>Paper against twin</h2>\n<table><tr><th>#</th><th>study</th><th>size</th><th>figure</th><th>paper</th><th>twin</th>"
          "<th>twin / paper</th></tr>\n";
  int row_no = 0;
  for (const json& r : rows) {
    const std::string ratio = r["ratio"].is_number() ? format_number(r["ratio"].get<double>(), 3) : "";
    ++row_no;
    md << "| " << row_no << " | " << r["study"].get<std::string>() << " | " << r["size"].get<std::string>() << " | " << r["figure"].get<std::string>()
       << " | " << r["paper"].get<std::string>() << " | " << r["twin"].get<std::string>() << " | " << ratio << " |\n";
    html << "<tr><td>" << row_no << "</td><td>" << html_escape(r["study"].get<std::string>()) << "</td><td>"
         << html_escape(r["size"].get<std::string>()) << "</td><td>" << html_escape(r["figure"].get<std::string>()) << "</td><td>" << html_escape(r["paper"].get<std::string>())
         << "</td><td>" << html_escape(r["twin"].get<std::string>()) << "</td><td class=\"num\">" << ratio << "</td></tr>\n";
  }
  html << "</table>\n";
  if (plotted) {
    md << "\n![twin / paper](ratios.png)\n";
    html << "<figure><img alt=\"twin / paper\" src=\"" << png_data_uri(out / "ratios.png")
         << "\"><figcaption>twin / paper per figure; below 1 meets a bound</figcaption></figure>\n";
  }
  md << "\n## Twin calibration (values the paper does not give)\n\n| parameter | value |\n|---|---|\n";
  html << "<h2>Twin calibration (values the paper does not give)</h2>\n<table><tr><th>parameter</th><th>value</th></tr>\n";
  for (const auto& [k, v] : calib.items()) {
    const std::string val = v.is_number() ? format_number(v.get<double>(), 6) : v.get<std::string>();
    md << "| " << k << " | " << val << " |\n";
    html << "<tr><td>" << html_escape(k) << "</td><td>" << html_escape(val) << "</td></tr>\n";
  }
  html << "</table>\n<h2>Studies</h2>\n<table><tr><th>study</th><th>size</th><th>seed</th><th>output</th></tr>\n";
  md << "\n## Studies\n\n| study | size | seed | output |\n|---|---|---|---|\n";
  for (const json& s : studies) {
    md << "| " << s["study"].get<std::string>() << " | " << s["size"].get<std::string>() << " | " << s["seed"].get<std::uint64_t>() << " | "
       << fs::path(s["dir"].get<std::string>()).filename().string() << " |\n";
    html << "<tr><td>" << html_escape(s["study"].get<std::string>()) << "</td><td>" << html_escape(s["size"].get<std::string>())
         << "</td><td>" << s["seed"].get<std::uint64_t>() << "</td><td>" << html_escape(fs::path(s["dir"].get<std::string>()).filename().string())
         << "</td></tr>\n";
  }
  html << "</table>\n</body></html>\n";
  write_text_atomic(out / "report.md", md.str());
  write_text_atomic(out / "report.html", html.str());
  dir.commit();
  return out_json;
}

}  // namespace sltwin::app
