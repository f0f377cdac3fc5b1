#include "sltwin/sim/speckle.h"

#include <algorithm>
#include <cmath>
#include <fftw3.h>
#include <mutex>
#include <new>
#include <opencv2/core.hpp>
#include <stdexcept>

#include "sltwin/core/limits.h"
#include "sltwin/core/rng.h"

namespace sltwin::sim {

double micro_height(const SpeckleParams& p, std::uint64_t object_id, const Eigen::Vector3d& local) {
  // The lattice is offset by an irrational fraction of a cell: surfaces at round object
  // coordinates (a plane at z = 0, a box face at +-size/2) would otherwise lie on cell faces,
  // where the rounding noise of a hit point (1e-9 m) picks one cell or its neighbour at random,
  // and the speckle would change with any change of the viewing rays (a moving rig).
  constexpr double kOffset = 0.3819660112501051;  // 2 - golden ratio
  const auto cell = [&](double v) { return std::uint64_t(std::int64_t(std::floor(v / p.cell_m + kOffset))); };
  Rng rng(hash_coords({0x5bec1e5eedULL, object_id, cell(local.x()), cell(local.y()), cell(local.z())}));
  return p.height_range_m * rng.uniform();
}

FacetLattice facet_lattice(std::uint64_t object_id, const Eigen::Vector3d& normal, double offset_m) {
  // The plane is keyed by its normal and offset rounded to 2^-24 and 0.1 um, so facets that
  // are coplanar up to rounding share it, and the frame is built from the rounded normal, so
  // they share it bit for bit.
  const auto q = [](double v, double unit) { return std::int64_t(std::llround(v / unit)); };
  std::int64_t qx = q(normal.x(), 0x1.0p-24), qy = q(normal.y(), 0x1.0p-24), qz = q(normal.z(), 0x1.0p-24);
  if (qx == 0 && qy == 0 && qz == 0) qz = 1;  // a degenerate facet: any plane will do
  // One orientation per plane, whichever way its facets wind.
  if (qz < 0 || (qz == 0 && (qy < 0 || (qy == 0 && qx < 0)))) {
    qx = -qx, qy = -qy, qz = -qz;
    offset_m = -offset_m;
  }
  const Eigen::Vector3d n = Eigen::Vector3d(double(qx), double(qy), double(qz)).normalized();
  FacetLattice L;
  L.origin = offset_m * n;
  L.key = hash_coords({0x5ca77e7e1a77ull, object_id, std::uint64_t(qx), std::uint64_t(qy), std::uint64_t(qz),
                       std::uint64_t(q(offset_m, 1e-7))});
  // Orthonormal basis from a unit vector without a branch on its direction (Duff et al.,
  // "Building an orthonormal basis, revisited", JCGT 6(1), 2017).
  const double sign = std::copysign(1.0, n.z());
  const double a = -1.0 / (sign + n.z()), b = n.x() * n.y() * a;
  L.t1 = Eigen::Vector3d(1.0 + sign * n.x() * n.x() * a, sign * b, -sign * n.x());
  L.t2 = Eigen::Vector3d(b, sign + n.y() * n.y() * a, -n.y());
  return L;
}

namespace {

using cfloat = std::complex<float>;  // layout-compatible with fftwf_complex

fftwf_complex* fc(cfloat* p) { return reinterpret_cast<fftwf_complex*>(p); }

// FFTW's planner (plan creation and destruction) is not thread-safe; executing a plan on new
// arrays is, so the filters' apply() can run concurrently.
std::mutex& planner_mutex() {
  static std::mutex m;
  return m;
}

class Plan {
 public:
  explicit Plan(fftwf_plan p) : p_(p) {}
  ~Plan() {
    const std::lock_guard lock(planner_mutex());
    fftwf_destroy_plan(p_);
  }
  Plan(const Plan&) = delete;
  Plan& operator=(const Plan&) = delete;
  void c2c(cfloat* in, cfloat* out) const { fftwf_execute_dft(p_, fc(in), fc(out)); }
  void r2c(float* in, cfloat* out) const { fftwf_execute_dft_r2c(p_, in, fc(out)); }
  void c2r(cfloat* in, float* out) const { fftwf_execute_dft_c2r(p_, fc(in), out); }

 private:
  fftwf_plan p_;
};

// FFTW_ESTIMATE plans in milliseconds and picks the same algorithm on every run, so a render is
// reproducible bit for bit. FFTW_MEASURE's plans run about 20 % faster but take 0.3-0.7 s per
// filter the first time in a process, more than the 20 pupil filterings of a render save.
template <class Create>
Plan make_plan(Create create) {
  const std::lock_guard lock(planner_mutex());
  const fftwf_plan p = create(FFTW_ESTIMATE);
  if (!p) throw std::runtime_error("speckle: FFTW planning failed");
  return Plan(p);
}

// Scratch aligned to 64 bytes, more than FFTW's SIMD needs: a plan made on such arrays runs on
// any other of them.
constexpr std::align_val_t kAlign{64};
struct AlignedDelete {
  void operator()(void* p) const { ::operator delete(p, kAlign); }
};
template <class T>
using Buffer = std::unique_ptr<T[], AlignedDelete>;
template <class T>
Buffer<T> buffer(std::size_t n) {
  return Buffer<T>(static_cast<T*>(::operator new(n * sizeof(T), kAlign)));
}

// The spectrum band of an apply(), reused by later applies on the same thread: it is megabytes,
// and fresh pages cost a fault each. Grown to the largest request, never shrunk.
cfloat* band_scratch(std::size_t n) {
  thread_local Buffer<cfloat> band;
  thread_local std::size_t size = 0;
  if (n > size) {
    band = buffer<cfloat>(n);
    size = n;
  }
  return band.get();
}

// Row stride of a scratch array: a multiple of 64 bytes, so every row keeps that alignment,
// and an odd number of cache lines, so that the transposes' strided accesses (the FFT sizes
// are mostly 2^k 3^l) do not all fall into the same cache set.
template <class T>
std::size_t stride(int n) {
  const std::size_t lines = (std::size_t(n) * sizeof(T) + 63) / 64;
  return (lines | 1) * 64 / sizeof(T);
}

// An out-of-place complex transform of length n that leaves its input intact (the row passes
// keep the zeros of their input rows).
Plan c2c_plan(int n, int sign) {
  const auto a = buffer<cfloat>(n), b = buffer<cfloat>(n);
  return make_plan([&](unsigned fl) { return fftwf_plan_dft_1d(n, fc(a.get()), fc(b.get()), sign, fl | FFTW_PRESERVE_INPUT); });
}

int padded_size(int n, double pitch_m, double wavelength_m, double f_number) {
  const std::int64_t s = psf_fft_size(n, pitch_m, wavelength_m, f_number);
  // The renderer checks the size when a render starts (check_render_limits).
  if (s == 0) throw std::length_error("speckle: the PSF's FFT is beyond limits::kMaxFftSide");
  return int(s);
}

// Both filters run the 2-D FFT row by row and column by column, pruned to what they pass: the
// row transforms of the h image rows (the padding rows below are zero, or repeat the last row),
// the passed spectrum columns (40 % of them for the pupil, 80 % of the half spectrum for the
// OTF at the renderer's sampling) moved into a column-major band so each column transform is
// contiguous, and the inverse row transforms of only the h rows read out. The rows go in
// blocks: the band is written and read in runs of kBlock rows while the block is in cache.
constexpr int kBlock = 16;

// band[j * ldb + r] = rows[r * ldr + cols[j]] for the n rows of a block, and back.
template <class T>
void to_band(const T* rows, std::size_t ldr, int n, const std::vector<int>& cols, T* band, std::size_t ldb) {
  for (std::size_t j = 0; j < cols.size(); ++j)
    for (int r = 0; r < n; ++r) band[j * ldb + r] = rows[r * ldr + cols[j]];
}
template <class T>
void from_band(const T* band, std::size_t ldb, int n, const std::vector<int>& cols, T* rows, std::size_t ldr) {
  for (std::size_t j = 0; j < cols.size(); ++j)
    for (int r = 0; r < n; ++r) rows[r * ldr + cols[j]] = band[j * ldb + r];
}

}  // namespace

std::int64_t psf_fft_size(int n, double pitch_m, double wavelength_m, double f_number) {
  // Pad by the PSF's reach (eight first-zero radii) so the circular convolution does not wrap.
  const double pad = std::ceil(8 * 1.22 * wavelength_m * f_number / pitch_m);
  if (!(n >= 1 && pad >= 0 && double(n) + pad <= double(limits::kMaxFftSide))) return 0;
  return cv::getOptimalDFTSize(n + int(pad));
}

struct PupilFilter::Plans {
  Plan row_fwd, row_inv, col_fwd, col_inv;
};

PupilFilter::PupilFilter(int w, int h, double pitch_m, double wavelength_m, double f_number)
    : w_(w), h_(h), pw_(padded_size(w, pitch_m, wavelength_m, f_number)), ph_(padded_size(h, pitch_m, wavelength_m, f_number)) {
  // Coherent cutoff NA / lambda = 1 / (2 lambda F#) in the image plane (cycles/m): the amplitude
  // PSF is the jinc with its first zero at 1.22 lambda F#.
  const double cutoff = 0.5 / (wavelength_m * f_number);
  const auto inside = [&](int u, int v) {
    const double fx = (u <= pw_ / 2 ? u : u - pw_) / (pw_ * pitch_m);
    const double fy = (v <= ph_ / 2 ? v : v - ph_) / (ph_ * pitch_m);
    return fx * fx + fy * fy < cutoff * cutoff;
  };
  // In a column the disc is |fy| below a bound: the rows from v = 0 up and from v = ph - 1
  // down (fy of v and ph - v differ only in sign), and none if v = 0 is outside.
  long passed = 0;
  for (int u = 0; u < pw_; ++u) {
    if (!inside(u, 0)) continue;
    int lo = 1, hi = ph_;
    while (lo < ph_ && inside(u, lo)) ++lo;
    while (hi > lo && inside(u, hi - 1)) --hi;
    cols_.push_back(u);
    lo_.push_back(lo);
    hi_.push_back(hi);
    passed += lo + (ph_ - hi);
    const double fx = (u <= pw_ / 2 ? u : u - pw_) / (pw_ * pitch_m);
    rho2_col_.push_back(fx * fx / (cutoff * cutoff));
  }
  for (int v = 0; v < ph_; ++v) {
    const double fy = (v <= ph_ / 2 ? v : v - ph_) / (ph_ * pitch_m);
    rho2_row_.push_back(fy * fy / (cutoff * cutoff));
  }
  const auto gain = [](int u, int n) {
    const double omega = 2 * M_PI * double(u <= n / 2 ? u : u - n) / n;
    return float(1.0 / std::sqrt(bilinear_deposit_power(omega)));
  };
  for (int u : cols_) gain_col_.push_back(gain(u, pw_));
  for (int v = 0; v < ph_; ++v) gain_row_.push_back(gain(v, ph_));
  frac_ = double(passed) / (double(pw_) * ph_);
  // Inverse with 1/N, and 1/sqrt(passed fraction) on the amplitude: the mean intensity of a
  // random-phase field is kept.
  scale_ = float(1.0 / std::sqrt(frac_) / (double(pw_) * ph_));

  plans_.reset(new Plans{c2c_plan(pw_, FFTW_FORWARD), c2c_plan(pw_, FFTW_BACKWARD), c2c_plan(ph_, FFTW_FORWARD),
                         c2c_plan(ph_, FFTW_BACKWARD)});
}

void PupilFilter::apply(Field& f, double defocus_waves) const {
  const std::size_t nc = cols_.size(), ldb = stride<cfloat>(ph_), ldr = stride<cfloat>(pw_);
  cfloat* const band = band_scratch(nc * ldb);  // the passed columns, each contiguous
  const auto in = buffer<cfloat>(kBlock * ldr), out = buffer<cfloat>(kBlock * ldr);
  // Rows, zero padded on the right (the pad stays zero: only the image part is copied in).
  std::fill_n(in.get(), kBlock * ldr, cfloat(0));
  for (int y0 = 0; y0 < h_; y0 += kBlock) {
    const int n = std::min(kBlock, h_ - y0);
    for (int r = 0; r < n; ++r) {
      std::copy_n(&f[std::size_t(y0 + r) * w_], w_, &in[r * ldr]);
      plans_->row_fwd.c2c(&in[r * ldr], &out[r * ldr]);
    }
    to_band(out.get(), ldr, n, cols_, &band[y0], ldb);
  }
  // Columns: zero padding below, the pupil with the scale, back; out of place through a
  // one-column scratch, as FFTW's in-place transforms are slower.
  const auto col = buffer<cfloat>(ph_);
  for (std::size_t j = 0; j < nc; ++j) {
    cfloat* c = &band[j * ldb];
    std::fill(c + h_, c + ph_, cfloat(0));
    plans_->col_fwd.c2c(c, col.get());
    const float gc = scale_ * gain_col_[j];
    const auto pupil = [&](int v) {
      const float g = gc * gain_row_[std::size_t(v)];
      return defocus_waves == 0 ? cfloat(g, 0.f)
                                : cfloat(std::polar(double(g), 2 * M_PI * defocus_waves * (rho2_col_[j] + rho2_row_[v])));
    };
    for (int v = 0; v < lo_[j]; ++v) col[v] *= pupil(v);
    for (int v = hi_[j]; v < ph_; ++v) col[v] *= pupil(v);
    std::fill(&col[lo_[j]], &col[hi_[j]], cfloat(0));
    plans_->col_inv.c2c(col.get(), c);
  }
  // Rows back, only the h that are read out; their spectra are zero outside the band.
  std::fill_n(in.get(), kBlock * ldr, cfloat(0));
  for (int y0 = 0; y0 < h_; y0 += kBlock) {
    const int n = std::min(kBlock, h_ - y0);
    from_band(&band[y0], ldb, n, cols_, in.get(), ldr);
    for (int r = 0; r < n; ++r) {
      plans_->row_inv.c2c(&in[r * ldr], &out[r * ldr]);
      std::copy_n(&out[r * ldr], w_, &f[std::size_t(y0 + r) * w_]);
    }
  }
}

double OtfFilter::otf(double nu, double wavelength_m, double f_number) {
  const double u = std::abs(nu) * wavelength_m * f_number;
  if (u >= 1) return 0;
  return 2.0 / 3.14159265358979323846 * (std::acos(u) - u * std::sqrt(1 - u * u));
}

double OtfFilter::otf_defocus(double nu, double wavelength_m, double f_number, double w) {
  if (w == 0) return otf(nu, wavelength_m, f_number);
  // Unit pupils shifted by +-s/2, s = 2 nu / (incoherent cutoff): their overlap spans
  // |x1| <= 1 - s/2, with half-height sqrt(1 - (|x1| + s/2)^2); the defocus phase difference
  // across it is 4 pi W20 s x1. With x1 + s/2 = sin(t) the square-root end is smooth:
  // OTF = (2/pi) integral_{asin(s/2)}^{pi/2} 2 cos^2(t) cos(4 pi W20 s (sin t - s/2)) dt.
  const double s = 2 * std::abs(nu) * wavelength_m * f_number;
  if (s >= 2) return 0;
  const double t0 = std::asin(0.5 * s), t1 = 0.5 * M_PI;
  constexpr int n = 512;  // Simpson, even
  double sum = 0;
  for (int i = 0; i <= n; ++i) {
    const double t = t0 + (t1 - t0) * i / n;
    const double c = std::cos(t);
    const double f = 2 * c * c * std::cos(4 * M_PI * w * s * (std::sin(t) - 0.5 * s));
    sum += (i == 0 || i == n ? 1 : (i % 2 ? 4 : 2)) * f;
  }
  return 2 / M_PI * ((t1 - t0) / n / 3 * sum);
}

struct OtfFilter::Plans {
  Plan row_fwd, row_inv, col_fwd, col_inv;
};

OtfFilter::OtfFilter(int w, int h, double pitch_m, double wavelength_m, double f_number, double defocus_waves)
    : w_(w), h_(h), pw_(padded_size(w, pitch_m, wavelength_m, f_number)), ph_(padded_size(h, pitch_m, wavelength_m, f_number)) {
  // Real input: the half spectrum u <= pw/2. The OTF falls with |nu|, so its support is the
  // columns from u = 0 up to the first zero on the fy = 0 row.
  const int nh = pw_ / 2 + 1, nv = ph_ / 2 + 1;
  const double inv_n = 1.0 / (double(pw_) * ph_);  // the inverse DFT's 1/N, applied here
  for (int u = 0; u < nh && otf(u / (pw_ * pitch_m), wavelength_m, f_number) > 0; ++u) cols_.push_back(u);
  otf_.assign(cols_.size() * nv, 0.f);
  // Defocused: the radial OTF tabulated over the support [0, 1/(lambda F#)] and interpolated.
  const double nu_max = 1.0 / (wavelength_m * f_number);
  std::vector<double> radial;
  constexpr int kRadial = 2048;
  if (defocus_waves != 0)
    for (int i = 0; i <= kRadial; ++i) radial.push_back(otf_defocus(nu_max * i / kRadial, wavelength_m, f_number, defocus_waves));
  for (const int u : cols_) {  // u = 0, 1, ..., so also the column's index
    const double fx = u / (pw_ * pitch_m);
    for (int v = 0; v < nv; ++v) {
      const double fy = v / (ph_ * pitch_m);
      const double nu = std::sqrt(fx * fx + fy * fy);
      double t = otf(nu, wavelength_m, f_number);
      if (t == 0) break;  // outside the support, and so for the larger |fy|
      if (!radial.empty()) {
        const double q = std::min(nu / nu_max, 1.0) * kRadial;
        const int i = std::min(int(q), kRadial - 1);
        t = radial[i] + (q - i) * (radial[i + 1] - radial[i]);
      }
      otf_[std::size_t(u) * nv + v] = float(t * inv_n);
    }
  }

  const auto c = buffer<cfloat>(nh);
  const auto r = buffer<float>(pw_);
  plans_.reset(new Plans{
      make_plan([&](unsigned fl) { return fftwf_plan_dft_r2c_1d(pw_, r.get(), fc(c.get()), fl); }),
      make_plan([&](unsigned fl) { return fftwf_plan_dft_c2r_1d(pw_, fc(c.get()), r.get(), fl); }),
      c2c_plan(ph_, FFTW_FORWARD), c2c_plan(ph_, FFTW_BACKWARD)});
}

void OtfFilter::apply(std::vector<float>& image) const {
  const int nh = pw_ / 2 + 1, nv = ph_ / 2 + 1;
  const std::size_t nc = cols_.size(), ldb = stride<cfloat>(ph_), ldr = stride<float>(pw_), ldh = stride<cfloat>(nh);
  cfloat* const band = band_scratch(nc * ldb);
  const auto re = buffer<float>(kBlock * ldr);
  const auto spec = buffer<cfloat>(kBlock * ldh);
  // Edge-replicated padding: a uniform image stays uniform up to its border. The padding rows
  // below repeat the last image row, so their spectra are its spectrum.
  for (int y0 = 0; y0 < h_; y0 += kBlock) {
    const int n = std::min(kBlock, h_ - y0);
    for (int r = 0; r < n; ++r) {
      const float* src = &image[std::size_t(y0 + r) * w_];
      float* d = &re[r * ldr];
      std::fill(std::copy_n(src, w_, d), d + pw_, src[w_ - 1]);
      plans_->row_fwd.r2c(d, &spec[r * ldh]);
    }
    to_band(spec.get(), ldh, n, cols_, &band[y0], ldb);
  }
  // Columns: the padding rows, the OTF with the 1/N, back.
  const auto col = buffer<cfloat>(ph_);
  for (std::size_t j = 0; j < nc; ++j) {
    cfloat* c = &band[j * ldb];
    std::fill(c + h_, c + ph_, c[h_ - 1]);
    plans_->col_fwd.c2c(c, col.get());
    const float* o = &otf_[j * nv];
    for (int v = 0; v < nv; ++v) col[v] *= o[v];
    for (int v = nv; v < ph_; ++v) col[v] *= o[ph_ - v];  // the OTF is even in fy
    plans_->col_inv.c2c(col.get(), c);
  }
  // Rows back, only the h that are read out (c2r overwrites its input: rebuilt per row).
  for (int y0 = 0; y0 < h_; y0 += kBlock) {
    const int n = std::min(kBlock, h_ - y0);
    for (int r = 0; r < n; ++r) std::fill_n(&spec[r * ldh], nh, cfloat(0));
    from_band(&band[y0], ldb, n, cols_, spec.get(), ldh);
    for (int r = 0; r < n; ++r) {
      plans_->row_inv.c2r(&spec[r * ldh], &re[r * ldr]);
      std::copy_n(&re[r * ldr], w_, &image[std::size_t(y0 + r) * w_]);
    }
  }
}

}  // namespace sltwin::sim
