// `sltwin study` at the --quick size: outputs, resumability (a finished point is not recomputed,
// a lost one is, and the data come out byte for byte the same), bad input, and the headline
// figures against the committed reference summaries (results/reference/).
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "support/cli_run.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace {
const fs::path kTmp = fs::path(SLTWIN_TEST_TMP) / "studies";
const std::string kStudies = std::string(SLTWIN_DATA_DIR) + "/scenes/studies/";

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

json summary(const fs::path& dir) { return json::parse(slurp(dir / "summary.json")); }

bool is_png(const fs::path& p) { return slurp(p).rfind("\x89PNG\r\n\x1a\n", 0) == 0; }

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

// The headline figure against the committed reference: within `rel` of it.
void check_reference(const json& now, const std::string& file, const std::string& key, double rel) {
  const json ref = json::parse(slurp(std::string(SLTWIN_DATA_DIR) + "/results/reference/" + file));
  INFO(file << ": " << key << " now " << now[key] << ", reference " << ref[key] << ", tolerance " << rel);
  REQUIRE(ref[key].is_number());
  REQUIRE(now[key].is_number());
  CHECK(std::abs(now[key].get<double>() / ref[key].get<double>() - 1) <= rel);
}

sltwin::test::Run study(const std::string& args) { return sltwin::test::run_sltwin(kTmp, "study " + args, false); }
}  // namespace

TEST_CASE("study precision --quick: outputs, resume, reference figures") {
  fs::create_directories(kTmp);
  const fs::path out = kTmp / "precision";
  fs::remove_all(out);
  const std::string args = "precision " + kStudies + "precision.yaml --quick --out " + out.string();
  const sltwin::test::Run first = study(args);
  INFO(first.err);
  REQUIRE(first.code == 0);
  CHECK(first.err.find("5 points computed") != std::string::npos);
  CHECK(first.err.find("ETA") != std::string::npos);  // progress with an estimate (plain lines off a terminal)
  const json s = summary(out);
  for (const char* k : {"sigma_um_dark_at_0p6m", "exponent_dark", "sigma_um_sun_at_0p6m", "max_range_m_sun"}) {
    INFO(k);
    CHECK(s[k].is_number());
  }
  // Physics the figures must obey (PHYSICS.md): the exponent lies between frozen-speckle z^2
  // and read-noise z^4 limits (with some slack for three distances); the filtered per-pixel
  // sigma lies below the closed form of the unfiltered disparity, sunlight costs precision.
  CHECK(s["exponent_dark"].get<double>() > 1.5);
  CHECK(s["exponent_dark"].get<double>() < 4.5);
  CHECK(s["sigma_um_dark_at_0p6m"].get<double>() < s["sigma_theory_unfiltered_um_dark_at_0p6m"].get<double>());
  CHECK(s["sigma_um_sun_at_0p6m"].get<double>() > s["sigma_um_dark_at_0p6m"].get<double>());
  // Outputs: one data row per point, plots, reports with the plots embedded.
  const std::string csv = slurp(out / "data.csv");
  CHECK(count(csv, "\n") == 6);
  CHECK(is_png(out / "precision.png"));
  CHECK(is_png(out / "coverage.png"));
  const std::string html = slurp(out / "report.html");
  CHECK(count(html, "src=\"data:image/png;base64,") == 2);
  CHECK(html.find("Paper against twin") != std::string::npos);
  CHECK(html.find("&quot;seed&quot;: 1") != std::string::npos);
  CHECK(fs::exists(out / "report.md"));

  // A rerun computes nothing; a lost point is recomputed, and the data come out identical.
  const sltwin::test::Run again = study(args);
  REQUIRE(again.code == 0);
  CHECK(again.err.find("0 points computed") != std::string::npos);
  fs::remove(out / "points" / "dark_z_0.600.json");
  const sltwin::test::Run resumed = study(args);
  REQUIRE(resumed.code == 0);
  CHECK(resumed.err.find("1 points computed") != std::string::npos);
  CHECK(slurp(out / "data.csv") == csv);

  // The headline figures against the committed reference (same seed: deterministic, so the
  // tolerances allow only for deliberate model changes to be noticed and re-referenced).
  check_reference(s, "precision_quick_summary.json", "sigma_um_dark_at_0p6m", 0.05);
  check_reference(s, "precision_quick_summary.json", "sigma_um_sun_at_0p6m", 0.05);
  check_reference(s, "precision_quick_summary.json", "exponent_dark", 0.05);
  check_reference(s, "precision_quick_summary.json", "max_range_m_sun", 0.0);
}

TEST_CASE("study motion --quick: deviation grows with velocity") {
  fs::create_directories(kTmp);
  const fs::path out = kTmp / "motion";
  fs::remove_all(out);
  const sltwin::test::Run r = study("motion " + kStudies + "motion.yaml --quick --out " + out.string());
  INFO(r.err);
  REQUIRE(r.code == 0);
  const json s = summary(out);
  REQUIRE(s["deviation_um_at_0"].is_number());
  REQUIRE(s["deviation_um_at_8cm_s"].is_number());
  CHECK(s["deviation_um_at_8cm_s"].get<double>() > s["deviation_um_at_0"].get<double>());
  CHECK(is_png(out / "deviation.png"));
  check_reference(s, "motion_quick_summary.json", "deviation_um_at_0", 0.05);
  check_reference(s, "motion_quick_summary.json", "deviation_um_at_8cm_s", 0.10);
}

TEST_CASE("study materials --quick: a Lambertian plastic tolerant at all angles, a mirror non-compliant") {
  fs::create_directories(kTmp);
  const fs::path out = kTmp / "materials";
  fs::remove_all(out);
  const sltwin::test::Run r = study("materials " + kStudies + "materials.yaml --quick --out " + out.string());
  INFO(r.err);
  REQUIRE(r.code == 0);
  const json s = summary(out);
  // Physics, not tuning: diffuse plastic returns the pattern at every angle; the optical solar
  // reflector's mirror sends it away from both cameras at every angle tested.
  CHECK(s["classes"]["white_plastic"] == "tolerant at all angles");
  CHECK(s["classes"]["osr"] == "non-compliant");
  CHECK(count(slurp(out / "data.csv"), "\n") == 7);
  CHECK(is_png(out / "coverage.png"));
  CHECK(is_png(out / "noise.png"));
  const json ref = json::parse(slurp(std::string(SLTWIN_DATA_DIR) + "/results/reference/materials_quick_summary.json"));
  CHECK(s["classes"] == ref["classes"]);
}

TEST_CASE("study trajectory --quick: the camera follows the approach, the offset is recovered, precision at rest") {
  fs::create_directories(kTmp);
  const fs::path out = kTmp / "trajectory";
  fs::remove_all(out);
  const sltwin::test::Run r = study("trajectory " + kStudies + "trajectory.yaml --quick --out " + out.string());
  INFO(r.err);
  REQUIRE(r.code == 0);
  const json s = summary(out);
  const json cfg = json::parse(slurp(out / "config_resolved.json"))["parameters"];
  // Three captures along the approach (one per 400 mm of the 850 mm path), two at rest.
  CHECK(s["captures"] == 3);
  CHECK(s["captures_failed"] == 0);
  CHECK(count(slurp(out / "data.csv"), "\n") == 6);
  // The paper's figures: XYZ within 1 % of distance, precision at rest < 50 um and 1 mrad.
  CHECK(s["trueness_pct_max"].get<double>() < 1.0);
  CHECK(s["precision_um_static"].get<double>() < 50);
  CHECK(s["precision_mrad_static"].get<double>() < 1);
  // The alignment: the estimated camera-robot offset is the configured one plus the camera's own
  // time bias (both least-squares shifts of one model), to within the timestamp jitter.
  const double jitter = cfg["timestamp_jitter_ms"].get<double>();
  CHECK(std::abs(s["time_offset_ms_estimated"].get<double>() - s["camera_time_bias_ms"].get<double>() -
                 cfg["time_offset_ms"].get<double>()) < 2 * jitter);
  // Correcting the robot's clock cannot make the fit worse.
  CHECK(s["trueness_pct_max_offset_corrected"].get<double>() <= s["trueness_pct_max"].get<double>() + 1e-9);
  CHECK(is_png(out / "xyz.png"));
  CHECK(is_png(out / "trueness.png"));
  check_reference(s, "trajectory_quick_summary.json", "trueness_pct_max_vs_truth", 0.10);
  check_reference(s, "trajectory_quick_summary.json", "camera_time_bias_ms", 0.10);
}

TEST_CASE("study mockup: the ring, the pyramid marker and the cube are in the 3D image, drawn depth-coloured") {
  fs::create_directories(kTmp);
  const fs::path out = kTmp / "mockup";
  fs::remove_all(out);
  const sltwin::test::Run r = study("mockup " + kStudies + "mockup.yaml --quick --out " + out.string());
  INFO(r.err);
  REQUIRE(r.code == 0);
  const json s = summary(out);
  // The paper's Fig. 7 shows the ring and the marker; the MLI blanket at 20 deg is "limited".
  CHECK(s["visible_adapter_ring"] == 1);
  CHECK(s["visible_pyramid_marker"] == 1);
  CHECK(s["visible_cube"] == 1);
  CHECK(s["coverage_background"].get<double>() < s["coverage_pyramid_marker"].get<double>());
  CHECK(is_png(out / "depth.png"));
  CHECK(is_png(out / "frame.png"));
  // data.csv: a header, one row per part and the images' scalars (the arrays stay in points/).
  const std::string csv = slurp(out / "data.csv");
  CHECK(count(csv, "\n") == 6);
  std::string header(",");
  header.append(csv, 0, csv.find('\n'));
  header.push_back(',');
  CHECK(header.find(",depth_m,") == std::string::npos);
  CHECK(header.find(",raw,") == std::string::npos);
  CHECK(header.find(",coverage,") != std::string::npos);
  for (const char* k : {"coverage_adapter_ring", "coverage_pyramid_marker", "coverage_cube"})
    check_reference(s, "mockup_quick_summary.json", k, 0.05);
}

TEST_CASE("study: bad input exits 2, names the file and field, and writes nothing") {
  fs::create_directories(kTmp);
  const fs::path out = kTmp / "bad_out";
  auto bad = [&](const std::string& name, const std::string& body, const std::string& expect, const std::string& study_name = "precision") {
    fs::remove_all(out);
    const fs::path cfg = kTmp / name;
    std::ofstream(cfg) << body;
    const sltwin::test::Run r = study(study_name + " " + cfg.string() + " --quick --out " + out.string());
    INFO(name << ": " << r.err);
    CHECK(r.code == 2);
    CHECK(r.err.find(expect) != std::string::npos);
    CHECK(r.err.find(cfg.filename().string()) != std::string::npos);
    CHECK(!fs::exists(out));
  };
  bad("typo.yaml", "repeatz: 3\n", "repeatz");
  bad("quick_typo.yaml", "quick: {distancs_m: [0.6]}\n", "distancs_m");
  bad("range.yaml", "distances_m: [0.6, 9]\n", "distances_m");
  bad("repeats.yaml", "repeats: 1\n", "repeats");
  bad("override_index.yaml", "overrides: {objects.7.size: [1, 1]}\n", "objects.7.size");
  bad("override_value.yaml", "overrides: {render.supersampling: -2}\n", "supersampling");
  bad("scene.yaml", "scene: nowhere.yaml\n", "scene");
  bad("velocity.yaml", "velocities_cm_s: [0, -3]\n", "velocities_cm_s", "motion");
  bad("material.yaml", "materials: [white_plastic, unobtainium]\n", "materials", "materials");
  bad("speeds.yaml", "speeds_cm_s: [1, 0]\n", "speeds_cm_s", "trajectory");
  bad("mockup_step.yaml", "image_step: 0\n", "image_step", "mockup");
  bad("rest.yaml", "rest_captures: 1\n", "rest_captures", "trajectory");
  bad("start.yaml", "start_position_m: [0, 0]\n", "start_position_m", "trajectory");
  bad("spacing.yaml", "capture_spacing_mm: 900\n", "capture_spacing_mm", "trajectory");
  fs::remove_all(out);
  const sltwin::test::Run full = study("precision " + kStudies + "precision.yaml --full --out " + out.string());
  CHECK(full.code == 2);
  CHECK(full.err.find("full") != std::string::npos);
  CHECK(!fs::exists(out));
  const sltwin::test::Run r = study("nosuch " + kStudies + "precision.yaml --out " + out.string());
  CHECK(r.code == 2);
  CHECK(r.err.find("nosuch") != std::string::npos);
}
