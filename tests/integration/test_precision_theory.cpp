// The whole chain against the temporal-code matching limit (PHYSICS.md, "Precision theory"):
// a speckle-free plane at 0.6 m with shot noise only. The unfiltered subpixel disparity scatter
// must match sigma_d = sigma_I / (pi B f_rms sqrt(N)) (left and right noise together), with the
// bilinear rectification's noise reduction, within 20 %.
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "sltwin/recon/recon.h"
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"
#include "sltwin/sim/theory.h"

using namespace sltwin;
namespace fs = std::filesystem;

namespace {
// RMS residual of an affine fit d = a x + b y + c over the finite pixels of a window: a plane
// in the scene has an exactly affine disparity in rectified geometry.
double affine_residual_rms(const ImageF& d, int x0, int x1, int y0, int y1, long* count) {
  Eigen::Matrix3d AtA = Eigen::Matrix3d::Zero();
  Eigen::Vector3d Atb = Eigen::Vector3d::Zero();
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x)
      if (std::isfinite(d(x, y))) {
        const Eigen::Vector3d a(x, y, 1);
        AtA += a * a.transpose();
        Atb += a * double(d(x, y));
      }
  const Eigen::Vector3d p = AtA.ldlt().solve(Atb);
  double ss = 0;
  long n = 0;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x)
      if (std::isfinite(d(x, y))) {
        const double r = d(x, y) - (p.x() * x + p.y() * y + p.z());
        ss += r * r;
        ++n;
      }
  *count = n;
  return std::sqrt(ss / double(n));
}
}  // namespace

TEST_CASE("unfiltered disparity scatter matches the temporal-code matching limit", "[physics]") {
  const fs::path dir = fs::path(SLTWIN_TEST_TMP) / "precision";
  fs::create_directories(dir);
  const fs::path file = dir / "plane.yaml";
  std::ofstream(file) << "seed: 11\nrig:\n  camera: " << SLTWIN_DATA_DIR << "/calib/prototype.yaml\n"
                      << "sensor: {shot_noise: true, read_noise: false, dark_current_e_per_s: 0}\n"
                      << "objects:\n  - {name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, "
                         "material: white_panel}\n"
                      << "render: {supersampling: 3}\n";
  const scenes::Scene scene = scenes::load_scene(file.string());
  sim::RenderOptions ro;
  ro.keep_signal = true;
  ro.progress = false;
  const sim::RenderResult r = sim::render(scene, ro);
  // Closed form per raw pixel of each camera, summed over both (sim/theory.h), shot noise only.
  const double var_mean = sim::code_disparity_variance_px2(scene, r, 150, 350, 150, 350, 10, 0.0);
  // Raw px -> rectified px, and the bilinear rectification: the noise variance of each
  // interpolated code is ((1-fx)^2 + fx^2)((1-fy)^2 + fy^2), 4/9 on average.
  recon::ReconOptions opt;
  const recon::ReconPlan plan = recon::make_plan(r.calib, opt);
  const double scale = plan.rect.fx() / r.calib.left.fx;
  const double sigma_theory = std::sqrt(var_mean * 4.0 / 9.0) * scale;

  Stack stack;
  stack.meta = r.meta;
  stack.left = r.left;
  stack.right = r.right;
  const recon::ReconResult rec = recon::reconstruct(stack, plan, opt);
  long n_raw = 0, n_med = 0;
  const double sigma_raw = affine_residual_rms(rec.disparity_raw, 150, 350, 150, 350, &n_raw);
  const double sigma_med = affine_residual_rms(rec.disparity, 150, 350, 150, 350, &n_med);
  const double z = 0.6, b = r.calib.baseline_m(), f = plan.rect.fx();
  INFO("sigma_d unfiltered " << sigma_raw << " px, theory " << sigma_theory << " px; after the 5-tap median "
                             << sigma_med << " px (sigma_z " << 1e6 * z * z * sigma_med / (f * b) << " um)");
  REQUIRE(n_raw > 30000);
  CHECK(std::abs(sigma_raw / sigma_theory - 1) < 0.2);
  // The 1D median of 5 lowers it, but neighbours share interpolated raw pixels, so by less than
  // the factor sqrt(pi / (2 * 5)) = 0.56 of independent samples.
  CHECK(sigma_med < sigma_raw);
  CHECK(sigma_med > 0.56 * sigma_raw);
}
