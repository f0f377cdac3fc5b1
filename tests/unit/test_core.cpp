#include <catch2/catch.hpp>

#include <sys/stat.h>

#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

#include "sltwin/core/error.h"
#include "sltwin/core/input_file.h"
#include "sltwin/core/io.h"
#include "sltwin/core/limits.h"
#include "sltwin/core/phase.h"
#include "sltwin/core/rng.h"
#include "sltwin/core/stack.h"
#include "sltwin/core/yaml.h"

using namespace sltwin;
namespace fs = std::filesystem;

TEST_CASE("YAML reader names file, line and field") {
  const auto r = YamlReader::load_string("a: 1\nb:\n  c: 2\n  typo: 3\n", "x.yaml");
  CHECK(r.get<int>("a") == 1);
  const auto b = r.child("b");
  CHECK(b.get<int>("c") == 2);
  try {
    b.finish();
    FAIL("unknown key accepted");
  } catch (const InputError& e) {
    CHECK(e.file() == "x.yaml");
    CHECK(e.field() == "b.typo");
    CHECK(e.line() == 4);
  }
  CHECK_THROWS_AS(r.get<int>("missing"), InputError);
  CHECK_THROWS_AS(YamlReader::load_string("a: [1, 2\n", "bad.yaml"), InputError);
  CHECK_THROWS_AS(r.get<std::string>("b"), InputError);  // a map is not a string
}

TEST_CASE("Hashed RNG streams are reproducible and Poisson moments are right") {
  Rng a(hash_coords({1, 2, 3})), b(hash_coords({1, 2, 3})), c(hash_coords({1, 2, 4}));
  CHECK(a.next_u64() == b.next_u64());
  CHECK(a.next_u64() != c.next_u64());
  // A hashed prefix extends to the same stream as the whole list (the sensor hashes a row once).
  CHECK(hash_extend(hash_coords({9, 1, 4, 250}), 17) == hash_coords({9, 1, 4, 250, 17}));
  CHECK(hash_extend(hash_coords({9, 1, 4, 250}), 17) != hash_coords({9, 1, 4, 251, 17}));
  for (double mean : {3.0, 40.0, 5000.0}) {
    Rng r(hash_coords({7, std::uint64_t(mean)}));
    const int n = 200000;
    double s = 0, s2 = 0;
    for (int i = 0; i < n; ++i) {
      const double k = double(r.poisson(mean));
      s += k;
      s2 += k * k;
    }
    const double m = s / n, var = s2 / n - m * m;
    // Standard error of the mean is sqrt(mean/n); of the variance about mean*sqrt(2/n).
    CHECK(std::abs(m - mean) < 5 * std::sqrt(mean / n));
    CHECK(std::abs(var - mean) < 6 * mean * std::sqrt(2.0 / n) + 0.05);
  }
}

TEST_CASE("Stack round trip and validation") {
  const fs::path dir = fs::path(SLTWIN_TEST_TMP) / "core_stack";
  fs::remove_all(dir);
  fs::create_directories(dir);
  StackMeta m;
  m.width = 8;
  m.height = 6;
  m.bit_depth = 12;
  m.exposure_s = 1e-3;
  m.frame_period_s = 1e-2;
  m.wavelength_m = 810e-9;
  std::vector<ImageU16> l, r;
  for (int i = 0; i < 4; ++i) {
    FrameInfo f;
    f.index = i;
    f.timestamp_s = i * 0.01;
    f.exposure_s = 1e-3;
    m.frames.push_back(f);
    l.emplace_back(8, 6, static_cast<unsigned short>(100 + i));
    r.emplace_back(8, 6, static_cast<unsigned short>(200 + i));
  }
  write_stack_frames(dir, m, l, r);
  const Stack s = read_stack(dir);
  REQUIRE(s.frame_count() == 4);
  CHECK(s.left[3](7, 5) == 103);
  CHECK(s.right[0](0, 0) == 200);
  CHECK(s.meta.exposure_s == Approx(1e-3));

  // A value beyond the declared bit depth is rejected, naming the file.
  write_png16(dir / "left" / "002.png", ImageU16(8, 6, 5000));
  CHECK_THROWS_WITH(read_stack(dir), Catch::Contains("left/002.png") && Catch::Contains("bit_depth"));
  write_png16(dir / "left" / "002.png", ImageU16(8, 6, 100));
  // A wrong size.
  write_png16(dir / "right" / "001.png", ImageU16(7, 6, 100));
  CHECK_THROWS_WITH(read_stack(dir), Catch::Contains("right/001.png") && Catch::Contains("image_size"));
  write_png16(dir / "right" / "001.png", ImageU16(8, 6, 100));
  // A missing frame.
  fs::remove(dir / "left" / "003.png");
  CHECK_THROWS_WITH(read_stack(dir), Catch::Contains("left/003.png") && Catch::Contains("missing"));
}

TEST_CASE("EXR round trip") {
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / "core.exr";
  fs::create_directories(p.parent_path());
  ImageF a(5, 3);
  for (std::size_t i = 0; i < a.size(); ++i) a.data[i] = float(i) * 0.25f;
  write_exr(p, a, "Z");
  const ImageF b = read_exr(p, "Z");
  REQUIRE(b.same_size(5, 3));
  CHECK(b.data == a.data);
  CHECK_THROWS_AS(read_exr(p, "Q"), InputError);
}

TEST_CASE("sincos_phase equals libm's sine and cosine over optical phases") {
  // Phases as the renderer meets them: k times paths from micrometres to 100 m at 810 nm
  // (up to 8e8 rad), both signs, and the quadrant boundaries. The error bound is the
  // reduction's, ulp(phase) * 2, plus 1e-14 for the series.
  std::mt19937_64 gen(7);
  std::uniform_real_distribution<double> expo(-6, 2), unit(-1, 1);
  const double k = 2 * M_PI / 810e-9;
  double worst = 0;
  int n = 0;
  auto check = [&](double ph) {
    const sltwin::SinCos e = sltwin::sincos_phase(ph);
    const long double tol = 2.0L * std::nextafter(std::fabs(ph), INFINITY) - 2.0L * std::fabs(ph) + 1e-14L;
    const long double ds = std::fabs(e.s - std::sin((long double)ph)), dc = std::fabs(e.c - std::cos((long double)ph));
    worst = std::max(worst, double(std::max(ds, dc) / tol));
    ++n;
    REQUIRE(ds <= tol);
    REQUIRE(dc <= tol);
  };
  for (int i = 0; i < 20000; ++i) check(k * std::copysign(std::pow(10.0, expo(gen)), unit(gen)));
  for (int q = -8; q <= 8; ++q)
    for (double d : {-1e-9, 0.0, 1e-9}) check(q * M_PI / 4 + d);
  INFO("worst error / bound: " << worst << " over " << n << " phases");
  CHECK(worst <= 1.0);
}

TEST_CASE("bounded input reader: files, limits, directories, devices and FIFOs") {
  const fs::path dir = fs::path(SLTWIN_TEST_TMP) / "core_input_file";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const auto message = [](auto&& f) -> std::string {
    try {
      f();
    } catch (const InputError& e) {
      return e.what();
    }
    return "(no InputError)";
  };
  // A regular file, whole.
  const fs::path f = dir / "a.yaml";
  std::ofstream(f, std::ios::binary) << "seed: 1\n";
  CHECK(read_input_file(f, FileKind::yaml) == "seed: 1\n");
  CHECK(input_file_problem(f, FileKind::yaml).empty());
  // Beyond its kind's limit: refused from its size, before a byte is read (a sparse file).
  const fs::path big = dir / "big.yaml";
  std::ofstream(big).close();
  fs::resize_file(big, std::uintmax_t(file_size_limit(FileKind::calibration)) + 1);
  const std::string m = message([&] { read_input_file(big, FileKind::calibration); });
  CHECK_THAT(m, Catch::Contains("big.yaml") && Catch::Contains(std::to_string(file_size_limit(FileKind::calibration) + 1)) &&
                    Catch::Contains("beyond the limit of " + std::to_string(file_size_limit(FileKind::calibration))));
  CHECK(read_input_file(big, FileKind::yaml).size() == std::size_t(file_size_limit(FileKind::calibration)) + 1);
  CHECK(file_size_limit(FileKind::yaml) >= 64 << 20);
  // Missing, a directory, a device: named, with the reason and the field given.
  CHECK_THAT(message([&] { read_input_file(dir / "none.yaml", FileKind::yaml); }), Catch::Contains("file is missing"));
  CHECK_THAT(message([&] { read_input_file(dir, FileKind::yaml, "rig.camera"); }),
             Catch::Contains("is a directory, not a file") && Catch::Contains("rig.camera"));
  CHECK_THAT(message([&] { read_input_file("/dev/zero", FileKind::json); }),
             Catch::Contains("/dev/zero") && Catch::Contains("character device"));
  CHECK_THAT(input_file_problem("/dev/urandom", FileKind::png), Catch::Contains("character device"));
  // A FIFO: read to its end while a writer fills it (as `--calib <(...)` is).
  const fs::path fifo = dir / "fifo.yaml";
  REQUIRE(::mkfifo(fifo.c_str(), 0644) == 0);
  std::string text;
  for (int i = 0; i < 20000; ++i) text += "key" + std::to_string(i) + ": " + std::to_string(i) + "\n";  // several pipe buffers
  {
    std::thread writer([&] { std::ofstream(fifo, std::ios::binary) << text; });
    const std::string got = read_input_file(fifo, FileKind::yaml);
    writer.join();
    CHECK(got == text);
  }
  // A FIFO nobody writes to: given up after the timeout (short here; 10 s by default).
  CHECK(limits::kFifoTimeoutMs == 10000);
  CHECK_THAT(message([&] { read_input_file(fifo, FileKind::yaml, "", 200); }),
             Catch::Contains("fifo.yaml") && Catch::Contains("no data within 0.2 s"));
  // A FIFO that gives more than the limit: refused at the limit (the writer then gets EPIPE).
  std::signal(SIGPIPE, SIG_IGN);
  {
    std::thread writer([&] {
      std::ofstream out(fifo, std::ios::binary);
      const std::string chunk(1 << 16, 'x');
      for (int i = 0; i < 40 && out; ++i) out << chunk;  // 2.5 MiB
    });
    const std::string m2 = message([&] { read_input_file(fifo, FileKind::calibration); });
    writer.join();
    CHECK_THAT(m2, Catch::Contains("FIFO") && Catch::Contains("more than the limit"));
  }
}

TEST_CASE("PLY and EXR headers are checked against the limits before allocating") {
  const fs::path dir = fs::path(SLTWIN_TEST_TMP) / "core_headers";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string head = "ply\nformat binary_little_endian 1.0\nobj_info width 10 height 10\nelement vertex ";
  const std::string props = "\nproperty float x\nproperty float y\nproperty float z\nproperty float score\nproperty uchar valid\nend_header\n";
  std::ofstream(dir / "huge.ply", std::ios::binary) << head << "100000000" << props;
  CHECK_THROWS_WITH(read_ply_organized(dir / "huge.ply"), Catch::Contains("huge.ply") && Catch::Contains("beyond the limit"));
  std::ofstream(dir / "short.ply", std::ios::binary) << head << "1000" << props << std::string(17 * 999, '\0');
  CHECK_THROWS_WITH(read_ply_organized(dir / "short.ply"), Catch::Contains("file ends before its 1000 vertices"));
  std::ofstream(dir / "ok.ply", std::ios::binary) << head << "2" << props << std::string(34, '\0');
  CHECK(read_ply_organized(dir / "ok.ply").size() == 2);
  // PNGs: 8 and 16 bits read back from memory; a PNG of 8 bits is not a 16-bit frame.
  ImageU8 g8(3, 2);
  for (std::size_t i = 0; i < g8.data.size(); ++i) g8.data[i] = static_cast<unsigned char>(40 * i);
  write_png8(dir / "g8.png", g8);
  int bits = 0;
  const ImageU16 dn = read_png_dn(dir / "g8.png", &bits);
  CHECK(bits == 8);
  CHECK(dn(2, 1) == 200);
  CHECK(read_png8(dir / "g8.png").data == g8.data);
  CHECK_THROWS_WITH(read_png16(dir / "g8.png"), Catch::Contains("16-bit"));
  // An EXR header claiming 30000 x 30000 px (3.6 GB as floats), without the pixels.
  std::string exr("\x76\x2f\x31\x01\x02\0\0\0", 8);
  const auto attr = [&](const std::string& name, const std::string& type, const std::string& value) {
    const std::int32_t n = std::int32_t(value.size());
    exr += name + '\0' + type + '\0' + std::string(reinterpret_cast<const char*>(&n), 4) + value;
  };
  const auto box = [](std::int32_t a, std::int32_t b, std::int32_t c, std::int32_t d) {
    const std::int32_t v[4] = {a, b, c, d};
    return std::string(reinterpret_cast<const char*>(v), 16);
  };
  const std::int32_t ch[4] = {2, 0, 1, 1};  // FLOAT, pLinear + reserved, x and y sampling
  attr("channels", "chlist", std::string("Z\0", 2) + std::string(reinterpret_cast<const char*>(ch), 16) + std::string(1, '\0'));
  attr("compression", "compression", std::string(1, '\0'));
  attr("dataWindow", "box2i", box(0, 0, 29999, 29999));
  attr("displayWindow", "box2i", box(0, 0, 29999, 29999));
  attr("lineOrder", "lineOrder", std::string(1, '\0'));
  exr += '\0';
  std::ofstream(dir / "huge.exr", std::ios::binary) << exr;
  CHECK_THROWS_WITH(read_exr(dir / "huge.exr"), Catch::Contains("huge.exr") && Catch::Contains("dataWindow") &&
                                                    Catch::Contains("30000x30000"));
}
