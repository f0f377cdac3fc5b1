// One bounded reader for every file a user gives: it refuses directories, devices and sockets,
// refuses a regular file beyond its kind's size limit before reading a byte, and reads a FIFO
// (`--calib <(...)`) without blocking, up to the same limit and until 10 s pass without data.
// Limits: core/limits.h, docs/limits.md.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>

#include "sltwin/core/limits.h"

namespace sltwin {

enum class FileKind {
  yaml,         // scene, camera definition, material, board, study and dataset config
  json,         // stack.json, poses, patterns, trajectories, plans
  calibration,  // OpenCV FileStorage YAML
  gltf,         // .gltf / .glb and their external buffers
  ply,          // organised point clouds
  png,
  exr,
  csv,          // spectra
};

// The most bytes a file of this kind may hold, and its name in messages.
std::int64_t file_size_limit(FileKind kind);
std::string file_kind_name(FileKind kind);

// What keeps `path` from being read as a file of this kind, without opening it: "" when it is
// a regular file within the limit or a FIFO; otherwise the reason, e.g. "is a directory, not a
// file" (for loaders that name their own key in the message).
std::string input_file_problem(const std::filesystem::path& path, FileKind kind);

// The whole file. Throws InputError naming the file (and `field`, where given) when it is
// missing, not a regular file or FIFO, beyond the limit, or a FIFO that gives nothing for
// fifo_timeout_ms.
std::string read_input_file(const std::filesystem::path& path, FileKind kind, const std::string& field = "",
                            int fifo_timeout_ms = limits::kFifoTimeoutMs);

}  // namespace sltwin
