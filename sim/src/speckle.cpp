#include "sltwin/sim/speckle.h"

#include <cmath>
#include <opencv2/core.hpp>

#include "sltwin/core/rng.h"

namespace sltwin::sim {

double micro_height(const SpeckleParams& p, std::uint64_t object_id, const Eigen::Vector3d& local) {
  const auto cell = [&](double v) { return std::uint64_t(std::int64_t(std::floor(v / p.cell_m))); };
  Rng rng(hash_coords({0x5bec1e5eedULL, object_id, cell(local.x()), cell(local.y()), cell(local.z())}));
  return p.height_range_m * rng.uniform();
}

PupilFilter::PupilFilter(int w, int h, double pitch_m, double wavelength_m, double f_number) : w_(w), h_(h) {
  // Pad by the PSF's reach (eight first-zero radii) so the circular convolution does not wrap.
  const int pad = int(std::ceil(8 * 1.22 * wavelength_m * f_number / pitch_m));
  pw_ = cv::getOptimalDFTSize(w + pad);
  ph_ = cv::getOptimalDFTSize(h + pad);
  // Coherent cutoff NA / lambda = 1 / (2 lambda F#) in the image plane (cycles/m): the amplitude
  // PSF is the jinc with its first zero at 1.22 lambda F#.
  const double cutoff = 0.5 / (wavelength_m * f_number);
  mask_.assign(std::size_t(pw_) * ph_, 0);
  long inside = 0;
  for (int v = 0; v < ph_; ++v) {
    const double fy = (v <= ph_ / 2 ? v : v - ph_) / (ph_ * pitch_m);
    for (int u = 0; u < pw_; ++u) {
      const double fx = (u <= pw_ / 2 ? u : u - pw_) / (pw_ * pitch_m);
      const bool in = fx * fx + fy * fy < cutoff * cutoff;
      mask_[std::size_t(v) * pw_ + u] = in;
      inside += in;
    }
  }
  frac_ = double(inside) / (double(pw_) * ph_);
}

void PupilFilter::apply(Field& f) const {
  cv::Mat m(ph_, pw_, CV_32FC2, cv::Scalar(0, 0));
  for (int y = 0; y < h_; ++y) {
    auto* row = m.ptr<std::complex<float>>(y);
    for (int x = 0; x < w_; ++x) row[x] = f[std::size_t(y) * w_ + x];
  }
  cv::dft(m, m, cv::DFT_COMPLEX_OUTPUT);
  for (int v = 0; v < ph_; ++v) {
    auto* row = m.ptr<std::complex<float>>(v);
    const unsigned char* mk = &mask_[std::size_t(v) * pw_];
    for (int u = 0; u < pw_; ++u)
      if (!mk[u]) row[u] = 0;
  }
  // Inverse with 1/N, and 1/sqrt(passed fraction) on the amplitude: the mean intensity of a
  // random-phase field is kept.
  cv::dft(m, m, cv::DFT_INVERSE | cv::DFT_SCALE);
  const float s = float(1.0 / std::sqrt(frac_));
  for (int y = 0; y < h_; ++y) {
    const auto* row = m.ptr<std::complex<float>>(y);
    for (int x = 0; x < w_; ++x) f[std::size_t(y) * w_ + x] = row[x] * s;
  }
}

double OtfFilter::otf(double nu, double wavelength_m, double f_number) {
  const double u = std::abs(nu) * wavelength_m * f_number;
  if (u >= 1) return 0;
  return 2.0 / 3.14159265358979323846 * (std::acos(u) - u * std::sqrt(1 - u * u));
}

OtfFilter::OtfFilter(int w, int h, double pitch_m, double wavelength_m, double f_number) : w_(w), h_(h) {
  const int pad = int(std::ceil(8 * 1.22 * wavelength_m * f_number / pitch_m));
  pw_ = cv::getOptimalDFTSize(w + pad);
  ph_ = cv::getOptimalDFTSize(h + pad);
  otf_.assign(std::size_t(pw_) * ph_, 0.f);
  for (int v = 0; v < ph_; ++v) {
    const double fy = (v <= ph_ / 2 ? v : v - ph_) / (ph_ * pitch_m);
    for (int u = 0; u < pw_; ++u) {
      const double fx = (u <= pw_ / 2 ? u : u - pw_) / (pw_ * pitch_m);
      otf_[std::size_t(v) * pw_ + u] = float(otf(std::hypot(fx, fy), wavelength_m, f_number));
    }
  }
}

void OtfFilter::apply(std::vector<float>& image) const {
  // Edge-replicated padding: a uniform image stays uniform up to its border.
  cv::Mat m(ph_, pw_, CV_32FC2);
  for (int y = 0; y < ph_; ++y) {
    auto* row = m.ptr<std::complex<float>>(y);
    const int yy = std::min(y, h_ - 1);
    for (int x = 0; x < pw_; ++x) row[x] = image[std::size_t(yy) * w_ + std::min(x, w_ - 1)];
  }
  cv::dft(m, m, cv::DFT_COMPLEX_OUTPUT);
  for (int v = 0; v < ph_; ++v) {
    auto* row = m.ptr<std::complex<float>>(v);
    const float* o = &otf_[std::size_t(v) * pw_];
    for (int u = 0; u < pw_; ++u) row[u] *= o[u];
  }
  cv::dft(m, m, cv::DFT_INVERSE | cv::DFT_SCALE);
  for (int y = 0; y < h_; ++y) {
    const auto* row = m.ptr<std::complex<float>>(y);
    for (int x = 0; x < w_; ++x) image[std::size_t(y) * w_ + x] = row[x].real();
  }
}

}  // namespace sltwin::sim
