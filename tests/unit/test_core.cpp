#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <random>

#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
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

TEST_CASE("OutputDir leaves nothing behind unless committed") {
  const fs::path base = fs::path(SLTWIN_TEST_TMP) / "core_outdir";
  fs::remove_all(base);
  fs::create_directories(base);
  {
    OutputDir o(base / "a");
    write_text_atomic(o / "x.txt", "hello");
  }
  CHECK(!fs::exists(base / "a"));
  CHECK(fs::is_empty(base));
  {
    OutputDir o(base / "a");
    write_text_atomic(o / "x.txt", "hello");
    o.commit();
  }
  CHECK(fs::exists(base / "a" / "x.txt"));
  {
    OutputDir o(base / "a");  // replaces a complete previous result
    write_text_atomic(o / "y.txt", "new");
    o.commit();
  }
  CHECK(fs::exists(base / "a" / "y.txt"));
  CHECK(!fs::exists(base / "a" / "x.txt"));
  int entries = 0;
  for (auto& e : fs::directory_iterator(base)) (void)e, ++entries;
  CHECK(entries == 1);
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
