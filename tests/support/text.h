// Small text helpers shared by tests.
#pragma once
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstdint>
#include <sstream>
#include <string>
#include <utility>

namespace sltwin::test {

// NEAR FAR out of a window message's "try --range NEAR FAR".
inline std::pair<double, double> suggested_range(const std::string& m) {
  const auto at = m.find("try --range ");
  REQUIRE(at != std::string::npos);
  std::istringstream in(m.substr(at + 12));
  double n = 0, f = 0;
  in >> n >> f;
  return {n, f};
}

// Standard base64 (RFC 4648) of a byte string, for glTF data URIs.
inline std::string base64(const std::string& bytes) {
  static const char* abc = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (std::size_t i = 0; i < bytes.size(); i += 3) {
    const std::size_t n = std::min<std::size_t>(3, bytes.size() - i);
    std::uint32_t v = 0;
    for (std::size_t k = 0; k < 3; ++k) v = (v << 8) | (k < n ? std::uint8_t(bytes[i + k]) : 0u);
    for (std::size_t k = 0; k < 4; ++k) out += k <= n ? abc[(v >> (18 - 6 * k)) & 63] : '=';
  }
  return out;
}

}  // namespace sltwin::test
