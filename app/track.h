// `sltwin track`: a known object followed through a sequence of stacks (reconstructed on the
// fly) or reconstructions, with constant-velocity prediction and re-initialization.
#pragma once
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "sltwin/core/stack.h"
#include "sltwin/pose/track.h"

namespace sltwin::app {

struct TrackArgs {
  std::vector<std::string> inputs;  // Stack directories (stack.json) or reconstructions (cloud.ply)
  std::string model, init, out;     // glTF mesh (m), initial scene_from_model JSON, track.csv
  std::string calib;                // for stacks: calibration (default STACK/calib.yaml)
  std::string truth_object;         // name of the tracked object in rendered truth (default: the first)
  bool constant_velocity = true;
  double spacing_mm = 1.0, voxel_mm = 2.0, crop_margin_mm = 10, max_distance_mm = 10;
  double max_rmse_mm = 1.0, min_inlier_fraction = 0.5;
  int min_inliers = 100;
  float min_score = 0.f;
  std::string kernel = "tukey";
  int threads = 0;
};

// The tracker's options from the command's (InputError naming the option when out of range).
pose::TrackOptions track_options(const TrackArgs& a);
// Mid-exposure of a stack's middle frame: a 3D image's timestamp (where the renderer takes its
// truth).
double mid_exposure_s(const StackMeta& m);

// Writes track.csv and track.json (summary) beside it; returns the summary. Throws InputError
// (exit code 2) for bad input, before anything is written.
nlohmann::json run_track(const TrackArgs& a);

}  // namespace sltwin::app
