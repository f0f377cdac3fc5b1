// OpenCV pinhole camera with (k1, k2, p1, p2, k3) distortion, templated on the scalar so the
// same code serves double precision and automatic differentiation. Pixel centres sit at
// integer coordinates (DESIGN.md, "Pixels"): pixel (0,0) covers [-0.5, 0.5]^2.
#pragma once
#include <Eigen/Core>
#include <array>
#include <cmath>

namespace sltwin::calib {

struct CameraIntrinsics {
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::array<double, 5> dist{0, 0, 0, 0, 0};  // k1, k2, p1, p2, k3 (OpenCV order)

  Eigen::Matrix3d K() const {
    Eigen::Matrix3d k;
    k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
    return k;
  }
};

// Distorts normalised coordinates (x/z, y/z), OpenCV's model (Brown-Conrady).
template <class T>
Eigen::Matrix<T, 2, 1> distort(const CameraIntrinsics& c, const Eigen::Matrix<T, 2, 1>& xn) {
  const T x = xn(0), y = xn(1);
  const T r2 = x * x + y * y;
  const T radial = T(1) + r2 * (T(c.dist[0]) + r2 * (T(c.dist[1]) + r2 * T(c.dist[4])));
  const T p1 = T(c.dist[2]), p2 = T(c.dist[3]);
  return {x * radial + T(2) * p1 * x * y + p2 * (r2 + T(2) * x * x),
          y * radial + p1 * (r2 + T(2) * y * y) + T(2) * p2 * x * y};
}

// Camera-frame point to pixel. The caller checks z > 0.
template <class T>
Eigen::Matrix<T, 2, 1> project(const CameraIntrinsics& c, const Eigen::Matrix<T, 3, 1>& p) {
  const Eigen::Matrix<T, 2, 1> d = distort<T>(c, Eigen::Matrix<T, 2, 1>(p(0) / p(2), p(1) / p(2)));
  return {T(c.fx) * d(0) + T(c.cx), T(c.fy) * d(1) + T(c.cy)};
}

// Pixel to normalised undistorted coordinates, by Newton iteration on the distortion model.
Eigen::Vector2d undistort_normalized(const CameraIntrinsics& c, const Eigen::Vector2d& pixel);
// The same from a starting point (a neighbouring pixel's solution saves iterations); the
// result agrees with the above to the iteration's tolerance, about 1e-13.
Eigen::Vector2d undistort_normalized(const CameraIntrinsics& c, const Eigen::Vector2d& pixel,
                                     const Eigen::Vector2d& start);

// Pixel to the ray direction (x, y, 1) in the camera frame.
inline Eigen::Vector3d unproject(const CameraIntrinsics& c, const Eigen::Vector2d& pixel) {
  const Eigen::Vector2d n = undistort_normalized(c, pixel);
  return {n(0), n(1), 1.0};
}

}  // namespace sltwin::calib
