#include "sltwin/sim/spectral.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "sltwin/core/error.h"
#include "sltwin/core/input_file.h"

namespace sltwin::sim {

namespace {

constexpr double kPi = 3.14159265358979323846;

// Gauss-Legendre nodes and weights on [0, 1] (weights sum to 1), by Newton iteration on the
// Legendre polynomial P_n from the usual cosine starting guesses.
struct GaussLegendre {
  std::vector<double> x, w;
};

GaussLegendre make_gauss_legendre(int n) {
  GaussLegendre g;
  for (int i = 0; i < n; ++i) {
    double z = std::cos(kPi * (i + 0.75) / (n + 0.5));
    double dp = 1;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1, p1 = z;
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2 * k - 1) * z * p1 - (k - 1) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      dp = n * (z * p1 - p0) / (z * z - 1);
      const double dz = p1 / dp;
      z -= dz;
      if (std::fabs(dz) < 1e-16) break;
    }
    g.x.push_back(0.5 * (1 - z));
    g.w.push_back(1.0 / ((1 - z * z) * dp * dp));  // 2 / ((1 - z^2) P_n'^2), halved for [0, 1]
  }
  return g;
}

// Nodes for the cone (in r^2 over the disc) and for each 1 nm interval of the spectrum.
const GaussLegendre& cone_nodes() {
  static const GaussLegendre g = make_gauss_legendre(32);
  return g;
}
const GaussLegendre& spectral_nodes() {
  static const GaussLegendre g = make_gauss_legendre(8);
  return g;
}
constexpr int kAzimuths = 48;  // midpoint rule on [0, pi]; the integrand is even in azimuth

// Mean of f(sin^2 aoi) over the uniform disc of ray directions (see the header):
// (1 / pi a^2) int int f r dr dphi = int_0^1 ds (1 / 2 pi) int_0^2pi f dphi, with s = (r / a)^2.
// Averaged over a full circle, a smooth f is a smooth function of s, so Gauss-Legendre in s
// converges fast.
template <class F>
double cone_average(F&& f_of_sin2, double chief_angle_rad, double half_cone_rad) {
  const double c = std::tan(chief_angle_rad);
  if (half_cone_rad == 0) return f_of_sin2(c * c / (1 + c * c));
  const double a = std::tan(half_cone_rad);
  const GaussLegendre& g = cone_nodes();
  double sum = 0;
  for (std::size_t i = 0; i < g.x.size(); ++i) {
    const double r = a * std::sqrt(g.x[i]);
    double ring = 0;
    for (int j = 0; j < kAzimuths; ++j) {
      const double phi = (j + 0.5) * kPi / kAzimuths;
      const double tx = c + r * std::cos(phi), ty = r * std::sin(phi);
      const double t2 = tx * tx + ty * ty;
      ring += f_of_sin2(t2 / (1 + t2));  // sin^2 of the angle between (tx, ty, 1) and z
    }
    sum += g.w[i] * ring;
  }
  return sum / kAzimuths;
}

double centre_from_sin2(const calib::FilterParams& f, double sin2) {
  return f.centre_nm * std::sqrt(1.0 - sin2 / (f.n_eff * f.n_eff));
}

double transmission_from_sin2(const calib::FilterParams& f, double wavelength_nm, double sin2) {
  const double u = (wavelength_nm - centre_from_sin2(f, sin2)) / f.fwhm_nm;
  return std::max(f.peak_transmission * filter_shape(f.shape, f.order, u),
                  std::pow(10.0, -f.blocking_od));
}

double in_band_from_sin2(const SolarSpectrum& sun, const calib::FilterParams& f, double sin2) {
  // Per table interval: E is linear there, T smooth; Gauss-Legendre with 8 nodes.
  const auto& lam = sun.wavelengths_nm();
  const auto& e = sun.values();
  const GaussLegendre& g = spectral_nodes();
  double sum = 0;
  for (std::size_t k = 0; k + 1 < lam.size(); ++k) {
    const double h = lam[k + 1] - lam[k];
    for (std::size_t i = 0; i < g.x.size(); ++i) {
      const double l = lam[k] + g.x[i] * h;
      const double ei = e[k] + g.x[i] * (e[k + 1] - e[k]);
      sum += g.w[i] * h * ei * transmission_from_sin2(f, l, sin2);
    }
  }
  return sum;
}

std::string trim(std::string_view s) {
  std::size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return std::string(s.substr(b, e - b));
}

std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> out;
  std::size_t start = 0;
  for (;;) {
    const std::size_t comma = line.find(',', start);
    out.push_back(trim(std::string_view(line).substr(start, comma == std::string::npos ? std::string::npos : comma - start)));
    if (comma == std::string::npos) return out;
    start = comma + 1;
  }
}

const char* column_name(SolarSpectrumKind kind) {
  return kind == SolarSpectrumKind::am0 ? "extraterrestrial" : "global_tilt";
}

}  // namespace

// ---------------------------------------------------------------------------------------------

std::optional<SolarSpectrumKind> solar_spectrum_from_name(std::string_view name) {
  std::string n;
  for (char ch : name) n.push_back(char(std::tolower(static_cast<unsigned char>(ch))));
  if (n == "am0") return SolarSpectrumKind::am0;
  if (n == "am1.5g") return SolarSpectrumKind::am1_5g;
  return std::nullopt;
}

const char* solar_spectrum_name(SolarSpectrumKind kind) {
  return kind == SolarSpectrumKind::am0 ? "AM0" : "AM1.5G";
}

SolarSpectrum::SolarSpectrum(SolarSpectrumKind kind, std::vector<double> wavelength_nm,
                             std::vector<double> irradiance_w_m2_nm)
    : kind_(kind), wavelength_nm_(std::move(wavelength_nm)), irradiance_(std::move(irradiance_w_m2_nm)) {
  if (wavelength_nm_.size() < 2 || wavelength_nm_.size() != irradiance_.size())
    throw std::invalid_argument("SolarSpectrum: need at least two (wavelength, value) pairs");
  for (std::size_t i = 0; i < wavelength_nm_.size(); ++i) {
    if (i > 0 && !(wavelength_nm_[i] > wavelength_nm_[i - 1]))
      throw std::invalid_argument("SolarSpectrum: wavelengths must increase strictly");
    if (!(irradiance_[i] >= 0)) throw std::invalid_argument("SolarSpectrum: negative irradiance");
  }
}

double SolarSpectrum::irradiance(double wavelength_nm) const {
  if (!(wavelength_nm >= min_nm() && wavelength_nm <= max_nm()))
    throw std::out_of_range("SolarSpectrum: wavelength outside the tabulated range");
  const auto it = std::upper_bound(wavelength_nm_.begin(), wavelength_nm_.end(), wavelength_nm);
  const std::size_t k = it == wavelength_nm_.end() ? wavelength_nm_.size() - 2
                                                   : std::size_t(it - wavelength_nm_.begin()) - 1;
  const double t = (wavelength_nm - wavelength_nm_[k]) / (wavelength_nm_[k + 1] - wavelength_nm_[k]);
  return irradiance_[k] + t * (irradiance_[k + 1] - irradiance_[k]);
}

std::string default_solar_spectrum_path() {
  return std::string(SLTWIN_DATA_DIR) + "/data/astm_g173_780_840nm.csv";
}

SolarSpectrum load_solar_spectrum(SolarSpectrumKind kind, const std::string& path) {
  std::istringstream in(read_input_file(path, FileKind::csv));
  const std::string col = column_name(kind);
  std::vector<std::string> header;
  int wl_col = -1, e_col = -1;
  std::vector<double> lam, e;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') continue;
    const std::vector<std::string> cells = split_csv(t);
    if (header.empty()) {
      header = cells;
      for (int i = 0; i < int(header.size()); ++i) {
        if (header[i] == "wavelength_nm") wl_col = i;
        if (header[i] == col) e_col = i;
      }
      if (wl_col < 0) throw_input(path, "wavelength_nm", "column missing from the header", line_no);
      if (e_col < 0) throw_input(path, col, "column missing from the header", line_no);
      continue;
    }
    if (cells.size() != header.size())
      throw_input(path, "", "expected " + std::to_string(header.size()) + " columns", line_no);
    auto number = [&](int c) {
      const std::string& s = cells[std::size_t(c)];
      double v = 0;
      const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
      if (ec != std::errc() || end != s.data() + s.size() || !std::isfinite(v))
        throw_input(path, header[std::size_t(c)], "not a number: '" + s + "'", line_no);
      return v;
    };
    const double l = number(wl_col), v = number(e_col);
    if (!lam.empty() && !(l > lam.back()))
      throw_input(path, "wavelength_nm", "wavelengths must increase strictly", line_no);
    if (!(v >= 0)) throw_input(path, col, "irradiance must be >= 0", line_no);
    lam.push_back(l);
    e.push_back(v);
  }
  if (header.empty()) throw_input(path, "", "no header row");
  if (lam.size() < 2) throw_input(path, col, "at least two rows are needed");
  return SolarSpectrum(kind, std::move(lam), std::move(e));
}

double band_irradiance(const SolarSpectrum& sun, double lo_nm, double hi_nm) {
  if (!(lo_nm <= hi_nm)) throw std::invalid_argument("band_irradiance: lo_nm > hi_nm");
  // Trapezoids between lo, the table nodes strictly inside, and hi: exact for the interpolant.
  const auto& lam = sun.wavelengths_nm();
  double prev_l = lo_nm, prev_e = sun.irradiance(lo_nm);
  const double e_hi = sun.irradiance(hi_nm);
  double sum = 0;
  for (std::size_t k = 0; k < lam.size(); ++k) {
    if (!(lam[k] > lo_nm && lam[k] < hi_nm)) continue;
    sum += 0.5 * (prev_e + sun.values()[k]) * (lam[k] - prev_l);
    prev_l = lam[k];
    prev_e = sun.values()[k];
  }
  return sum + 0.5 * (prev_e + e_hi) * (hi_nm - prev_l);
}

// ---------------------------------------------------------------------------------------------

double filter_centre_nm(const calib::FilterParams& f, double aoi_rad) {
  const double s = std::sin(aoi_rad);
  return centre_from_sin2(f, s * s);
}

double filter_shape(calib::FilterShape shape, int order, double u) {
  const double x2 = 4 * u * u;  // (2u)^2
  double p = 1;                 // (2u)^(2m)
  for (int i = 0; i < order; ++i) p *= x2;
  switch (shape) {
    case calib::FilterShape::butterworth: return 1.0 / (1.0 + p);
    case calib::FilterShape::super_gaussian: return std::exp(-std::log(2.0) * p);
  }
  return 0;
}

double filter_transmission(const calib::FilterParams& f, double wavelength_nm, double aoi_rad) {
  const double s = std::sin(aoi_rad);
  return transmission_from_sin2(f, wavelength_nm, s * s);
}

double marginal_half_angle(double f_number) { return std::atan(1.0 / (2.0 * f_number)); }

double cone_averaged_transmission(const calib::FilterParams& f, double wavelength_nm,
                                  double chief_angle_rad, double half_cone_rad) {
  return cone_average([&](double sin2) { return transmission_from_sin2(f, wavelength_nm, sin2); },
                      chief_angle_rad, half_cone_rad);
}

double chief_ray_angle(const calib::CameraIntrinsics& cam, bool telecentric,
                       const Eigen::Vector2d& pixel) {
  if (telecentric) return 0.0;
  const Eigen::Vector3d ray = calib::unproject(cam, pixel);
  return std::atan(ray.head<2>().norm());
}

// ---------------------------------------------------------------------------------------------

double in_band_irradiance(const SolarSpectrum& sun, const calib::FilterParams& f, double aoi_rad) {
  const double s = std::sin(aoi_rad);
  return in_band_from_sin2(sun, f, s * s);
}

double cone_averaged_in_band_irradiance(const SolarSpectrum& sun, const calib::FilterParams& f,
                                        double chief_angle_rad, double half_cone_rad) {
  return cone_average([&](double sin2) { return in_band_from_sin2(sun, f, sin2); },
                      chief_angle_rad, half_cone_rad);
}

double lens_transmission(const calib::RigDefinition& rig) {
  return rig.transmission / rig.filter.peak_transmission;
}

// ---------------------------------------------------------------------------------------------

double laser_wavelength_nm(const calib::RigDefinition& rig) {
  return rig.projector.wavelength_m * 1e9 + rig.laser.wavelength_drift_nm;
}

namespace {
double laser_factor_at(const calib::RigDefinition& rig, double chief_angle_rad) {
  return cone_averaged_transmission(rig.filter, laser_wavelength_nm(rig), chief_angle_rad,
                                    marginal_half_angle(rig.f_number)) /
         rig.filter.peak_transmission;
}
}  // namespace

double laser_filter_factor(const calib::RigDefinition& rig, const calib::CameraIntrinsics& cam,
                           const Eigen::Vector2d& pixel) {
  return laser_factor_at(rig, chief_ray_angle(cam, rig.telecentric, pixel));
}

ImageF laser_filter_factor_map(const calib::RigDefinition& rig, const calib::CameraIntrinsics& cam) {
  ImageF out(cam.width, cam.height);
  if (rig.telecentric) {
    std::fill(out.data.begin(), out.data.end(), float(laser_factor_at(rig, 0.0)));
    return out;
  }
  Image<double> chief(cam.width, cam.height);
  double max_angle = 0;
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      chief(x, y) = chief_ray_angle(cam, false, Eigen::Vector2d(x, y));
      max_angle = std::max(max_angle, chief(x, y));
    }
  // Linear interpolation in a table over [0, max_angle]; the factor is smooth in the angle.
  constexpr int kTable = 1024;
  const double step = max_angle > 0 ? max_angle / (kTable - 1) : 1.0;
  std::vector<double> table(kTable);
  for (int i = 0; i < kTable; ++i) table[std::size_t(i)] = laser_factor_at(rig, i * step);
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      const double q = std::min(chief(x, y) / step, double(kTable - 1));
      const int i = std::min(int(q), kTable - 2);
      const double t = q - i;
      out(x, y) = float((1 - t) * table[std::size_t(i)] + t * table[std::size_t(i) + 1]);
    }
  return out;
}

double coherence_visibility(const calib::LaserParams& laser, double path_difference_m) {
  return std::exp(-std::fabs(path_difference_m) / laser.coherence_length_m);
}

}  // namespace sltwin::sim
