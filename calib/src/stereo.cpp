#include "sltwin/calib/stereo.h"
#include "sltwin/core/limits.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/core/persistence.hpp>

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <set>
#include <sstream>
#include <tuple>

#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
#include "sltwin/core/yaml.h"

namespace sltwin::calib {

double Rectification::disparity_at_depth(double z) const {
  // Q maps (x, y, d, 1) to (X, Y, Z, W) with Z/W = f / (Q32 d + Q33): invert for d.
  const double f = Q(2, 3), a = Q(3, 2), b = Q(3, 3);
  return (f / z - b) / a;
}

StereoCalibration calibration_from_rig(const RigDefinition& rig) {
  StereoCalibration c;
  c.left = rig.left;
  c.right = rig.right;
  const Pose rl = rig.right_from_left();
  c.R = rl.linear();
  c.T = rl.translation();
  return c;
}

namespace {
cv::Mat dist_mat(const CameraIntrinsics& c) {
  return (cv::Mat_<double>(1, 5) << c.dist[0], c.dist[1], c.dist[2], c.dist[3], c.dist[4]);
}
cv::Mat k_mat(const CameraIntrinsics& c) {
  cv::Mat k;
  cv::eigen2cv(c.K(), k);
  return k;
}
}  // namespace

void write_calibration(const std::filesystem::path& path, const StereoCalibration& c, const std::string& comment,
                       const OutputKind* kind) {
  // Built in memory and written through the atomic writer: one temporary naming rule.
  cv::FileStorage fs(".yaml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
  if (!comment.empty()) fs.writeComment(comment);
  fs << "image_size" << cv::Size(c.left.width, c.left.height);
  fs << "K1" << k_mat(c.left) << "D1" << dist_mat(c.left);
  fs << "K2" << k_mat(c.right) << "D2" << dist_mat(c.right);
  cv::Mat R, T;
  cv::eigen2cv(c.R, R);
  cv::eigen2cv(c.T, T);
  fs << "R" << R << "T" << T;
  if (c.rect) {
    cv::Mat R1, R2, P1, P2, Q;
    cv::eigen2cv(c.rect->R1, R1);
    cv::eigen2cv(c.rect->R2, R2);
    cv::eigen2cv(c.rect->P1, P1);
    cv::eigen2cv(c.rect->P2, P2);
    cv::eigen2cv(c.rect->Q, Q);
    fs << "rectified_size" << cv::Size(c.rect->width, c.rect->height);
    fs << "R1" << R1 << "R2" << R2 << "P1" << P1 << "P2" << P2 << "Q" << Q;
    fs << "rectify_alpha" << c.rect->alpha;
    fs << "rectify_zero_disparity" << int(c.rect->zero_disparity);
  }
  write_text_atomic(path, fs.releaseAndGetString(), kind);
}

namespace {
// The calibration is OpenCV FileStorage YAML, written by OpenCV and readable by any OpenCV
// tool. It is read here with yaml-cpp rather than cv::FileStorage: OpenCV 4.6's YAML reader
// loops forever on some malformed inputs (a lone tag line under an indented root, stray
// directive or document-marker lines; found by fuzz_calibration), and allocates a matrix's
// rows x cols before it has read the data. The subset OpenCV writes is plain YAML: a mapping
// of named nodes, sizes as [w, h] sequences, and !!opencv-matrix mappings {rows, cols, dt, data}.
struct Doc {
  YAML::Node root;
  std::string file;
  int line(const YAML::Node& n) const { return n.Mark().line >= 0 ? n.Mark().line + 1 : -1; }
  [[noreturn]] void fail(const char* name, const YAML::Node& n, const std::string& message) const {
    throw_input(file, name, message, line(n));
  }
  YAML::Node get(const char* name) const { return root[name]; }
};

// A scalar of type T (int or double), or the message.
template <class T>
T scalar(const Doc& d, const char* name, const YAML::Node& n, const std::string& what) {
  T v{};
  if (!n.IsScalar() || !YAML::convert<T>::decode(n, v)) d.fail(name, n, what);
  return v;
}

// An !!opencv-matrix node, as a rows x cols matrix of finite values.
Eigen::MatrixXd read_matrix_node(const Doc& d, const char* name) {
  const YAML::Node n = d.get(name);
  if (!n) throw_input(d.file, name, "required matrix is missing");
  const std::string shape = "is not an OpenCV matrix (!!opencv-matrix with rows, cols, dt, data)";
  if (!n.IsMap()) d.fail(name, n, shape);
  const YAML::Node rows = n["rows"], cols = n["cols"], dt = n["dt"], data = n["data"];
  if (!rows || !cols || !dt || !data || !dt.IsScalar() || !data.IsSequence()) d.fail(name, n, shape);
  const int r = scalar<int>(d, name, rows, shape), c = scalar<int>(d, name, cols, shape);
  constexpr int kMax = 16;  // no matrix of a calibration is larger than 4 x 4
  if (r < 1 || c < 1 || r > kMax || c > kMax) d.fail(name, n, "has an impossible size");
  if (dt.Scalar() != "d" && dt.Scalar() != "f") d.fail(name, dt, "dt must be d or f");
  if (data.size() != std::size_t(r) * std::size_t(c))
    d.fail(name, data,
           "holds " + std::to_string(data.size()) + " values for " + std::to_string(r) + "x" + std::to_string(c));
  Eigen::MatrixXd m(r, c);
  for (int i = 0; i < r; ++i)
    for (int j = 0; j < c; ++j) {
      const YAML::Node v = data[std::size_t(i * c + j)];
      m(i, j) = scalar<double>(d, name, v, "holds a value that is not a number");
      if (!std::isfinite(m(i, j))) d.fail(name, v, "contains a non-finite value");
    }
  return m;
}

Eigen::MatrixXd read_mat(const Doc& d, const char* name, int rows, int cols) {
  Eigen::MatrixXd m = read_matrix_node(d, name);
  // A vector may be written as a row or as a column.
  if (m.size() == rows * cols && (m.rows() == 1 || m.cols() == 1) && (rows == 1 || cols == 1))
    m = Eigen::Map<Eigen::MatrixXd>(m.data(), rows, cols).eval();
  if (m.rows() != rows || m.cols() != cols)
    d.fail(name, d.get(name), "expected a " + std::to_string(rows) + "x" + std::to_string(cols) + " matrix");
  return m;
}

cv::Size read_size(const Doc& d, const char* name) {
  const YAML::Node n = d.get(name);
  if (!n) throw_input(d.file, name, "required field is missing");
  const std::string what = "expected [width, height] in whole pixels";
  if (!n.IsSequence() || n.size() != 2) d.fail(name, n, what);
  const int w = scalar<int>(d, name, n[0], what), h = scalar<int>(d, name, n[1], what);
  const std::string problem = limits::image_size_problem(double(w), double(h));
  if (!problem.empty()) d.fail(name, n, problem);
  return {w, h};
}

CameraIntrinsics read_camera(const Doc& d, const char* K, const char* D, cv::Size size) {
  const Eigen::MatrixXd k = read_mat(d, K, 3, 3);
  // A pinhole camera matrix [fx 0 cx; 0 fy cy; 0 0 1]: anything else (a skew, which the
  // camera model leaves out, or a singular third row) is refused rather than ignored.
  if (k(1, 0) != 0 || k(2, 0) != 0 || k(2, 1) != 0 || k(2, 2) != 1)
    d.fail(K, d.get(K), "is not a camera matrix [fx 0 cx; 0 fy cy; 0 0 1]");
  if (k(0, 1) != 0) d.fail(K, d.get(K), "has a skew (K[0][1] != 0), which the camera model does not have");
  const Eigen::MatrixXd dist = read_matrix_node(d, D);
  if ((dist.size() != 5 && dist.size() != 4) || (dist.rows() != 1 && dist.cols() != 1))
    d.fail(D, d.get(D), "expected 4 or 5 distortion coefficients (k1 k2 p1 p2 [k3])");
  CameraIntrinsics c;
  c.width = size.width;
  c.height = size.height;
  c.fx = k(0, 0);
  c.fy = k(1, 1);
  c.cx = k(0, 2);
  c.cy = k(1, 2);
  if (!(c.fx > 0 && c.fy > 0)) d.fail(K, d.get(K), "focal lengths must be positive");
  for (Eigen::Index i = 0; i < dist.size(); ++i) c.dist[std::size_t(i)] = dist.data()[i];
  return c;
}

void check_rotation(const Eigen::Matrix3d& R, const Doc& d, const char* name) {
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 || R.determinant() < 0)
    d.fail(name, d.get(name), "is not a rotation (R^T R must be the identity to 1e-6, det R = +1)");
}

StereoCalibration parse_calibration(const Doc& d) {
  {
    std::set<std::string> seen;
    for (const auto& kv : d.root) {
      if (!kv.first.IsScalar()) throw_input(d.file, "", "a key is not a name", d.line(kv.first));
      if (!seen.insert(kv.first.Scalar()).second)
        throw_input(d.file, kv.first.Scalar(), "appears more than once", d.line(kv.first));
    }
  }
  const cv::Size size = read_size(d, "image_size");
  StereoCalibration c;
  c.left = read_camera(d, "K1", "D1", size);
  c.right = read_camera(d, "K2", "D2", size);
  // The lens model over the image (docs/limits.md, "Parameter ranges"): a D that folds the
  // image or a K far off it would give a degenerate rectification, not an error.
  for (const auto& [cam, K, D] : {std::tuple{&c.left, "K1", "D1"}, std::tuple{&c.right, "K2", "D2"}}) {
    bool in_distortion = false;
    const std::string p = lens_model_problem(*cam, &in_distortion);
    if (!p.empty()) d.fail(in_distortion ? D : K, d.get(in_distortion ? D : K), p);
  }
  c.R = read_mat(d, "R", 3, 3);
  c.T = read_mat(d, "T", 3, 1);
  check_rotation(c.R, d, "R");
  if (!(c.T.norm() > 0)) d.fail("T", d.get("T"), "baseline is zero");
  if (!(c.T.norm() >= kMinBaselineM && c.T.norm() <= kMaxBaselineM)) {
    char b[32];
    std::snprintf(b, sizeof b, "%.6g", c.T.norm());
    d.fail("T", d.get("T"),
           "the baseline |T| = " + std::string(b) +
               " m is outside [0.001, 10] m (T is in metres; docs/limits.md, \"Parameter ranges\")");
  }
  if (d.get("R1")) {
    Rectification r;
    const cv::Size rs = d.get("rectified_size") ? read_size(d, "rectified_size") : size;
    r.width = rs.width;
    r.height = rs.height;
    r.R1 = read_mat(d, "R1", 3, 3);
    r.R2 = read_mat(d, "R2", 3, 3);
    check_rotation(r.R1, d, "R1");
    check_rotation(r.R2, d, "R2");
    r.P1 = read_mat(d, "P1", 3, 4);
    r.P2 = read_mat(d, "P2", 3, 4);
    for (const auto& [P, name] : {std::pair{&r.P1, "P1"}, std::pair{&r.P2, "P2"}})
      if (!((*P)(0, 0) > 0 && (*P)(1, 1) > 0) || (*P)(2, 2) != 1)
        d.fail(name, d.get(name), "is not a rectified projection matrix (positive focal lengths, P[2][2] = 1)");
    r.Q = read_mat(d, "Q", 4, 4);
    if (const YAML::Node a = d.get("rectify_alpha")) {
      r.alpha = scalar<double>(d, "rectify_alpha", a, "must be a number");
      if (!(r.alpha == -1 || (r.alpha >= 0 && r.alpha <= 1)))
        d.fail("rectify_alpha", a, "must be -1 (OpenCV's default scaling) or in [0, 1]");
    }
    int zd = 0;
    if (const YAML::Node z = d.get("rectify_zero_disparity")) zd = scalar<int>(d, "rectify_zero_disparity", z, "must be 0 or 1");
    if (zd != 0 && zd != 1) d.fail("rectify_zero_disparity", d.get("rectify_zero_disparity"), "must be 0 or 1");
    r.zero_disparity = zd != 0;
    c.rect = r;
  }
  return c;
}
}  // namespace

StereoCalibration read_calibration(const std::filesystem::path& path) {
  const std::string file = path.string();
  if (!path_exists(path)) throw_input(file, "", "calibration file is missing");
  // Bounded (docs/limits.md): a calibration is a few kB; `--calib <(...)` is a FIFO.
  std::string text = read_input_file(path, FileKind::calibration);
  // What OpenCV writes, and what sltwin accepts, is one document: a %YAML:1.0 line, a ---
  // line, then the nodes. The %YAML:1.0 directive is OpenCV's spelling, not YAML's, so the
  // parser sees an empty first line instead (line numbers stay those of the file).
  {
    std::istringstream lines(text);
    std::string line;
    int n = 0;
    while (std::getline(lines, line)) {
      if (!line.empty() && line.back() == '\r') line.pop_back();
      ++n;
      const bool directive = !line.empty() && line[0] == '%';
      const bool marker = line.rfind("---", 0) == 0 || line.rfind("...", 0) == 0;
      if (n == 1 && line.rfind("%YAML", 0) != 0)
        throw_input(file, "", "expected OpenCV FileStorage YAML, starting with %YAML:1.0", 1);
      if (n == 2 && line != "---") throw_input(file, "", "expected --- after the %YAML line", 2);
      if (n > 2 && (directive || marker))
        throw_input(file, "", "holds more than one YAML document or directive", n);
      if (line.find('\0') != std::string::npos) throw_input(file, "", "holds a NUL byte", n);
    }
    if (n < 2) throw_input(file, "", "expected --- after the %YAML line", n + 1);
  }
  text.erase(0, text.find('\n'));
  // The project's YAML loading: a syntax error, an empty document or a root that is not a
  // mapping is an InputError with the line.
  const Doc d{YamlReader::load_string(text, file).node(), file};
  try {
    return parse_calibration(d);
  } catch (const InputError&) {
    throw;
  } catch (const YAML::Exception& e) {
    throw_input(file, "", "not a valid calibration: " + e.msg, e.mark.line >= 0 ? e.mark.line + 1 : -1);
  }
}

Rectification rectify(const StereoCalibration& c, const RectifyOptions& opt) {
  cv::Mat R, T;
  cv::eigen2cv(c.R, R);
  cv::eigen2cv(c.T, T);
  cv::Mat R1, R2, P1, P2, Q;
  const cv::Size in(c.left.width, c.left.height);
  const cv::Size out(int(std::lround(in.width * opt.size_scale)),
                     int(std::lround(in.height * opt.size_scale)));
  cv::stereoRectify(k_mat(c.left), dist_mat(c.left), k_mat(c.right), dist_mat(c.right), in, R, T,
                    R1, R2, P1, P2, Q, opt.zero_disparity ? cv::CALIB_ZERO_DISPARITY : 0,
                    opt.alpha, out);
  Rectification r;
  r.width = out.width;
  r.height = out.height;
  cv::cv2eigen(R1, r.R1);
  cv::cv2eigen(R2, r.R2);
  cv::cv2eigen(P1, r.P1);
  cv::cv2eigen(P2, r.P2);
  cv::cv2eigen(Q, r.Q);
  r.alpha = opt.alpha;
  r.zero_disparity = opt.zero_disparity;
  return r;
}

}  // namespace sltwin::calib
