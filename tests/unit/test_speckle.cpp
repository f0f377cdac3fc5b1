// Laser speckle statistics against Goodman's closed forms (PHYSICS.md, "Laser speckle"). The
// module-level cases use the renderer's own pieces (micro-height field, path phases, pupil
// filter) on a plane seen by an ideal camera; the render-level cases use the full renderer.
#include <catch2/catch.hpp>

#include <cmath>
#include <complex>
#include <filesystem>
#include <fstream>
#include <numeric>

#include <Eigen/Dense>

#include "sltwin/calib/camera.h"
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"
#include "sltwin/sim/spectral.h"
#include "sltwin/sim/speckle.h"

using namespace sltwin;
namespace fs = std::filesystem;

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kLambda = 810e-9;

// A plane z = z0 seen by an ideal pinhole camera at the origin (focal length f_m, image-plane
// grid of w x w samples at `pitch`, centred), lit by a point source: the coherent image-plane
// field of the renderer's model before and after the pupil. The plane's scatterer lattice
// (sim/speckle.h) is deposited at each scatterer's image position by bilinear weights, with the
// amplitude that gives a mean intensity of 1 per grid cell.
sim::Field plane_field(int w, double pitch, double f_m, double z0, const Eigen::Vector3d& source, double f_number,
                       std::uint64_t object_id = 1) {
  sim::SpeckleParams sp;
  const double k = 2 * kPi / kLambda;
  const sim::FacetLattice L = sim::facet_lattice(object_id, Eigen::Vector3d(0, 0, 1), z0);
  REQUIRE(L.t1.isApprox(Eigen::Vector3d::UnitX()));
  REQUIRE(L.t2.isApprox(Eigen::Vector3d::UnitY()));
  const double footprint = pitch * z0 / f_m;  // one grid cell on the plane
  const double amp = sp.cell_m / footprint;
  sim::Field f(std::size_t(w) * w);
  const double half = 0.5 * w * footprint;
  const auto lo = std::int64_t(std::floor(-half / sp.cell_m)) - 1, hi = std::int64_t(std::ceil(half / sp.cell_m)) + 1;
  for (std::int64_t j = lo; j <= hi; ++j)
    for (std::int64_t i = lo; i <= hi; ++i) {
      const sim::Scatterer sc = sim::lattice_scatterer(sp, L, i, j);
      const Eigen::Vector3d X = L.point(sc.u, sc.v);
      const double gx = sc.u / footprint + 0.5 * w, gy = sc.v / footprint + 0.5 * w;  // grid position
      const int bx = int(std::floor(gx)), by = int(std::floor(gy));
      if (bx < 0 || by < 0 || bx + 1 >= w || by + 1 >= w) continue;
      const Eigen::Vector3d n(0, 0, -1);
      const Eigen::Vector3d wi = (source - X).normalized(), wo = (-X).normalized();
      const double path = sc.h * (wi.dot(n) + wo.dot(n)) + (X - source).norm() + X.norm();
      const std::complex<float> a = std::polar(float(amp), float(std::fmod(k * path, 2 * kPi)));
      const float fx = float(gx - bx), fy = float(gy - by);
      f[std::size_t(by) * w + bx] += (1 - fx) * (1 - fy) * a;
      f[std::size_t(by) * w + bx + 1] += fx * (1 - fy) * a;
      f[std::size_t(by + 1) * w + bx] += (1 - fx) * fy * a;
      f[std::size_t(by + 1) * w + bx + 1] += fx * fy * a;
    }
  const sim::PupilFilter pupil(w, w, pitch, kLambda, f_number);
  pupil.apply(f);
  return f;
}

std::vector<double> intensity(const sim::Field& f) {
  std::vector<double> i(f.size());
  for (std::size_t k = 0; k < f.size(); ++k) i[k] = std::norm(f[k]);
  return i;
}

double pearson(const std::vector<double>& a, const std::vector<double>& b) {
  const double n = double(a.size());
  const double ma = std::accumulate(a.begin(), a.end(), 0.0) / n, mb = std::accumulate(b.begin(), b.end(), 0.0) / n;
  double sab = 0, saa = 0, sbb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return sab / std::sqrt(saa * sbb);
}

// Normalised intensity autocorrelation along x at integer lags, over the interior.
double acf_fwhm_m(const std::vector<double>& I, int w, double pitch) {
  const int m = 24, lo = 40, hi = w - 40 - m;
  double mean = 0;
  long cnt = 0;
  for (int y = lo; y < hi; ++y)
    for (int x = lo; x < hi; ++x) mean += I[std::size_t(y) * w + x], ++cnt;
  mean /= double(cnt);
  std::vector<double> c(m + 1, 0);
  for (int y = lo; y < hi; ++y)
    for (int x = lo; x < hi; ++x)
      for (int l = 0; l <= m; ++l) c[l] += (I[std::size_t(y) * w + x] - mean) * (I[std::size_t(y) * w + x + l] - mean);
  for (int l = m; l >= 0; --l) c[l] /= c[0];
  for (int l = 1; l <= m; ++l)
    if (c[l] < 0.5) {  // linear interpolation of the half-maximum crossing
      const double t = (c[l - 1] - 0.5) / (c[l - 1] - c[l]);
      return 2.0 * (l - 1 + t) * pitch;
    }
  return 2.0 * m * pitch;
}

scenes::Scene plane_scene(const std::string& name, std::uint64_t seed, const std::string& extra = "",
                          const std::string& position = "[0, 0, 0.6]") {
  const fs::path dir = fs::path(SLTWIN_TEST_TMP) / "speckle";
  fs::create_directories(dir);
  // Uniform coherent light: both sources 1 nm apart at the projector centre (three phase steps,
  // the least a pattern file holds; frame 0 has both sources in phase).
  std::ofstream(dir / "uniform_patterns.json")
      << R"({"name": "uniform", "frames": [{"tilt_mrad": 0.0001, "phase_deg": 0}, {"tilt_mrad": 0.0001, "phase_deg": 120}, {"tilt_mrad": 0.0001, "phase_deg": 240}]})";
  const fs::path p = dir / (name + ".yaml");
  std::ofstream(p) << "seed: " << seed << "\nrig:\n  camera: " << SLTWIN_DATA_DIR << "/calib/prototype.yaml\n"
                   << "projector: {patterns: uniform_patterns.json}\n"
                   << "sensor: {shot_noise: false, read_noise: false}\n"
                   << "objects:\n  - {name: p, type: plane, size: [0.6, 0.6], pose: {position: " << position << "}, "
                      "material: white_panel}\n"
                   << extra;
  return scenes::load_scene(p.string());
}

// The speckle factor of each camera: coherent signal over the incoherent one, per pixel.
struct SpeckleImages {
  ImageF ratio[2];
  sim::RenderResult coherent;
};
SpeckleImages render_ratio(std::uint64_t seed, const std::string& render_section) {
  sim::RenderOptions ro;
  ro.keep_signal = true;
  ro.progress = false;
  SpeckleImages s;
  const auto on = plane_scene("plane_on_" + std::to_string(seed), seed, "render: {supersampling: 3, speckle: true" + render_section + "}\n");
  const auto off = plane_scene("plane_off_" + std::to_string(seed), seed, "render: {supersampling: 3}\n");
  s.coherent = sim::render(on, ro);
  const sim::RenderResult inc = sim::render(off, ro);
  for (int c = 0; c < 2; ++c) {
    const ImageF& a = s.coherent.signal[c][0];
    const ImageF& b = inc.signal[c][0];
    s.ratio[c] = ImageF(a.width, a.height, 0.f);
    for (std::size_t i = 0; i < a.size(); ++i) s.ratio[c].data[i] = b.data[i] > 0 ? a.data[i] / b.data[i] : 0.f;
  }
  return s;
}

std::vector<double> central(const ImageF& im, int border) {
  std::vector<double> v;
  for (int y = border; y < im.height - border; ++y)
    for (int x = border; x < im.width - border; ++x) v.push_back(im(x, y));
  return v;
}
}  // namespace

TEST_CASE("speckle grain: intensity ACF FWHM of the unintegrated field is 1.03 lambda F#, and scales with F#",
          "[physics][speckle]") {
  const int w = 384;
  const double pitch = 0.5e-6;  // well below lambda F# / 2 = 2.3 um
  for (double fn : {5.6, 11.2}) {
    INFO("F# " << fn);
    const auto I = intensity(plane_field(w, pitch, 10.44e-3, 0.6, Eigen::Vector3d(0.05, 0, 0), fn));
    const double fwhm = acf_fwhm_m(I, w, pitch);
    const double expect = 1.03 * kLambda * fn;  // 4.67 um at f/5.6
    CHECK(std::abs(fwhm / expect - 1) < 0.15);
    // Fully developed: contrast of the unintegrated intensity is 1.
    double m = 0, s2 = 0;
    for (double v : I) m += v;
    m /= double(I.size());
    for (double v : I) s2 += (v - m) * (v - m);
    CHECK(std::sqrt(s2 / double(I.size())) / m == Approx(1.0).margin(0.1));
  }
}

TEST_CASE("speckle decorrelates with the source displacement as the pupil overlap 1 - (4/pi) ds/D",
          "[physics][speckle]") {
  // Prototype optics: f = 1899 px x 5.5 um = 10.44 mm, f/5.6 -> D = 1.865 mm. Supersample pitch
  // of the renderer (5.5 um / 3). Source beside the camera, plane at 0.6 m (source and pupil at
  // the same distance, so the pupil-plane shift equals ds).
  const int w = 384;
  const double pitch = 5.5e-6 / 3, f_m = 1899 * 5.5e-6, D = f_m / 5.6;
  const Eigen::Vector3d s0(0.05, 0, 0);
  const sim::Field a = plane_field(w, pitch, f_m, 0.6, s0, 5.6);
  for (double ds : {62e-6, 250e-6}) {
    INFO("ds " << ds * 1e6 << " um");
    const Eigen::Vector3d s1 = s0 + Eigen::Vector3d(ds, 0, 0);
    const sim::Field b = plane_field(w, pitch, f_m, 0.6, s1, 5.6);
    // Complex coherence with the deterministic phase of the moved source (smooth over the
    // image) taken out at each image point.
    std::complex<double> ab = 0;
    double aa = 0, bb = 0;
    for (std::size_t i = 0; i < a.size(); ++i) {
      const double u = (int(i % w) - 0.5 * w) * pitch, v = (int(i / w) - 0.5 * w) * pitch;
      const Eigen::Vector3d X = 0.6 * Eigen::Vector3d(u / f_m, v / f_m, 1.0);
      const double dpsi = 2 * kPi / kLambda * ((X - s1).norm() - (X - s0).norm());
      ab += std::complex<double>(a[i]) * std::conj(std::complex<double>(b[i]) * std::polar(1.0, -dpsi));
      aa += std::norm(a[i]);
      bb += std::norm(b[i]);
    }
    const double mu_field = std::abs(ab) / std::sqrt(aa * bb);
    const double mu = 1 - 4 / kPi * ds / D;  // 0.958 at 62 um, 0.829 at 250 um
    CHECK(std::abs(mu_field - mu) < 0.02);
    // Intensity correlation of circular Gaussian speckle is |mu|^2.
    CHECK(std::abs(pearson(intensity(a), intensity(b)) - mu * mu) < 0.03);
  }
}

TEST_CASE("rendered speckle: contrast 1/sqrt(M) after pixel integration, independent cameras, frozen across captures",
          "[physics][speckle]") {
  const SpeckleImages s = render_ratio(3, "");
  // Contrast over the central region (ratio removes the envelope and the cos^4 falloff).
  const std::vector<double> v = central(s.ratio[0], 100);
  double m = 0, s2 = 0;
  for (double x : v) m += x;
  m /= double(v.size());
  for (double x : v) s2 += (x - m) * (x - m);
  const double contrast = std::sqrt(s2 / double(v.size())) / m;
  // From the rendered scene's own sensor and lens (0.62 for 6.5 um pixels at f/5.6).
  const scenes::Scene scene = plane_scene("plane_on_3", 3, "render: {supersampling: 3, speckle: true}\n");
  const double expect = sim::speckle_contrast_integrated(scene.rig.sensor.pitch_um * 1e-6, kLambda, scene.rig.f_number);
  INFO("contrast " << contrast << " expected " << expect);
  CHECK(std::abs(contrast / expect - 1) < 0.15);
  CHECK(m == Approx(1.0).margin(0.05));  // speckle redistributes, it does not add or remove light

  // Inter-camera: the same surface points seen by the two cameras (through the truth depth).
  const calib::StereoCalibration& cal = s.coherent.calib;
  std::vector<double> l, r;
  for (int y = 100; y < 400; y += 2)
    for (int x = 100; x < 400; x += 2) {
      const double z = s.coherent.truth[0].depth(x, y);
      if (!(z > 0)) continue;
      const Eigen::Vector3d X = calib::unproject(cal.left, Eigen::Vector2d(x, y)) * z;
      const Eigen::Vector2d pr = calib::project<double>(cal.right, Eigen::Vector3d(cal.R * X + cal.T));
      const int xr = int(std::lround(pr.x())), yr = int(std::lround(pr.y()));
      if (xr < 1 || yr < 1 || xr >= 499 || yr >= 499) continue;
      l.push_back(s.ratio[0](x, y));
      r.push_back(s.ratio[1](xr, yr));
    }
  REQUIRE(l.size() > 10000);
  const double rho_lr = pearson(l, r);
  INFO("inter-camera correlation " << rho_lr);
  CHECK(std::abs(rho_lr) < 0.1);

  // Another capture of the same static scene (different capture seed): the same speckle.
  const SpeckleImages again = render_ratio(4, "");
  const double rho_repeat = pearson(central(s.ratio[0], 100), central(again.ratio[0], 100));
  INFO("repeat correlation " << rho_repeat);
  CHECK(rho_repeat > 0.99);
  // A different micro-height field (another cell size) is another speckle pattern.
  const SpeckleImages other = render_ratio(3, ", speckle_cell_um: 17");
  CHECK(std::abs(pearson(central(s.ratio[0], 100), central(other.ratio[0], 100))) < 0.1);
}

// The grid resolves the speckle intensity (band 1/(lambda F#)) when the supersample pitch is at
// most lambda F# / 2: 2.27 um at 810 nm and f/5.6, so n >= 3 for the prototype's 6.5 um pixel.
TEST_CASE("speckle grid: a supersampling too coarse for the speckle is reported", "[speckle]") {
  const scenes::Scene fine = plane_scene("grid_3", 3, "render: {supersampling: 3, speckle: true}\n");
  const scenes::Scene coarse = plane_scene("grid_2", 3, "render: {supersampling: 2, speckle: true}\n");
  const scenes::Scene off = plane_scene("grid_off", 3, "render: {supersampling: 1}\n");
  const sim::SpeckleGrid g = sim::speckle_grid(fine);
  const double need = 0.5 * sim::laser_wavelength_nm(fine.rig) * 1e-3 * fine.rig.f_number;
  CHECK(g.required_pitch_um == Approx(need).epsilon(1e-6));
  CHECK(g.supersample_pitch_um == Approx(fine.rig.sensor.pitch_um / 3).epsilon(1e-12));
  CHECK(g.min_supersampling == int(std::ceil(fine.rig.sensor.pitch_um / need)));
  CHECK(g.resolved == (fine.rig.sensor.pitch_um / 3 <= need));
  CHECK(sim::speckle_grid_warning(fine).empty());
  CHECK_FALSE(sim::speckle_grid(coarse).resolved);
  const std::string w = sim::speckle_grid_warning(coarse);
  CHECK_THAT(w, Catch::Contains("render.supersampling 2") && Catch::Contains("supersampling >= 3") &&
                    Catch::Contains(coarse.file));
  CHECK(sim::speckle_grid_warning(off).empty());  // no speckle, nothing to resolve
}

TEST_CASE("incoherent imaging: a sinusoid through the pupil keeps its mean and loses contrast as the OTF",
          "[physics]") {
  const int w = 300;
  const double pitch = 5.5e-6 / 3;
  for (double cycles_per_um : {0.02, 0.08, 0.15}) {
    INFO("frequency " << cycles_per_um << " cycles/um");
    const double nu = cycles_per_um * 1e6;
    std::vector<float> im(std::size_t(w) * w);
    for (int y = 0; y < w; ++y)
      for (int x = 0; x < w; ++x) im[std::size_t(y) * w + x] = float(1.0 + 0.5 * std::cos(2 * kPi * nu * x * pitch));
    const sim::OtfFilter otf(w, w, pitch, kLambda, 5.6);
    otf.apply(im);
    // Mean and amplitude over the interior: least squares on [1, cos, sin] of the carrier.
    Eigen::Matrix3d AtA = Eigen::Matrix3d::Zero();
    Eigen::Vector3d Atb = Eigen::Vector3d::Zero();
    for (int y = 100; y < 200; ++y)
      for (int x = 60; x < 240; ++x) {
        const double ph = 2 * kPi * nu * x * pitch;
        const Eigen::Vector3d a(1, std::cos(ph), std::sin(ph));
        AtA += a * a.transpose();
        Atb += a * double(im[std::size_t(y) * w + x]);
      }
    const Eigen::Vector3d p = AtA.ldlt().solve(Atb);
    const double expect = 0.5 * sim::OtfFilter::otf(nu, kLambda, 5.6);  // 0.84, 0.41, 0.07 of 0.5
    CHECK(p.x() == Approx(1.0).margin(0.005));
    CHECK(std::abs(std::hypot(p.y(), p.z()) - expect) < 0.005);
  }
}

TEST_CASE("rendered speckle moves with the surface: it follows a lateral move and survives an axial one",
          "[physics][speckle]") {
  sim::RenderOptions ro;
  ro.keep_signal = true;
  ro.progress = false;
  const std::string on = "render: {supersampling: 3, speckle: true}\n";
  const sim::RenderResult inc = sim::render(plane_scene("move_off", 3, "render: {supersampling: 3}\n"), ro);
  // The speckle factor of the left camera for the plane at `position`, over the static plane's
  // incoherent image (its envelope changes by well under 1 % with these moves).
  const auto ratio = [&](const std::string& name, const std::string& position) {
    const sim::RenderResult r = sim::render(plane_scene(name, 3, on, position), ro);
    ImageF q(500, 500, 0.f);
    for (std::size_t i = 0; i < q.size(); ++i) {
      const float b = inc.signal[0][0].data[i];
      q.data[i] = b > 0 ? r.signal[0][0].data[i] / b : 0.f;
    }
    return q;
  };
  const ImageF base = ratio("move_base", "[0, 0, 0.6]");
  // Correlation of base(x, y) with moved(x + dx, y + dy) over the central region.
  const auto shifted = [&](const ImageF& moved, int dx, int dy) {
    std::vector<double> a, b;
    for (int y = 120; y < 380; ++y)
      for (int x = 120; x < 380; ++x) {
        a.push_back(base(x, y));
        b.push_back(moved(x + dx, y + dy));
      }
    return pearson(a, b);
  };
  // 0.2 mm along the line of sight: the image scales by 0.03 % (at most 0.04 px here) and every
  // path changes by about the same length, so the speckle stays (a camera-fixed random field
  // would decorrelate as soon as a surface point crossed one of its cells).
  const double rho_axial = shifted(ratio("move_axial", "[0, 0, 0.6002]"), 0, 0);
  INFO("axial 0.2 mm: correlation " << rho_axial);
  CHECK(rho_axial > 0.95);
  // Sideways by 0.317 mm, in the plane: the image moves 1.0 px (f cos^2(yaw) / z = 3153 px/m for
  // the converged left camera) and the speckle moves with it. Seen from the surface, the source
  // and the camera both move by -0.317 mm at about 0.6 m, which shifts the part of the angular
  // spectrum the pupil takes by 2 x 0.317 mm in its plane: the field coherence is the overlap
  // of two pupil discs (D = f / F# = 2.20 mm) 0.634 mm apart, mu = 0.639; the correlation of
  // point intensities would be |mu|^2 = 0.41, that of pixel values is computed below.
  const ImageF lateral = ratio("move_lateral", "[0.0003172, 0, 0.6]");
  double best = -1;
  int best_dx = 0, best_dy = 0;
  for (int dy = -2; dy <= 2; ++dy)
    for (int dx = -3; dx <= 3; ++dx) {
      const double r = shifted(lateral, dx, dy);
      if (r > best) best = r, best_dx = dx, best_dy = dy;
    }
  const double D = 1899 * 6.5e-6 / 5.6, x = 2 * 0.3172e-3 / D;
  const double mu = 2 / kPi * (std::acos(x) - x * std::sqrt(1 - x * x));
  // The pixel sums its 3 x 3 supersamples, so the correlation of the pixel values is
  // sum_ab |G_s(r_ab)|^2 / sum_ab |G_0(r_ab)|^2 over the supersample pairs, G_s(r) the Fourier
  // transform of the overlap of the pupil disc (radius 1 / (2 lambda F#) in the image plane)
  // with its copy shifted by x times its diameter (Goodman, Speckle Phenomena in Optics, ch. 4).
  const auto pixel_sum = [&](double shift) {
    const double nc = 0.5 / (kLambda * 5.6), step = 6.5e-6 / 3;
    const int m = 160;
    double sum = 0;
    for (int ry = -2; ry <= 2; ++ry)
      for (int rx = -2; rx <= 2; ++rx) {
        std::complex<double> g = 0;
        for (int j = 0; j < m; ++j)
          for (int i = 0; i < m; ++i) {
            const double u = nc * (2 * (i + 0.5) / m - 1), v = nc * (2 * (j + 0.5) / m - 1);
            const double us = u - shift * 2 * nc;
            if (u * u + v * v < nc * nc && us * us + v * v < nc * nc)
              g += std::polar(1.0, 2 * kPi * (u * rx + v * ry) * step);
          }
        sum += (3 - std::abs(rx)) * (3 - std::abs(ry)) * std::norm(g);  // pairs at that offset
      }
    return sum;
  };
  const double expect = pixel_sum(x) / pixel_sum(0);
  INFO("lateral 0.317 mm: best correlation " << best << " at (" << best_dx << ", " << best_dy << ") px; unshifted "
                                              << shifted(lateral, 0, 0) << "; point |mu|^2 " << mu * mu
                                              << ", pixel-integrated " << expect);
  CHECK(best_dx == 1);
  CHECK(best_dy == 0);
  CHECK(std::abs(best - expect) < 0.05);
}
