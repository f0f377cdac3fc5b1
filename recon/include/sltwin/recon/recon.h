// Reconstruction: the pipeline that real hardware uses. It reads only a Stack and a stereo
// calibration: rectify -> temporal normalisation -> full-search ZNCC -> subpixel -> left-right
// check -> 1D median -> reprojection with Q -> points in the left-camera frame.
#pragma once
#include <filesystem>
#include <limits>
#include <new>
#include <optional>
#include <string>
#include <Eigen/Core>
#include <vector>

#include <nlohmann/json.hpp>

#include "sltwin/calib/stereo.h"
#include "sltwin/core/image.h"
#include "sltwin/core/stack.h"

namespace sltwin::recon {

// 64-byte aligned storage for vector kernels. resize() leaves new elements uninitialised
// (default construction), so large buffers that a pass overwrites completely are not
// zero-filled first; assign() and value-taking constructors initialise as usual.
template <class T>
struct AlignedAlloc {
  using value_type = T;
  AlignedAlloc() = default;
  template <class U>
  AlignedAlloc(const AlignedAlloc<U>&) {}
  T* allocate(std::size_t n) { return static_cast<T*>(::operator new(n * sizeof(T), std::align_val_t(64))); }
  void deallocate(T* p, std::size_t) { ::operator delete(p, std::align_val_t(64)); }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    if constexpr (sizeof...(Args) == 0)
      ::new (static_cast<void*>(p)) U;
    else
      ::new (static_cast<void*>(p)) U(static_cast<Args&&>(args)...);
  }
  template <class U>
  bool operator==(const AlignedAlloc<U>&) const { return true; }
};
template <class T>
using AlignedVector = std::vector<T, AlignedAlloc<T>>;

enum class Subpixel { Parabola, Equiangular, Cosine };
const char* subpixel_name(Subpixel s);
Subpixel parse_subpixel(const std::string& name);  // throws InputError naming "subpixel"

struct ReconOptions {
  double z_min_m = 0.45;          // working range: sets the disparity window
  double z_max_m = 1.5;
  int disparity_margin_px = 2;    // added on both sides of the window
  double min_modulation_dn = 6.0; // temporal std below this (DN) is invalid
  double min_score = 0.6;         // ZNCC below this is rejected
  int lr_max_diff_px = 1;         // left-right consistency tolerance (integer disparities)
  int median_taps = 5;            // 1D horizontal median; 1 disables
  // Peak refinement, compared by `sltwin bench subpixel` on rendered planes: pixel-locking
  // (worst bin) noise-free 0.0022 / 0.0012 px for parabola, 0.0019 / 0.0008 px for the cosine
  // fit, equal under shot and read noise (0.0019 / 0.0012 px, disparity RMS 0.034 / 0.025 px
  // for both); equiangular 0.08 px. Parabola stays the default: the cosine fit's 0.0003 px is
  // far below the noise and costs about 1.7 ms of the 2-core budget.
  Subpixel subpixel = Subpixel::Parabola;
  calib::RectifyOptions rectify;
  int threads = 0;                // 0: all hardware threads
  std::string engine = "fast";    // fast (SIMD, runtime ISA dispatch) | reference (scalar)
  std::string isa = "auto";       // fast engine: auto | avx512 | avx2 | portable
  // Fast engine with 9 to 16 frames: rectify and normalise row by row inside the search (the
  // normalised stacks never reach memory). false: full stacks first, then the search.
  bool fuse = true;
  // Where the working range and the calibration came from, for the window check's messages
  // (check_window): the CLI names --range and the calibration file, a scene its working_range_m.
  std::string range_file = "<options>", range_field = "range";
  std::string calib_file = "<calibration>";
  // Temporal normalisation: "stack" (the default; the paper's Sec. III.B step 2, "performed per
  // pixel": one mean and one norm over all frames) or "group" (frames that share a commanded
  // fringe frequency, each group centred and scaled on its own; FrameGroups).
  std::string normalize = "stack";
  std::string stack_file = "stack.json";  // named by --normalize group's errors
  // The projected code, one frequency per frame in cycles per radian (stack.json's
  // projector.frequency_cycles_per_rad). A Stack's own frames take precedence in reconstruct();
  // check_window() uses these. Empty (or all zero): the code is unknown and its window is not
  // checked.
  std::vector<double> code_cycles_per_rad;
  // A window longer than the code's unique window (CodeWindow) is refused unless this is set
  // (--allow-ambiguous); then gross-error detection runs: a match whose second peak, outside
  // the segment of right pixels around its best match and the two beside it, scores above
  // best - ambiguity_margin is rejected as ambiguous.
  bool allow_ambiguous = false;
  double ambiguity_margin = 0.1;
  // The engines' switch for that detection: 0 off, else the segment width in px (a multiple
  // of 32, up to 4096). reconstruct() sets it from the code when the detection runs.
  int ambiguity_segment_px = 0;
  void check() const;             // throws InputError naming the bad option
};

// --normalize group: the frames that share a commanded fringe frequency (stack.json's
// projector.frequency_cycles_per_rad, equal to 1e-9 relative) form a group, numbered in order of
// their first frame. Each group of a pixel's vector is centred on its own mean and scaled to
// norm 1/sqrt(G) (G groups), so that the ZNCC of two such vectors is the mean of the groups'
// ZNCCs: a gain or offset that changes from one group to the next (speckle that decorrelates
// under motion, a drifting source) does not enter the score. A group whose centred energy is
// below kMinGroupShare of its frames' share of the pixel's (an unmodulated group, which the
// scaling would amplify to full weight) makes the pixel invalid, counted as low modulation.
inline constexpr double kMinGroupShare = 1e-3;
struct FrameGroups {
  std::vector<int> of;    // group of each frame
  std::vector<int> size;  // frames per group
  std::vector<double> cycles_per_rad;  // each group's frequency
  int count() const { return int(size.size()); }
};
// Throws InputError naming `file` (stack.json) and `frames` when a frame records no frequency
// or a group holds fewer than 3 frames (three phase steps determine a fringe's offset,
// amplitude and phase; fewer cannot be centred and scaled without losing the code).
FrameGroups frame_groups(const StackMeta& meta, const std::string& file);
// In place, on one pixel's stack-normalised vector v (frames entries, zero mean, unit norm):
// the group normalisation above. False (v zeroed) when a group falls below kMinGroupShare.
bool regroup(float* v, const FrameGroups& g);

// The projected code's unique window on a rectified grid (docs/limits.md, "The pattern code's
// unique window"): the frequencies of the frames in cycles per rectified pixel (cycles per
// radian over the rectified focal length, the image centre's value) and U, the offset at which
// the code's ZNCC rho(d) first reaches calib::kUniqueSideLobe beyond its main lobe. A search
// window spanning d_max - d_min > U px is ambiguous.
struct CodeWindow {
  bool known = false;                 // false: no frame records a fringe frequency
  std::vector<double> cycles_per_px;  // distinct, highest first
  std::vector<double> frames;         // frames per frequency
  double unique_px = std::numeric_limits<double>::infinity();
  double main_lobe_half_width_px = 0;
  // The detection's segment width: a multiple of 32 that covers the main lobe, about 0.4 U.
  int segment_px = 64;
};
// max_px: how far rho is followed (the rectified width: no window is longer).
CodeWindow code_window(const std::vector<double>& frame_cycles_per_rad, double f_rect_px, double max_px);
// The per-frame fringe frequencies a Stack records (cycles per radian; 0 where none).
std::vector<double> frame_frequencies(const StackMeta& meta);

// Threads a command may ask for (0: all hardware threads); TBB arenas far beyond the cores
// are not safe (a 100000-slot arena crashed a worker thread).
inline constexpr int kMaxThreads = 256;
// The largest working range end (m): the disparity at infinity is reached long before.
inline constexpr double kMaxRangeM = 1e6;

struct ReconResult {
  calib::Rectification rect;
  int d_min = 0, d_max = 0;       // disparity window searched (px)
  ImageF disparity;               // rectified grid, after LR check and median; NaN invalid
  ImageF disparity_raw;           // rectified grid, subpixel before the median; NaN invalid
  ImageF score;                   // rectified grid, ZNCC at the best match; NaN invalid
  ImageF X, Y, Z;                 // rectified grid, points in the left-camera frame; NaN invalid
  ImageF depth;                   // raw left grid, z in the left-camera frame; 0 invalid
  std::string engine;             // engine and ISA actually used
  CodeWindow code;                // the Stack's code (or the options')
  bool code_exceeded = false;     // d_max - d_min > code.unique_px
  int ambiguity_segment_px = 0;   // > 0: gross-error detection ran (counts["ambiguous"])
  FrameGroups groups;             // --normalize group: the groups used (empty otherwise)
  nlohmann::json counts = nlohmann::json::object();
  nlohmann::json timings_ms = nlohmann::json::object();
};

// Rectified, temporally normalised stack: per pixel a zero-mean, unit-norm vector of the
// frames, padded with zeros to `stride` floats (8, 16 or 32), so that a dot product is the ZNCC.
struct NormalizedStack {
  int width = 0, height = 0, frames = 0, stride = 0;
  AlignedVector<float> data;        // (y * width + x) * stride + t, plus 16 pixels of zero padding
  std::vector<unsigned char> valid; // y * width + x
  const float* at(int x, int y) const { return data.data() + (std::size_t(y) * width + x) * stride; }
  bool ok(int x, int y) const { return valid[std::size_t(y) * width + x] != 0; }
};

// Disparity window of the working range for a rectification (from the raw image corners
// and centre at z_min and z_max), widened by the margin. Throws InputError (through
// check_window's rules) where the window is not finite or no engine could take it.
std::pair<int, int> disparity_window(const calib::StereoCalibration& c, const calib::Rectification& r,
                                     const ReconOptions& opt);
// The same in real numbers, before rounding and the margin, for a range [z_near, z_far]:
// ok is false where a ray of the range leaves the rectified cameras' front (or is not finite).
struct DisparitySpan {
  double lo = 0, hi = 0;
  bool ok = false;
};
DisparitySpan disparity_span(const calib::StereoCalibration& c, const calib::Rectification& r, double z_near,
                             double z_far);
// Why an engine ("fast" or "reference") cannot search the window [d_min, d_max] on a rectified
// grid `width` px wide, or "". Both take disparities within +-(width - 1) px (a larger one
// matches nothing); the fast engine's row buffers also hold at most kFastMaxRowPx of
// padded row plus window (recon/src/zncc_fast.cpp).
std::string window_problem(int width, double d_min, double d_max, const std::string& engine);
inline constexpr int kFastMaxRowPx = 4112;

struct CheckedWindow {
  calib::Rectification rect;
  int d_min = 0, d_max = 0;
};
// The rectification and the disparity window of a calibration under the options, checked
// before anything is allocated: every rectification output finite, the baseline within 45 deg
// of the rectified x axis, every raw image corner in front of its rectified camera, a window
// the engine can take and, with opt.code_cycles_per_rad and unless opt.allow_ambiguous, one the
// code is unique over (CodeWindow). Throws InputError naming opt.range_file / opt.range_field
// with the range that would fit (the nearest near distance for the far one), or naming the
// calibration field (T, D1, ...) of `calib_file` when no range could fit.
CheckedWindow check_window(const calib::StereoCalibration& c, const ReconOptions& opt, const std::string& calib_file);
// Before a renderer writes a Stack: the rig's true calibration over the scene's working range
// must give a window that `sltwin reconstruct` takes (fast engine, default options), or the
// renderer would write a stack its own reconstruction refuses. Range errors name
// `range_field` of `scene_file`; calibration errors name the scene's rig.camera.
// With the scene's code (its projector's per-frame frequencies, cycles per radian), a window
// longer than the code's unique window is refused too, unless allow_ambiguous; the check's
// findings are returned.
struct CodeCheck {
  CheckedWindow window;
  CodeWindow code;
  bool exceeded = false;  // window.d_max - window.d_min > code.unique_px
  std::string problem;    // then, the message check_window gives
};
CodeCheck check_scene_window(const calib::StereoCalibration& truth, double z_min_m, double z_max_m,
                             const std::string& scene_file, const std::string& range_field = "working_range_m",
                             const std::vector<double>& code_cycles_per_rad = {}, bool allow_ambiguous = false);
// The window of a calibration under the options and the code of opt.code_cycles_per_rad,
// checked as check_window does, except that a window longer than the code is reported, not
// refused.
CodeCheck check_code_window(const calib::StereoCalibration& c, const ReconOptions& opt, const std::string& calib_file);
// A line for stderr when gross-error detection ran ("" otherwise): the window, the code's
// limit and the fraction rejected.
std::string ambiguity_note(const ReconResult& r);
// The range [near, far] the engine takes that keeps opt's far end and starts as near as
// possible (near rounded up to 3 significant digits), or nothing when no near distance fits
// with that far end.
// max_span_px: the window may also span at most this (the code's unique window, when it
// applies).
std::optional<std::pair<double, double>> fitting_range(const calib::StereoCalibration& c,
                                                       const calib::Rectification& r, const ReconOptions& opt,
                                                       double max_span_px = std::numeric_limits<double>::infinity());

// Bilinear rectification look-up table of one camera: for each rectified pixel, the raw
// top-left source index (-1 when the 2x2 support leaves the raw image) and its four weights.
// Float weights: no fixed-point subpixel grid (cv::remap quantises to 1/32 px).
struct RemapLut {
  int width = 0, height = 0;          // rectified size
  int src_width = 0, src_height = 0;  // raw size
  std::vector<int> index;
  // Bilinear weights as four planes of width * height: (x0,y0) (x0+1,y0) (x0,y0+1) (x0+1,y0+1).
  std::vector<float> weight;
  const float* w(int k) const { return weight.data() + std::size_t(k) * width * height; }
  // Per group of 16 rectified pixels of a row (groups_per_row() per row): the raw index of the
  // top-left of a 32-pixel window over two rows (rows y and y + 1 of it hold the top and bottom
  // taps) and 32 16-bit permute lanes into [row y | row y+1] of that window (0-15: left taps,
  // 16-31: right taps). group_base is -1 where the taps do not fit one window.
  std::vector<int> group_base;
  std::vector<unsigned short> group_perm;
  int groups_per_row() const { return (width + 15) / 16; }
};
RemapLut make_remap_lut(const calib::CameraIntrinsics& K, const Eigen::Matrix3d& R,
                        const Eigen::Matrix<double, 3, 4>& P, int out_w, int out_h);

// Rectifies one camera's frames through the table and normalises them (temporal mean and
// norm per pixel) in one pass, writing the time-major layout directly. With simd (and 9 to 16
// frames) the work runs on vectors of the ISA named by `isa` (auto, avx512, avx2, portable),
// gathering straight from the planar frames; otherwise a plain loop.
NormalizedStack rectify_normalize(const std::vector<ImageU16>& frames, int max_dn, const RemapLut& lut,
                                  double min_modulation_dn, bool simd = true, const std::string& isa = "auto",
                                  const FrameGroups* groups = nullptr);
// The same into existing storage (capacity is reused: no allocation for a stack of the same size).
// groups (non-null): the group normalisation (regroup) after the stack's, on every path.
void rectify_normalize_into(const std::vector<ImageU16>& frames, int max_dn, const RemapLut& lut,
                            double min_modulation_dn, bool simd, const std::string& isa, NormalizedStack& out,
                            const FrameGroups* groups = nullptr);
// The same, building the table first.
NormalizedStack rectify_normalize(const std::vector<ImageU16>& frames, int max_dn,
                                  const calib::CameraIntrinsics& K, const Eigen::Matrix3d& R,
                                  const Eigen::Matrix<double, 3, 4>& P, int out_w, int out_h,
                                  double min_modulation_dn);

// Everything that depends only on the calibration and the options, computed once and reused
// for every stack of a camera (as the hardware pipeline keeps its look-up tables).
struct ReconPlan {
  calib::StereoCalibration calib;
  calib::Rectification rect;
  int d_min = 0, d_max = 0;
  RemapLut lut_left, lut_right;
  // Per raw left pixel, where it lands on the rectified grid: the top-left neighbour (x0 is
  // kOutside when the 2x2 support misses the image), the bilinear fractions, and z_num, with
  // z = z_num / (Q32 d + Q33) the depth in the left-camera frame for a rectified disparity d.
  static constexpr int kOutside = -0x40000000;
  std::vector<int> raw_x0, raw_y0;               // raw row-major
  std::vector<float> raw_fx, raw_fy, raw_znum;
};
ReconPlan make_plan(const calib::StereoCalibration& calib, const ReconOptions& opt);

struct MatchResult {
  ImageF disparity;  // subpixel, NaN invalid (rectified left grid)
  ImageF score;
  long candidates = 0, matched = 0, lr_rejected = 0, low_score = 0, edge = 0;
  long ambiguous = 0;  // rejected by gross-error detection (ReconOptions::ambiguity_segment_px)
  // Fast engine: CPU time (summed over threads) of the search proper and of the per-pixel
  // score threshold, LR check and subpixel pass, which run fused row by row.
  double search_cpu_ms = 0, post_cpu_ms = 0;
  double rectify_cpu_ms = 0;  // fused with rectification: its CPU time (else 0)
};

// Scalar reference full-search ZNCC with subpixel refinement and the left-right check.
MatchResult match_reference(const NormalizedStack& L, const NormalizedStack& R, int d_min,
                            int d_max, const ReconOptions& opt);

// 1D horizontal median over valid neighbours.
ImageF median_1d(const ImageF& d, int taps);

ReconResult reconstruct(const Stack& stack, const calib::StereoCalibration& calib,
                        const ReconOptions& opt);
// Buffers of the pipeline kept between stacks of one camera (a live or replay loop holds one).
struct ReconWorkspace {
  NormalizedStack left, right;
};
ReconResult reconstruct(const Stack& stack, const ReconPlan& plan, const ReconOptions& opt,
                        ReconWorkspace* workspace = nullptr);

// The reconstructed points (left-camera frame, m) with their ZNCC scores, in grid order,
// skipping invalid pixels: the scene cloud for localization.
void valid_points(const ReconResult& r, std::vector<Eigen::Vector3d>& points, std::vector<float>& scores);

// Writes cloud.ply, depth.exr, disparity.exr, score.exr, rectification.yaml and recon.json
// into a directory, atomically.
void write_recon(const std::filesystem::path& dir, const ReconResult& r,
                 const calib::StereoCalibration& calib, const ReconOptions& opt,
                 const nlohmann::json& provenance);
// The same files into an existing directory (the caller owns atomicity).
void write_recon_files(const std::filesystem::path& dir, const ReconResult& r,
                       const calib::StereoCalibration& calib, const ReconOptions& opt,
                       const nlohmann::json& provenance);

}  // namespace sltwin::recon
