#include "sltwin/core/input_file.h"
#include "sltwin/core/output.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>

#include "sltwin/core/error.h"
#include "sltwin/core/limits.h"

namespace sltwin {

namespace {

std::string mib(std::int64_t bytes) {
  const double m = double(bytes) / double(1 << 20);
  char b[48];
  std::snprintf(b, sizeof b, m >= 10 ? "%.0f MiB" : "%.3g MiB", m);
  return b;
}

std::string limit_text(FileKind kind) {
  return "the limit of " + std::to_string(file_size_limit(kind)) + " bytes (" + mib(file_size_limit(kind)) +
         ") for a " + file_kind_name(kind) + " (docs/limits.md)";
}

// The reason a stat result cannot be read as an input file, or "".
std::string type_problem(const struct stat& st, FileKind kind) {
  if (S_ISDIR(st.st_mode)) return "is a directory, not a file";
  if (S_ISCHR(st.st_mode)) return "is a character device, not a file";
  if (S_ISBLK(st.st_mode)) return "is a block device, not a file";
  if (S_ISSOCK(st.st_mode)) return "is a socket, not a file";
  if (!S_ISREG(st.st_mode) && !S_ISFIFO(st.st_mode)) return "is not a regular file";
  if (S_ISREG(st.st_mode) && std::int64_t(st.st_size) > file_size_limit(kind))
    return "is " + std::to_string(std::int64_t(st.st_size)) + " bytes, beyond " + limit_text(kind);
  return {};
}

std::string errno_problem(int err) {
  if (err == ENOENT || err == ENOTDIR) return "file is missing";
  if (err == ENAMETOOLONG) return "the file name is too long";
  if (err == EACCES) return "permission denied";
  if (err == ELOOP) return "too many levels of symbolic links";
  return std::string("cannot be read: ") + std::strerror(err);
}

struct Fd {
  int fd;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

}  // namespace

std::int64_t file_size_limit(FileKind kind) {
  switch (kind) {
    case FileKind::yaml: return limits::kMaxYamlFileBytes;
    case FileKind::json: return limits::kMaxJsonFileBytes;
    case FileKind::calibration: return limits::kMaxCalibrationFileBytes;
    case FileKind::gltf: return limits::kMaxGltfFileBytes;
    case FileKind::ply: return limits::kMaxPlyFileBytes;
    case FileKind::png: return limits::kMaxPngFileBytes;
    case FileKind::exr: return limits::kMaxExrFileBytes;
    case FileKind::csv: return limits::kMaxCsvFileBytes;
  }
  return 0;
}

std::string file_kind_name(FileKind kind) {
  switch (kind) {
    case FileKind::yaml: return "YAML file (scene, camera, material, board or config)";
    case FileKind::json: return "JSON file";
    case FileKind::calibration: return "calibration file";
    case FileKind::gltf: return "glTF file or buffer";
    case FileKind::ply: return "PLY point cloud";
    case FileKind::png: return "PNG image";
    case FileKind::exr: return "EXR image";
    case FileKind::csv: return "CSV table";
  }
  return "file";
}

std::string input_file_problem(const std::filesystem::path& path, FileKind kind) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return errno_problem(errno);
  return type_problem(st, kind);
}

std::string read_input_file(const std::filesystem::path& path, FileKind kind, const std::string& field,
                            int fifo_timeout_ms) {
  const std::string file = path.string();
  note_input(path);  // an output may not be written over it (core/output.h)
  // stat before opening: opening a device can have effects of its own (a tape rewinds).
  if (const std::string p = input_file_problem(path, kind); !p.empty()) throw_input(file, field, p);
  // Non-blocking, so that opening a FIFO nobody writes to returns at once.
  Fd f{::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC)};
  if (f.fd < 0) throw_input(file, field, errno_problem(errno));
  struct stat st {};
  if (::fstat(f.fd, &st) != 0) throw_input(file, field, errno_problem(errno));
  // What was opened, in case the path changed since the stat.
  if (const std::string p = type_problem(st, kind); !p.empty()) throw_input(file, field, p);
  const std::int64_t cap = file_size_limit(kind);
  const bool fifo = S_ISFIFO(st.st_mode);
  std::string out;
  if (!fifo) out.reserve(std::size_t(st.st_size));
  char buf[1 << 16];
  for (;;) {
    if (fifo) {
      pollfd p{f.fd, POLLIN, 0};
      const int r = ::poll(&p, 1, fifo_timeout_ms);
      if (r < 0) {
        if (errno == EINTR) continue;
        throw_input(file, field, errno_problem(errno));
      }
      if (r == 0) {
        char s[32];
        std::snprintf(s, sizeof s, "%g", fifo_timeout_ms / 1000.0);
        throw_input(file, field, std::string("is a FIFO that gave no data within ") + s + " s (nothing writes to it?)");
      }
      // POLLHUP without POLLIN: the writer closed; the read below returns 0.
    }
    const ssize_t n = ::read(f.fd, buf, sizeof buf);
    if (n < 0) {
      if (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK) continue;
      throw_input(file, field, errno_problem(errno));
    }
    if (n == 0) break;
    if (std::int64_t(out.size()) + n > cap)
      throw_input(file, field,
                  std::string(fifo ? "is a FIFO that gave" : "grew while being read to") + " more than " + limit_text(kind));
    out.append(buf, std::size_t(n));
  }
  return out;
}

}  // namespace sltwin
