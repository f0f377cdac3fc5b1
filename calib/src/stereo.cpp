#include "sltwin/calib/stereo.h"
#include "sltwin/core/limits.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/core/persistence.hpp>

#include <fstream>
#include <iterator>
#include <sstream>

#include "sltwin/core/error.h"
#include "sltwin/core/io.h"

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

void write_calibration(const std::filesystem::path& path, const StereoCalibration& c) {
  const std::string tmp = path.string() + ".tmp.yaml";
  {
    cv::FileStorage fs(tmp, cv::FileStorage::WRITE);
    if (!fs.isOpened()) throw std::runtime_error("cannot write " + tmp);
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
  }
  std::filesystem::rename(tmp, path);
}

namespace {
// An !!opencv-matrix node is checked before OpenCV reads it: OpenCV allocates rows x cols
// first and reads the data after, so a node claiming 10^9 rows would take the memory.
void check_matrix_node(const cv::FileNode& n, const std::string& file, const char* name) {
  constexpr int kMax = 16;  // no matrix of a calibration is larger than 4 x 4
  if (!n.isMap()) throw_input(file, name, "is not an OpenCV matrix (!!opencv-matrix with rows, cols, dt, data)");
  const cv::FileNode rows = n["rows"], cols = n["cols"], dt = n["dt"], data = n["data"];
  if (!rows.isInt() || !cols.isInt() || !dt.isString() || !data.isSeq())
    throw_input(file, name, "is not an OpenCV matrix (!!opencv-matrix with rows, cols, dt, data)");
  const int r = int(rows), c = int(cols);
  if (r < 1 || c < 1 || r > kMax || c > kMax) throw_input(file, name, "has an impossible size");
  if (std::string(dt) != "d" && std::string(dt) != "f") throw_input(file, name, "dt must be d or f");
  if (int(data.size()) != r * c)
    throw_input(file, name, "holds " + std::to_string(data.size()) + " values for " + std::to_string(r) + "x" +
                                std::to_string(c));
}

cv::Mat read_mat(const cv::FileStorage& fs, const std::string& file, const char* name, int rows,
                 int cols) {
  cv::FileNode n = fs[name];
  if (n.empty()) throw_input(file, name, "required matrix is missing");
  check_matrix_node(n, file, name);
  cv::Mat m;
  try {
    n >> m;
  } catch (const cv::Exception&) {
    throw_input(file, name, "is not an OpenCV matrix");
  }
  if (m.rows * m.cols == rows * cols && (m.rows == 1 || m.cols == 1) && (rows == 1 || cols == 1))
    m = m.reshape(1, rows);
  if (m.rows != rows || m.cols != cols)
    throw_input(file, name,
                "expected a " + std::to_string(rows) + "x" + std::to_string(cols) + " matrix");
  m.convertTo(m, CV_64F);
  for (int i = 0; i < m.rows; ++i)
    for (int j = 0; j < m.cols; ++j)
      if (!std::isfinite(m.at<double>(i, j))) throw_input(file, name, "contains a non-finite value");
  return m;
}

CameraIntrinsics read_camera(const cv::FileStorage& fs, const std::string& file, const char* K,
                             const char* D, cv::Size size) {
  const cv::Mat k = read_mat(fs, file, K, 3, 3);
  // A pinhole camera matrix [fx 0 cx; 0 fy cy; 0 0 1]: anything else (a skew, which the
  // camera model leaves out, or a singular third row) is refused rather than ignored.
  if (k.at<double>(1, 0) != 0 || k.at<double>(2, 0) != 0 || k.at<double>(2, 1) != 0 || k.at<double>(2, 2) != 1)
    throw_input(file, K, "is not a camera matrix [fx 0 cx; 0 fy cy; 0 0 1]");
  if (k.at<double>(0, 1) != 0) throw_input(file, K, "has a skew (K[0][1] != 0), which the camera model does not have");
  cv::FileNode dn = fs[D];
  if (dn.empty()) throw_input(file, D, "required matrix is missing");
  check_matrix_node(dn, file, D);
  cv::Mat d;
  try {
    dn >> d;
  } catch (const cv::Exception&) {
    throw_input(file, D, "is not an OpenCV matrix");
  }
  if (d.total() != 5 && d.total() != 4)
    throw_input(file, D, "expected 4 or 5 distortion coefficients (k1 k2 p1 p2 [k3])");
  d.convertTo(d, CV_64F);
  for (std::size_t i = 0; i < d.total(); ++i)
    if (!std::isfinite(d.ptr<double>()[i])) throw_input(file, D, "contains a non-finite value");
  CameraIntrinsics c;
  c.width = size.width;
  c.height = size.height;
  c.fx = k.at<double>(0, 0);
  c.fy = k.at<double>(1, 1);
  c.cx = k.at<double>(0, 2);
  c.cy = k.at<double>(1, 2);
  if (!(c.fx > 0 && c.fy > 0)) throw_input(file, K, "focal lengths must be positive");
  for (std::size_t i = 0; i < d.total(); ++i) c.dist[i] = d.ptr<double>()[i];
  return c;
}

StereoCalibration parse_calibration(const cv::FileStorage& fs, const std::string& file);
}  // namespace

StereoCalibration read_calibration(const std::filesystem::path& path) {
  const std::string file = path.string();
  if (!path_exists(path)) throw_input(file, "", "calibration file is missing");
  // The text is checked before OpenCV parses it: OpenCV 4.6's YAML reader loops forever on some
  // malformed directive and document-marker sequences (found by fuzz_calibration). What it
  // writes itself, and what sltwin accepts, is one document: a %YAML:1.0 line, a --- line,
  // then the nodes.
  std::string text;
  {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw_input(file, "", "calibration file is unreadable");
    constexpr std::streamsize kMaxBytes = 1 << 20;  // a calibration is a few kB
    text.assign(std::istreambuf_iterator<char>(in), {});
    if (std::streamsize(text.size()) > kMaxBytes)
      throw_input(file, "", "is larger than 1 MiB: not a calibration");
  }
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
  }
  cv::FileStorage fs;
  try {
    fs.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_YAML);
  } catch (const cv::Exception& e) {
    throw_input(file, "", "not a readable OpenCV FileStorage file: " + e.msg);
  } catch (const std::exception& e) {  // OpenCV's parser lets some of its own failures through
    throw_input(file, "", std::string("not a readable OpenCV FileStorage file: ") + e.what());
  }
  if (!fs.isOpened()) throw_input(file, "", "not a readable OpenCV FileStorage file");
  try {
    return parse_calibration(fs, file);
  } catch (const cv::Exception& e) {
    throw_input(file, "", "not a valid calibration: " + e.msg);
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    throw_input(file, "", std::string("not a valid calibration: ") + e.what());
  }
}

namespace {
cv::Size read_size(const cv::FileStorage& fs, const std::string& file, const char* name) {
  const cv::FileNode n = fs[name];
  if (n.empty()) throw_input(file, name, "required field is missing");
  if (!n.isSeq() || n.size() != 2 || !n[0].isInt() || !n[1].isInt())
    throw_input(file, name, "expected [width, height] in whole pixels");
  const std::string problem = limits::image_size_problem(double(int(n[0])), double(int(n[1])));
  if (!problem.empty()) throw_input(file, name, problem);
  return {int(n[0]), int(n[1])};
}

void check_rotation(const Eigen::Matrix3d& R, const std::string& file, const char* name) {
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 || R.determinant() < 0)
    throw_input(file, name, "is not a rotation (R^T R must be the identity to 1e-6, det R = +1)");
}

StereoCalibration parse_calibration(const cv::FileStorage& fs, const std::string& file) {
  const cv::Size size = read_size(fs, file, "image_size");
  StereoCalibration c;
  c.left = read_camera(fs, file, "K1", "D1", size);
  c.right = read_camera(fs, file, "K2", "D2", size);
  cv::cv2eigen(read_mat(fs, file, "R", 3, 3), c.R);
  cv::cv2eigen(read_mat(fs, file, "T", 3, 1), c.T);
  check_rotation(c.R, file, "R");
  if (!(c.T.norm() > 0)) throw_input(file, "T", "baseline is zero");
  if (!fs["R1"].empty()) {
    Rectification r;
    const cv::Size rs = fs["rectified_size"].empty() ? size : read_size(fs, file, "rectified_size");
    r.width = rs.width;
    r.height = rs.height;
    cv::cv2eigen(read_mat(fs, file, "R1", 3, 3), r.R1);
    cv::cv2eigen(read_mat(fs, file, "R2", 3, 3), r.R2);
    check_rotation(r.R1, file, "R1");
    check_rotation(r.R2, file, "R2");
    cv::cv2eigen(read_mat(fs, file, "P1", 3, 4), r.P1);
    cv::cv2eigen(read_mat(fs, file, "P2", 3, 4), r.P2);
    for (const auto& [P, name] : {std::pair{&r.P1, "P1"}, std::pair{&r.P2, "P2"}})
      if (!((*P)(0, 0) > 0 && (*P)(1, 1) > 0) || (*P)(2, 2) != 1)
        throw_input(file, name, "is not a rectified projection matrix (positive focal lengths, P[2][2] = 1)");
    cv::cv2eigen(read_mat(fs, file, "Q", 4, 4), r.Q);
    if (!fs["rectify_alpha"].empty()) {
      if (!fs["rectify_alpha"].isReal() && !fs["rectify_alpha"].isInt())
        throw_input(file, "rectify_alpha", "must be a number");
      fs["rectify_alpha"] >> r.alpha;
      if (!std::isfinite(r.alpha)) throw_input(file, "rectify_alpha", "must be finite");
    }
    int zd = 0;
    if (!fs["rectify_zero_disparity"].empty()) {
      if (!fs["rectify_zero_disparity"].isInt()) throw_input(file, "rectify_zero_disparity", "must be 0 or 1");
      fs["rectify_zero_disparity"] >> zd;
    }
    r.zero_disparity = zd != 0;
    c.rect = r;
  }
  return c;
}

}  // namespace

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
