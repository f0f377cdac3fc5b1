// Closed loop: render with Embree -> Stack on disk -> the hardware reconstruction pipeline ->
// evaluation against the rendered ground truth. Shot and read noise only (v1 simulator).
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <vector>

#include "sltwin/calib/stereo.h"
#include "sltwin/core/stack.h"
#include "sltwin/eval/eval.h"
#include "sltwin/recon/recon.h"
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"

using namespace sltwin;
namespace fs = std::filesystem;

namespace {
nlohmann::json loop(const std::string& name, const scenes::Scene& scene) {
  const fs::path base = fs::path(SLTWIN_TEST_TMP) / ("loop_" + name);
  sim::RenderOptions ro;
  ro.progress = false;
  const sim::RenderResult r = sim::render(scene, ro);
  sim::write_stack(base / "stack", scene, r);
  // recon sees only what is on disk: the stack and its calibration file.
  const Stack stack = read_stack(base / "stack");
  const calib::StereoCalibration cal = calib::read_calibration(base / "stack" / "calib.yaml");
  recon::ReconOptions opt;
  const recon::ReconResult rr = recon::reconstruct(stack, cal, opt);
  recon::write_recon(base / "recon", rr, cal, opt, {});
  const nlohmann::json e = eval::evaluate(base / "recon", base / "stack");
  UNSCOPED_INFO(name << ": " << e.dump());
  return e;
}

scenes::Scene scene_from_text(const std::string& name, const std::string& body) {
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / (name + ".yaml");
  fs::create_directories(p.parent_path());
  std::ofstream(p) << "seed: 21\nrig:\n  camera: " << SLTWIN_DATA_DIR << "/calib/prototype.yaml\n" << body;
  return scenes::load_scene(p.string());
}

void check_locking(const nlohmann::json& e, int min_bins) {
  int populated = 0;
  for (const auto& b : e["pixel_locking"]["bins"]) {
    if (b["count"].get<long>() < 200) continue;
    ++populated;
    INFO("bin " << b.dump());
    CHECK(std::abs(b["mean_error_px"].get<double>()) <= 0.03);
  }
  CHECK(populated >= min_bins);
}
}  // namespace

TEST_CASE("closed loop: plane at 600 mm") {
  const auto e = loop("plane600", scenes::load_scene(scenes::scenes_dir() + "/plane_600mm.yaml"));
  CHECK(e["coverage"].get<double>() >= 0.98);
  CHECK(std::abs(e["depth_bias_mm"].get<double>()) <= 0.1);
  REQUIRE(e.contains("plane_fit_rms_mm"));
  CHECK(e["plane_fit_rms_mm"].get<double>() <= 0.15);
  CHECK(e["outlier_fraction"].get<double>() <= 0.001);
  check_locking(e, 8);
}

TEST_CASE("closed loop: plane tilted 30 deg at 900 mm") {
  const auto scene = scene_from_text("tilted", "objects:\n  - {name: p, type: plane, size: [0.8, 0.8], "
      "pose: {position: [0, 0, 0.9], rotation_deg: [0, 30, 0]}, material: white_plastic}\n");
  const auto e = loop("tilted", scene);
  CHECK(e["coverage"].get<double>() >= 0.98);
  CHECK(std::abs(e["depth_bias_mm"].get<double>()) <= 0.1);
  REQUIRE(e.contains("plane_fit_rms_mm"));
  CHECK(e["plane_fit_rms_mm"].get<double>() <= 0.15);
  CHECK(e["outlier_fraction"].get<double>() <= 0.001);
  check_locking(e, 10);
}

TEST_CASE("closed loop: sphere in front of a panel") {
  const auto scene = scene_from_text("sphere", "objects:\n"
      "  - {name: ball, type: sphere, radius: 0.08, pose: {position: [0.0, 0.01, 0.7]}, material: grey_plastic}\n"
      "  - {name: panel, type: plane, size: [1, 1], pose: {position: [0, 0, 1.0]}, material: white_panel}\n");
  const auto e = loop("sphere", scene);
  CHECK(e["coverage"].get<double>() >= 0.98);
  CHECK(std::abs(e["depth_bias_mm"].get<double>()) <= 0.1);
  CHECK(e["depth_rmse_mm"].get<double>() <= 0.3);
  CHECK(e["outlier_fraction"].get<double>() <= 0.005);
  check_locking(e, 10);
}

TEST_CASE("closed loop: the frame count follows the pattern file (6 and 24 frames)") {
  // 2 and 8 frequencies x 3 phases: the normalised stack pads to 8 and 32 frames, so both the
  // narrow and the wide kernel paths and the plain rectification loop run end to end.
  const std::vector<std::vector<double>> sets = {{6.0, 2.25}, {6.0, 5.4, 4.875, 4.2, 3.3, 2.25, 1.875, 1.5}};
  for (const auto& tilts : sets) {
    const int frames = int(tilts.size()) * 3;
    INFO(frames << " frames");
    const fs::path pf = fs::path(SLTWIN_TEST_TMP) / ("patterns_" + std::to_string(frames) + ".json");
    {
      std::ofstream out(pf);
      out << "{\"frames\": [";
      for (std::size_t i = 0; i < tilts.size(); ++i)
        for (int k = 0; k < 3; ++k)
          out << (i || k ? ", " : "") << "{\"tilt_mrad\": " << tilts[i] << ", \"phase_deg\": " << 120 * k << "}";
      out << "]}\n";
    }
    const auto scene = scene_from_text("frames" + std::to_string(frames),
        "projector: {patterns: " + pf.string() + "}\n"
        "working_range_m: [0.5, 0.75]\n"
        "objects:\n  - {name: p, type: plane, size: [0.8, 0.8], pose: {position: [0, 0, 0.6], rotation_deg: [0, 5, 0]}, "
        "material: white_plastic}\n");
    REQUIRE(int(scene.rig.projector.patterns.size()) == frames);
    const fs::path base = fs::path(SLTWIN_TEST_TMP) / ("loop_frames" + std::to_string(frames));
    sim::RenderOptions ro;
    ro.progress = false;
    const sim::RenderResult r = sim::render(scene, ro);
    sim::write_stack(base / "stack", scene, r);
    const Stack stack = read_stack(base / "stack");
    REQUIRE(stack.frame_count() == frames);
    recon::ReconOptions opt;
    opt.z_min_m = 0.5;  // a short window: two frequencies are not unique over 0.45-1.5 m
    opt.z_max_m = 0.75;
    const auto rr = recon::reconstruct(stack, calib::read_calibration(base / "stack" / "calib.yaml"), opt);
    recon::write_recon(base / "recon", rr, r.calib, opt, {});
    const nlohmann::json e = eval::evaluate(base / "recon", base / "stack");
    UNSCOPED_INFO(e.dump());
    CHECK(e["coverage"].get<double>() >= 0.95);
    CHECK(std::abs(e["depth_bias_mm"].get<double>()) <= 0.1);
    CHECK(e["plane_fit_rms_mm"].get<double>() <= 0.3);
  }
}
