#include "sltwin/core/limits.h"

#include <cmath>
#include <cstdio>

#include "sltwin/core/error.h"

namespace sltwin::limits {

namespace {
std::string number(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.15g", v);
  return b;
}
}  // namespace

std::string image_size_problem(double w, double h) {
  if (!(w > 0 && h > 0)) return "image size must be positive";
  if (w != std::floor(w) || h != std::floor(h)) return "image size must be whole pixels";
  if (w > kMaxImageSide || h > kMaxImageSide || w * h > double(kMaxImagePixels))
    return "image size " + number(w) + "x" + number(h) + " is beyond the limit of " + std::to_string(kMaxImageSide) +
           " px a side and " + std::to_string(kMaxImagePixels) + " px in all (docs/limits.md)";
  return {};
}

std::string frame_count_problem(double frames) {
  if (!(frames <= kMaxFrames))
    return number(frames) + " frames is beyond the limit of " + std::to_string(kMaxFrames) + " (docs/limits.md)";
  return {};
}

void check_image_size(const std::string& file, const std::string& field, std::int64_t w, std::int64_t h) {
  if (const std::string p = image_size_problem(double(w), double(h)); !p.empty()) throw_input(file, field, p);
}

void check_frame_count(const std::string& file, const std::string& field, std::int64_t frames) {
  if (const std::string p = frame_count_problem(double(frames)); !p.empty()) throw_input(file, field, p);
}

void check_stack_size(const std::string& file, const std::string& field, std::int64_t w, std::int64_t h,
                      std::int64_t frames) {
  check_image_size(file, field, w, h);
  check_frame_count(file, field, frames);
  if (2 * w * h * frames > kMaxStackSamples)
    throw_input(file, field,
                "a stack of " + std::to_string(frames) + " frame pairs of " + std::to_string(w) + "x" +
                    std::to_string(h) + " px needs " + std::to_string(4 * w * h * frames >> 20) +
                    " MiB, beyond the limit of " + std::to_string(2 * kMaxStackSamples >> 20) +
                    " MiB (docs/limits.md)");
}

}  // namespace sltwin::limits
