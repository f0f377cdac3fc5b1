// `sltwin study` at the --quick size: outputs, resumability (a finished point is not recomputed,
// a lost one is, and the data come out byte for byte the same), bad input, and the headline
// figures against the committed reference summaries (results/reference/).
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdlib>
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

TEST_CASE("study motion --quick with group normalisation: recorded, and less deviation under motion") {
  // Runs after the case above (declaration order), against its stack-normalised summary.
  const fs::path out = kTmp / "motion_group";
  fs::remove_all(out);
  const sltwin::test::Run r = study("motion " + kStudies + "motion_group.yaml --quick --no-plots --out " + out.string());
  INFO(r.err);
  REQUIRE(r.code == 0);
  const json g = summary(out), s = summary(kTmp / "motion");
  CHECK(g["normalize"] == "group");
  CHECK(s["normalize"] == "stack");
  CHECK(json::parse(slurp(out / "config_resolved.json"))["normalize"] == "group");
  // At rest the two agree; at 8 cm/s the speckle that changes from one frequency's frames to
  // the next no longer enters the score (docs/studies.md: 0.82 against 5.8 mm plane-fit RMS).
  CHECK(g["deviation_um_at_0"].get<double>() == Approx(s["deviation_um_at_0"].get<double>()).epsilon(0.1));
  CHECK(g["deviation_um_at_8cm_s"].get<double>() < 0.7 * s["deviation_um_at_8cm_s"].get<double>());
}

TEST_CASE("study plan, points and merge: the same bytes as one run, a process pool too; partial merges refused") {
  // The motion study of the case above (2 points) is the single-process reference.
  const fs::path ref = kTmp / "motion";
  REQUIRE(fs::exists(ref / "summary.json"));
  const std::string cfg = kStudies + "motion.yaml";
  // Two worker processes.
  const fs::path pool = kTmp / "motion_pool";
  fs::remove_all(pool);
  const sltwin::test::Run rp = study("motion " + cfg + " --quick --jobs 2 --out " + pool.string());
  INFO(rp.err);
  REQUIRE(rp.code == 0);
  for (const char* f : {"summary.json", "data.csv", "report.md", "plan.json"}) CHECK(slurp(ref / f) == slurp(pool / f));
  // By hand: plan, status, point 1 alone, a refused merge, a partial one, point 0, the merge.
  const fs::path dir = kTmp / "motion_plan";
  fs::remove_all(dir);
  REQUIRE(study("motion " + cfg + " --quick --plan " + dir.string()).code == 0);
  CHECK(!fs::exists(dir / "summary.json"));
  const json plan = json::parse(slurp(dir / "plan.json"));
  REQUIRE(plan["points"].size() == 2);
  REQUIRE(study("motion --run-point " + dir.string() + " 1").code == 0);
  const sltwin::test::Run again = study("motion --run-point " + dir.string() + " 1");
  CHECK(again.code == 0);
  CHECK(again.err.find("already done") != std::string::npos);
  const sltwin::test::Run refused = study("motion --merge " + dir.string());
  CHECK(refused.code == 2);
  CHECK(refused.err.find(plan["points"][0]["id"].get<std::string>()) != std::string::npos);
  CHECK(!fs::exists(dir / "summary.json"));
  REQUIRE(study("motion --merge " + dir.string() + " --allow-partial").code == 0);
  CHECK(summary(dir)["partial_missing_points"] == 1);
  CHECK(study("motion --run-point " + dir.string() + " 2").code == 2);      // not in the plan
  CHECK(study("precision --run-point " + dir.string() + " 0").code == 2);   // another study's plan
  CHECK(study("motion " + cfg + " --run-point " + dir.string() + " 0").code == 2);  // the plan names its config
  REQUIRE(study("motion --run-point " + dir.string() + " 0").code == 0);
  REQUIRE(study("motion --merge " + dir.string()).code == 0);
  for (const char* f : {"summary.json", "data.csv", "report.md", "report.html"}) CHECK(slurp(ref / f) == slurp(dir / f));
  // A failing point: recorded as failed, reported by --status, retried by a rerun.
  const fs::path fdir = kTmp / "motion_fail";
  fs::remove_all(fdir);
  const std::string victim = plan["points"][0]["id"].get<std::string>();
  const sltwin::test::Run failed =
      sltwin::test::run_sltwin(kTmp, "study motion " + cfg + " --quick --out " + fdir.string(), false);  // no injection: reference
  REQUIRE(failed.code == 0);
  fs::remove(fdir / "points" / (victim + ".json"));
  fs::remove(fdir / "summary.json");
  ::setenv("SLTWIN_FAIL_POINTS", victim.c_str(), 1);
  const sltwin::test::Run f2 = study("motion " + cfg + " --quick --out " + fdir.string());
  ::unsetenv("SLTWIN_FAIL_POINTS");
  CHECK(f2.code != 0);
  CHECK(f2.err.find("on purpose") != std::string::npos);
  CHECK(!fs::exists(fdir / "summary.json"));
  const sltwin::test::Run st = sltwin::test::run_sltwin(kTmp, "study motion --status " + fdir.string(), false);
  CHECK(st.err.find("1 done, 1 failed, 0 pending") != std::string::npos);
  REQUIRE(study("motion " + cfg + " --quick --out " + fdir.string()).code == 0);
  CHECK(slurp(ref / "summary.json") == slurp(fdir / "summary.json"));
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

TEST_CASE("study patterns --quick: the search's set beats a naive one, its pattern file drives a scene") {
  fs::create_directories(kTmp);
  const fs::path out = kTmp / "patterns";
  fs::remove_all(out);
  const sltwin::test::Run r = study("patterns " + kStudies + "patterns.yaml --quick --out " + out.string());
  INFO(r.err);
  REQUIRE(r.code == 0);
  const json s = summary(out);
  // The search is exhaustive: no set it lists, nor the camera definition's own set (which
  // includes the highest frequency too), has a lower side lobe than the one it picks, beyond
  // the tie tolerance it trades for RMS frequency.
  const double tol = 0.02;  // tie_tolerance of scenes/studies/patterns.yaml
  CHECK(s["side_lobe_optimized"].get<double>() <= s["side_lobe_prototype"].get<double>() + tol);
  CHECK(s["sets_searched"].get<long>() == 52360);  // C(35, 4) on the quick grid of 0.001 cycles/px
  // The naive equal-step set repeats inside the window (beat period 1 / step < window).
  CHECK(s["side_lobe_naive"].get<double>() > 0.95);
  CHECK(s["optimized_beats_naive"] == true);
  // The reconstruction's window fits the optimized set's unique window; the naive set's points
  // run with gross-error detection, marked.
  CHECK(s["unique_over_window_optimized"] == true);
  CHECK(s["unique_over_window_naive"] == false);
  CHECK(s["rows_beyond_code_window_naive"].get<long>() > 0);
  CHECK(s["coverage_dark_mean_optimized"].get<double>() > s["coverage_dark_mean_naive"].get<double>() + 0.1);
  CHECK(s["coverage_dark_mean_optimized"].get<double>() > 0.9);
  for (const char* png : {"zncc.png", "precision_by_set.png", "coverage_by_set.png"}) CHECK(is_png(out / png));
  // The pattern file: 5 x 3 frames, the projector's highest tilt first, and a scene uses it.
  const json pat = json::parse(slurp(out / "patterns.json"));
  REQUIRE(pat["frames"].size() == 15);
  CHECK(pat["frames"][0]["tilt_mrad"].get<double>() == Approx(6.0));
  CHECK(pat["frames"][1]["phase_deg"].get<double>() == Approx(120));
  const fs::path scene = kTmp / "patterns_scene.yaml";
  std::ofstream(scene) << "seed: 3\nrig: {camera: " << SLTWIN_DATA_DIR << "/calib/prototype.yaml}\n"
                       << "projector: {patterns: " << (out / "patterns.json").string() << "}\n"
                       << "render: {supersampling: 1}\nobjects:\n  - {name: p, type: plane, size: [0.6, 0.6], "
                          "pose: {position: [0, 0, 0.7]}, material: white_plastic}\n";
  const sltwin::test::Run rr = sltwin::test::run_sltwin(kTmp, "render " + scene.string() + " --out " + (kTmp / "patterns_stack").string());
  INFO(rr.err);
  REQUIRE(rr.code == 0);
  // The stack's frames are commanded with the file's tilts and phases.
  const json st = json::parse(slurp(kTmp / "patterns_stack" / "stack.json"));
  REQUIRE(st["frames"].size() == 15);
  for (std::size_t i = 0; i < 15; ++i) {
    INFO("frame " << i << ": " << st["frames"][i].dump());
    CHECK(st["frames"][i]["projector"]["tilt_rad"].get<double>() == Approx(pat["frames"][i]["tilt_mrad"].get<double>() * 1e-3).margin(1e-9));
    CHECK(st["frames"][i]["projector"]["phase_rad"].get<double>() == Approx(pat["frames"][i]["phase_deg"].get<double>() * M_PI / 180).margin(1e-9));
  }
  check_reference(s, "patterns_quick_summary.json", "coverage_dark_mean_optimized", 0.02);
  check_reference(s, "patterns_quick_summary.json", "sigma_um_dark_at_0p6m_optimized", 0.05);
}

TEST_CASE("study sweep --quick: precision over the baseline follows sigma ~ 1 / b") {
  fs::create_directories(kTmp);
  const fs::path out = kTmp / "sweep";
  fs::remove_all(out);
  const sltwin::test::Run r = study("sweep " + kStudies + "sweep.yaml --quick --out " + out.string());
  INFO(r.err);
  REQUIRE(r.code == 0);
  const json s = summary(out);
  REQUIRE(s["settings_count"] == 2);
  const json& a = s["settings"][0];
  const json& b = s["settings"][1];
  const double ba = a["rig.camera_overrides.geometry.baseline_m"].get<double>(), bb = b["rig.camera_overrides.geometry.baseline_m"].get<double>();
  CHECK(ba == Approx(0.08));
  CHECK(bb == Approx(0.12));
  // sigma_z = z^2 sigma_d / (f b): the ratio of the two sigmas is the inverse ratio of the
  // baselines, within the noise of two-repeat estimates.
  const double ratio = a["sigma_um_dark_at_0p6m"].get<double>() / b["sigma_um_dark_at_0p6m"].get<double>();
  INFO("sigma ratio " << ratio << ", baseline ratio " << bb / ba);
  CHECK(ratio == Approx(bb / ba).epsilon(0.2));
  CHECK(s["sigma_um_dark_at_0p6m_argmin"] == "s_baseline-m-0.12");
  // data.csv carries the swept key as a column; one plot per key and metric.
  const std::string csv = slurp(out / "data.csv");
  CHECK(csv.find("rig.camera_overrides.geometry.baseline_m") != std::string::npos);
  CHECK(is_png(out / "sweep_baseline-m_sigma_um_dark_at_0p6m.png"));
  CHECK(is_png(out / "sweep_baseline-m_plane_rms_um_dark_at_0p6m.png"));
  CHECK(slurp(out / "report.md").find("| 0.12 |") != std::string::npos);
  // At 0.12 m the sunlit point's widened working range needs a window longer than the code:
  // marked in data.csv and the report, left out of the metrics; 0.08 m fits.
  CHECK(a["rows_beyond_code_window"] == 0);
  CHECK(b["rows_beyond_code_window"].get<long>() >= 1);
  CHECK(s["rows_beyond_code_window"] == b["rows_beyond_code_window"]);
  CHECK(csv.find("code_window_exceeded") != std::string::npos);
  CHECK(slurp(out / "report.md").find("rows beyond the code's unique window, not summarized") != std::string::npos);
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
  bad("freqs.yaml", "frequencies: 1\n", "frequencies", "patterns");
  bad("naive.yaml", "naive_cycles_per_px: [0.04, 0.02]\n", "naive_cycles_per_px", "patterns");
  bad("grid.yaml", "compare: false\nquick: {grid_cycles_per_px: 0.00001}\n", "grid_cycles_per_px", "patterns");
  bad("sweep_nostudy.yaml", "keys: [{key: sensor.read_noise_e, values: [5]}]\nmetrics: [sigma_um_dark_at_0p6m]\n", "study", "sweep");
  bad("sweep_metric.yaml", "study: precision\nkeys: [{key: sensor.read_noise_e, values: [5]}]\nmetrics: [sigma_mm]\n", "sigma_mm", "sweep");
  bad("sweep_key.yaml", "study: precision\nkeys: [{key: sensor.read_noise_x, values: [5]}]\nmetrics: [sigma_um_dark_at_0p6m]\n",
      "read_noise_x", "sweep");
  bad("sweep_camera.yaml",
      "study: precision\nkeys: [{key: rig.camera_overrides.geometry.baseline_m, values: [-0.1]}]\nmetrics: [sigma_um_dark_at_0p6m]\n",
      "baseline_m", "sweep");
  bad("sweep_range.yaml", "study: precision\nkeys: [{key: sensor.read_noise_e, range: {from: 1, to: 5, steps: 1}}]\nmetrics: [sigma_um_dark_at_0p6m]\n",
      "steps", "sweep");
  bad("sweep_inner.yaml", "study: precision\nsettings: {repeatz: 2}\nkeys: [{key: sensor.read_noise_e, values: [5]}]\nmetrics: [sigma_um_dark_at_0p6m]\n",
      "repeatz", "sweep");
  fs::remove_all(out);
  const sltwin::test::Run full = study("precision " + kStudies + "precision.yaml --full --out " + out.string());
  CHECK(full.code == 2);
  CHECK(full.err.find("full") != std::string::npos);
  CHECK(!fs::exists(out));
  const sltwin::test::Run r = study("nosuch " + kStudies + "precision.yaml --out " + out.string());
  CHECK(r.code == 2);
  CHECK(r.err.find("nosuch") != std::string::npos);
}

TEST_CASE("fidelity: one row per paper figure from the studies above, bad input refused") {
  // Runs after the study cases of this file (declaration order), on their outputs.
  const fs::path out = kTmp / "fidelity";
  fs::remove_all(out);
  std::string dirs;
  int expected = 0;
  for (const char* n : {"precision", "motion", "motion_group", "materials", "trajectory", "mockup", "patterns"}) {
    if (!fs::exists(kTmp / n / "summary.json")) continue;
    dirs += ' ';
    dirs += (kTmp / n).string();
    expected += int(summary(kTmp / n)["paper"].size());
  }
  REQUIRE(expected > 10);
  const sltwin::test::Run r = sltwin::test::run_sltwin(kTmp, "fidelity" + dirs + " --out " + out.string());
  INFO(r.err);
  REQUIRE(r.code == 0);
  const json f = json::parse(slurp(out / "fidelity.json"));
  CHECK(int(f["rows"].size()) == expected);
  CHECK(f["twin_calibration"]["pixel_pitch_um"].is_number());
  // Each row as the study wrote it: the precision study's 0.6 m figure with its ratio to the bound.
  const json p = summary(kTmp / "precision");
  bool found = false;
  for (const json& row : f["rows"])
    if (row["study"] == "precision" && row["figure"] == p["paper"][0]["figure"]) {
      found = true;
      CHECK(row["ratio"].get<double>() == Approx(p["sigma_um_dark_at_0p6m"].get<double>() / 100).epsilon(1e-9));
    }
  CHECK(found);
  // The group-normalised motion study: its own rows, named.
  long group_rows = 0;
  for (const json& row : f["rows"]) group_rows += row["study"] == "motion (--normalize group)";
  CHECK(group_rows == long(summary(kTmp / "motion_group")["paper"].size()));
  CHECK(count(slurp(out / "fidelity.csv"), "\n") == std::size_t(expected + 1));
  CHECK(is_png(out / "ratios.png"));
  CHECK(slurp(out / "report.html").find("data:image/png;base64,") != std::string::npos);
  // A directory without a summary: exit 2, named, nothing written.
  const fs::path bad_out = kTmp / "fidelity_bad";
  fs::remove_all(bad_out);
  const sltwin::test::Run b = sltwin::test::run_sltwin(kTmp, "fidelity " + (kTmp / "nowhere").string() + " --out " + bad_out.string());
  CHECK(b.code == 2);
  CHECK(b.err.find("nowhere") != std::string::npos);
  CHECK(!fs::exists(bad_out));
}
