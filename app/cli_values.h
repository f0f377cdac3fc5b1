// Value checks of command-line options (CLI11 validators): a value the code cannot take is
// refused at parsing, exit code 2, with the option named and the valid range given
// (docs/limits.md, "Parameter ranges").
#pragma once
#include <CLI/CLI.hpp>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <string>

#include "sltwin/core/input_file.h"

namespace sltwin::app::cli {

inline std::string range_text(double lo, double hi, bool open_lo, bool open_hi) {
  auto num = [](double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.10g", v);
    return std::string(b);
  };
  return std::string(open_lo ? "(" : "[") + num(lo) + ", " + num(hi) + (open_hi ? ")" : "]");
}

// A whole number in plain decimal within [lo, hi]. CLI11 alone reads "0x10" and "010" as hex
// and octal, and wraps "-1" into an unsigned option; the text is rewritten to its canonical
// decimal form before CLI11 converts it.
inline CLI::Validator integer(long long lo, long long hi, const std::string& note = "") {
  const std::string valid = "a whole number in " + range_text(double(lo), double(hi), false, false) +
                            (note.empty() ? "" : " (" + note + ")");
  return CLI::Validator(
      [lo, hi, valid](std::string& s) -> std::string {
        long long v = 0;
        const char* end = s.data() + s.size();
        const char* b = s.data() + (s.size() > 1 && s[0] == '+' ? 1 : 0);
        const auto r = std::from_chars(b, end, v);
        if (s.empty() || r.ec == std::errc::invalid_argument || r.ptr != end)
          return "'" + s + "' is not a whole number in plain decimal: expected " + valid;
        if (r.ec != std::errc() || v < lo || v > hi)
          return "'" + s + "' is out of range: expected " + valid + " (docs/limits.md, \"Parameter ranges\")";
        s = std::to_string(v);
        return "";
      },
      "in " + range_text(double(lo), double(hi), false, false));
}

// A 64-bit seed: a whole number in [0, 2^64 - 1] in plain decimal (not negative, not wrapped).
inline CLI::Validator seed() {
  return CLI::Validator(
      [](std::string& s) -> std::string {
        std::uint64_t v = 0;
        const char* end = s.data() + s.size();
        const auto r = std::from_chars(s.data(), end, v);
        if (s.empty() || r.ec != std::errc() || r.ptr != end)
          return "'" + s + "' is not a seed: expected a whole number in [0, 18446744073709551615]";
        s = std::to_string(v);
        return "";
      },
      "in [0, 2^64 - 1]");
}

// A finite number within lo..hi (each end open or closed). CLI::Range lets NaN through.
inline CLI::Validator number(double lo, double hi, bool open_lo = false, bool open_hi = false,
                             const std::string& note = "") {
  const std::string valid =
      "a number in " + range_text(lo, hi, open_lo, open_hi) + (note.empty() ? "" : " (" + note + ")");
  return CLI::Validator(
      [=](std::string& s) -> std::string {
        char* end = nullptr;
        const double v = s.empty() ? std::nan("") : std::strtod(s.c_str(), &end);
        const bool ok = end && *end == '\0' && std::isfinite(v) && (open_lo ? v > lo : v >= lo) &&
                        (open_hi ? v < hi : v <= hi);
        if (!ok) return "'" + s + "' is out of range: expected " + valid + " (docs/limits.md, \"Parameter ranges\")";
        return "";
      },
      "in " + range_text(lo, hi, open_lo, open_hi));
}

// Worker threads: 0 (all hardware threads) to 256.
inline CLI::Validator threads() { return integer(0, 256, "0: all hardware threads"); }

// cv::stereoRectify's free scaling: -1 (OpenCV's default scaling) or [0, 1].
inline CLI::Validator rectify_alpha() {
  return CLI::Validator(
      [](std::string& s) -> std::string {
        char* end = nullptr;
        const double v = std::strtod(s.c_str(), &end);
        if (s.empty() || *end != '\0' || !(v == -1 || (v >= 0 && v <= 1)))
          return "'" + s + "' is out of range: expected -1 (OpenCV's default scaling) or a number in [0, 1]";
        return "";
      },
      "-1 or in [0, 1]");
}

// A file option (--calib, --truth, ...): a directory, a device or a socket is refused where the
// option is parsed, naming it; a missing file is left to the command, which says what it is for.
inline CLI::Validator input_file(FileKind kind) {
  return CLI::Validator(
      [kind](std::string& s) -> std::string {
        const std::string p = input_file_problem(s, kind);
        if (p.empty() || p == "file is missing") return "";
        return "'" + s + "' " + p;
      },
      file_kind_name(kind));
}

}  // namespace sltwin::app::cli
