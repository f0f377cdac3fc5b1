// `sltwin fidelity STUDY_DIR... --out DIR`: the twin against the paper, one row per paper
// figure, gathered from the studies' summary.json files (their `paper` rows), with the twin's
// calibration (the camera-definition values the paper does not give) beside them.
#pragma once
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace sltwin::app {

struct FidelityArgs {
  std::vector<std::string> studies;  // study output directories
  std::string out;
  std::string camera;  // camera definition whose values are listed (default: calib/prototype.yaml)
};

// Writes DIR/fidelity.csv, fidelity.json, report.md and report.html; returns fidelity.json.
nlohmann::json run_fidelity(const FidelityArgs& a);

}  // namespace sltwin::app
