// Stereo calibration (OpenCV FileStorage YAML), read and validated, then rectified as recon
// would do with it.
#include "fuzz_support.h"
#include "sltwin/calib/stereo.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::filesystem::path p = sltwin::fuzz::scratch() / "calib.yaml";
  sltwin::fuzz::write_bytes(p, data, size);
  return sltwin::fuzz::run([&] {
    const sltwin::calib::StereoCalibration c = sltwin::calib::read_calibration(p);
    if (!c.rect) (void)sltwin::calib::rectify(c, sltwin::calib::RectifyOptions{});
  });
}
