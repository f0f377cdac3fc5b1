#include "sltwin/calib/camera.h"

#include <Eigen/LU>

namespace sltwin::calib {

Eigen::Vector2d undistort_normalized(const CameraIntrinsics& c, const Eigen::Vector2d& pixel) {
  const Eigen::Vector2d target((pixel(0) - c.cx) / c.fx, (pixel(1) - c.cy) / c.fy);
  Eigen::Vector2d x = target;
  for (int it = 0; it < 20; ++it) {
    const Eigen::Vector2d r = distort<double>(c, x) - target;
    if (r.squaredNorm() < 1e-30) break;
    // Jacobian by central differences; the model is smooth and cheap.
    Eigen::Matrix2d J;
    const double h = 1e-7;
    for (int k = 0; k < 2; ++k) {
      Eigen::Vector2d dp = x, dm = x;
      dp(k) += h;
      dm(k) -= h;
      J.col(k) = (distort<double>(c, dp) - distort<double>(c, dm)) / (2 * h);
    }
    x -= J.lu().solve(r);
  }
  return x;
}

}  // namespace sltwin::calib
