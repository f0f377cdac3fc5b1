// Where stacks come from: the one virtual boundary between the pipeline (reconstruct,
// localize, track) and what produced the images. Implementations: `replay` (Stack directories
// or folders of image pairs, here), `genicam` (two GigE Vision cameras through Aravis and a
// projector, genicam.h) and `sim` (the renderer, in the app, since live does not depend on sim).
#pragma once
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "sltwin/calib/stereo.h"
#include "sltwin/core/stack.h"

namespace sltwin::live {

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual std::string describe() const = 0;
  // The next complete stack (2 x N frames, all present and paired), or nullopt when the source
  // is exhausted. Throws HardwareError when a stack cannot be completed: a partial stack is
  // never returned.
  virtual std::optional<Stack> next() = 0;
  // The calibration the source knows for its last stack (the renderer's truth), if any.
  virtual std::optional<calib::StereoCalibration> calibration() const { return std::nullopt; }
};

// Replays inputs in order: each a Stack directory (stack.json) or a folder of image pairs
// (left/ and right/ holding the same PNG file names; frames in name order; 8- or 16-bit PNG,
// bit depth from the files). Bad inputs throw InputError naming the directory and the field,
// checked before the first stack is returned.
class ReplaySource final : public FrameSource {
 public:
  explicit ReplaySource(std::vector<std::filesystem::path> inputs);
  std::string describe() const override { return "replay"; }
  std::optional<Stack> next() override;
  const std::vector<std::filesystem::path>& inputs() const { return inputs_; }

 private:
  std::vector<std::filesystem::path> inputs_;
  std::size_t at_ = 0;
};

// A folder of image pairs as a Stack (source "replay", no projector state).
Stack read_image_pairs(const std::filesystem::path& dir);

// Writes a Stack directory atomically (DIR.tmp-* renamed when complete): stack.json and the
// frames, plus calib.yaml when a calibration is given.
void write_stack_dir(const std::filesystem::path& dir, const Stack& s, const calib::StereoCalibration* calib = nullptr);

}  // namespace sltwin::live
