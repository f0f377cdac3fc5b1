#include "sltwin/calib/camera.h"

#include <Eigen/LU>

namespace sltwin::calib {

Eigen::Vector2d undistort_normalized(const CameraIntrinsics& c, const Eigen::Vector2d& pixel) {
  return undistort_normalized(c, pixel, Eigen::Vector2d((pixel(0) - c.cx) / c.fx, (pixel(1) - c.cy) / c.fy));
}

Eigen::Vector2d undistort_normalized(const CameraIntrinsics& c, const Eigen::Vector2d& pixel,
                                     const Eigen::Vector2d& start) {
  const Eigen::Vector2d target((pixel(0) - c.cx) / c.fx, (pixel(1) - c.cy) / c.fy);
  const double k1 = c.dist[0], k2 = c.dist[1], p1 = c.dist[2], p2 = c.dist[3], k3 = c.dist[4];
  Eigen::Vector2d x = start;
  for (int it = 0; it < 20; ++it) {
    const Eigen::Vector2d r = distort<double>(c, x) - target;
    if (r.squaredNorm() < 1e-30) break;
    // Newton step with the model's analytic Jacobian: with r2 = x^2 + y^2,
    // radial = 1 + k1 r2 + k2 r2^2 + k3 r2^3 and R' = d radial / d r2 * 2.
    const double u = x(0), v = x(1), r2 = u * u + v * v;
    const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    const double dr = 2 * k1 + r2 * (4 * k2 + r2 * 6 * k3);
    // The symmetric 2x2 Jacobian, solved by Cramer's rule.
    const double j00 = radial + dr * u * u + 2 * p1 * v + 6 * p2 * u;
    const double j01 = dr * u * v + 2 * p1 * u + 2 * p2 * v;
    const double j11 = radial + dr * v * v + 6 * p1 * v + 2 * p2 * u;
    const double det = j00 * j11 - j01 * j01;
    const Eigen::Vector2d step((j11 * r(0) - j01 * r(1)) / det, (j00 * r(1) - j01 * r(0)) / det);
    x -= step;
    // Quadratic convergence: a step this small leaves a residual far below double precision.
    if (step.squaredNorm() < 1e-26) break;
  }
  return x;
}

}  // namespace sltwin::calib
