#include "sltwin/live/frame_source.h"

#include <opencv2/imgcodecs.hpp>

#include <algorithm>

#include "sltwin/core/error.h"
#include "sltwin/core/io.h"

namespace sltwin::live {

namespace fs = std::filesystem;

namespace {

std::vector<std::string> png_names(const fs::path& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  fs::directory_iterator it(dir, ec);
  if (ec) throw InputError(dir.string(), "", "cannot list the folder: " + ec.message());
  for (const auto& e : it)
    if (e.is_regular_file() && e.path().extension() == ".png") names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// An 8- or 16-bit single-channel PNG as 16-bit DN, with its bit depth (the bounded reader).
ImageU16 read_dn(const fs::path& p, int& bits) { return read_png_dn(p, &bits); }

}  // namespace

Stack read_image_pairs(const fs::path& dir) {
  if (!path_is_directory(dir / "left") || !path_is_directory(dir / "right"))
    throw InputError(dir.string(), "left/, right/", "an image-pair folder needs left/ and right/ subfolders (or a stack.json)");
  const std::vector<std::string> l = png_names(dir / "left"), r = png_names(dir / "right");
  if (l.empty()) throw InputError((dir / "left").string(), "", "holds no PNG frames");
  if (l != r) {
    std::string only;
    for (const auto& n : l)
      if (!std::binary_search(r.begin(), r.end(), n)) only = "left/" + n;
    for (const auto& n : r)
      if (!std::binary_search(l.begin(), l.end(), n)) only = "right/" + n;
    throw InputError(dir.string(), only, "left/ and right/ must hold the same file names (this one has no partner)");
  }
  if (l.size() > 1000) throw InputError(dir.string(), "left/", "more than 1000 frames");
  Stack s;
  s.dir = dir;
  s.meta.source = "replay";
  s.meta.camera_models = {"unknown", "unknown"};
  s.meta.camera_serials = {"unknown", "unknown"};
  int bits = 0;
  for (std::size_t i = 0; i < l.size(); ++i)
    for (int c = 0; c < 2; ++c) {
      const fs::path p = dir / (c == 0 ? "left" : "right") / l[i];
      int b = 0;
      ImageU16 img = read_dn(p, b);
      if (bits == 0) {
        bits = b;
        s.meta.width = img.width;
        s.meta.height = img.height;
      }
      if (b != bits) throw InputError(p.string(), "bit_depth", "mixes " + std::to_string(b) + "-bit and " + std::to_string(bits) + "-bit frames");
      if (!img.same_size(s.meta.width, s.meta.height))
        throw InputError(p.string(), "image_size",
                         std::to_string(img.width) + "x" + std::to_string(img.height) + ", the first frame is " +
                             std::to_string(s.meta.width) + "x" + std::to_string(s.meta.height));
      (c == 0 ? s.left : s.right).push_back(std::move(img));
    }
  s.meta.bit_depth = bits;
  for (std::size_t i = 0; i < l.size(); ++i) {
    FrameInfo fi;
    fi.index = int(i);
    s.meta.frames.push_back(fi);
  }
  s.meta.extra = {{"image_pairs", l}};
  return s;
}

ReplaySource::ReplaySource(std::vector<fs::path> inputs) : inputs_(std::move(inputs)) {
  if (inputs_.empty()) throw InputError("<options>", "source", "replay needs at least one Stack directory or image-pair folder");
  // Every input's shape is checked before the first stack is given out (the frames themselves
  // are read, and checked, one stack at a time).
  for (const auto& p : inputs_) {
    if (!path_is_directory(p)) throw InputError(p.string(), "", "replay input is not a directory");
    if (path_exists(p / "stack.json")) {
      stack_meta_from_json(read_json(p / "stack.json"), (p / "stack.json").string());
    } else if (!path_is_directory(p / "left") || !path_is_directory(p / "right")) {
      throw InputError(p.string(), "stack.json", "neither a Stack (stack.json) nor an image-pair folder (left/, right/)");
    }
  }
}

std::optional<Stack> ReplaySource::next() {
  if (at_ >= inputs_.size()) return std::nullopt;
  const fs::path& p = inputs_[at_++];
  if (path_exists(p / "stack.json")) return read_stack(p);
  return read_image_pairs(p);
}

void write_stack_dir(const fs::path& dir, const Stack& s, const calib::StereoCalibration* calib) {
  OutputDir out(dir, output_kinds::capture());
  StackMeta meta = s.meta;
  meta.written_by = "capture";
  write_stack_frames(out.tmp(), meta, s.left, s.right);
  if (calib) calib::write_calibration(out / "calib.yaml", *calib);
  out.commit();
}

}  // namespace sltwin::live
