// The pattern code's unique window (docs/studies.md, "The code's unique window"): a fronto-
// parallel plane at 1.3 m turned 5 deg, with the prototype and a 0.12 m baseline rig. A window
// longer than the code is refused with a range that fits, or accepted with --allow-ambiguous,
// whose gross-error detection leaves no outlier; a code searched for the longer window
// reconstructs it, and `calibrate --render` checks the rig over its own working range.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "sltwin/eval/eval.h"
#include "support/cli_run.h"
#include "support/text.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace {
const fs::path kTmp = fs::path(SLTWIN_TEST_TMP) / "code_window";
const std::string kData = SLTWIN_DATA_DIR;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

sltwin::test::Run sltwin_run(const std::string& args) { return sltwin::test::run_sltwin(kTmp, args); }

// The prototype's camera definition with another baseline, working range and pattern file.
fs::path camera(const std::string& name, const std::string& baseline, const std::string& range, const std::string& patterns) {
  std::string t = slurp(kData + "/calib/prototype.yaml");
  auto replace = [&](const std::string& from, const std::string& to) {
    const auto at = t.find(from);
    REQUIRE(at != std::string::npos);
    t.replace(at, from.size(), to);
  };
  replace("baseline_m: 0.100", "baseline_m: " + baseline);
  replace("working_range_m: [0.45, 1.5]", "working_range_m: " + range);
  replace("patterns: prototype_patterns.json", "patterns: " + patterns);
  const fs::path p = kTmp / name;
  std::ofstream(p) << t;
  return p;
}

// The plane at 1.3 m, rendered with a camera definition.
fs::path render_plane(const std::string& name, const fs::path& cam) {
  const fs::path scene = kTmp / (name + "_scene.yaml"), stack = kTmp / name;
  std::ofstream(scene) << "seed: 5\nrig: {camera: " << cam.string() << "}\nworking_range_m: [0.45, 1.5]\nobjects:\n"
                       << "  - {name: plane, type: plane, size: [1.2, 1.2], pose: {position: [0, 0, 1.3], rotation_deg: [0, 5, 0]}, "
                          "material: white_plastic}\n";
  fs::remove_all(stack);
  const sltwin::test::Run r = sltwin_run("render " + scene.string() + " --out " + stack.string());
  INFO(r.err);
  REQUIRE(r.code == 0);
  return stack;
}

struct Recon {
  sltwin::test::Run run;
  json recon, eval;
};

Recon reconstruct(const fs::path& stack, const std::string& name, const std::string& options) {
  const fs::path out = kTmp / name;
  fs::remove_all(out);
  Recon r;
  r.run = sltwin_run("reconstruct " + stack.string() + " --out " + out.string() + " " + options);
  if (r.run.code == 0) {
    r.recon = json::parse(slurp(out / "recon.json"));
    r.eval = sltwin::eval::evaluate(out, stack);
  }
  CHECK((r.run.code == 0) == fs::exists(out));  // a refusal writes nothing
  return r;
}

}  // namespace

TEST_CASE("the issue's table: windows past the code are refused, or reconstructed without gross errors when allowed") {
  fs::create_directories(kTmp);
  const std::string proto_patterns = kData + "/calib/prototype_patterns.json";
  struct Row {
    std::string name, baseline, long_range;
  };
  for (const Row& row : {Row{"prototype", "0.100", "0.35 1.5"}, Row{"baseline_0.12", "0.120", "0.40 1.5"}}) {
    INFO(row.name);
    const fs::path stack = render_plane(row.name, camera(row.name + "_camera.yaml", row.baseline, "[0.45, 1.5]", proto_patterns));
    // The default working range: a window within the code, no outlier.
    const Recon fine = reconstruct(stack, row.name + "_default", "");
    INFO(fine.run.err);
    REQUIRE(fine.run.code == 0);
    const json& cw = fine.recon["code_window"];
    CHECK(cw["known"] == true);
    CHECK(cw["exceeded"] == false);
    CHECK(cw["window_span_px"].get<double>() < cw["unique_px"].get<double>());
    CHECK(cw["gross_error_detection"]["enabled"] == false);
    CHECK(fine.eval["coverage"].get<double>() > 0.99);
    CHECK(fine.eval["outlier_fraction"].get<double>() <= 1e-4);
    // The longer range: refused, naming the range, its window, the code's limit and a start that fits.
    const Recon refused = reconstruct(stack, row.name + "_long", "--range " + row.long_range);
    INFO(refused.run.err);
    CHECK(refused.run.code == 2);
    const std::string& m = refused.run.err;
    CHECK(m.find("'--range'") != std::string::npos);
    CHECK(m.find("unique window of " + std::to_string(int(std::floor(cw["unique_px"].get<double>()))) + " px") != std::string::npos);
    CHECK(m.find("--allow-ambiguous") != std::string::npos);
    const auto [n, f] = sltwin::test::suggested_range(m);
    const Recon fitted = reconstruct(stack, row.name + "_fitted", "--range " + std::to_string(n) + " " + std::to_string(f));
    INFO(fitted.run.err);
    CHECK(fitted.run.code == 0);
    // Allowed: the gross errors are rejected, and their fraction reported.
    const Recon allowed = reconstruct(stack, row.name + "_allowed", "--range " + row.long_range + " --allow-ambiguous");
    INFO(allowed.run.err);
    REQUIRE(allowed.run.code == 0);
    const json& g = allowed.recon["code_window"]["gross_error_detection"];
    CHECK(allowed.recon["code_window"]["exceeded"] == true);
    CHECK(m.find("spanning " + std::to_string(allowed.recon["code_window"]["window_span_px"].get<int>()) + " px") != std::string::npos);
    CHECK(g["enabled"] == true);
    const double frac = g["rejected_fraction"].get<double>();
    CHECK(frac > 0.01);
    CHECK(frac == Approx(double(allowed.recon["counts"]["ambiguous"].get<long>()) / allowed.recon["counts"]["candidates"].get<long>()));
    char pct[32];
    std::snprintf(pct, sizeof pct, "(%.2f %%) rejected as ambiguous", 100 * frac);
    CHECK(allowed.run.err.find(pct) != std::string::npos);
    CHECK(allowed.eval["outlier_fraction"].get<double>() <= 1e-4);
    CHECK(std::abs(allowed.eval["depth_bias_mm"].get<double>()) < 0.1);
    CHECK(allowed.eval["coverage"].get<double>() > 0.5);
    if (row.name == "prototype") {
      // What the check prevents: a stack that records no fringe frequencies is not checked,
      // and the same window then gives gross errors silently; the detection removes them.
      const fs::path blind = kTmp / "prototype_blind";
      fs::remove_all(blind);
      fs::copy(stack, blind, fs::copy_options::recursive);
      json st = json::parse(slurp(blind / "stack.json"));
      for (json& fr : st["frames"]) fr["projector"]["frequency_cycles_per_rad"] = 0.0;
      std::ofstream(blind / "stack.json") << st.dump(1);
      const Recon silent = reconstruct(blind, "prototype_blind_recon", "--range " + row.long_range);
      REQUIRE(silent.run.code == 0);
      CHECK(silent.recon["code_window"]["known"] == false);
      CHECK(silent.eval["outlier_fraction"].get<double>() > 0.01);
      const Recon caught = reconstruct(blind, "prototype_blind_allowed", "--range " + row.long_range + " --allow-ambiguous");
      REQUIRE(caught.run.code == 0);
      CHECK(caught.recon["code_window"]["gross_error_detection"]["enabled"] == true);
      CHECK(caught.eval["outlier_fraction"].get<double>() <= 1e-4);
    }
  }
  // The margin goes with the detection only.
  const Recon margin = reconstruct(kTmp / "prototype", "margin_alone", "--ambiguity-margin 0.2");
  CHECK(margin.run.code == 2);
  CHECK(margin.run.err.find("--ambiguity-margin") != std::string::npos);
}

TEST_CASE("a 0.12 m baseline rig with a code searched for its window: no outlier at 1.3 m, calibrate over its own range") {
  fs::create_directories(kTmp);
  // The rig's working range needs a window longer than the prototype's code: calibrate refuses
  // it before rendering anything.
  const fs::path proto = camera("rig12_prototype_code.yaml", "0.120", "[0.40, 1.5]", kData + "/calib/prototype_patterns.json");
  {
    const fs::path out = kTmp / "calib_refused";
    fs::remove_all(out);
    fs::create_directories(out);
    const sltwin::test::Run r = sltwin_run("calibrate --render " + proto.string() + " --board " + kData +
                                           "/calib/boards/checker_9x7_10mm.yaml --views 6 --out " + (out / "calib.yaml").string());
    INFO(r.err);
    CHECK(r.code == 2);
    CHECK(r.err.find("working_range_m") != std::string::npos);
    CHECK(r.err.find("sltwin study patterns") != std::string::npos);
    CHECK(fs::is_empty(out));
  }
  // `study patterns` finds a code for the rig's window.
  const fs::path scene = kTmp / "rig12_search.yaml", study = kTmp / "rig12_patterns";
  std::ofstream(scene) << "seed: 1\nrig: {camera: " << proto.string() << "}\nobjects:\n"
                       << "  - {name: plane, type: plane, size: [1, 1], pose: {position: [0, 0, 1]}, material: white_plastic}\n";
  const fs::path cfg = kTmp / "rig12_patterns.yaml";
  std::ofstream(cfg) << "scene: " << scene.string() << "\ncompare: false\n";
  fs::remove_all(study);
  const sltwin::test::Run s = sltwin::test::run_sltwin(kTmp, "study patterns " + cfg.string() + " --quick --no-plots --out " + study.string());
  INFO(s.err);
  REQUIRE(s.code == 0);
  const json sum = json::parse(slurp(study / "summary.json"));
  CHECK(sum["unique_over_window_prototype"] == false);
  CHECK(sum["unique_over_window_optimized"] == true);
  const fs::path cam = camera("rig12.yaml", "0.120", "[0.40, 1.5]", (study / "patterns.json").string());
  // The plane at 1.3 m over the rig's range: no outlier, without gross-error detection.
  const fs::path stack = render_plane("rig12_plane", cam);
  const Recon r = reconstruct(stack, "rig12_recon", "--range 0.40 1.5");
  INFO(r.run.err);
  REQUIRE(r.run.code == 0);
  CHECK(r.recon["code_window"]["exceeded"] == false);
  CHECK(r.recon["code_window"]["window_span_px"].get<double>() == Approx(sum["recon_window_span_px"].get<double>()));
  CHECK(r.eval["coverage"].get<double>() > 0.99);
  CHECK(r.eval["outlier_fraction"].get<double>() <= 1e-4);
  // calibrate --render: the rendered planes reconstructed with the true calibration over the
  // rig's own working range are true to 0.01 % of distance at every depth.
  const fs::path out = kTmp / "calib12";
  fs::remove_all(out);
  fs::create_directories(out);
  const sltwin::test::Run c = sltwin_run("calibrate --render " + cam.string() + " --board " + kData +
                                         "/calib/boards/checker_9x7_10mm.yaml --views 6 --out " + (out / "calib.yaml").string());
  INFO(c.err);
  REQUIRE(c.code == 0);
  const json rep = json::parse(slurp(out / "calib_report.json"));
  const json& t = rep["truth_comparison"];
  CHECK(t["trueness_via_recon_range_m"] == json::array({0.40, 1.5}));
  REQUIRE(t["trueness_via_recon"].size() >= 2);
  for (const json& p : t["trueness_via_recon"]) {
    INFO(p.dump());
    CHECK(std::abs(p["true_calibration"]["bias_percent"].get<double>()) < 0.01);
    CHECK(p["true_calibration"]["pixels"].get<long>() > 100000);
  }
}
