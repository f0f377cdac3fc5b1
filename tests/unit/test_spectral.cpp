// Spectral radiometry and the EMVA 1288 sensor extras, checked against closed forms and
// independent quadratures (PHYSICS.md, "Sunlight and the 4 nm filter", "Sensor: EMVA 1288").
#include <catch2/catch.hpp>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "sltwin/calib/rig.h"
#include "sltwin/core/error.h"
#include "sltwin/core/rng.h"
#include "sltwin/materials/brdf.h"
#include "sltwin/sim/sensor.h"
#include "sltwin/sim/spectral.h"
#include "sltwin/calib/camera.h"
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"

using namespace sltwin;
using namespace sltwin::sim;
namespace fs = std::filesystem;

namespace {

const std::string kProto = std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml";
constexpr double kDeg = M_PI / 180.0;

fs::path tmp_dir() {
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / "spectral";
  fs::create_directories(p);
  return p;
}

void write_file(const fs::path& p, const std::string& text) {
  std::ofstream(p) << text;
}

// The test's own reading of the ASTM table: column `name` against wavelength, no validation.
std::vector<std::pair<double, double>> read_table(const std::string& name) {
  std::ifstream in(default_solar_spectrum_path());
  std::string line;
  std::vector<std::string> header;
  std::vector<std::pair<double, double>> out;
  int col = -1;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    if (header.empty()) {
      header = cells;
      for (int i = 0; i < int(cells.size()); ++i)
        if (cells[i] == name) col = i;
      continue;
    }
    out.emplace_back(std::stod(cells[0]), std::stod(cells[std::size_t(col)]));
  }
  REQUIRE(col > 0);
  return out;
}

double table_interp(const std::vector<std::pair<double, double>>& t, double l) {
  for (std::size_t k = 0; k + 1 < t.size(); ++k)
    if (l <= t[k + 1].first) {
      const double a = (l - t[k].first) / (t[k + 1].first - t[k].first);
      return t[k].second + a * (t[k + 1].second - t[k].second);
    }
  return t.back().second;
}

// The filter model written out again, independently of spectral.cpp.
double ref_centre(const calib::FilterParams& f, double aoi) {
  return f.centre_nm * std::sqrt(1 - std::pow(std::sin(aoi) / f.n_eff, 2));
}
double ref_transmission(const calib::FilterParams& f, double l, double aoi) {
  const double x = 2 * (l - ref_centre(f, aoi)) / f.fwhm_nm;
  const double shape = f.shape == calib::FilterShape::butterworth
                           ? 1 / (1 + std::pow(x * x, f.order))
                           : std::exp(-std::log(2.0) * std::pow(x * x, f.order));
  return std::max(f.peak_transmission * shape, std::pow(10.0, -f.blocking_od));
}

// Brute force: a fine Cartesian grid over the disc of ray directions (tangent plane), the AOI of
// each ray from its direction vector.
double ref_cone_average(const calib::FilterParams& f, double l, double chief, double half) {
  const int n = 1201;
  const double c = std::tan(chief), a = std::tan(half);
  double sum = 0;
  long count = 0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const double u = a * (2 * (i + 0.5) / n - 1), v = a * (2 * (j + 0.5) / n - 1);
      if (u * u + v * v > a * a) continue;
      const Eigen::Vector3d d(c + u, v, 1);
      sum += ref_transmission(f, l, std::acos(d.z() / d.norm()));
      ++count;
    }
  return sum / double(count);
}

// Writes a copy of the prototype rig with an edit applied; the pattern file stays absolute.
std::string rig_variant(const std::string& name, const std::function<void(YAML::Node&)>& edit) {
  YAML::Node root = YAML::LoadFile(kProto);
  root["projector"]["patterns"] = std::string(SLTWIN_DATA_DIR) + "/calib/prototype_patterns.json";
  edit(root);
  YAML::Emitter em;
  em << root;
  const fs::path p = tmp_dir() / (name + ".yaml");
  write_file(p, em.c_str());
  return p.string();
}

// Loads a rig variant that must fail, and returns the error's field.
std::string failing_field(const std::string& name, const std::function<void(YAML::Node&)>& edit) {
  const std::string p = rig_variant(name, edit);
  try {
    calib::load_rig(p);
  } catch (const InputError& e) {
    INFO(e.what());
    return e.field();
  }
  FAIL("loading " << p << " did not fail");
  return "";
}

}  // namespace

// ---------------------------------------------------------------------------------------------

TEST_CASE("solar spectrum: ASTM G173-03 in-band irradiance at 808-812 nm") {
  const SolarSpectrum am0 = load_solar_spectrum(SolarSpectrumKind::am0);
  const SolarSpectrum am15 = load_solar_spectrum(SolarSpectrumKind::am1_5g);
  CHECK(am0.min_nm() == 780);
  CHECK(am0.max_nm() == 840);
  // Table values at 810 nm, and linear interpolation between nodes.
  CHECK(am0.irradiance(810) == Approx(1.11).epsilon(1e-12));
  CHECK(am15.irradiance(810) == Approx(1.0559).epsilon(1e-12));
  CHECK(am0.irradiance(809.25) == Approx(0.75 * 1.098 + 0.25 * 1.11).epsilon(1e-12));
  CHECK_THROWS_AS(am0.irradiance(779.9), std::out_of_range);
  // PHYSICS.md: about 1.11 W/m^2/nm -> 4.44 W/m^2 (AM0), 1.055 -> 4.22 W/m^2 (AM1.5G).
  const double e0 = band_irradiance(am0, 808, 812), e15 = band_irradiance(am15, 808, 812);
  INFO("in-band 808-812 nm: AM0 " << e0 << " W/m^2, AM1.5G " << e15 << " W/m^2");
  CHECK(e0 == Approx(4.44).epsilon(0.01));
  CHECK(e15 == Approx(4.22).epsilon(0.01));
  // The band integral is exact for the interpolant: a sub-band at a non-node bound.
  CHECK(band_irradiance(am0, 809.5, 810) == Approx(0.25 * (1.104 + 1.11)).epsilon(1e-12));
  CHECK(solar_spectrum_from_name("AM1.5G") == SolarSpectrumKind::am1_5g);
  CHECK(solar_spectrum_from_name("am0") == SolarSpectrumKind::am0);
  CHECK_FALSE(solar_spectrum_from_name("AM2").has_value());
}

TEST_CASE("solar spectrum: a bad file or column is an InputError naming it") {
  const fs::path dir = tmp_dir();
  auto field_of = [](SolarSpectrumKind k, const fs::path& p) -> std::string {
    try {
      load_solar_spectrum(k, p.string());
    } catch (const InputError& e) {
      INFO(e.what());
      return e.field().empty() ? "<none>" : e.field();
    }
    return "";
  };
  CHECK(field_of(SolarSpectrumKind::am0, dir / "absent.csv") == "<none>");
  write_file(dir / "no_global.csv", "# c\nwavelength_nm,extraterrestrial\n800,1.1\n801,1.2\n");
  CHECK(field_of(SolarSpectrumKind::am1_5g, dir / "no_global.csv") == "global_tilt");
  CHECK(field_of(SolarSpectrumKind::am0, dir / "no_global.csv").empty());  // AM0 loads
  write_file(dir / "nan.csv", "wavelength_nm,extraterrestrial,global_tilt\n800,1.1,1.0\n801,x,1.0\n");
  CHECK(field_of(SolarSpectrumKind::am0, dir / "nan.csv") == "extraterrestrial");
  write_file(dir / "order.csv", "wavelength_nm,extraterrestrial,global_tilt\n800,1.1,1.0\n800,1.2,1.0\n");
  CHECK(field_of(SolarSpectrumKind::am0, dir / "order.csv") == "wavelength_nm");
  write_file(dir / "negative.csv", "wavelength_nm,extraterrestrial,global_tilt\n800,1.1,-1\n801,1.2,1.0\n");
  CHECK(field_of(SolarSpectrumKind::am1_5g, dir / "negative.csv") == "global_tilt");
}

TEST_CASE("sun through the filter: in-band irradiance against an independent quadrature") {
  const calib::RigDefinition rig = calib::load_rig(kProto);
  const calib::FilterParams& f = rig.filter;
  REQUIRE(f.shape == calib::FilterShape::butterworth);
  for (const auto& [kind, column] : {std::pair{SolarSpectrumKind::am0, "extraterrestrial"},
                                     std::pair{SolarSpectrumKind::am1_5g, "global_tilt"}}) {
    const SolarSpectrum sun = load_solar_spectrum(kind);
    const auto table = read_table(column);
    for (double aoi : {0.0, 10 * kDeg}) {
      // Trapezoid rule on a 0.001 nm grid over the file's range.
      const double h = 1e-3;
      const int n = int(std::lround((table.back().first - table.front().first) / h));
      double ref = 0;
      for (int i = 0; i <= n; ++i) {
        const double l = table.front().first + i * h;
        ref += (i == 0 || i == n ? 0.5 : 1.0) * h * table_interp(table, l) * ref_transmission(f, l, aoi);
      }
      const double got = in_band_irradiance(sun, f, aoi);
      INFO(solar_spectrum_name(kind) << " aoi " << aoi / kDeg << " deg: " << got << " vs " << ref);
      CHECK(got == Approx(ref).epsilon(0.02));
      CHECK(got == Approx(ref).epsilon(1e-4));  // the quadratures agree far better than 2 %
    }
    // An ideal 4 nm box at T_peak gives 4 E(810) T_peak. The 4-cavity Butterworth curve has an
    // equivalent width of FWHM (pi / 2m) / sin(pi / 2m) = 1.026 FWHM, plus the OD4 floor.
    const double filtered = in_band_irradiance(sun, f, 0.0);
    const double box = f.fwhm_nm * sun.irradiance(810) * f.peak_transmission;
    const double m = f.order;
    const double eq_width = f.fwhm_nm * (M_PI / (2 * m)) / std::sin(M_PI / (2 * m));
    INFO(solar_spectrum_name(kind) << " through the filter at normal incidence: " << filtered
                                   << " W/m^2; 4 E(810) T_peak = " << box << " (ratio "
                                   << filtered / box << ")");
    CHECK(filtered == Approx(box).epsilon(0.05));
    CHECK(filtered == Approx(sun.irradiance(810) * f.peak_transmission * eq_width).epsilon(0.02));
    // A wrong (single-cavity, Lorentzian) shape would be far off: 1.57 FWHM.
    calib::FilterParams lorentz = f;
    lorentz.order = 1;
    CHECK(in_band_irradiance(sun, lorentz, 0.0) > 1.3 * box);
  }
  // Through the f/5.6 cone at the image centre, the sun's in-band part changes little.
  const SolarSpectrum am0 = load_solar_spectrum(SolarSpectrumKind::am0);
  const double cone = cone_averaged_in_band_irradiance(am0, f, 0.0, marginal_half_angle(rig.f_number));
  CHECK(cone == Approx(in_band_irradiance(am0, f, 0.0)).epsilon(0.02));
}

TEST_CASE("filter: the centre follows the thin-film angle shift") {
  const calib::RigDefinition rig = calib::load_rig(kProto);
  const calib::FilterParams& f = rig.filter;
  for (double deg : {0.0, 3.0, 7.5, 12.6, 20.0, 40.0})
    CHECK(filter_centre_nm(f, deg * kDeg) ==
          Approx(f.centre_nm * std::sqrt(1 - std::pow(std::sin(deg * kDeg), 2) / (f.n_eff * f.n_eff)))
              .epsilon(1e-14));
  // PHYSICS.md: -4.8 nm at 12.6 deg. That statement alone gives n_eff; the default agrees.
  const double shift = filter_centre_nm(f, 12.6 * kDeg) - f.centre_nm;
  INFO("filter shift at 12.6 deg: " << shift << " nm (n_eff " << f.n_eff << ")");
  CHECK(shift == Approx(-4.8).margin(0.1));
  const double n_derived = std::sin(12.6 * kDeg) / std::sqrt(1 - std::pow(1 - 4.8 / 810, 2));
  CHECK(n_derived == Approx(2.0067).margin(1e-3));
  CHECK(f.n_eff == Approx(n_derived).margin(0.02));
  // The shift scales with 1/n_eff^2 at small angles: a wrong index would miss it.
  calib::FilterParams low = f;
  low.n_eff = 1.5;
  CHECK(filter_centre_nm(low, 12.6 * kDeg) - f.centre_nm < -8.0);
}

TEST_CASE("filter: exact FWHM, and transmission at the laser line against angle") {
  const calib::RigDefinition rig = calib::load_rig(kProto);
  for (auto shape : {calib::FilterShape::butterworth, calib::FilterShape::super_gaussian})
    for (int m = 1; m <= 6; ++m) {
      calib::FilterParams f = rig.filter;
      f.shape = shape;
      f.order = m;
      const double lc = filter_centre_nm(f, 0.0);
      CHECK(filter_transmission(f, lc, 0.0) == Approx(f.peak_transmission).epsilon(1e-14));
      CHECK(filter_transmission(f, lc + 0.5 * f.fwhm_nm, 0.0) == Approx(0.5 * f.peak_transmission).epsilon(1e-12));
      CHECK(filter_transmission(f, lc - 0.5 * f.fwhm_nm, 0.0) == Approx(0.5 * f.peak_transmission).epsilon(1e-12));
      CHECK(filter_transmission(f, lc + 30, 0.0) == Approx(ref_transmission(f, lc + 30, 0.0)).epsilon(1e-12));
      if (m >= 3)  // far out of band only the blocking floor is left
        CHECK(filter_transmission(f, lc + 30, 0.0) == Approx(std::pow(10.0, -f.blocking_od)).epsilon(1e-12));
    }
  const calib::FilterParams& f = rig.filter;
  const double laser = laser_wavelength_nm(rig);
  double prev = 2;
  for (double deg = 0; deg <= 15.0; deg += 0.25) {
    const double t = filter_transmission(f, laser, deg * kDeg);
    CHECK(t == Approx(ref_transmission(f, laser, deg * kDeg)).epsilon(1e-12));
    CHECK(t <= prev);  // the band walks away from the line monotonically
    prev = t;
  }
  // Half power where the centre has moved by FWHM/2: sin(theta) = n_eff sqrt(1 - (1 - w/2l0)^2).
  const double half = std::asin(f.n_eff * std::sqrt(1 - std::pow(1 - 0.5 * f.fwhm_nm / f.centre_nm, 2)));
  INFO("laser at half transmission for a chief ray of " << half / kDeg << " deg");
  CHECK(filter_transmission(f, f.centre_nm, half) == Approx(0.5 * f.peak_transmission).epsilon(1e-9));
  // At 12.6 deg the laser falls outside the band (PHYSICS.md).
  CHECK(filter_transmission(f, laser, 12.6 * kDeg) < 0.01 * f.peak_transmission);
}

TEST_CASE("filter: cone-averaged transmission matches brute force over the aperture disc") {
  const calib::RigDefinition rig = calib::load_rig(kProto);
  const calib::FilterParams& f = rig.filter;
  const double cone = marginal_half_angle(rig.f_number);
  CHECK(cone / kDeg == Approx(std::atan(1 / (2 * 5.6)) / kDeg).epsilon(1e-12));
  CHECK(cone / kDeg == Approx(5.1).margin(0.01));
  const double corner = std::atan(250 * std::sqrt(2.0) / rig.left.fx);
  double worst = 0;
  for (double chief : {0.0, 4 * kDeg, 8 * kDeg, corner})
    for (double l : {810.0, 811.5, 808.0}) {
      const double got = cone_averaged_transmission(f, l, chief, cone);
      const double ref = ref_cone_average(f, l, chief, cone);
      INFO("chief " << chief / kDeg << " deg, lambda " << l << ": " << got << " vs " << ref);
      CHECK(std::fabs(got - ref) < 1e-3);
      worst = std::max(worst, std::fabs(got - ref));
    }
  INFO("cone average vs brute force: worst |difference| " << worst);
  CHECK(worst < 1e-4);  // the quadrature is far better than the 1e-3 asked for
  // At a normal chief ray the cone shifts the band a little (mean sin^2 = tan^2(cone)/2 in the
  // paraxial limit): the laser sees slightly less than the peak.
  const double t0 = cone_averaged_transmission(f, 810.0, 0.0, cone);
  INFO("cone-averaged T at a normal chief ray: " << t0 << " (T_peak " << f.peak_transmission << ")");
  CHECK(t0 < f.peak_transmission);
  CHECK(t0 > 0.99 * f.peak_transmission);
  // A zero cone is the single ray.
  CHECK(cone_averaged_transmission(f, 811.0, 6 * kDeg, 0.0) == Approx(filter_transmission(f, 811.0, 6 * kDeg)));
}

TEST_CASE("laser filter factor: telecentric against non-telecentric lens") {
  calib::RigDefinition rig = calib::load_rig(kProto);
  REQUIRE(rig.telecentric);  // the paper's lens
  const calib::CameraIntrinsics& cam = rig.left;
  const Eigen::Vector2d centre(cam.cx, cam.cy), corner(-0.5, -0.5);
  CHECK(chief_ray_angle(cam, true, corner) == 0.0);
  // Non-telecentric: the field angle, about atan(250 sqrt 2 / 1899) = 10.5 deg at the corner.
  CHECK(chief_ray_angle(cam, false, centre) == Approx(0.0).margin(1e-9));
  CHECK(chief_ray_angle(cam, false, corner) / kDeg == Approx(10.5).margin(0.3));

  const double tele_c = laser_filter_factor(rig, cam, centre), tele_e = laser_filter_factor(rig, cam, corner);
  rig.telecentric = false;
  const double non_c = laser_filter_factor(rig, cam, centre), non_e = laser_filter_factor(rig, cam, corner);
  INFO("laser filter factor centre/corner: telecentric " << tele_c << " / " << tele_e << " (ratio "
       << tele_e / tele_c << "), non-telecentric " << non_c << " / " << non_e << " (ratio "
       << non_e / non_c << ")");
  CHECK(tele_c == Approx(cone_averaged_transmission(rig.filter, 810, 0, marginal_half_angle(5.6)) / 0.9));
  CHECK(tele_e / tele_c >= 0.95);
  CHECK(non_c == Approx(tele_c).epsilon(1e-9));
  CHECK(non_e / non_c < 0.5);
  // The non-telecentric falloff is monotone along the diagonal.
  double prev = 2;
  for (int i = 0; i <= 10; ++i) {
    const Eigen::Vector2d p = centre + (corner - centre) * (i / 10.0);
    const double v = laser_filter_factor(rig, cam, p);
    CHECK(v <= prev + 1e-12);
    prev = v;
  }
  // The tabulated map equals the direct evaluation.
  const ImageF map = laser_filter_factor_map(rig, cam);
  REQUIRE(map.same_size(cam.width, cam.height));
  double worst = 0;
  for (int y = 0; y < cam.height; y += 37)
    for (int x = 0; x < cam.width; x += 41)
      worst = std::max(worst, std::fabs(map(x, y) - laser_filter_factor(rig, cam, Eigen::Vector2d(x, y))));
  CHECK(worst < 1e-5);
  rig.telecentric = true;
  const ImageF tmap = laser_filter_factor_map(rig, cam);
  CHECK(tmap(0, 0) == Approx(tele_c).epsilon(1e-6));

  // Wavelength drift: +2 nm puts the line near the upper band edge, shifted once more by the cone.
  rig.laser.wavelength_drift_nm = 2.0;
  CHECK(laser_wavelength_nm(rig) == Approx(812.0));
  const double drifted = laser_filter_factor(rig, cam, centre);
  INFO("laser filter factor at the centre with +2 nm drift: " << drifted);
  CHECK(drifted == Approx(cone_averaged_transmission(rig.filter, 812, 0, marginal_half_angle(5.6)) / 0.9));
  CHECK(drifted < 0.5);
  // How the renderer combines it: lens alone x filter = rig.transmission x factor.
  CHECK(lens_transmission(rig) * rig.filter.peak_transmission == Approx(rig.transmission));
}

TEST_CASE("laser coherence length: fringe visibility against path difference") {
  calib::RigDefinition rig = calib::load_rig(kProto);
  CHECK(coherence_visibility(rig.laser, 0.0) == 1.0);
  CHECK(coherence_visibility(rig.laser, rig.laser.coherence_length_m) == Approx(std::exp(-1.0)));
  CHECK(coherence_visibility(rig.laser, -0.5 * rig.laser.coherence_length_m) == Approx(std::exp(-0.5)));
  // In the projector the arms differ by the source separation times the sine of the field
  // angle plus the piston: micrometres, negligible for the TEC-stabilised diode (PHYSICS.md).
  const double dl = rig.projector.separation_m(rig.projector.max_tilt_mrad * 1e-3) * std::sin(10 * kDeg) + 1e-6;
  CHECK(coherence_visibility(rig.laser, dl) > 0.99999);
  rig.laser.coherence_length_m = 1e-5;  // a multimode diode would wash the fringes out
  CHECK(coherence_visibility(rig.laser, dl) < 0.5);
}

// ---------------------------------------------------------------------------------------------

TEST_CASE("sensor: the photon-transfer curve gives back gain and read noise (EMVA 1288)") {
  const calib::RigDefinition rig = calib::load_rig(kProto);
  calib::SensorParams s = rig.sensor;
  REQUIRE(s.prnu_percent == 0);
  REQUIRE(s.dsnu_e == 0);
  const int W = 256, H = 256, levels = 12;
  const double t = 10e-3;
  // Mean and temporal variance of one flat-field pair (EMVA 1288 4.0: the variance from the
  // difference of the two frames, which cancels any fixed pattern).
  auto pair_stats = [&](int level, double photo_e) {
    double sum = 0, sum_d = 0, sum_d2 = 0;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        Rng a(hash_coords({7, std::uint64_t(level), 0, std::uint64_t(y), std::uint64_t(x)}));
        Rng b(hash_coords({7, std::uint64_t(level), 1, std::uint64_t(y), std::uint64_t(x)}));
        const double ya = expose_pixel(s, photo_e / t, t, a), yb = expose_pixel(s, photo_e / t, t, b);
        sum += ya + yb;
        sum_d += ya - yb;
        sum_d2 += (ya - yb) * (ya - yb);
      }
    const double n = double(W) * H;
    const double mean_d = sum_d / n;
    return std::pair{sum / (2 * n), 0.5 * (sum_d2 / n - mean_d * mean_d)};
  };
  const auto [mu_dark, var_dark] = pair_stats(0, 0.0);
  // Levels up to 70 % of saturation; K is the slope of (var - var_dark) against (mu - mu_dark),
  // a regression through the origin.
  double sxy = 0, sxx = 0;
  for (int i = 1; i < levels; ++i) {
    const auto [mu, var] = pair_stats(i, 0.7 * s.full_well_e * i / (levels - 1));
    sxy += (mu - mu_dark) * (var - var_dark);
    sxx += (mu - mu_dark) * (mu - mu_dark);
  }
  const double K = sxy / sxx;
  // Dark temporal noise sigma_d^2 = (var_dark - 1/12) / K^2 (quantisation removed); it holds the
  // dark current's shot noise, mu_e.dark = (mu_dark - black) / K, and the read noise.
  const double sigma_d2 = (var_dark - 1.0 / 12.0) / (K * K);
  const double read = std::sqrt(sigma_d2 - (mu_dark - s.black_level_dn) / K);
  INFO("PTC: K " << K << " DN/e- (set " << s.gain_dn_per_e << "), read noise " << read << " e- (set "
                 << s.read_noise_e << ")");
  CHECK(K == Approx(s.gain_dn_per_e).epsilon(0.03));
  CHECK(read == Approx(s.read_noise_e).epsilon(0.03));
}

TEST_CASE("sensor: PRNU and DSNU are a frozen fixed pattern, recovered from flat frames") {
  const calib::RigDefinition rig = calib::load_rig(kProto);
  const int W = 200, H = 200, L = 16;
  const double t = 10e-3;
  const double n = double(W) * H;
  double prev_var = 0;
  for (double prnu : {0.5, 1.0, 2.0}) {
    calib::SensorParams s = rig.sensor;
    s.prnu_percent = prnu;
    s.dsnu_e = 5.0;
    // EMVA 1288 4.0, spatial non-uniformity: average L frames, subtract the residual temporal
    // variance sigma_y^2 / L from the spatial variance, then
    // PRNU = sqrt(s_y^2 - s_y.dark^2) / (mu_y - mu_y.dark) and DSNU = s_y.dark / K.
    auto spatial = [&](double photo_e, int tag) {
      std::vector<double> avg(std::size_t(W) * H, 0.0);
      double d_sum = 0, d2_sum = 0;
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
          const PixelFpn fpn = pixel_fpn(s, 0, x, y);
          double y0 = 0;
          for (int k = 0; k < L; ++k) {
            Rng rng(hash_coords({11, std::uint64_t(tag), std::uint64_t(k), std::uint64_t(y), std::uint64_t(x)}));
            const double v = expose_pixel(s, photo_e / t, t, rng, fpn);
            avg[std::size_t(y) * W + x] += v / L;
            if (k == 0) y0 = v;
            if (k == 1) {
              d_sum += y0 - v;
              d2_sum += (y0 - v) * (y0 - v);
            }
          }
        }
      double mu = 0, var = 0;
      for (double v : avg) mu += v / n;
      for (double v : avg) var += (v - mu) * (v - mu) / (n - 1);
      const double temporal = 0.5 * (d2_sum / n - std::pow(d_sum / n, 2));
      return std::pair{mu, var - temporal / L};
    };
    const auto [mu_dark, s2_dark] = spatial(0.0, 0);
    const auto [mu, s2] = spatial(0.5 * s.full_well_e, 1);
    const double prnu_got = 100 * std::sqrt(s2 - s2_dark) / (mu - mu_dark);
    const double dsnu_got = std::sqrt(s2_dark) / s.gain_dn_per_e;
    INFO("PRNU set " << prnu << " %: recovered " << prnu_got << " %, DSNU recovered " << dsnu_got
                     << " e- (set " << s.dsnu_e << "), spatial variance " << s2 << " DN^2");
    CHECK(prnu_got == Approx(prnu).epsilon(0.10));
    CHECK(dsnu_got == Approx(s.dsnu_e).epsilon(0.10));
    CHECK(s2 > prev_var);  // grows with PRNU
    prev_var = s2;
  }

  // Frozen: the same map on every call; the two cameras have independent maps.
  calib::SensorParams s = rig.sensor;
  s.prnu_percent = 1.0;
  s.dsnu_e = 3.0;
  double s01 = 0, s00 = 0, s11 = 0, sg = 0;
  bool same = true, differ = false;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const PixelFpn a = pixel_fpn(s, 0, x, y), a2 = pixel_fpn(s, 0, x, y), b = pixel_fpn(s, 1, x, y);
      same = same && a.gain == a2.gain && a.offset_e == a2.offset_e;
      differ = differ || a.gain != b.gain;
      s01 += (a.gain - 1) * (b.gain - 1);
      s00 += (a.gain - 1) * (a.gain - 1);
      s11 += (b.gain - 1) * (b.gain - 1);
      sg += a.offset_e * a.offset_e;
    }
  CHECK(same);
  CHECK(differ);
  CHECK(std::fabs(s01 / std::sqrt(s00 * s11)) < 0.03);
  CHECK(100 * std::sqrt(s00 / n) == Approx(s.prnu_percent).epsilon(0.02));
  CHECK(std::sqrt(sg / n) == Approx(s.dsnu_e).epsilon(0.02));
}

TEST_CASE("sensor: without fixed pattern the exposure chain is unchanged") {
  const calib::RigDefinition rig = calib::load_rig(kProto);
  const calib::SensorParams& s = rig.sensor;
  const PixelFpn none = pixel_fpn(s, 1, 17, 23);
  CHECK(none.gain == 1.0);
  CHECK(none.offset_e == 0.0);
  for (double rate : {0.0, 1e4, 3e5, 2e6}) {
    for (int i = 0; i < 200; ++i) {
      Rng a(hash_coords({3, std::uint64_t(i)})), b(hash_coords({3, std::uint64_t(i)}));
      CHECK(expose_pixel(s, rate, 5e-3, a) == expose_pixel(s, rate, 5e-3, b, none));
    }
  }
  // The fixed pattern does enter: gain 1.1 on the signal without any noise.
  calib::SensorParams q = s;
  q.shot_noise = q.read_noise = false;
  q.dark_current_e_per_s = 0;
  Rng r(1);
  CHECK(expose_pixel(q, 1e5, 10e-3, r, PixelFpn{1.1, 0.0}) ==
        (unsigned short)std::nearbyint(q.black_level_dn + q.gain_dn_per_e * 1100));
  CHECK(expose_pixel(q, 0.0, 10e-3, r, PixelFpn{1.0, 20.0}) ==
        (unsigned short)std::nearbyint(q.black_level_dn + q.gain_dn_per_e * 20));
}

// ---------------------------------------------------------------------------------------------

TEST_CASE("rig: filter, lens, laser and fixed-pattern keys parse and are range-checked") {
  const calib::RigDefinition proto = calib::load_rig(kProto);
  // The prototype's values are the struct defaults: leaving the new keys out changes nothing.
  const calib::RigDefinition bare = calib::load_rig(rig_variant("bare", [](YAML::Node& r) {
    r.remove("filter");
    r.remove("laser");
    r["lens"].remove("telecentric");
    r["sensor"].remove("prnu_percent");
    r["sensor"].remove("dsnu_e");
  }));
  const calib::FilterParams def_f;
  const calib::LaserParams def_l;
  for (const calib::RigDefinition* r : {&proto, &bare}) {
    CHECK(r->transmission == 0.9);  // the renderer's fixed number, unchanged
    CHECK(r->telecentric);
    CHECK(r->filter.centre_nm == def_f.centre_nm);
    CHECK(r->filter.fwhm_nm == def_f.fwhm_nm);
    CHECK(r->filter.n_eff == def_f.n_eff);
    CHECK(r->filter.peak_transmission == def_f.peak_transmission);
    CHECK(r->filter.shape == def_f.shape);
    CHECK(r->filter.order == def_f.order);
    CHECK(r->filter.blocking_od == def_f.blocking_od);
    CHECK(r->laser.wavelength_drift_nm == def_l.wavelength_drift_nm);
    CHECK(r->laser.coherence_length_m == def_l.coherence_length_m);
    CHECK(r->sensor.prnu_percent == 0);
    CHECK(r->sensor.dsnu_e == 0);
  }
  CHECK(laser_filter_factor(bare, bare.left, {0, 0}) == laser_filter_factor(proto, proto.left, {0, 0}));

  // Every key is read and reaches the model.
  const calib::RigDefinition v = calib::load_rig(rig_variant("custom", [](YAML::Node& r) {
    r["lens"]["telecentric"] = false;
    r["filter"]["centre_nm"] = 811.0;
    r["filter"]["fwhm_nm"] = 3.0;
    r["filter"]["n_eff"] = 1.8;
    r["filter"]["peak_transmission"] = 0.95;
    r["filter"]["shape"] = "super_gaussian";
    r["filter"]["order"] = 2;
    r["filter"]["blocking_od"] = 5.0;
    r["laser"]["wavelength_drift_nm"] = 0.7;
    r["laser"]["coherence_length_m"] = 0.2;
    r["sensor"]["prnu_percent"] = 1.5;
    r["sensor"]["dsnu_e"] = 4.0;
  }));
  CHECK_FALSE(v.telecentric);
  CHECK(v.filter.centre_nm == 811.0);
  CHECK(v.filter.fwhm_nm == 3.0);
  CHECK(v.filter.n_eff == 1.8);
  CHECK(v.filter.peak_transmission == 0.95);
  CHECK(v.filter.shape == calib::FilterShape::super_gaussian);
  CHECK(v.filter.order == 2);
  CHECK(v.filter.blocking_od == 5.0);
  CHECK(v.laser.wavelength_drift_nm == 0.7);
  CHECK(v.laser.coherence_length_m == 0.2);
  CHECK(v.sensor.prnu_percent == 1.5);
  CHECK(v.sensor.dsnu_e == 4.0);
  CHECK(laser_wavelength_nm(v) == Approx(810.7));
  CHECK(filter_transmission(v.filter, 811.0 + 1.5, 0.0) == Approx(0.475).epsilon(1e-12));
  CHECK(filter_transmission(v.filter, 850.0, 0.0) == Approx(1e-5).epsilon(1e-9));
  CHECK(coherence_visibility(v.laser, 0.2) == Approx(std::exp(-1.0)));
  CHECK(lens_transmission(v) == Approx(0.9 / 0.95));
  CHECK(pixel_fpn(v.sensor, 0, 3, 4).gain != 1.0);

  // A bad value fails with an error naming the key.
  CHECK(failing_field("bad_fwhm", [](YAML::Node& r) { r["filter"]["fwhm_nm"] = -1.0; }) == "filter.fwhm_nm");
  CHECK(failing_field("bad_centre", [](YAML::Node& r) { r["filter"]["centre_nm"] = 10.0; }) == "filter.centre_nm");
  CHECK(failing_field("bad_neff", [](YAML::Node& r) { r["filter"]["n_eff"] = 0.5; }) == "filter.n_eff");
  CHECK(failing_field("bad_peak", [](YAML::Node& r) { r["filter"]["peak_transmission"] = 1.2; }) ==
        "filter.peak_transmission");
  CHECK(failing_field("bad_shape", [](YAML::Node& r) { r["filter"]["shape"] = "box"; }) == "filter.shape");
  CHECK(failing_field("bad_order", [](YAML::Node& r) { r["filter"]["order"] = 0; }) == "filter.order");
  CHECK(failing_field("bad_od", [](YAML::Node& r) { r["filter"]["blocking_od"] = 0.1; }) == "filter.blocking_od");
  CHECK(failing_field("bad_key", [](YAML::Node& r) { r["filter"]["fwhm"] = 4.0; }) == "filter.fwhm");
  CHECK(failing_field("bad_tele", [](YAML::Node& r) { r["lens"]["telecentric"] = "maybe"; }) == "lens.telecentric");
  CHECK(failing_field("bad_drift", [](YAML::Node& r) { r["laser"]["wavelength_drift_nm"] = 80.0; }) ==
        "laser.wavelength_drift_nm");
  CHECK(failing_field("bad_coh", [](YAML::Node& r) { r["laser"]["coherence_length_m"] = 0.0; }) ==
        "laser.coherence_length_m");
  CHECK(failing_field("bad_prnu", [](YAML::Node& r) { r["sensor"]["prnu_percent"] = -1.0; }) ==
        "sensor.prnu_percent");
  CHECK(failing_field("bad_dsnu", [](YAML::Node& r) { r["sensor"]["dsnu_e"] = -2.0; }) == "sensor.dsnu_e");
  // lens.transmission holds the filter's peak, so it cannot exceed it.
  CHECK(failing_field("bad_lens_t", [](YAML::Node& r) { r["filter"]["peak_transmission"] = 0.8; }) ==
        "lens.transmission");
}

// A noise-free white Lambertian plane at 0.6 m on the prototype, with extra scene sections.
static scenes::Scene white_plane_scene(const std::string& name, const std::string& extra, int supersampling,
                                       const std::string& material = "white_panel", double yaw_deg = 0) {
  const fs::path dir = tmp_dir();
  fs::create_directories(dir);
  const fs::path p = dir / (name + ".yaml");
  std::ofstream(p) << "seed: 2\nrig:\n  camera: " << kProto << "\n"
                   << "sensor: {shot_noise: false, read_noise: false}\n" << extra
                   << "objects:\n  - {name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6], rotation_deg: [0, " << yaw_deg << ", 0]}, "
                      "material: " << material << "}\n"
                   << "render: {supersampling: " << supersampling << "}\n";
  return scenes::load_scene(p.string());
}

// The renderer's sun: a sunlit white Lambertian plane, seen on axis, against the closed form
// rate = (rho / pi) cos(theta_sun) E_in_band x (electrons per radiance, lens only) x cos^4.
TEST_CASE("rendered sun: in-band irradiance on a sunlit white plane matches spectrum x filter", "[physics]") {
  auto scene_file = [](const std::string& name, const std::string& extra) { return white_plane_scene(name, extra, 2); };
  const Eigen::Vector3d to_sun = Eigen::Vector3d(0.4, -0.3, -1.0).normalized();
  RenderOptions ro;
  ro.keep_signal = true;
  ro.progress = false;
  for (const char* spec : {"AM0", "AM1.5G"}) {
    INFO("spectrum " << spec);
    const auto lit = scene_file(std::string("sun_") + spec,
                                std::string("sun: {direction_to_sun: [0.4, -0.3, -1.0], spectrum: ") + spec + "}\n");
    const auto dark = scene_file("nosun", "");
    const RenderResult a = render(lit, ro), b = render(dark, ro);
    const calib::RigDefinition& rig = lit.rig;
    const SolarSpectrum sp = load_solar_spectrum(*solar_spectrum_from_name(spec));
    // Telecentric prototype: every pixel sees the filter through the on-axis cone.
    const double e_band = lens_transmission(rig) * cone_averaged_in_band_irradiance(sp, rig.filter, 0.0,
                                                                                      marginal_half_angle(rig.f_number));
    const double e_per_l = electrons_per_radiance(rig.sensor, rig.f_number, 1.0, rig.filter.centre_nm * 1e-9);
    const double rho = 0.70;  // materials/white_panel.yaml
    // The plane's normal faces the camera (-z); world = device frame; left camera nearly on axis.
    const double cos_sun = to_sun.dot(Eigen::Vector3d(0, 0, -1));
    double worst = 0;
    int n = 0;
    for (int y = 150; y < 350; y += 25)
      for (int x = 150; x < 350; x += 25) {
        const double measured = a.signal[0][0](x, y) - b.signal[0][0](x, y);
        const Eigen::Vector3d d = calib::unproject(rig.left, Eigen::Vector2d(x, y)).normalized();
        const double expect = rho / M_PI * cos_sun * e_band * e_per_l * std::pow(d.z(), 4);
        worst = std::max(worst, std::abs(measured / expect - 1));
        ++n;
      }
    INFO("worst relative difference " << worst << " over " << n << " pixels; in-band " << e_band << " W/m^2");
    CHECK(worst < 0.02);
    CHECK(e_band > 3.5);  // AM0 about 4.1, AM1.5G about 3.9 W/m^2 through the 4 nm filter
  }
}

// Ambient (Earth albedo) light: an isotropic radiance fraction * E_in_band / pi, unshadowed,
// reflected with each first hit's directional albedo. With the sun behind the plane only the
// ambient term is left: rho * fraction * E / pi for the white Lambertian plane, and for glossy
// paint the albedo from an independent quadrature of its BRDF (the renderer estimates it from
// 16 stratified BSDF samples per pixel).
TEST_CASE("rendered ambient light: a plane returns its directional albedo x fraction x E_in_band / pi", "[physics]") {
  RenderOptions ro;
  ro.keep_signal = true;
  ro.progress = false;
  const double fraction = 0.3;
  const std::string sun = "sun: {direction_to_sun: [0, 0, 1], ambient_fraction: 0.3}\n";  // behind the plane
  // The white panel and glossy white paint on axis; glossy black paint turned 75 degrees, whose
  // albedo is mostly its clear coat's Fresnel reflection and so depends on the view.
  const std::vector<std::pair<std::string, double>> cases{{"white_panel", 0}, {"glossy_white_paint", 0}, {"glossy_black_paint", 75}};
  for (const auto& [material, yaw] : cases) {
    INFO(material << " turned " << yaw << " deg");
    const std::string tag = material + "_" + std::to_string(int(yaw));
    const auto lit = white_plane_scene("ambient_" + tag, sun, 2, material, yaw);
    const auto dark = white_plane_scene("noambient_" + tag, "", 2, material, yaw);
    const RenderResult a = render(lit, ro), b = render(dark, ro);
    const calib::RigDefinition& rig = lit.rig;
    const SolarSpectrum sp = load_solar_spectrum(*solar_spectrum_from_name("AM0"));
    const double e_band = lens_transmission(rig) * cone_averaged_in_band_irradiance(sp, rig.filter, 0.0,
                                                                                      marginal_half_angle(rig.f_number));
    const double e_per_l = electrons_per_radiance(rig.sensor, rig.f_number, 1.0, rig.filter.centre_nm * 1e-9);
    // Directional albedo toward the camera at the centre pixel (left camera frame: the truth
    // normal, the reversed pixel ray), by midpoint quadrature of f cos over the hemisphere.
    const materials::Bsdf& bsdf = lit.materials[std::size_t(lit.objects[0].material_id - 1)].bsdf;
    const Eigen::Vector3d nrm(a.truth[0].nx(250, 250), a.truth[0].ny(250, 250), a.truth[0].nz(250, 250));
    const materials::Frame frame = materials::make_frame(nrm.normalized());
    const Eigen::Vector3d wo = -calib::unproject(rig.left, Eigen::Vector2d(250, 250)).normalized();
    INFO("cos(view) " << wo.dot(frame.n));
    auto quadrature_albedo = [&](const Eigen::Vector3d& view) {
      double sum = 0;
      const int nt = 400, np = 200;
      for (int i = 0; i < nt; ++i)
        for (int j = 0; j < np; ++j) {
          const double th = (i + 0.5) / nt * M_PI / 2, ph = (j + 0.5) / np * 2 * M_PI;
          const Eigen::Vector3d wi =
              std::sin(th) * (std::cos(ph) * frame.t + std::sin(ph) * frame.b) + std::cos(th) * frame.n;
          sum += materials::eval(bsdf, frame, wi, view) * std::cos(th) * std::sin(th) * (M_PI / 2 / nt) * (2 * M_PI / np);
        }
      return sum;
    };
    const double albedo = quadrature_albedo(wo);
    // Turned: a renderer that took the normal for the view would be off by far more than the
    // tolerance below.
    if (yaw != 0) CHECK(std::abs(albedo / quadrature_albedo(frame.n) - 1) > 0.2);
    double sum = 0, worst = 0;
    int n = 0;
    for (int y = 230; y < 270; y += 4)
      for (int x = 230; x < 270; x += 4) {
        const double measured = a.signal[0][0](x, y) - b.signal[0][0](x, y);
        const Eigen::Vector3d d = calib::unproject(rig.left, Eigen::Vector2d(x, y)).normalized();
        const double expect = albedo * fraction * e_band / M_PI * e_per_l * std::pow(d.z(), 4);
        sum += measured / expect;
        worst = std::max(worst, std::abs(measured / expect - 1));
        ++n;
      }
    INFO("albedo " << albedo << "; mean ratio " << sum / n << ", worst " << worst << " over " << n << " pixels");
    CHECK(sum / n == Approx(1.0).epsilon(0.01));
    // Per pixel, 16 samples are exact for the Lambertian panel. On the paints a pixel's
    // estimate is off by up to 2.5 % (white, on axis: the clear coat, F = 0.04, is picked in
    // about one sample of 16) and 14 % (black, 75 degrees: the coat's glossy lobe dominates);
    // the mean over the pixels is unbiased.
    CHECK(worst < (material == "white_panel" ? 0.01 : 0.2));
    if (material == "white_panel") CHECK(albedo == Approx(0.70).epsilon(1e-3));
  }
  // Out of range: a clear error naming the field.
  CHECK_THROWS_WITH(white_plane_scene("ambient_bad", "sun: {direction_to_sun: [0, 0, 1], ambient_fraction: 2}\n", 1),
                    Catch::Contains("sun.ambient_fraction"));
}

// Ambient light is not shadowed: a plate outside the view casts the sun's shadow over the
// image centre; there the sun's share is gone, and the ambient share is what it is in the open.
TEST_CASE("rendered ambient light is not shadowed; the sun is", "[physics]") {
  RenderOptions ro;
  ro.keep_signal = true;
  ro.progress = false;
  // Sun from the camera's side, 36.9 deg off axis. The plate (0.1 m, at z = 0.44 m and x = 0.12 m)
  // is outside the left camera's view (the right one sees its edge, in columns 455-499); its
  // shadow on the back plane (z = 0.6 m) is centred on x = 0.12 - 0.16 x 0.6 / 0.8 = 0 and spans
  // 0.1 m, columns 131-445 of the left image. Only the left image is read.
  // ambient < 0: no sun at all.
  auto scene = [&](const std::string& name, double ambient, bool plate) {
    const fs::path dir = tmp_dir();
    fs::create_directories(dir);
    const fs::path p = dir / (name + ".yaml");
    std::ofstream f(p);
    f << "seed: 2\nrig:\n  camera: " << kProto << "\n"
      << "sensor: {shot_noise: false, read_noise: false}\n";
    if (ambient >= 0) f << "sun: {direction_to_sun: [0.6, 0, -0.8], ambient_fraction: " << ambient << "}\n";
    f << "render: {supersampling: 1}\nobjects:\n"
      << "  - {name: back, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_panel}\n";
    if (plate)
      f << "  - {name: plate, type: plane, size: [0.1, 0.1], pose: {position: [0.12, 0, 0.44]}, material: black_paint}\n";
    f.close();
    return scenes::load_scene(p.string());
  };
  for (const bool plate : {false, true}) {
    INFO((plate ? "with" : "without") << " the plate");
    const std::string tag = plate ? "_plate" : "_open";
    const scenes::Scene lit = scene("shadow_sun" + tag, 0.0, plate);
    const RenderResult dark = render(scene("shadow_dark" + tag, -1, plate), ro), sun = render(lit, ro),
                       amb = render(scene("shadow_amb" + tag, 0.3, plate), ro);
    // Mean sun and ambient shares of the centre (the plate's shadow), and the sun's far from it.
    double sun_c = 0, amb_c = 0, sun_edge = 0;
    int n = 0, m = 0;
    for (int y = 235; y < 265; y += 3) {
      for (int x = 235; x < 265; x += 3, ++n) {
        sun_c += sun.signal[0][0](x, y) - dark.signal[0][0](x, y);
        amb_c += amb.signal[0][0](x, y) - sun.signal[0][0](x, y);
      }
      for (int x = 10; x < 40; x += 3, ++m) sun_edge += sun.signal[0][0](x, y) - dark.signal[0][0](x, y);
    }
    sun_c /= n;
    amb_c /= n;
    sun_edge /= m;
    // The ambient share: directional albedo (0.70, Lambertian) x fraction x E_in_band / pi.
    const calib::RigDefinition& rig = lit.rig;
    const SolarSpectrum sp = load_solar_spectrum(*solar_spectrum_from_name("AM0"));
    const double e_band = lens_transmission(rig) * cone_averaged_in_band_irradiance(sp, rig.filter, 0.0,
                                                                                      marginal_half_angle(rig.f_number));
    const double e_per_l = electrons_per_radiance(rig.sensor, rig.f_number, 1.0, rig.filter.centre_nm * 1e-9);
    const double amb_expect = 0.70 * 0.3 * e_band / M_PI * e_per_l;  // cos^4 within 1e-4 at the centre
    const double sun_expect = 0.70 / M_PI * 0.8 * e_band * e_per_l;
    INFO("centre: sun share " << sun_c << " (open plane: " << sun_expect << "), ambient share " << amb_c << " ("
                              << amb_expect << "); sun share far from the shadow " << sun_edge);
    CHECK(amb_c == Approx(amb_expect).epsilon(0.01));  // not shadowed, with or without the plate
    CHECK(sun_edge > 0.95 * sun_expect);
    if (plate) {
      // The shadow takes the whole direct share; what is left (6.6e-4 of it) is the Airy PSF's
      // tail from the sunlit plane beyond the shadow's edge, 104 px from the sampled box.
      CHECK(std::abs(sun_c) < 2e-3 * sun_expect);
    } else {
      CHECK(sun_c == Approx(sun_expect).epsilon(0.01));
    }
  }
}

// The laser drift moves the line in every pixel's filter cone: the rendered laser signal scales
// with the filter factor, and the fringes with the wavenumber.
TEST_CASE("rendered laser drift: the signal follows the filter factor at the drifted line", "[physics]") {
  auto scene_file = [](const std::string& name, const std::string& extra) { return white_plane_scene(name, extra, 1); };
  RenderOptions ro;
  ro.keep_signal = true;
  ro.progress = false;
  const auto nominal = scene_file("drift0", "");
  const auto drifted = scene_file("drift2", "laser: {wavelength_drift_nm: 2.0}\n");
  const RenderResult a = render(nominal, ro), b = render(drifted, ro);
  const Eigen::Vector2d c(250, 250);
  const double fa = laser_filter_factor(nominal.rig, nominal.rig.left, c);
  const double fb = laser_filter_factor(drifted.rig, drifted.rig.left, c);
  // Mean over the three phase steps of the first frequency removes the fringes; the photon
  // energy changes by 810/812 as well.
  auto mean3 = [&](const RenderResult& r) {
    return (r.signal[0][0](250, 250) + r.signal[0][1](250, 250) + r.signal[0][2](250, 250)) / 3.0;
  };
  const double expect = fb / fa * (812.0 / 810.0);
  INFO("signal ratio " << mean3(b) / mean3(a) << ", expected " << expect);
  CHECK(mean3(b) / mean3(a) == Approx(expect).epsilon(0.01));
  CHECK(expect < 0.5);  // 2 nm pushes the line out of the blue-shifted cone
  CHECK(b.meta.wavelength_m == Approx(812e-9).epsilon(1e-9));
}
