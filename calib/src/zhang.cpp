#include "sltwin/calib/zhang.h"

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <map>
#include <stdexcept>
#include <type_traits>

#include "sltwin/core/error.h"
#include "sltwin/core/rng.h"

namespace sltwin::calib {

namespace {

cv::Point3f object_point(const Eigen::Vector3d& p) {
  return {float(p.x()), float(p.y()), float(p.z())};
}
cv::Point2f image_point(const Eigen::Vector2d& p) { return {float(p.x()), float(p.y())}; }

// ---------------------------------------------------------------- detection

cv::Mat to_mat(const ImageU8& img) {
  return cv::Mat(img.height, img.width, CV_8UC1, const_cast<unsigned char*>(img.data.data()));
}

// The 0.5th and 99.5th percentiles map to 0 and 255: robust to a few hot or dead pixels, and
// independent of the bit depth and exposure.
std::optional<cv::Mat> to_8bit(const ImageU16& img) {
  if (img.empty()) return std::nullopt;
  std::vector<unsigned short> v = img.data;
  const auto at = [&](double q) {
    auto it = v.begin() + std::ptrdiff_t(q * double(v.size() - 1));
    std::nth_element(v.begin(), it, v.end());
    return double(*it);
  };
  const double lo = at(0.005), hi = at(0.995);
  if (!(hi > lo)) return std::nullopt;  // a flat image shows no board
  cv::Mat m16(img.height, img.width, CV_16UC1, const_cast<unsigned short*>(img.data.data()));
  cv::Mat m8;
  m16.convertTo(m8, CV_8UC1, 255.0 / (hi - lo), -lo * 255.0 / (hi - lo));
  return m8;
}

double mean_around(const cv::Mat& gray, const Eigen::Vector2d& p) {
  const int x0 = std::clamp(int(std::lround(p.x())), 1, gray.cols - 2);
  const int y0 = std::clamp(int(std::lround(p.y())), 1, gray.rows - 2);
  double s = 0;
  for (int y = y0 - 1; y <= y0 + 1; ++y)
    for (int x = x0 - 1; x <= x0 + 1; ++x) s += gray.at<unsigned char>(y, x);
  return s / 9;
}

// Puts the detector's corner grid into board_corners order (see detect_corners in zhang.h).
void canonical_order(std::vector<Eigen::Vector2d>& p, const Board& b, const cv::Mat& gray) {
  const int nx = b.corners_x();
  // The board x and y axes must map to a clockwise pair in the image (x right, y down), as
  // for any view of the printed face; otherwise the grid was numbered mirrored.
  const Eigen::Vector2d ax = p[1] - p[0], ay = p[nx] - p[0];
  if (ax.x() * ay.y() - ax.y() * ay.x() < 0)
    for (auto row = p.begin(); row != p.end(); row += nx) std::reverse(row, row + nx);
  bool half_turn;
  if ((b.squares_x + b.squares_y) % 2 == 1) {
    // Square (0, 0), outside corner 0, is black; after a half turn it would be white.
    const Eigen::Vector2d bx = p[1] - p[0], by = p[nx] - p[0];
    const double first = mean_around(gray, p[0] - 0.5 * (bx + by));
    const double next = mean_around(gray, p[0] + 0.5 * (bx - by));
    half_turn = first > next;
  } else {
    half_turn = p.back().sum() < p.front().sum();
  }
  if (half_turn) std::reverse(p.begin(), p.end());
}

// Bilinear sample of a CV_32F image (clamped at the border).
double bilinear(const cv::Mat& m, double x, double y) {
  x = std::clamp(x, 0.0, double(m.cols - 1) - 1e-9);
  y = std::clamp(y, 0.0, double(m.rows - 1) - 1e-9);
  const int x0 = int(x), y0 = int(y);
  const double fx = x - x0, fy = y - y0;
  const float* r0 = m.ptr<float>(y0);
  const float* r1 = m.ptr<float>(std::min(y0 + 1, m.rows - 1));
  const int x1 = std::min(x0 + 1, m.cols - 1);
  return (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x1]) + fy * ((1 - fx) * r1[x0] + fx * r1[x1]);
}

// A checkerboard corner is an X-junction of two straight edges, and every X-junction is point
// symmetric about its centre: I(c + v) = I(c - v). Blur keeps that symmetry, so on the
// Gaussian-smoothed image the corner is where the window's antisymmetric part vanishes:
// Gauss-Newton on sum_v w(v) (J(c + v) - J(c - v))^2 over half a disc of offsets v. Unlike
// cv::cornerSubPix, whose gradient-orthogonality estimate moves with the corner's position
// within a pixel (a few hundredths of a pixel, enough to bias f by several 0.01 %), this has
// no preferred sub-pixel phase. Returns nullopt when it does not converge within a pixel.
std::optional<Eigen::Vector2d> symmetric_centre(const cv::Mat& smooth, Eigen::Vector2d c, int r) {
  const Eigen::Vector2d start = c;
  const double sigma_w = 0.5 * r;
  for (int it = 0; it < 20; ++it) {
    Eigen::Matrix2d A = Eigen::Matrix2d::Zero();
    Eigen::Vector2d g = Eigen::Vector2d::Zero();
    for (int dy = 0; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx) {
        if (dy == 0 && dx <= 0) continue;
        if (dx * dx + dy * dy > r * r) continue;
        const double w = std::exp(-(dx * dx + dy * dy) / (2 * sigma_w * sigma_w));
        const double px = c.x() + dx, py = c.y() + dy, mx = c.x() - dx, my = c.y() - dy;
        const double res = bilinear(smooth, px, py) - bilinear(smooth, mx, my);
        constexpr double h = 0.5;
        const Eigen::Vector2d jac((bilinear(smooth, px + h, py) - bilinear(smooth, px - h, py) -
                                   bilinear(smooth, mx + h, my) + bilinear(smooth, mx - h, my)) / (2 * h),
                                  (bilinear(smooth, px, py + h) - bilinear(smooth, px, py - h) -
                                   bilinear(smooth, mx, my + h) + bilinear(smooth, mx, my - h)) / (2 * h));
        A += w * jac * jac.transpose();
        g += w * jac * res;
      }
    if (!(A.determinant() > 1e-12 * A.squaredNorm())) return std::nullopt;
    const Eigen::Vector2d step = -A.ldlt().solve(g);
    c += step;
    if (!c.allFinite() || (c - start).norm() > 1.0) return std::nullopt;
    if (step.norm() < 1e-4) return c;
  }
  return std::nullopt;
}

// cv::cornerSubPix on the full-depth image, each corner with its own window: as large as
// possible for noise, but clear of every other edge (half_width from the caller), as an edge
// that does not pass through the corner biases the solution. Then the symmetric centre on the
// smoothed image, in a window as clear of other edges; cornerSubPix's estimate stands where
// that does not converge.
Eigen::Vector2d refine_corner(const cv::Mat& image, const cv::Mat& smooth, const Eigen::Vector2d& p,
                              double half_width) {
  const int w = std::clamp(int(half_width), 2, 8);
  std::vector<cv::Point2f> q{image_point(p)};
  cv::cornerSubPix(image, q, cv::Size(w, w), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 50, 1e-4));
  const Eigen::Vector2d sub(q[0].x, q[0].y);
  // The smoothing (sigma 1 px) reaches about 2 px: keep the window that far inside.
  const int r = std::clamp(int(half_width) - 1, 2, 7);
  return symmetric_centre(smooth, sub, r).value_or(sub);
}

std::optional<Detection> detect_checkerboard(const cv::Mat& gray, const cv::Mat& image,
                                             const cv::Mat& smooth, const Board& b) {
  std::vector<cv::Point2f> found;
  if (!cv::findChessboardCornersSB(gray, cv::Size(b.corners_x(), b.corners_y()), found,
                                   cv::CALIB_CB_EXHAUSTIVE | cv::CALIB_CB_ACCURACY))
    return std::nullopt;
  Detection d;
  for (const cv::Point2f& q : found) d.points.emplace_back(q.x, q.y);
  canonical_order(d.points, b, gray);
  // The detector's own sub-pixel estimate is biased next to the board's edge (by half a pixel
  // on a steeply tilted board), so every corner is refined again. The nearest other edges are
  // those through the neighbouring corners.
  const int nx = b.corners_x(), ny = b.corners_y();
  std::vector<Eigen::Vector2d> refined(d.points.size());
  for (int y = 0; y < ny; ++y)
    for (int x = 0; x < nx; ++x) {
      const Eigen::Vector2d& p = d.points[y * nx + x];
      double nearest = std::numeric_limits<double>::infinity();
      for (const auto& [dx, dy] :
           {std::pair{-1, 0}, std::pair{1, 0}, std::pair{0, -1}, std::pair{0, 1}})
        if (x + dx >= 0 && x + dx < nx && y + dy >= 0 && y + dy < ny)
          nearest = std::min(nearest, (d.points[(y + dy) * nx + x + dx] - p).norm());
      refined[y * nx + x] = refine_corner(image, smooth, p, 0.5 * nearest - 1);
    }
  d.points = std::move(refined);
  d.ids.resize(d.points.size());
  for (std::size_t k = 0; k < d.ids.size(); ++k) d.ids[k] = int(k);
  return d;
}

// board_albedo paints OpenCV's CharucoBoard layout; OpenCV changed that layout between
// versions (4.7 for boards with an even number of rows), so verify it rather than trust it.
void check_charuco_layout(const cv::aruco::CharucoBoard& cb, const Board& b) {
  const std::vector<Eigen::Vector3d> corners = board_corners(b);
  bool same = cb.chessboardCorners.size() == corners.size();
  for (std::size_t k = 0; same && k < corners.size(); ++k)
    same = std::abs(cb.chessboardCorners[k].x - corners[k].x()) < 1e-6 &&
           std::abs(cb.chessboardCorners[k].y - corners[k].y()) < 1e-6;
  const cv::aruco::Dictionary& dict = *cb.dictionary;
  const int cells = dict.markerSize + 2;
  for (std::size_t m = 0; same && m < cb.objPoints.size(); ++m) {
    const cv::Mat bits =
        cv::aruco::Dictionary::getBitsFromByteList(dict.bytesList.row(cb.ids[m]), dict.markerSize);
    const auto& q = cb.objPoints[m];  // top-left, top-right, bottom-right, bottom-left
    const Eigen::Vector2d o(q[0].x, q[0].y), u(q[1].x - q[0].x, q[1].y - q[0].y),
        v(q[3].x - q[0].x, q[3].y - q[0].y);
    for (int r = 0; same && r < dict.markerSize; ++r)
      for (int c = 0; same && c < dict.markerSize; ++c) {
        const Eigen::Vector2d at = o + (c + 1.5) / cells * u + (r + 1.5) / cells * v;
        const double want = bits.at<unsigned char>(r, c) ? b.albedo_white : b.albedo_black;
        same = board_albedo(b, at) == want;
      }
  }
  if (!same)
    throw std::logic_error(
        "OpenCV's ChArUco board layout differs from the one board_albedo paints");
}

std::optional<Detection> detect_charuco(const cv::Mat& gray, const cv::Mat& image, const cv::Mat& smooth,
                                       const Board& b) {
  const cv::Ptr<cv::aruco::Dictionary> dict =
      cv::aruco::getPredefinedDictionary(aruco_dictionary_id(b.dictionary));
  const cv::Ptr<cv::aruco::CharucoBoard> cb = cv::aruco::CharucoBoard::create(
      b.squares_x, b.squares_y, float(b.square_m), float(b.marker_m), dict);
  check_charuco_layout(*cb, b);
  std::vector<std::vector<cv::Point2f>> markers;
  std::vector<int> marker_ids;
  cv::aruco::detectMarkers(gray, dict, markers, marker_ids);
  if (marker_ids.empty()) return std::nullopt;
  std::vector<cv::Point2f> found;
  std::vector<int> ids;
  cv::aruco::interpolateCornersCharuco(markers, marker_ids, gray, cb, found, ids);
  if (ids.empty()) return std::nullopt;
  // OpenCV 4.6 refines these only to 0.1 px, from the marker outlines (about half a pixel off),
  // so refine again. The nearest other edges are the outlines of the markers in the adjacent
  // squares, whose corners lie diagonally from the chessboard corner.
  Detection d;
  d.ids = ids;
  for (const cv::Point2f& q : found) {
    const Eigen::Vector2d p(q.x, q.y);
    double nearest = std::numeric_limits<double>::infinity();
    for (const auto& m : markers)
      for (const cv::Point2f& c : m)
        nearest = std::min(nearest, (Eigen::Vector2d(c.x, c.y) - p).norm());
    d.points.push_back(refine_corner(image, smooth, p, nearest / std::sqrt(2.0) - 1));
  }
  return d;
}

// gray: 8 bits for the detectors; image: the full-depth data for the sub-pixel refinement.
std::optional<Detection> detect(const cv::Mat& gray, const cv::Mat& image, const Board& b) {
  b.check();
  cv::Mat smooth;
  cv::GaussianBlur(image, smooth, cv::Size(0, 0), 1.0);
  return b.type == Board::checkerboard ? detect_checkerboard(gray, image, smooth, b)
                                       : detect_charuco(gray, image, smooth, b);
}

// ---------------------------------------------------------------- calibration

// OpenCV's default for calibrateCamera, used for every solve. In a narrow field k3 is barely
// observable and keeps the solver from converging tightly; more iterations move fx and cx by
// far less than their standard deviations and cost seconds.
const cv::TermCriteria kCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 30, DBL_EPSILON);

// Zhang's homographies need corners off a single line.
bool collinear(const std::vector<Eigen::Vector3d>& corners, const std::vector<int>& ids,
               double square_m) {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (int id : ids) mean += corners[id].head<2>();
  mean /= double(ids.size());
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (int id : ids) {
    const Eigen::Vector2d d = corners[id].head<2>() - mean;
    cov += d * d.transpose();
  }
  cov /= double(ids.size());
  return Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(cov).eigenvalues()(0) <
         0.01 * square_m * square_m;
}

void add_reason(ViewReport& v, const std::string& why) {
  v.reason += (v.reason.empty() ? "" : "; ") + why;
}

std::string format_px(double v) {
  char s[32];
  std::snprintf(s, sizeof s, "%.3f px", v);
  return s;
}

[[noreturn]] void too_few(const std::vector<ViewReport>& views, int usable, const char* what,
                          const CalibrateOptions& opt) {
  std::string msg = std::to_string(usable) + " of " + std::to_string(views.size()) +
                    " views are usable for the " + what + " solve, at least " +
                    std::to_string(opt.min_views) + " are needed";
  for (const ViewReport& v : views)
    if (!v.reason.empty()) msg += "; view '" + v.name + "': " + v.reason;
  throw_input("", "views", msg);
}

CameraIntrinsics intrinsics(const cv::Mat& K, const cv::Mat& D, int width, int height) {
  CameraIntrinsics c;
  c.width = width;
  c.height = height;
  c.fx = K.at<double>(0, 0);
  c.fy = K.at<double>(1, 1);
  c.cx = K.at<double>(0, 2);
  c.cy = K.at<double>(1, 2);
  for (int i = 0; i < 5; ++i) c.dist[i] = D.at<double>(i);
  return c;
}

int distortion_flags(const CalibrateOptions& opt) {
  return (opt.zero_k3 ? cv::CALIB_FIX_K3 : 0) |
         (opt.zero_tangential ? cv::CALIB_ZERO_TANGENT_DIST : 0);
}

struct CameraFit {
  cv::Mat K, D;
  CameraReport report;
};

// cv::calibrateCameraExtended on every usable view of one camera; views above
// max_view_rms_px are dropped and the solve repeated once.
CameraFit fit_camera(const std::vector<const Detection*>& dets, const char* cam,
                     const std::vector<Eigen::Vector3d>& corners, const Board& board, cv::Size size,
                     const CalibrateOptions& opt, std::vector<ViewReport>& views,
                     double ViewReport::*rms_field) {
  std::vector<int> use;
  for (std::size_t v = 0; v < dets.size(); ++v) {
    const Detection* d = dets[v];
    if (!d)
      add_reason(views[v], std::string(cam) + ": board not found");
    else if (int(d->ids.size()) < opt.min_corners)
      add_reason(views[v], std::string(cam) + ": " + std::to_string(d->ids.size()) +
                               " corners, fewer than min_corners");
    else if (collinear(corners, d->ids, board.square_m))
      add_reason(views[v], std::string(cam) + ": the corners are collinear");
    else
      use.push_back(int(v));
  }
  CameraFit fit;
  for (int pass = 0;; ++pass) {
    if (int(use.size()) < opt.min_views) too_few(views, int(use.size()), cam, opt);
    std::vector<std::vector<cv::Point3f>> object;
    std::vector<std::vector<cv::Point2f>> image;
    for (int v : use) {
      object.emplace_back();
      image.emplace_back();
      for (std::size_t k = 0; k < dets[v]->ids.size(); ++k) {
        object.back().push_back(object_point(corners[dets[v]->ids[k]]));
        image.back().push_back(image_point(dets[v]->points[k]));
      }
    }
    std::vector<cv::Mat> rvecs, tvecs;
    cv::Mat sd_intrinsics, sd_extrinsics, per_view;
    fit.K = cv::Mat();
    fit.D = cv::Mat::zeros(1, 5, CV_64F);  // k1 k2 p1 p2 k3: CameraIntrinsics' model
    fit.report.rms_px =
        cv::calibrateCamera(object, image, size, fit.K, fit.D, rvecs, tvecs, sd_intrinsics,
                            sd_extrinsics, per_view, distortion_flags(opt), kCriteria);
    fit.report.views = int(use.size());
    for (int i = 0; i < 9; ++i) fit.report.std_dev[i] = sd_intrinsics.at<double>(i);
    std::vector<int> keep;
    for (std::size_t i = 0; i < use.size(); ++i) {
      const double e = per_view.at<double>(int(i));
      views[use[i]].*rms_field = e;
      if (pass == 0 && e > opt.max_view_rms_px) {
        add_reason(views[use[i]],
                   std::string(cam) + ": per-view RMS " + format_px(e) + " above max_view_rms_px");
        views[use[i]].*rms_field = ViewReport::kNaN;
      } else {
        keep.push_back(use[i]);
      }
    }
    if (keep.size() == use.size()) return fit;
    use = std::move(keep);
  }
}

}  // namespace

std::optional<Detection> detect_corners(const ImageU8& image, const Board& board) {
  if (image.empty()) return std::nullopt;
  const cv::Mat gray = to_mat(image);
  cv::Mat f;
  gray.convertTo(f, CV_32F);
  return detect(gray, f, board);
}

std::optional<Detection> detect_corners(const ImageU16& image, const Board& board) {
  const std::optional<cv::Mat> gray = to_8bit(image);
  if (!gray) return std::nullopt;
  cv::Mat f;
  cv::Mat(image.height, image.width, CV_16UC1, const_cast<unsigned short*>(image.data.data()))
      .convertTo(f, CV_32F);
  return detect(*gray, f, board);
}

void CalibrateOptions::check() const {
  auto bad = [](const char* f, const char* m) {
    throw std::invalid_argument(std::string("calibrate.") + f + ": " + m);
  };
  if (min_views < 3) bad("min_views", "must be >= 3");
  if (min_corners < 6) bad("min_corners", "must be >= 6");
  if (!(max_view_rms_px > 0)) bad("max_view_rms_px", "must be positive");
}

int CalibrationReport::views_used() const {
  return int(std::count_if(views.begin(), views.end(), [](const ViewReport& v) { return v.used; }));
}

CalibrationReport calibrate_stereo(const std::vector<ViewPair>& views, const Board& board,
                                   const CalibrateOptions& options) {
  if (views.empty()) throw_input("", "views", "no views to calibrate from");
  const int w = views[0].left.width, h = views[0].left.height;
  std::vector<DetectionPair> dets;
  for (std::size_t i = 0; i < views.size(); ++i) {
    const ViewPair& v = views[i];
    for (const ImageU16* img : {&v.left, &v.right})
      if (!img->same_size(w, h))
        throw_input("", "views[" + std::to_string(i) + "]",
                    "view '" + v.name + "' differs in size from the first view");
    dets.push_back({v.name, detect_corners(v.left, board), detect_corners(v.right, board)});
  }
  return calibrate_stereo(dets, board, w, h, options);
}

CalibrationReport calibrate_stereo(const std::vector<DetectionPair>& views, const Board& board,
                                   int width, int height, const CalibrateOptions& opt) {
  opt.check();
  board.check();
  if (width <= 0 || height <= 0) throw std::invalid_argument("calibrate_stereo: empty image size");
  const std::vector<Eigen::Vector3d> corners = board_corners(board);
  for (const DetectionPair& v : views)
    for (const auto* d : {&v.left, &v.right})
      if (*d) {
        if (d->value().ids.size() != d->value().points.size())
          throw std::invalid_argument("calibrate_stereo: ids and points differ in number");
        for (int id : d->value().ids)
          if (id < 0 || id >= int(corners.size()))
            throw std::invalid_argument("calibrate_stereo: corner id out of range");
      }

  CalibrationReport rep;
  for (const DetectionPair& v : views) {
    rep.views.emplace_back();
    rep.views.back().name = v.name;
  }
  const cv::Size size(width, height);
  std::vector<const Detection*> left, right;
  for (const DetectionPair& v : views) {
    left.push_back(v.left ? &*v.left : nullptr);
    right.push_back(v.right ? &*v.right : nullptr);
  }
  CameraFit fl =
      fit_camera(left, "left", corners, board, size, opt, rep.views, &ViewReport::rms_left_px);
  CameraFit fr =
      fit_camera(right, "right", corners, board, size, opt, rep.views, &ViewReport::rms_right_px);
  rep.left = fl.report;
  rep.right = fr.report;

  // Stereo: views both cameras kept, on the corners both saw.
  std::vector<int> use;
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image_l, image_r;
  for (std::size_t v = 0; v < views.size(); ++v) {
    if (std::isnan(rep.views[v].rms_left_px) || std::isnan(rep.views[v].rms_right_px)) continue;
    std::map<int, Eigen::Vector2d> in_right;
    for (std::size_t k = 0; k < right[v]->ids.size(); ++k)
      in_right[right[v]->ids[k]] = right[v]->points[k];
    std::vector<int> common;
    std::vector<cv::Point3f> o;
    std::vector<cv::Point2f> pl, pr;
    for (std::size_t k = 0; k < left[v]->ids.size(); ++k) {
      const auto it = in_right.find(left[v]->ids[k]);
      if (it == in_right.end()) continue;
      common.push_back(it->first);
      o.push_back(object_point(corners[it->first]));
      pl.push_back(image_point(left[v]->points[k]));
      pr.push_back(image_point(it->second));
    }
    if (int(common.size()) < opt.min_corners || collinear(corners, common, board.square_m)) {
      add_reason(rep.views[v], "stereo: too few or collinear corners seen by both cameras");
      continue;
    }
    use.push_back(int(v));
    object.push_back(std::move(o));
    image_l.push_back(std::move(pl));
    image_r.push_back(std::move(pr));
  }

  cv::Mat K1 = fl.K, D1 = fl.D, K2 = fr.K, D2 = fr.D, R, T, E, F, per_view;
  auto solve = [&](int flags) {
    if (int(use.size()) < opt.min_views) too_few(rep.views, int(use.size()), "stereo", opt);
    return cv::stereoCalibrate(object, image_l, image_r, K1, D1, K2, D2, size, R, T, E, F, per_view,
                               flags, kCriteria);
  };
  rep.stereo_rms_px = solve(cv::CALIB_FIX_INTRINSIC);
  // A view whose two images disagree (the board moved between the exposures) is dropped here.
  std::vector<std::size_t> keep;
  for (std::size_t i = 0; i < use.size(); ++i) {
    const double e = std::max(per_view.at<double>(int(i), 0), per_view.at<double>(int(i), 1));
    if (e > opt.max_view_rms_px)
      add_reason(rep.views[use[i]],
                 "stereo: per-view RMS " + format_px(e) + " above max_view_rms_px");
    else
      keep.push_back(i);
  }
  if (keep.size() != use.size()) {
    const auto select = [&keep](auto& v) {
      std::decay_t<decltype(v)> kept;
      for (std::size_t i : keep) kept.push_back(std::move(v[i]));
      v = std::move(kept);
    };
    select(use);
    select(object);
    select(image_l);
    select(image_r);
    rep.stereo_rms_px = solve(cv::CALIB_FIX_INTRINSIC);
  }
  if (opt.joint_refine)
    rep.stereo_rms_px = solve(cv::CALIB_USE_INTRINSIC_GUESS | cv::CALIB_USE_EXTRINSIC_GUESS |
                              distortion_flags(opt));
  for (std::size_t i = 0; i < use.size(); ++i) {
    ViewReport& v = rep.views[use[i]];
    v.used = true;
    v.stereo_rms_left_px = per_view.at<double>(int(i), 0);
    v.stereo_rms_right_px = per_view.at<double>(int(i), 1);
  }

  StereoCalibration& cal = rep.calibration;
  cal.left = intrinsics(K1, D1, width, height);
  cal.right = intrinsics(K2, D2, width, height);
  cv::cv2eigen(R, cal.R);
  cv::cv2eigen(T, cal.T);
  cal.rect = rectify(cal, opt.rectify);
  return rep;
}

// ---------------------------------------------------------------- calibration poses

void PoseSetOptions::check() const {
  auto bad = [](const char* f, const char* m) {
    throw std::invalid_argument(std::string("poses.") + f + ": " + m);
  };
  if (count < 1) bad("count", "must be >= 1");
  if (!(z_min_m > 0)) bad("z_min_m", "must be positive");
  if (!(z_max_m > z_min_m)) bad("z_max_m", "must be above z_min_m");
  if (!(max_tilt_deg >= 0 && max_tilt_deg < 80)) bad("max_tilt_deg", "must be in [0, 80)");
  if (!(max_roll_deg >= 0 && max_roll_deg <= 45)) bad("max_roll_deg", "must be in [0, 45]");
  if (!(border_px >= 0)) bad("border_px", "must be >= 0");
}

namespace {

// Whether the whole board outline is inside the camera's image, with its printed face toward
// the camera. The largest undistorted field radius guards against the distortion polynomial
// folding far-off points back into the image.
bool board_in_view(const CameraIntrinsics& c, const Pose& cam_from_board,
                   const std::vector<Eigen::Vector3d>& outline, const Eigen::Vector3d& centre,
                   double border_px, double r2_max) {
  if (cam_from_board.linear().col(2).dot(cam_from_board * centre) <= 0)
    return false;  // from behind
  for (const Eigen::Vector3d& p : outline) {
    const Eigen::Vector3d q = cam_from_board * p;
    if (q.z() <= 0 || q.head<2>().squaredNorm() > r2_max * q.z() * q.z()) return false;
    const Eigen::Vector2d px = project<double>(c, q);
    if (px.x() < border_px || px.y() < border_px || px.x() > c.width - 1 - border_px ||
        px.y() > c.height - 1 - border_px)
      return false;
  }
  return true;
}

double field_radius2(const CameraIntrinsics& c) {
  double r2 = 0;
  for (const Eigen::Vector2d& corner :
       {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(c.width - 0.5, -0.5),
        Eigen::Vector2d(-0.5, c.height - 0.5), Eigen::Vector2d(c.width - 0.5, c.height - 0.5)})
    r2 = std::max(r2, undistort_normalized(c, corner).squaredNorm());
  return 1.5 * r2;
}

}  // namespace

std::vector<Pose> calibration_poses(const StereoCalibration& cal, const Board& board,
                                    const PoseSetOptions& opt) {
  opt.check();
  board.check();
  // Outline of the physical board, sampled densely enough that distortion cannot bow an edge
  // out of the image between samples.
  const Eigen::Vector2d o = board_origin_m(board), s = board_size_m(board);
  std::vector<Eigen::Vector3d> outline;
  constexpr int kPerEdge = 8;
  const Eigen::Vector2d quad[4] = {o, o + Eigen::Vector2d(s.x(), 0), o + s,
                                   o + Eigen::Vector2d(0, s.y())};
  for (int e = 0; e < 4; ++e)
    for (int k = 0; k < kPerEdge; ++k) {
      const Eigen::Vector2d p = quad[e] + (quad[(e + 1) % 4] - quad[e]) * (double(k) / kPerEdge);
      outline.emplace_back(p.x(), p.y(), 0.0);
    }
  const Eigen::Vector3d centre(o.x() + 0.5 * s.x(), o.y() + 0.5 * s.y(), 0.0);
  Pose right_from_left = Pose::Identity();
  right_from_left.linear() = cal.R;
  right_from_left.translation() = cal.T;
  const double r2_left = field_radius2(cal.left), r2_right = field_radius2(cal.right);
  const double deg = M_PI / 180.0;

  Rng rng(opt.seed);
  std::vector<Pose> poses;
  std::vector<Eigen::Vector2d> centres;  // left-image positions of the chosen board centres
  constexpr int kCandidates = 8, kMaxTries = 20000;
  for (int i = 0; i < opt.count; ++i) {
    const double z_lo = opt.z_min_m + (opt.z_max_m - opt.z_min_m) * i / opt.count;
    const double z_hi = opt.z_min_m + (opt.z_max_m - opt.z_min_m) * (i + 1) / opt.count;
    std::optional<Pose> best;
    Eigen::Vector2d best_px = Eigen::Vector2d::Zero();
    double best_spread = -1;
    int found = 0;
    for (int t = 0; t < kMaxTries && found < kCandidates; ++t) {
      const double z = z_lo + (z_hi - z_lo) * rng.uniform();
      const Eigen::Vector2d u = rng.uniform2();
      const Eigen::Vector2d px(u.x() * (cal.left.width - 1), u.y() * (cal.left.height - 1));
      const Eigen::Vector3d at = unproject(cal.left, px) * z;
      // Facing the left camera along the line of sight, then tilted and rolled.
      const Eigen::Vector3d zb = at.normalized();
      const Eigen::Vector3d xb = (Eigen::Vector3d::UnitX() - zb.x() * zb).normalized();
      Eigen::Matrix3d facing;
      facing << xb, zb.cross(xb), zb;
      const double tilt = opt.max_tilt_deg * deg * std::sqrt(rng.uniform());
      const double dir = 2 * M_PI * rng.uniform();
      const double roll = opt.max_roll_deg * deg * (2 * rng.uniform() - 1);
      Pose p = Pose::Identity();
      p.linear() = facing *
                   Eigen::AngleAxisd(tilt, Eigen::Vector3d(std::cos(dir), std::sin(dir), 0))
                       .toRotationMatrix() *
                   Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()).toRotationMatrix();
      p.translation() = at - p.linear() * centre;
      if (!board_in_view(cal.left, p, outline, centre, opt.border_px, r2_left) ||
          !board_in_view(cal.right, right_from_left * p, outline, centre, opt.border_px, r2_right))
        continue;
      ++found;
      // Best candidate: the one farthest, in the image, from the centres chosen so far.
      double spread = std::numeric_limits<double>::infinity();
      for (const Eigen::Vector2d& c : centres) spread = std::min(spread, (c - px).norm());
      if (spread > best_spread) {
        best_spread = spread;
        best = p;
        best_px = px;
      }
    }
    if (!best)
      throw std::invalid_argument(
          "poses.z_min_m: the board cannot be seen whole by both cameras at " +
          std::to_string(0.5 * (z_lo + z_hi)) + " m; raise the depth range");
    poses.push_back(*best);
    centres.push_back(best_px);
  }
  return poses;
}

}  // namespace sltwin::calib
