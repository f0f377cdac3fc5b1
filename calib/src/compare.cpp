#include "sltwin/calib/compare.h"

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <utility>

namespace sltwin::calib {

namespace {

template <class F>
void pixel_grid(const CameraIntrinsics& c, F&& f) {
  constexpr int n = 21;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) f(Eigen::Vector2d((c.width - 1) * i / double(n - 1), (c.height - 1) * j / double(n - 1)));
}

CameraErrors camera_errors(const CameraIntrinsics& est, const CameraIntrinsics& tru) {
  CameraErrors e;
  e.fx_percent = 100 * (est.fx - tru.fx) / tru.fx;
  e.fy_percent = 100 * (est.fy - tru.fy) / tru.fy;
  e.cx_px = est.cx - tru.cx;
  e.cy_px = est.cy - tru.cy;
  CameraIntrinsics dist_only = tru;
  dist_only.dist = est.dist;
  double s_all = 0, s_dist = 0;
  int n = 0;
  pixel_grid(tru, [&](const Eigen::Vector2d& p) {
    const Eigen::Vector3d ray = unproject(tru, p);
    const double a = (project<double>(est, ray) - p).norm(), d = (project<double>(dist_only, ray) - p).norm();
    s_all += a * a;
    s_dist += d * d;
    e.projection_max_px = std::max(e.projection_max_px, a);
    e.distortion_max_px = std::max(e.distortion_max_px, d);
    ++n;
  });
  e.projection_rms_px = std::sqrt(s_all / n);
  e.distortion_rms_px = std::sqrt(s_dist / n);
  return e;
}

bool inside(const CameraIntrinsics& c, const Eigen::Vector2d& p) {
  return p.x() >= 0 && p.y() >= 0 && p.x() <= c.width - 1 && p.y() <= c.height - 1;
}

// The closest points o1 + s d1 and o2 + t d2 of two rays.
std::pair<Eigen::Vector3d, Eigen::Vector3d> closest_points(const Eigen::Vector3d& o1, const Eigen::Vector3d& d1,
                                                           const Eigen::Vector3d& o2, const Eigen::Vector3d& d2) {
  const Eigen::Vector3d w = o1 - o2;
  const double a = d1.dot(d1), b = d1.dot(d2), c = d2.dot(d2), d = d1.dot(w), e = d2.dot(w);
  const double den = a * c - b * b;
  const double s = (b * e - c * d) / den, t = (a * e - b * d) / den;
  return {o1 + s * d1, o2 + t * d2};
}

}  // namespace

CalibrationErrors compare_calibrations(const StereoCalibration& est, const StereoCalibration& tru,
                                       const std::vector<double>& depths) {
  CalibrationErrors e;
  e.left = camera_errors(est.left, tru.left);
  e.right = camera_errors(est.right, tru.right);
  e.baseline_percent = 100 * (est.T.norm() - tru.T.norm()) / tru.T.norm();
  const Eigen::AngleAxisd dr(est.R * tru.R.transpose());
  e.rotation_mrad = 1e3 * dr.angle();
  e.rotation_vector_mrad = 1e3 * dr.angle() * dr.axis();
  e.translation_direction_mrad = 1e3 * std::acos(std::clamp(est.T.normalized().dot(tru.T.normalized()), -1.0, 1.0));
  // Right camera centre and ray directions in the left frame: X_r = R X_l + T.
  const Eigen::Vector3d c_est = -est.R.transpose() * est.T;
  double pitch_sum = 0;
  int pitch_n = 0;
  for (double z : depths) {
    PlaneTrueness pt;
    pt.z_m = z;
    std::vector<double> rel;
    constexpr int n = 41;
    const double half = 0.5 * z * tru.left.width / tru.left.fx;  // the left camera's field at z
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const Eigen::Vector3d X(half * (2.0 * i / (n - 1) - 1), half * (2.0 * j / (n - 1) - 1), z);
        const Eigen::Vector3d Xr = tru.R * X + tru.T;
        if (Xr.z() <= 0) continue;
        const Eigen::Vector2d pl = project<double>(tru.left, X), pr = project<double>(tru.right, Xr);
        if (!inside(tru.left, pl) || !inside(tru.right, pr)) continue;
        const Eigen::Vector3d dl = unproject(est.left, pl);
        const Eigen::Vector3d dr_ = est.R.transpose() * unproject(est.right, pr);
        const auto [on_l, on_r] = closest_points(Eigen::Vector3d::Zero(), dl, c_est, dr_);
        rel.push_back((0.5 * (on_l + on_r).z() - z) / z);  // the midpoint's depth
        // The rays' vertical miss at their closest approach over the depth: zero when the
        // estimated epipolar geometry holds.
        pitch_sum += (on_l - on_r).y() / z;
        ++pitch_n;
      }
    pt.points = int(rel.size());
    if (!rel.empty()) {
      double m = 0, v = 0;
      for (double r : rel) m += r;
      m /= rel.size();
      for (double r : rel) v += (r - m) * (r - m);
      pt.bias_percent = 100 * m;
      pt.spread_percent = 100 * std::sqrt(v / rel.size());
    }
    e.trueness.push_back(pt);
  }
  // Depth bias against depth: bias(z) = scale - z * yaw / b (a parallax error yaw at every
  // depth, a scale error from f and b). Least squares over the planes.
  double sw = 0, sz = 0, sb = 0, szz = 0, szb = 0;
  for (const PlaneTrueness& p : e.trueness)
    if (p.points > 0) {
      sw += 1;
      sz += p.z_m;
      sb += p.bias_percent / 100;
      szz += p.z_m * p.z_m;
      szb += p.z_m * p.bias_percent / 100;
    }
  if (sw >= 2 && sw * szz - sz * sz > 0) {
    const double slope = (sw * szb - sz * sb) / (sw * szz - sz * sz);
    e.depth_scale_percent = 100 * (sb - slope * sz) / sw;
    e.effective_yaw_mrad = -1e3 * slope * tru.T.norm();
  }
  if (pitch_n > 0) e.effective_pitch_mrad = 1e3 * pitch_sum / pitch_n;
  return e;
}

nlohmann::json to_json(const CalibrationErrors& e) {
  auto cam = [](const CameraErrors& c) {
    return nlohmann::json{{"fx_error_percent", c.fx_percent},       {"fy_error_percent", c.fy_percent},
                          {"cx_error_px", c.cx_px},                 {"cy_error_px", c.cy_px},
                          {"projection_rms_px", c.projection_rms_px}, {"projection_max_px", c.projection_max_px},
                          {"distortion_projection_rms_px", c.distortion_rms_px},
                          {"distortion_projection_max_px", c.distortion_max_px}};
  };
  nlohmann::json t = nlohmann::json::array();
  for (const auto& p : e.trueness)
    t.push_back({{"z_m", p.z_m}, {"points", p.points}, {"bias_percent", p.bias_percent}, {"spread_percent", p.spread_percent}});
  return {{"left", cam(e.left)},
          {"right", cam(e.right)},
          {"baseline_error_percent", e.baseline_percent},
          {"relative_rotation_error_mrad", e.rotation_mrad},
          {"relative_rotation_vector_mrad", {e.rotation_vector_mrad.x(), e.rotation_vector_mrad.y(), e.rotation_vector_mrad.z()}},
          {"relative_yaw_error_mrad", e.rotation_vector_mrad.y()},
          {"translation_direction_error_mrad", e.translation_direction_mrad},
          {"effective_relative_yaw_error_mrad", e.effective_yaw_mrad},
          {"effective_relative_pitch_error_mrad", e.effective_pitch_mrad},
          {"depth_scale_error_percent", e.depth_scale_percent},
          {"effective_note", "the trueness planes fitted as bias(z) = scale - z * yaw / baseline: yaw is the parallax "
                             "error that the relative rotation and the principal points cause together (what depth sees "
                             "of them), scale the error from f and the baseline; pitch is the mean vertical miss of the "
                             "two estimated rays over the depth (epipolar misalignment)"},
          {"trueness", t},
          {"note", "trueness: a 41 x 41 grid on each fronto-parallel plane (left frame) imaged by the true rig, "
                   "triangulated with the estimated calibration (ray midpoints); bias = mean (z_est - z) / z"}};
}

namespace {

// RMS over the grid of |project_b(R ray_a) - p| with R the rotation taking a's unit rays
// closest to b's (Kabsch).
double aligned_rms(const CameraIntrinsics& a, const CameraIntrinsics& b) {
  std::vector<Eigen::Vector2d> px;
  std::vector<Eigen::Vector3d> ua, ub;
  pixel_grid(a, [&](const Eigen::Vector2d& p) {
    px.push_back(p);
    ua.push_back(unproject(a, p).normalized());
    ub.push_back(unproject(b, p).normalized());
  });
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < ua.size(); ++i) M += ub[i] * ua[i].transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  const Eigen::Matrix3d R = svd.matrixU() * D * svd.matrixV().transpose();
  double s = 0;
  for (std::size_t i = 0; i < ua.size(); ++i) s += (project<double>(b, Eigen::Vector3d(R * ua[i])) - px[i]).squaredNorm();
  return std::sqrt(s / ua.size());
}

}  // namespace

CrossValidation projection_difference(const StereoCalibration& a, const StereoCalibration& b, double z) {
  CrossValidation cv;
  double sl = 0, sr = 0;
  int nl = 0, nr = 0;
  pixel_grid(a.left, [&](const Eigen::Vector2d& p) {
    const Eigen::Vector3d X = unproject(a.left, p) * z;  // unit z
    const double dl = (project<double>(b.left, X) - p).norm();
    sl += dl * dl;
    cv.left_max_px = std::max(cv.left_max_px, dl);
    ++nl;
  });
  pixel_grid(a.right, [&](const Eigen::Vector2d& p) {
    // The point at depth z (left frame) on the right pixel's ray in calibration a.
    const Eigen::Vector3d d = a.R.transpose() * unproject(a.right, p);
    const Eigen::Vector3d c = -a.R.transpose() * a.T;
    const Eigen::Vector3d X = c + d * ((z - c.z()) / d.z());
    const Eigen::Vector3d Xb = b.R * X + b.T;
    const double dr = (project<double>(b.right, Xb) - p).norm();
    sr += dr * dr;
    cv.right_max_px = std::max(cv.right_max_px, dr);
    ++nr;
  });
  cv.left_rms_px = std::sqrt(sl / nl);
  cv.right_rms_px = std::sqrt(sr / nr);
  cv.left_aligned_rms_px = aligned_rms(a.left, b.left);
  cv.right_aligned_rms_px = aligned_rms(a.right, b.right);
  return cv;
}

}  // namespace sltwin::calib
