// Closed loop: render with Embree -> Stack on disk -> the hardware reconstruction pipeline ->
// evaluation against the rendered ground truth. Shot and read noise only (v1 simulator).
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>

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
