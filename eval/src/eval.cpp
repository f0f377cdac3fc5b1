#include "sltwin/eval/eval.h"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <vector>

#include "sltwin/calib/stereo.h"
#include "sltwin/core/error.h"
#include "sltwin/core/io.h"

namespace sltwin::eval {

namespace fs = std::filesystem;

namespace {
void require(const fs::path& p) {
  if (!path_exists(p)) throw_input(p.string(), "", "file is missing");
}
}  // namespace

nlohmann::json evaluate(const fs::path& recon_dir, const fs::path& stack_dir, const EvalOptions& opt) {
  const fs::path truth = stack_dir / "truth";
  if (!path_is_directory(truth))
    throw_input(truth.string(), "truth", "the stack has no ground truth (only simulated stacks do)");
  for (const char* f : {"depth.exr", "disparity.exr", "rectification.yaml"}) require(recon_dir / f);
  for (const char* f : {"depth_left.exr", "valid_left.png", "object_id_left.png", "poses.json"}) require(truth / f);
  require(stack_dir / "calib.yaml");

  const ImageF depth = read_exr(recon_dir / "depth.exr", "Z");
  const ImageF tdepth = read_exr(truth / "depth_left.exr", "Z");
  const ImageU8 tvalid = read_png8(truth / "valid_left.png");
  const ImageU16 tobj = read_png16(truth / "object_id_left.png");
  const calib::StereoCalibration gt = calib::read_calibration(stack_dir / "calib.yaml");
  const calib::StereoCalibration rc = calib::read_calibration(recon_dir / "rectification.yaml");
  if (!rc.rect) throw_input((recon_dir / "rectification.yaml").string(), "R1", "rectification is missing");
  const ImageF disp = read_exr(recon_dir / "disparity.exr", "D");
  if (!depth.same_size(tdepth.width, tdepth.height))
    throw_input((recon_dir / "depth.exr").string(), "image_size", "differs from the truth depth size");
  const nlohmann::json poses = read_json(truth / "poses.json");

  // Depth on the raw left grid.
  long n_truth = 0, n_cov = 0, n_out = 0;
  double sum = 0, sum2 = 0;
  std::vector<Eigen::Vector3d> pts;
  long n_flying = 0, n_other = 0;
  for (int v = 0; v < depth.height; ++v)
    for (int u = 0; u < depth.width; ++u) {
      if (!tvalid(u, v)) {
        // Reconstructed where truth has no single depth (mixed pixels at edges, shadows,
        // outside the other camera's view): count gross errors there separately.
        if (depth(u, v) > 0 && tdepth(u, v) > 0) {
          ++n_other;
          if (std::abs(double(depth(u, v)) - tdepth(u, v)) > opt.outlier_threshold_m) ++n_flying;
        }
        continue;
      }
      ++n_truth;
      const float z = depth(u, v);
      if (!(z > 0)) continue;
      ++n_cov;
      const double e = double(z) - tdepth(u, v);
      sum += e;
      sum2 += e * e;
      if (std::abs(e) > opt.outlier_threshold_m) ++n_out;
      pts.push_back(calib::unproject(gt.left, Eigen::Vector2d(u, v)) * double(z));
    }
  nlohmann::json j;
  j["coverage"] = n_truth ? double(n_cov) / n_truth : 0.0;
  j["depth_bias_mm"] = n_cov ? 1e3 * sum / n_cov : NAN;
  j["depth_rmse_mm"] = n_cov ? 1e3 * std::sqrt(sum2 / n_cov) : NAN;
  j["depth_error_std_mm"] =
      n_cov > 1 ? 1e3 * std::sqrt(std::max(0.0, sum2 / n_cov - (sum / n_cov) * (sum / n_cov))) : NAN;
  j["outlier_fraction"] = n_cov ? double(n_out) / n_cov : 0.0;
  j["outlier_threshold_mm"] = opt.outlier_threshold_m * 1e3;
  // Points outside the truth mask that are off by more than the threshold, per covered pixel.
  j["flying_pixel_fraction"] = n_cov ? double(n_flying) / n_cov : 0.0;

  // Plane fit, for scenes that are one plane.
  const auto& objs = poses.at("objects");
  if (objs.size() == 1 && objs[0].at("type") == "plane" && pts.size() >= 3) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& p : pts) c += p;
    c /= double(pts.size());
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    for (const auto& p : pts) C += (p - c) * (p - c).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
    const Eigen::Vector3d nrm = es.eigenvectors().col(0);
    double ss = 0;
    for (const auto& p : pts) ss += std::pow((p - c).dot(nrm), 2);
    j["plane_fit_rms_mm"] = 1e3 * std::sqrt(ss / double(pts.size()));
  }

  // Disparity error against the true disparity on the rectified grid, binned by the
  // fractional part of the true disparity (pixel-locking).
  const auto& r = *rc.rect;
  const Eigen::Matrix3d P1inv = r.P1.leftCols<3>().inverse();
  const int nb = opt.locking_bins;
  std::vector<double> bsum(nb, 0), bcnt(nb, 0);
  double dsum = 0, dsum2 = 0;
  long dn = 0, dout = 0;
  for (int y = 0; y < disp.height; ++y)
    for (int x = 0; x < disp.width; ++x) {
      const float d = disp(x, y);
      if (!std::isfinite(d)) continue;
      const Eigen::Vector3d ray_left = r.R1.transpose() * (P1inv * Eigen::Vector3d(x, y, 1));
      if (ray_left.z() <= 0) continue;
      const Eigen::Vector2d uv = calib::project<double>(gt.left, ray_left);
      const int u0 = int(std::floor(uv.x())), v0 = int(std::floor(uv.y()));
      if (u0 < 0 || v0 < 0 || u0 + 1 >= tdepth.width || v0 + 1 >= tdepth.height) continue;
      const double fu = uv.x() - u0, fv = uv.y() - v0;
      double inv = 0;
      bool ok = true;
      const int obj = tobj(u0, v0);
      for (int jj = 0; jj < 2 && ok; ++jj)
        for (int ii = 0; ii < 2 && ok; ++ii) {
          const int uu = u0 + ii, vv = v0 + jj;
          ok = tvalid(uu, vv) && tobj(uu, vv) == obj && tdepth(uu, vv) > 0;
          if (ok) inv += (ii ? fu : 1 - fu) * (jj ? fv : 1 - fv) / tdepth(uu, vv);
        }
      if (!ok) continue;
      const Eigen::Vector3d X = r.R1 * (ray_left * ((1.0 / inv) / ray_left.z()));
      const Eigen::Vector3d pr = r.P2 * X.homogeneous();
      const double dtrue = x - pr.x() / pr.z();
      const double e = d - dtrue;
      if (std::abs(e) > 1.0) {
        ++dout;
        continue;
      }
      const double frac = dtrue - std::floor(dtrue);
      const int b = std::min(nb - 1, int(frac * nb));
      bsum[b] += e;
      bcnt[b] += 1;
      dsum += e;
      dsum2 += e * e;
      ++dn;
    }
  nlohmann::json bins = nlohmann::json::array();
  double worst = 0;
  for (int b = 0; b < nb; ++b) {
    const double mean = bcnt[b] ? bsum[b] / bcnt[b] : NAN;
    if (bcnt[b]) worst = std::max(worst, std::abs(mean));
    bins.push_back({{"frac_lo", double(b) / nb}, {"frac_hi", double(b + 1) / nb},
                    {"count", long(bcnt[b])}, {"mean_error_px", mean}});
  }
  j["pixel_locking"] = {{"bins", bins}, {"max_abs_bin_mean_px", worst}};
  j["disparity_bias_px"] = dn ? dsum / dn : NAN;
  j["disparity_rms_px"] = dn ? std::sqrt(dsum2 / dn) : NAN;
  j["disparity_gross_errors"] = dout;
  j["counts"] = {{"truth_valid", n_truth}, {"covered", n_cov}, {"outliers", n_out},
                 {"reconstructed_outside_truth", n_other}, {"flying_pixels", n_flying}, {"disparity_compared", dn}};
  return j;
}

}  // namespace sltwin::eval
