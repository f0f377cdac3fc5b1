// The Stack directory: the one format shared by the simulator, replay and live capture
// (DESIGN.md, "The Stack directory"). recon reads only this and a calibration file.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "sltwin/core/image.h"

namespace sltwin {

struct ProjectorState {
  double tilt_rad = 0;                  // MEMS tilt as commanded
  double piston_m = 0;                  // MEMS piston (mirror displacement) as commanded
  double frequency_cycles_per_rad = 0;  // resulting fringe frequency, s/lambda
  double phase_rad = 0;                 // resulting fringe phase offset
};

struct FrameInfo {
  int index = 0;
  double timestamp_s = 0;  // start of exposure
  double exposure_s = 0;
  ProjectorState projector;
};

struct StackMeta {
  static constexpr int kFormatVersion = 1;
  std::string source = "sim";  // sim | live | replay
  // The command that wrote the directory: "render" (regenerable, so a later render may replace
  // it) or "capture" (never replaced); empty in a Stack written before the field existed.
  std::string written_by;
  std::uint64_t seed = 0;
  int width = 0, height = 0, bit_depth = 12;
  std::vector<std::string> camera_names{"left", "right"};
  std::vector<std::string> camera_models{"sltwin-sim", "sltwin-sim"};
  std::vector<std::string> camera_serials{"SIM-L", "SIM-R"};
  double exposure_s = 0, frame_period_s = 0, wavelength_m = 0;
  std::vector<FrameInfo> frames;
  nlohmann::json extra = nlohmann::json::object();  // producer-specific notes
};

struct Stack {
  std::filesystem::path dir;
  StackMeta meta;
  std::vector<ImageU16> left, right;  // raw DN, one image per frame
  int frame_count() const { return int(left.size()); }
};

nlohmann::json to_json(const StackMeta& m);
// Validates and names the bad field of stack.json on error.
StackMeta stack_meta_from_json(const nlohmann::json& j, const std::string& file);

// Writes stack.json, left/NNN.png and right/NNN.png into dir (which must exist).
void write_stack_frames(const std::filesystem::path& dir, const StackMeta& meta,
                        const std::vector<ImageU16>& left, const std::vector<ImageU16>& right);
// Reads and validates a Stack: all frames present, sizes and bit depth consistent.
Stack read_stack(const std::filesystem::path& dir);

std::string frame_name(int index);  // "000.png"

}  // namespace sltwin
