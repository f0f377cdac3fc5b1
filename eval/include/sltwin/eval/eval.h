// Evaluation of a reconstruction against the ground truth that travels with a simulated stack.
#pragma once
#include <filesystem>

#include <nlohmann/json.hpp>

namespace sltwin::eval {

struct EvalOptions {
  double outlier_threshold_m = 5e-3;  // |depth error| above this counts as an outlier
  int locking_bins = 10;              // bins over the fractional part of the true disparity
};

// Compares RECON_DIR (depth.exr, disparity.exr, rectification.yaml) with STACK_DIR/truth.
// Keys: coverage, depth_bias_mm, depth_rmse_mm, outlier_fraction, plane_fit_rms_mm (single
// plane scenes), pixel_locking {...}, counts.
nlohmann::json evaluate(const std::filesystem::path& recon_dir, const std::filesystem::path& stack_dir,
                        const EvalOptions& opt = {});

}  // namespace sltwin::eval
