// Shared pieces of the libFuzzer targets: a private scratch directory for the inputs that a
// loader reads from disk, and the contract every target checks. A loader given any bytes may
// return or throw sltwin::InputError (the user's mistake, exit code 2). Anything else that
// escapes (another exception, a crash, a sanitizer report, a hang) is a finding.
#pragma once
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "sltwin/core/error.h"

namespace sltwin::fuzz {

// $TMPDIR/sltwin-fuzz-<pid>, made on first use and removed at exit.
inline const std::filesystem::path& scratch() {
  static const std::filesystem::path dir = [] {
    const char* t = std::getenv("TMPDIR");
    std::filesystem::path d = std::filesystem::path(t && *t ? t : "/tmp") /
                              ("sltwin-fuzz-" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(scratch(), ec);
    });
    return d;
  }();
  return dir;
}

inline void write_bytes(const std::filesystem::path& p, const std::uint8_t* data, std::size_t size) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(data), std::streamsize(size));
}

// Runs the loader under the contract above.
template <class F>
int run(F&& load) {
  try {
    load();
  } catch (const InputError&) {
  }
  return 0;
}

}  // namespace sltwin::fuzz
