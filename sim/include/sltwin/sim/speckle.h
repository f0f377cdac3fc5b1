// Laser speckle by coherent summation (PHYSICS.md, "Laser speckle"). Every surface carries a
// random field of point scatterers fixed to it; the camera's image-plane field is their coherent
// sum through the f/F# pupil, and the pixel integrates its intensity.
//
//   - Scatterers: each facet plane of an object carries a jittered lattice in its own 2-D frame,
//     one scatterer per cell of side `cell_m`, at a random place in its cell and with a random
//     micro-height h, all hashed from the object, the plane and the cell (never from the capture
//     seed). Speckle is frozen for a static scene and moves with the surface: a scatterer's image
//     moves continuously with the object and the rig, and its phase with its paths.
//   - Field of a scatterer: amplitude sqrt(incoherent signal x cell area / footprint area) and
//     phase k h (cos th_i + cos th_o) + k |x - source| + k |x - camera centre|, deposited at its
//     exact image position on the regular supersample grid (pitch = pixel pitch / n) by bilinear
//     weights. Each supersample deposits the scatterers of its own footprint (the scatterers
//     whose image falls in its cell, found through the local plane-to-grid Jacobian), so every
//     scatterer is deposited once.
//   - Imaging: the grid field is low-pass filtered by the circular pupil, |nu| < 1 / (2 lambda
//     F#) in the image plane, i.e. convolved with the jinc amplitude PSF (first zero 1.22 lambda
//     F#); the filter also undoes the mean power response of the bilinear deposit at random
//     sub-grid offsets, 1 - (1 - cos w)/3 per axis, so the passed spectrum is flat. The
//     intensity then has the band 1 / (lambda F#), which the grid samples without aliasing when
//     pitch < lambda F# / 2. The path to the camera centre sets which part of the object's
//     angular spectrum the pupil takes, so the two cameras see independent speckle and a source
//     displacement ds decorrelates it by the pupil overlap 1 - (4/pi) ds / D.
//   - The intensity |field|^2 is averaged over the n x n supersamples of each pixel.
//   - Interreflection chains end at single points: each is one scatterer with the micro-height
//     of its 3-D cell (micro_height) at a random sub-grid offset.
#pragma once
#include <cmath>
#include <complex>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "sltwin/core/huge_pages.h"
#include "sltwin/core/rng.h"

namespace sltwin::sim {

struct SpeckleParams {
  bool enabled = false;
  double cell_m = 50e-6;            // scatterer lattice cell on the surface
  double height_range_m = 3.24e-6;  // heights uniform in [0, range): 4 wavelengths at 810 nm (sigma_h > lambda)
};

// Micro-height of a surface point: hashed from the object id and the 3-D cell (side cell_m) of
// its object-local position. Uniform in [0, range). Used for the single points that end
// interreflection chains.
double micro_height(const SpeckleParams& p, std::uint64_t object_id, const Eigen::Vector3d& local);

// The scatterer lattice of one facet plane of an object: an orthonormal tangent frame of the
// plane (object frame) and the hash key of the object and the plane. Coplanar facets (the two
// triangles of a rectangle, the faces of a mesh on one plane) share one lattice when their
// normals agree after rounding to 2^-24 and their offsets after rounding to 0.1 um; facets of a
// float mesh that straddle a rounding boundary get two lattices (a seam in the random field,
// and their pixels deposit supersample by supersample).
struct FacetLattice {
  Eigen::Vector3d t1 = Eigen::Vector3d::UnitX(), t2 = Eigen::Vector3d::UnitY();
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // the plane's point nearest the object origin
  std::uint64_t key = 0;
  // The object-frame point at plane coordinates (u, v).
  Eigen::Vector3d point(double u, double v) const { return origin + u * t1 + v * t2; }
};
// normal: the facet's unit normal in the object frame; offset_m: normal . (a point on it).
FacetLattice facet_lattice(std::uint64_t object_id, const Eigen::Vector3d& normal, double offset_m);

// The scatterer of lattice cell (i, j): plane coordinates (t1, t2 components, metres) inside
// [i, i+1) x [j, j+1) cells, and its micro-height in [0, height_range_m).
struct Scatterer {
  double u, v, h;
};
// One hash of the cell (i, j) (32 bits each, a range of 100 km at 50 um), split into 21 bits
// for each coordinate and 22 for the height.
inline Scatterer lattice_scatterer(const SpeckleParams& p, const FacetLattice& L, std::int64_t i, std::int64_t j) {
  const std::uint64_t h =
      mix64(hash_extend(L.key, (std::uint64_t(i) & 0xffffffffull) | (std::uint64_t(j) << 32)) + 0x9e3779b97f4a7c15ull);
  const double du = double(h >> 43) * 0x1.0p-21, dv = double((h >> 22) & 0x1fffffull) * 0x1.0p-21;
  const double ht = double(h & 0x3fffffull) * 0x1.0p-22;
  return {(double(i) + du) * p.cell_m, (double(j) + dv) * p.cell_m, ht * p.height_range_m};
}

// Mean power response of a bilinear deposit at a uniformly random sub-grid offset, along one
// axis, at angular frequency w (rad per grid sample): E|(1-d) + d e^{-iw}|^2 = 1 - (1 - cos w)/3.
inline double bilinear_deposit_power(double w) { return 1.0 - (1.0 - std::cos(w)) / 3.0; }

// The complex field on one camera's supersample grid, row-major, w x h.
using Field = std::vector<std::complex<float>, HugePageAllocator<std::complex<float>>>;

// The FFT length of PupilFilter and OtfFilter for n grid samples: n plus the PSF's reach (eight
// first-zero radii, 8 x 1.22 lambda F#), rounded up to a fast length; 0 when n plus the reach
// is beyond limits::kMaxFftSide.
std::int64_t psf_fft_size(int n, double pitch_m, double wavelength_m, double f_number);

// Coherent imaging through a circular pupil on a regular grid: multiplies the field's spectrum
// by the pupil disc |nu| < 1/(2 lambda F#). The grid is zero padded to an FFT-friendly size so
// the image edges do not wrap. Intensities come out in the units of |input|^2, scaled so that
// a random-phase field keeps its mean intensity (the pupil collects the incoherent radiance the
// input amplitudes stand for; speckle only redistributes it).
class PupilFilter {
 public:
  // The field is deposited from points at random sub-grid offsets by bilinear weights (the
  // renderer's scatterers): the filter divides its passband by the deposit's mean amplitude
  // response, the square root of bilinear_deposit_power per axis, so the passed spectrum is flat.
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
  std::vector<float> gain_col_, gain_row_;   // the deposit equaliser per passed column and row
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
