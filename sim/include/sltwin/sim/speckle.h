// Laser speckle by coherent summation (PHYSICS.md, "Laser speckle"). Every surface carries a
// random micro-height field fixed to it; the camera's image-plane field is the coherent sum of
// the surface field through the f/F# pupil, and the pixel integrates its intensity.
//
//   - Surface field at a supersample: amplitude sqrt(incoherent signal) and phase
//     k h(xi) (cos th_i + cos th_o) + k |x - source| + k |x - camera centre|, with h hashed from
//     the object id and the object-local position (never from the capture seed), so speckle is
//     frozen for a static scene and moves with the surface.
//   - Imaging: the field on the regular supersample grid (pitch = pixel pitch / n) is low-pass
//     filtered by the circular pupil, |nu| < 1 / (2 lambda F#) in the image plane, i.e. convolved
//     with the jinc amplitude PSF (first zero 1.22 lambda F#). The intensity then has the band
//     1 / (lambda F#), which the grid samples without aliasing when pitch < lambda F# / 2. The path to the camera centre sets which part of the
//     object's angular spectrum the pupil takes, so the two cameras see independent speckle
//     and a source displacement ds decorrelates it by the pupil overlap 1 - (4/pi) ds / D.
//   - The intensity |field|^2 is averaged over the n x n supersamples of each pixel.
#pragma once
#include <complex>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "sltwin/core/huge_pages.h"

namespace sltwin::sim {

struct SpeckleParams {
  bool enabled = false;
  double cell_m = 20e-6;            // micro-height cell on the surface (finer than any supersample footprint)
  double height_range_m = 3.24e-6;  // heights uniform in [0, range): 4 wavelengths at 810 nm (sigma_h > lambda)
};

// Micro-height of a surface point: hashed from the object id and the cell of its object-local
// position. Uniform in [0, range).
double micro_height(const SpeckleParams& p, std::uint64_t object_id, const Eigen::Vector3d& local);

// The complex field on one camera's supersample grid, row-major, w x h.
using Field = std::vector<std::complex<float>, HugePageAllocator<std::complex<float>>>;

// Coherent imaging through a circular pupil on a regular grid: multiplies the field's spectrum
// by the pupil disc |nu| < 1/(2 lambda F#). The grid is zero padded to an FFT-friendly size so
// the image edges do not wrap. Intensities come out in the units of |input|^2, scaled so that
// a random-phase field keeps its mean intensity (the pupil collects the incoherent radiance the
// input amplitudes stand for; speckle only redistributes it).
class PupilFilter {
 public:
  PupilFilter(int w, int h, double pitch_m, double wavelength_m, double f_number);
  // In place, w x h. defocus_waves W20 adds the thin-lens defocus phase 2 pi W20 (rho/rho_max)^2
  // across the pupil (Goodman, Introduction to Fourier Optics, sec. 6.4).
  void apply(Field& f, double defocus_waves = 0) const;
  double passed_fraction() const { return frac_; }  // disc area / sampled spectrum area
  int width() const { return w_; }
  int height() const { return h_; }

 private:
  struct Plans;  // FFTW plans, made once (planning is slow and not thread-safe; execution is)
  int w_, h_, pw_, ph_;
  double frac_;
  float scale_;                      // 1/sqrt(frac_) on the amplitude times the inverse DFT's 1/N
  std::vector<int> cols_;            // spectrum columns u the pupil passes in some row
  std::vector<int> lo_, hi_;         // per passed column: rows v < lo or v >= hi are inside the pupil
  std::vector<double> rho2_col_, rho2_row_;  // (nu / cutoff)^2 of each passed column and of each row
  std::shared_ptr<const Plans> plans_;
};

// Incoherent imaging through the same circular pupil: multiplies the spectrum of an intensity
// image on a regular grid by the diffraction-limited OTF (the pupil's autocorrelation),
// OTF(nu) = (2/pi) (acos(u) - u sqrt(1 - u^2)), u = nu lambda F#, zero beyond 1/(lambda F#):
// the Airy intensity PSF. The mean is kept (OTF(0) = 1).
class OtfFilter {
 public:
  // defocus_waves W20: the OTF of the defocused pupil (Hopkins 1955), by quadrature.
  OtfFilter(int w, int h, double pitch_m, double wavelength_m, double f_number, double defocus_waves = 0);
  void apply(std::vector<float>& image) const;  // in place, w x h, row-major
  static double otf(double nu_cycles_per_m, double wavelength_m, double f_number);
  // With defocus: (1/pi) integral over the overlap of the two shifted unit pupils of
  // cos(4 pi W20 x.s), s = 2 nu lambda F#; equal to otf() at W20 = 0.
  static double otf_defocus(double nu_cycles_per_m, double wavelength_m, double f_number, double defocus_waves);

 private:
  struct Plans;
  int w_, h_, pw_, ph_;
  std::vector<int> cols_;   // columns u <= pw_/2 of the half spectrum where the OTF is nonzero
  std::vector<float> otf_;  // per passed column, rows v <= ph_/2 (the OTF is even in v), times 1/N
  std::shared_ptr<const Plans> plans_;
};

// Speckle statistics helpers (PHYSICS.md closed forms).
// Correlation area of the unintegrated speckle, A_c = (4/pi) (lambda F#)^2.
inline double speckle_correlation_area(double wavelength_m, double f_number) {
  const double l = wavelength_m * f_number;
  return 4.0 / 3.14159265358979323846 * l * l;
}
// Speckle count M = 1 + A_pix / A_c and contrast 1 / sqrt(M) after pixel integration.
inline double speckle_contrast_integrated(double pixel_m, double wavelength_m, double f_number) {
  const double m = 1.0 + pixel_m * pixel_m / speckle_correlation_area(wavelength_m, f_number);
  return 1.0 / std::sqrt(m);
}

}  // namespace sltwin::sim
