// File formats users' tools already read: 16-bit PNG, float EXR, binary PLY, JSON;
// and atomic writes (temporary name, then rename) for files and directories.
#pragma once
#include <optional>
#include <utility>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

#include "sltwin/core/image.h"
#include "sltwin/core/input_file.h"  // every reader below goes through read_input_file
#include "sltwin/core/output.h"

namespace sltwin {

namespace fs = std::filesystem;

void write_png16(const fs::path& path, const ImageU16& img);
void write_png8(const fs::path& path, const ImageU8& img);
// Throws InputError naming the file if missing or unreadable, or not 16-bit.
ImageU16 read_png16(const fs::path& path);
// Width and height from a PNG's header, without decoding; nullopt where it is not a PNG.
std::optional<std::pair<int, int>> png_size(const fs::path& path);
ImageU8 read_png8(const fs::path& path);
// An 8- or 16-bit single-channel PNG as 16-bit DN, and which it was (8 or 16) in *bits.
ImageU16 read_png_dn(const fs::path& path, int* bits = nullptr);

// Float EXR with one channel per plane (e.g. {"Z"} or {"X","Y","Z"}).
void write_exr(const fs::path& path, const std::vector<const ImageF*>& planes,
               const std::vector<std::string>& channels);
inline void write_exr(const fs::path& path, const ImageF& img, const std::string& channel = "Z") {
  write_exr(path, {&img}, {channel});
}
// Reads one named channel (or the first channel if name is empty).
ImageF read_exr(const fs::path& path, const std::string& channel = "");

struct PlyVertex {
  float x, y, z;
  float score;
  unsigned char valid;
};
// Binary little-endian PLY, organised (width x height vertices in row order, invalid ones
// with NaN coordinates and valid = 0); width and height are recorded in header comments.
// Reads what write_ply_organized writes (x y z score valid, binary little-endian); errors name
// the file and what is wrong. width and height come from the obj_info line.
std::vector<PlyVertex> read_ply_organized(const fs::path& path, int* width = nullptr, int* height = nullptr);
void write_ply_organized(const fs::path& path, int width, int height,
                         const std::vector<PlyVertex>& vertices);

// A false-colour PNG (turbo colormap) of a float image over [lo, hi]; non-finite and
// `invalid` pixels are black. For quick looks and reports.
void write_colormap_png(const fs::path& path, const ImageF& img, float lo, float hi, float invalid = 0.f);
// An 8-bit grey PNG of a 16-bit image scaled by 255 / max_value.
void write_preview_png(const fs::path& path, const ImageU16& img, int max_value);

nlohmann::json read_json(const fs::path& path);
inline void write_json(const fs::path& path, const nlohmann::json& j) {
  write_text_atomic(path, j.dump(2) + "\n");
}

// Resolves a path given in a file relative to that file's directory.
fs::path resolve_relative(const fs::path& base_file, const std::string& rel);

// Whether a path names something that exists (a directory, for path_is_directory). A path the
// system cannot look up at all (a name too long, a component that is a file, no permission)
// counts as absent, so that the caller's "does not exist" message names it, instead of
// std::filesystem throwing filesystem_error out of a loader.
bool path_exists(const fs::path& p) noexcept;
bool path_is_directory(const fs::path& p) noexcept;

}  // namespace sltwin
