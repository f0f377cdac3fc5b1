// `sltwin localize`: the pose of a known object in a reconstruction (point-to-plane ICP).
#pragma once
#include <string>

#include <nlohmann/json.hpp>

namespace sltwin::app {

struct LocalizeArgs {
  std::string recon;  // reconstruction directory (cloud.ply)
  std::string model;  // glTF mesh of the object, metres
  std::string init;   // JSON: {"scene_from_model": 4x4} or a bare 4x4, left-camera frame
  std::string out;    // pose.json
  double spacing_mm = 1.0, voxel_mm = 2.0, crop_margin_mm = 10, max_distance_mm = 10;
  float min_score = 0.f;
  std::string kernel = "tukey";
  int threads = 0;
};

// Runs the command; throws InputError for bad input. Returns what it writes to `out`.
nlohmann::json run_localize(const LocalizeArgs& a);

}  // namespace sltwin::app
