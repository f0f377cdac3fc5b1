// Resource limits on what an input may ask for, checked where the input is read and before
// anything is allocated for it (docs/limits.md). Each check throws InputError naming the
// file and the field.
#pragma once
#include <cstdint>
#include <string>

namespace sltwin::limits {

inline constexpr int kMaxImageSide = 16384;                 // px, either dimension
inline constexpr std::int64_t kMaxImagePixels = 1LL << 26;  // 67 Mpx per image
inline constexpr int kMaxFrames = 4096;                     // frames in one Stack or pattern set
// Raw samples of one Stack in memory, both cameras (16-bit each): 4 GiB.
inline constexpr std::int64_t kMaxStackSamples = 1LL << 31;

// What is wrong with a request, or "" when it is within the limits (for loaders that report
// through their own reader, which knows the line).
std::string image_size_problem(double width, double height);
std::string frame_count_problem(double frames);

void check_image_size(const std::string& file, const std::string& field, std::int64_t width, std::int64_t height);
void check_frame_count(const std::string& file, const std::string& field, std::int64_t frames);
// Both of the above, and the Stack's total size.
void check_stack_size(const std::string& file, const std::string& field, std::int64_t width, std::int64_t height,
                      std::int64_t frames);

}  // namespace sltwin::limits
