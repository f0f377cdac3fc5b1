// Stack directory: the bytes up to the first NUL are stack.json; what follows it, if
// anything, replaces left/000.png. The directory holds 16 valid 8 x 6 frames per camera
// (12-bit), so a stack.json that fits them reads whole and one that does not must be refused.
// With SLTWIN_FUZZ_SEED_DIR set, the valid stack.json is also written there as a seed.
#include <algorithm>
#include <cstdlib>
#include <vector>

#include "fuzz_support.h"
#include "sltwin/core/io.h"
#include "sltwin/core/stack.h"

namespace {

const std::filesystem::path& stack_dir() {
  static const std::filesystem::path dir = [] {
    const std::filesystem::path d = sltwin::fuzz::scratch() / "stack";
    std::filesystem::create_directories(d);
    sltwin::StackMeta m;
    m.width = 8;
    m.height = 6;
    m.bit_depth = 12;
    m.exposure_s = 1e-3;
    m.frame_period_s = 0.01;
    m.wavelength_m = 810e-9;
    std::vector<sltwin::ImageU16> left, right;
    for (int i = 0; i < 16; ++i) {
      sltwin::FrameInfo f;
      f.index = i;
      f.timestamp_s = 0.01 * i;
      f.exposure_s = 1e-3;
      f.projector.tilt_rad = 1e-3 * i;
      f.projector.phase_rad = 0.5 * i;
      m.frames.push_back(f);
      sltwin::ImageU16 l(8, 6), r(8, 6);
      for (std::size_t k = 0; k < l.data.size(); ++k) {
        l.data[k] = std::uint16_t((k * 97 + i * 31) % 4096);
        r.data[k] = std::uint16_t((k * 89 + i * 17) % 4096);
      }
      left.push_back(std::move(l));
      right.push_back(std::move(r));
    }
    sltwin::write_stack_frames(d, m, left, right);
    std::filesystem::copy_file(d / "left" / "000.png", d / "left.000.valid");
    if (const char* seeds = std::getenv("SLTWIN_FUZZ_SEED_DIR"))
      std::filesystem::copy_file(d / "stack.json", std::filesystem::path(seeds) / "valid_stack.json",
                                 std::filesystem::copy_options::overwrite_existing);
    return d;
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::filesystem::path& d = stack_dir();
  const std::uint8_t* nul = std::find(data, data + size, std::uint8_t(0));
  sltwin::fuzz::write_bytes(d / "stack.json", data, std::size_t(nul - data));
  const bool png = nul != data + size;
  if (png) sltwin::fuzz::write_bytes(d / "left" / "000.png", nul + 1, std::size_t(data + size - nul - 1));
  const int r = sltwin::fuzz::run([&] { (void)sltwin::read_stack(d); });
  if (png) std::filesystem::copy_file(d / "left.000.valid", d / "left" / "000.png",
                                      std::filesystem::copy_options::overwrite_existing);
  return r;
}
