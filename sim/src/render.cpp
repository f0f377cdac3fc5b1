#include "sltwin/sim/render.h"

#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <complex>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <utility>

#include "sltwin/calib/projector.h"
#include "sltwin/core/error.h"
#include "sltwin/core/huge_pages.h"
#include "sltwin/core/io.h"
#include "sltwin/core/limits.h"
#include "sltwin/core/progress.h"
#include "sltwin/core/rng.h"
#include "sltwin/materials/brdf.h"
#include "sltwin/sim/ray_scene.h"
#include "sltwin/sim/sensor.h"
#include "sltwin/sim/expose.h"
#include "sltwin/sim/speckle.h"
#include "sltwin/sim/spectral.h"
#include "sltwin/core/phase.h"

namespace sltwin::sim {

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

using scenes::kMaxSupersampling;

// One supersample of one pixel: the hit point in the projector frame and its signal rate
// (e-/s) for a fringe factor of 1. rate == 0 means no light from the projector.
struct Sample {
  Eigen::Vector3f xp;
  float rate;
  // Speckle on: the coherent field deposited on this grid cell by the scatterers around it
  // (sim/speckle.h), for the projector centre as the source; the per-source path differences
  // are applied per frequency at this cell's point xp. Set for every hit, lit or not.
  std::complex<float> field;
};

// One camera supersample's hit, resolved before its shadow rays are traced.
struct RowPoint {
  Eigen::Vector3d X, nrm;
  int sp = -1;                      // index into the row's surface points; -1: no hit
  int sun_ray = -1, proj_ray = -1;  // indices into the row's shadow rays; -1: none
  double e = 0;                     // projector irradiance before the shadow test
};

// One row's lit supersamples, laid out by component, and their phases from the two sources of
// one frequency. The paths relative to the projector centre take the cancellation-free form
// |x - p| - |x| = (|p|^2 - 2 x.p) / (|x - p| + |x|); the loop has no call and no branch, so it
// vectorizes.
struct RowPhases {
  std::vector<double> x, y, z, c1, s1, c2, s2, dr;
  std::vector<std::size_t> g;  // grid cell
  std::vector<std::complex<float>> field;
  void clear() {
    x.clear();
    y.clear();
    z.clear();
    g.clear();
    field.clear();
  }
  void push(const Sample& s, std::size_t cell) {
    x.push_back(s.xp.x());
    y.push_back(s.xp.y());
    z.push_back(s.xp.z());
    g.push_back(cell);
    field.push_back(s.field);
  }
  void phases(const calib::FringeSources& src);
};

// The kernel of RowPhases::phases, built for three instruction sets (GCC picks the best one at
// load time): with AVX-512 it runs about 6x faster than with the x86-64 baseline. render.cpp is
// compiled without fused multiply-adds, so every set gives the same bits.
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#endif
void two_source_phases(std::size_t m, const double* __restrict X, const double* __restrict Y,
                       const double* __restrict Z, double k, const double* p1, const double* p2, double* __restrict C1,
                       double* __restrict S1, double* __restrict C2, double* __restrict S2, double* __restrict DR) {
  const double p1x = p1[0], p1y = p1[1], p1z = p1[2], q1 = p1x * p1x + p1y * p1y + p1z * p1z;
  const double p2x = p2[0], p2y = p2[1], p2z = p2[2], q2 = p2x * p2x + p2y * p2y + p2z * p2z;
  for (std::size_t i = 0; i < m; ++i) {
    const double px = X[i], py = Y[i], pz = Z[i];
    const double r0 = std::sqrt(px * px + py * py + pz * pz);
    const double ax = px - p1x, ay = py - p1y, az = pz - p1z;
    const double bx = px - p2x, by = py - p2y, bz = pz - p2z;
    const double r1 = (q1 - 2 * (px * p1x + py * p1y + pz * p1z)) / (std::sqrt(ax * ax + ay * ay + az * az) + r0);
    const double r2 = (q2 - 2 * (px * p2x + py * p2y + pz * p2z)) / (std::sqrt(bx * bx + by * by + bz * bz) + r0);
    const SinCos e1 = sincos_phase(k * r1), e2 = sincos_phase(k * r2);
    C1[i] = e1.c;
    S1[i] = e1.s;
    C2[i] = e2.c;
    S2[i] = e2.s;
    DR[i] = r1 - r2;
  }
}

void RowPhases::phases(const calib::FringeSources& src) {
  const std::size_t m = g.size();
  for (auto* v : {&c1, &s1, &c2, &s2, &dr}) v->resize(m);
  two_source_phases(m, x.data(), y.data(), z.data(), src.k, src.p1.data(), src.p2.data(), c1.data(), s1.data(),
                    c2.data(), s2.data(), dr.data());
}

// One supersample footprint on a facet's scatterer lattice (StackRenderer::footprint_field):
// the footprint's centre in plane coordinates (u, v), the inverse of its plane-to-grid Jacobian,
// and the path of a scatterer at plane offset (du, dv) as h * obl + c0 + b . d + d^T Q d.
struct FootprintCoef {
  const SpeckleParams* p;
  const FacetLattice* L;
  double u, v, ji00, ji01, ji10, ji11, half, obl, c0, b1, b2, q11, q12, q22, k;
};

// The kernels of footprint_field, built for the same instruction sets as two_source_phases,
// with the same bits on each. The first, over the m lattice cells (I, J) of a footprint
// flattened (its rows are only a few cells long, too short for vectors of 8): each cell's
// scatterer's grid offset (gx, gy) from the centre cell and its unit phasor (ar, ai), zero
// outside the block of bn x bn cells, [-half, half)^2.
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#endif
void footprint_cells(const FootprintCoef& c, int m, const std::int64_t* __restrict I, const std::int64_t* __restrict J,
                     float* __restrict AR, float* __restrict AI, float* __restrict GX, float* __restrict GY) {
  const FootprintCoef f = c;
  const SpeckleParams p = *c.p;
  const FacetLattice& L = *c.L;
  for (int t = 0; t < m; ++t) {
    const Scatterer sc = lattice_scatterer(p, L, I[t], J[t]);
    const double du = sc.u - f.u, dv = sc.v - f.v;
    const double gx = f.ji00 * du + f.ji01 * dv, gy = f.ji10 * du + f.ji11 * dv;
    // Bitwise, not short-circuit: the loop stays free of branches and vectorizes.
    const double inside = double((gx >= -f.half) & (gx < f.half) & (gy >= -f.half) & (gy < f.half));
    const double path = sc.h * f.obl + f.c0 + f.b1 * du + f.b2 * dv + (f.q11 * du + 2 * f.q12 * dv) * du + f.q22 * dv * dv;
    const SinCos e = sincos_phase(f.k * path);
    AR[t] = float(inside * e.c);
    AI[t] = float(inside * e.s);
    GX[t] = float(gx);
    GY[t] = float(gy);
  }
}

inline float clampf(float v, float lo, float hi) { return std::min(std::max(v, lo), hi); }
// A point at (px, py) in cell units spread by bilinear weights: the cell (bx, by) below and left
// of it and the weights of (bx, by), (bx + 1, by), (bx, by + 1), (bx + 1, by + 1).
struct Bilinear {
  int bx, by;
  float w[4];
};
Bilinear bilinear_at(double px, double py) {
  const double fx0 = std::floor(px), fy0 = std::floor(py);
  const float fx = float(px - fx0), fy = float(py - fy0);
  return {int(fx0), int(fy0), {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy}};
}

// floor(v) for v in (-8, 2^23): by truncation, which vectorizes (std::floor does not, inside a
// target_clones function).
inline float floor_small(float v) { return float(int(v + 8.f)) - 8.f; }

// The second: each scatterer's place in the bordered (bn + 2)^2 block. It falls in cell OWN
// (whose amplitude it takes) and is spread by bilinear weights onto the 2 x 2 cells o, o + 1,
// o + stride, o + stride + 1, o = IDX; W0..W7 are the real and imaginary parts of the four
// deposits, with the amplitude AMP of cell OWN. Clamps, not branches: a
// scatterer outside the block has a zero phasor and lands on the border.
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#endif
void footprint_deposits(int m, int bn, const float* __restrict AR, const float* __restrict AI,
                        const float* __restrict GX, const float* __restrict GY, const float* __restrict AMP,
                        int* __restrict IDX, float* __restrict W0, float* __restrict W1, float* __restrict W2,
                        float* __restrict W3, float* __restrict W4, float* __restrict W5, float* __restrict W6,
                        float* __restrict W7) {
  const float centre = 0.5f * float(bn - 1), top = float(bn - 1), fstride = float(bn + 2), fbn = float(bn);
  for (int t = 0; t < m; ++t) {
    const float px = clampf(centre + GX[t], -0.5f, top + 0.5f), py = clampf(centre + GY[t], -0.5f, top + 0.5f);
    const float ox = clampf(floor_small(px + 0.5f), 0.f, top), oy = clampf(floor_small(py + 0.5f), 0.f, top);
    const float bx = clampf(floor_small(px), -1.f, top), by = clampf(floor_small(py), -1.f, top);
    const float fx = px - bx, fy = py - by, re = AR[t], im = AI[t];
    const float w00 = (1 - fx) * (1 - fy), w10 = fx * (1 - fy), w01 = (1 - fx) * fy, w11 = fx * fy;
    IDX[t] = int((by + 1) * fstride + bx + 1);
    const float a = AMP[int(oy * fbn + ox)];
    W0[t] = a * (w00 * re);
    W1[t] = a * (w00 * im);
    W2[t] = a * (w10 * re);
    W3[t] = a * (w10 * im);
    W4[t] = a * (w01 * re);
    W5[t] = a * (w01 * im);
    W6[t] = a * (w11 * re);
    W7[t] = a * (w11 * im);
  }
}

// The directional albedo of a surface point toward wo, the integral of f cos over the upper
// hemisphere: the mean weight of 16 BSDF samples (exact for a Lambertian surface), stratified
// 4 x 4 over the direction and in 16 strata, randomly paired with those, over the lobe choice;
// from a stream hashed from the point's place in the image.
double directional_albedo(const materials::SurfacePoint& sp, const Eigen::Vector3d& wo, std::uint64_t seed) {
  constexpr int k = 4;
  Rng rng(seed);
  // The lobe strata in a random order per point (Fisher-Yates): a fixed pairing with the
  // direction strata would always give a lobe the same directions, a bias no average removes.
  int lobe[k * k];
  for (int s = 0; s < k * k; ++s) lobe[s] = s;
  for (int s = k * k - 1; s > 0; --s) std::swap(lobe[s], lobe[std::min(s, int(rng.uniform() * (s + 1)))]);
  double sum = 0;
  for (int j = 0; j < k; ++j)
    for (int i = 0; i < k; ++i) {
      const Eigen::Vector3d u = rng.uniform3();
      const double u3 = (lobe[j * k + i] + u.z()) / (k * k);
      const materials::BsdfSample bs = materials::sample(sp.bsdf, sp.frame, wo, (i + u.x()) / k, (j + u.y()) / k, u3);
      if (bs.weight > 0 && bs.wi.dot(sp.frame.n) > 0) sum += bs.weight;
    }
  return sum / (k * k);
}

// The stack renderer. One "instant" is a trace of both cameras' supersample grids with the
// geometry at given times (one time per image row: a rolling shutter exposes rows at different
// times); shading turns an instant into the signal rate of frames. A static scene needs one
// instant for the whole stack. Under motion every frame is the mean of motion_samples instants
// spread over its exposure.
class StackRenderer {
 public:
  StackRenderer(const scenes::Scene& scene, const RenderOptions& opt);
  RenderResult run();

 private:
  // Where everything is at one time.
  struct PoseSet {
    Pose world_from_cam[2], cam_from_world[2];
    Pose projector_from_world;
    Eigen::Vector3d projector_center;
    std::vector<Pose> world_from_object, object_from_world;
  };
  // One supersample's light along an interreflection chain, ending at a vertex lit by the
  // projector; k is the supersample's index within its row (x * nss + subsample).
  struct IndirectSample {
    std::uint32_t k;
    Sample s;
  };
  struct Instant {
    std::vector<Sample, HugePageAllocator<Sample>> samples;  // direct light, W * H * nss
    std::vector<std::vector<IndirectSample>> indirect;  // per row
    ImageF sun;                                        // incoherent sunlight (e-/s per pixel)
    // Thin-lens defocus W20 (waves) of each supersample's first hit; empty when all is in focus.
    std::vector<float> defocus;
    // Speckle on: 1 for the grid cells whose ray hit something (only those take deposits).
    std::vector<std::uint8_t> hit;
  };
  using RowTime = std::function<double(int)>;

  PoseSet poses_at(double t) const;
  double projector_irradiance(const RayScene& rays, const PoseSet& ps, const Eigen::Vector3d& x,
                              const Eigen::Vector3d& n, double t, long& count) const;
  // Its two parts: the irradiance before the shadow test, and the shadow ray toward the source.
  double projector_unshadowed(const PoseSet& ps, const Eigen::Vector3d& x, const Eigen::Vector3d& n) const;
  ShadowRay projector_shadow_ray(const PoseSet& ps, const Eigen::Vector3d& x) const;
  materials::SurfacePoint surface_point(const PoseSet& ps, int mesh, const Eigen::Vector3d& X,
                                        const Eigen::Vector3d& nrm, double footprint_m) const;
  // Mean print albedo of a board over a supersample's cell (side `cell` px, centred on px).
  double board_albedo_over_cell(const PoseSet& ps, int mesh, const calib::CameraIntrinsics& K,
                                const Eigen::Vector3d& origin, const Eigen::Matrix3d& R, const Eigen::Vector2d& px,
                                double cell, const Eigen::Vector3d& X, const Eigen::Vector3d& nrm) const;
  // The scatterers in the footprint of a block of bn x bn grid cells on one facet (sim/speckle.h):
  // one supersample (bn = 1) or a whole pixel (bn = n, n odd), deposited by bilinear weights
  // onto the (bn + 2)^2 cells of the block and its border, acc row-major. X: the hit of the
  // block's centre cell on triangle `prim` of `mesh`; o: the camera centre; t_d, d: its ray as
  // X = o + t_d d with d the world direction scaled to unit camera-frame z, and dd_x, dd_y its
  // change per grid cell; nrm, wi, wo: the shading normal and the unit directions to the
  // projector and the camera; rates: each cell's signal, row-major. A scatterer takes the
  // amplitude of the cell its image falls in. False (acc untouched) when the footprint is
  // degenerate or spans more than 64 lattice cells (grazing incidence).
  bool footprint_field(const PoseSet& ps, int mesh, int prim, const Eigen::Vector3d& X, const Eigen::Vector3d& o,
                       double t_d, const Eigen::Vector3d& d, const Eigen::Vector3d& dd_x, const Eigen::Vector3d& dd_y,
                       const Eigen::Vector3d& nrm, const Eigen::Vector3d& wi, const Eigen::Vector3d& wo, int bn,
                       const double* rates, std::complex<float>* acc) const;
  // The coherent surface field of a projector-lit point reached over `path_m` from the camera.
  std::complex<float> surface_field(int object, const PoseSet& ps, int mesh, const Eigen::Vector3d& X,
                                    const Eigen::Vector3d& nrm, const Eigen::Vector3d& wi,
                                    const Eigen::Vector3d& wo, double path_m, double rate) const;
  // shade_samples false: only what the truth needs (hits, materials, projector visibility for
  // the purity mask), without sunlight, interreflection chains or speckle fields.
  void trace(const RayScene& rays, int c, const RowTime& row_time, Instant& out, CameraTruth* truth, long& count,
             bool shade_samples = true);
  // One specular or glossy chain from a camera hit, as it goes (interreflect_row).
  struct Chain {
    int x, sub;
    Eigen::Vector3d X, nrm, wo;
    materials::SurfacePoint sp;
    double thr, path, cos4;
    Rng rng;
    float* sun_cell;  // the supersample's sunlight cell, or null without sun
    Eigen::Vector3d wi;
    double e = 0;     // the projector's unshadowed irradiance at the vertex
    int sun_ray = -1, proj_ray = -1;
    int mesh = -1;    // the mesh of the vertex
  };
  // True when a surface starts or continues a chain: one with a specular or glossy lobe.
  static bool chains(const materials::Bsdf& b);
  // Follows the chains of row y from their camera hits, depth by depth: each depth's rays, then
  // its shadow rays toward the sun and the projector, are traced together in 16-ray packets.
  // Appends the projector-lit vertices' light to the row's indirect list, chain by chain and
  // vertex by vertex (the order of one chain after the other), and the sun-lit ones' to the sun
  // grid. The chains are consumed.
  void interreflect_row(const RayScene& rays, const PoseSet& ps, double t, int c, int y, std::vector<Chain>& chains,
                        std::vector<IndirectSample>& out, long& count) const;
  void shade(const Instant inst[2], const std::vector<int>& frames, std::vector<ImageF> out[2]);
  // Camera-frame unit directions of row y's supersample rays, W * nss of them, x-major.
  void row_ray_dirs(int c, int y, Eigen::Vector3d* out) const;
  double sun_in_band(double chief) const;
  // The largest image displacement (px) of any object's bounding-box corner or centre during
  // one exposure, over the frames and both cameras.
  double max_blur_px(const std::vector<int>& frames, double period, double exposure) const;

  const scenes::Scene& scene_;
  const calib::RigDefinition& rig_;
  RenderOptions opt_;
  int W_, H_, n_, nss_, F_;
  calib::CameraIntrinsics K_[2];
  Pose device_from_cam_[2];
  double lambda_laser_, k_laser_, e_per_radiance_, sun_e_per_radiance_ = 0;
  double ambient_ = 0;  // sun.ambient_fraction
  ImageF laser_filter_[2], chief_[2];
  std::vector<double> sun_table_;
  double sun_table_step_ = 0;
  SpeckleParams speckle_;
  std::vector<std::vector<FacetLattice>> lattices_;  // speckle on: per object and triangle, its plane's scatterer lattice
  std::unique_ptr<PupilFilter> pupil_;
  // render.lens_psf: incoherent images (speckle-free laser light, the sun) through the lens's
  // OTF with the thin-lens defocus; off, an ideal lens.
  bool lens_psf_ = true;
  // The OTF per defocus layer (W20 in 1/32 wave) at the emitted laser wavelength, or at the
  // filter's centre for the sun, made on first use and shared by the cameras, the frequencies
  // and (under motion) the instants; construction is deterministic.
  const OtfFilter& otf(bool sun, double defocus_waves);
  std::mutex otf_mutex_;
  std::map<std::pair<bool, long>, std::unique_ptr<const OtfFilter>> otf_;
  std::vector<MirrorFrame> mirror_;
  tbb::task_arena arena_;
  std::unique_ptr<Progress> progress_;
  // Under motion every instant traces the same camera rays: their camera-frame unit directions
  // per supersample, computed once (undistortion is a Newton solve).
  std::vector<Eigen::Vector3d> ray_dirs_[2];
  // W20 per unit of (1/z - 1/focus) in waves, per camera: A^2 / (8 lambda), A = f / F#.
  double defocus_per_inv_m_[2] = {0, 0};
  int max_layers_ = limits::kMaxDefocusLayers;  // defocus layers a grid may have (its FFT's size)
};

// Defocus layers: W20 quantised to 1/32 wave (a phase error of at most pi/32 at the pupil
// edge); each layer of a grid is filtered with its own pupil or OTF and the results summed,
// which is exact for the quantised depths because imaging is linear (in the field for coherent
// light, in intensity for incoherent light).
struct DefocusLayers {
  std::vector<int> q;                // W20 of each layer in 1/32 wave, increasing; {0} in focus
  std::vector<std::uint32_t> layer;  // per grid cell: its index into q (kNone where unlit)
  static constexpr std::uint32_t kNone = ~0u;
};

// More defocus layers than limits::kMaxDefocusLayers (or, times the FFT area, than
// kMaxDefocusLayerSamples) in one grid; render() reports it as an InputError with the scene.
struct DefocusLayerOverflow : std::exception {
  int layers = 0;
  double w20_lo = 0, w20_hi = 0;  // waves, over all the lit cells of the grid
  const char* what() const noexcept override { return "too many defocus layers"; }
};

// The most defocus layers a grid may have with FFTs of fft_samples each.
int max_defocus_layers(std::int64_t fft_samples) {
  return int(std::max<std::int64_t>(
      1, std::min<std::int64_t>(limits::kMaxDefocusLayers, limits::kMaxDefocusLayerSamples / std::max<std::int64_t>(1, fft_samples))));
}

// The layers of the grid cells for which lit(i) holds; at most max_layers of them.
template <class Lit>
DefocusLayers defocus_layers(const std::vector<float>& defocus, std::size_t size, int max_layers, Lit&& lit) {
  DefocusLayers L;
  if (defocus.empty()) {
    L.q = {0};
    return L;
  }
  std::map<int, std::uint32_t> index;
  for (std::size_t i = 0; i < size; ++i)
    if (lit(i) && index.emplace(int(std::lround(defocus[i] * 32)), 0u).second && int(index.size()) > max_layers) {
      DefocusLayerOverflow e;  // with the whole span of the lit cells, for the message
      e.layers = int(index.size());
      float lo = defocus[i], hi = defocus[i];
      for (std::size_t j = 0; j < size; ++j)
        if (lit(j)) lo = std::min(lo, defocus[j]), hi = std::max(hi, defocus[j]);
      e.w20_lo = lo;
      e.w20_hi = hi;
      throw e;
    }
  for (auto& [q, k] : index) {
    k = std::uint32_t(L.q.size());
    L.q.push_back(q);
  }
  if (L.q.size() <= 1) return L;
  L.layer.assign(size, DefocusLayers::kNone);
  for (std::size_t i = 0; i < size; ++i)
    if (lit(i)) L.layer[i] = index.at(int(std::lround(defocus[i] * 32)));
  return L;
}

// filter(part, w20) on each layer's part of the grid, summed in the order of the layers. Cells
// outside every layer must be zero. part and sum are scratch (their capacity is reused).
template <class Grid, class Filter>
void filter_by_layers(Grid& grid, const DefocusLayers& L, Filter&& filter, Grid& part, Grid& sum) {
  using T = typename Grid::value_type;
  if (L.q.size() <= 1) {
    filter(grid, L.q.empty() ? 0.0 : L.q[0] / 32.0);
    return;
  }
  sum.assign(grid.size(), T(0));
  part.resize(grid.size());
  for (std::uint32_t k = 0; k < L.q.size(); ++k) {
    for (std::size_t i = 0; i < grid.size(); ++i) part[i] = L.layer[i] == k ? grid[i] : T(0);
    filter(part, L.q[k] / 32.0);
    for (std::size_t i = 0; i < grid.size(); ++i) sum[i] += part[i];
  }
  grid.swap(sum);
}

// One grid with the layers of its own nonzero cells.
template <class Grid, class Filter>
void filter_by_defocus_layer(Grid& grid, const std::vector<float>& defocus, int max_layers, Filter&& filter) {
  using T = typename Grid::value_type;
  Grid part, sum;
  filter_by_layers(grid, defocus_layers(defocus, grid.size(), max_layers, [&](std::size_t i) { return grid[i] != T(0); }),
                   std::forward<Filter>(filter), part, sum);
}

StackRenderer::StackRenderer(const scenes::Scene& scene, const RenderOptions& opt)
    : scene_(scene), rig_(scene.rig), opt_(opt), arena_(opt.threads > 0 ? opt.threads : tbb::task_arena::automatic) {
  const auto& rig = rig_;
  const auto& proj = rig.projector;
  W_ = rig.left.width;
  H_ = rig.left.height;
  n_ = scene.render.supersampling;
  nss_ = n_ * n_;
  F_ = int(proj.patterns.size());
  K_[0] = rig.left;
  K_[1] = rig.right;
  device_from_cam_[0] = rig.device_from_left;
  device_from_cam_[1] = rig.device_from_right;
  // The emitted line (projector wavelength plus drift) sets the fringe and speckle wavenumber,
  // the photon energy and where the line sits in each pixel's filter cone.
  lambda_laser_ = laser_wavelength_nm(rig) * 1e-9;
  k_laser_ = 2.0 * M_PI / lambda_laser_;
  e_per_radiance_ = electrons_per_radiance(rig.sensor, rig.f_number, rig.transmission, lambda_laser_);
  // Per pixel: the laser's filter factor (chief ray angle +- the f/F# cone; 1 on axis for a
  // telecentric lens) and, with the sun on, its in-band irradiance through the same cone.
  laser_filter_[0] = laser_filter_factor_map(rig, rig.left);
  laser_filter_[1] = laser_filter_factor_map(rig, rig.right);
  chief_[0] = ImageF(W_, H_, 0.f);
  chief_[1] = ImageF(W_, H_, 0.f);
  if (scene.sun.enabled) {
    const double cone = marginal_half_angle(rig.f_number);
    const SolarSpectrum spectrum = load_solar_spectrum(*solar_spectrum_from_name(scene.sun.spectrum));
    double max_chief = 0;
    for (const auto* K : {&rig.left, &rig.right})
      for (const Eigen::Vector2d& c : {Eigen::Vector2d(0, 0), Eigen::Vector2d(K->width - 1, 0),
                                      Eigen::Vector2d(0, K->height - 1), Eigen::Vector2d(K->width - 1, K->height - 1)})
        max_chief = std::max(max_chief, chief_ray_angle(*K, rig.telecentric, c));
    const int nodes = rig.telecentric ? 1 : 65;
    sun_table_step_ = nodes > 1 ? 1.001 * max_chief / (nodes - 1) : 0;
    for (int i = 0; i < nodes; ++i)
      sun_table_.push_back(scene.sun.scale * lens_transmission(rig) *
                           cone_averaged_in_band_irradiance(spectrum, rig.filter, i * sun_table_step_, cone));
    // Electrons per radiance for the sun's in-band light (the filter and lens are in the table).
    sun_e_per_radiance_ = electrons_per_radiance(rig.sensor, rig.f_number, 1.0, rig.filter.centre_nm * 1e-9);
    ambient_ = scene.sun.ambient_fraction;
    if (!rig.telecentric)
      for (int c = 0; c < 2; ++c)
        for (int y = 0; y < H_; ++y)
          for (int x = 0; x < W_; ++x) chief_[c](x, y) = float(chief_ray_angle(K_[c], false, Eigen::Vector2d(x, y)));
  }
  lens_psf_ = scene.render.lens_psf;
  if (scene.render.speckle && !lens_psf_)
    throw std::invalid_argument("render.lens_psf: must be true with speckle on (the pupil forms the speckle)");
  if (rig.focus_distance_m > 0 && lens_psf_)
    for (int c = 0; c < 2; ++c) {
      const double aperture = K_[c].fx * rig.sensor.pitch_um * 1e-6 / rig.f_number;
      defocus_per_inv_m_[c] = aperture * aperture / (8 * lambda_laser_);
    }
  if (lens_psf_) {
    const double pitch = rig.sensor.pitch_um * 1e-6 / n_;
    const double lambda = std::max(lambda_laser_, rig.filter.centre_nm * 1e-9);
    max_layers_ = max_defocus_layers(psf_fft_size(W_ * n_, pitch, lambda, rig.f_number) *
                                     psf_fft_size(H_ * n_, pitch, lambda, rig.f_number));
  }
  speckle_.enabled = scene.render.speckle;
  speckle_.cell_m = scene.render.speckle_cell_um * 1e-6;
  speckle_.height_range_m = scene.render.speckle_height_range_um * 1e-6;
  if (speckle_.enabled) {
    pupil_ = std::make_unique<PupilFilter>(W_ * n_, H_ * n_, rig.sensor.pitch_um * 1e-6 / n_, lambda_laser_, rig.f_number);
    for (const auto& o : scene_.objects) {
      std::vector<FacetLattice>& lat = lattices_.emplace_back();
      lat.reserve(o.mesh.triangles.size());
      for (const Eigen::Vector3i& tri : o.mesh.triangles) {
        const Eigen::Vector3d p0 = o.mesh.positions[tri[0]].cast<double>();
        const Eigen::Vector3d e = (o.mesh.positions[tri[1]].cast<double>() - p0)
                                      .cross(o.mesh.positions[tri[2]].cast<double>() - p0);
        const double len = e.norm();
        const Eigen::Vector3d nrm = len > 0 ? Eigen::Vector3d(e / len) : Eigen::Vector3d::UnitZ();
        lat.push_back(facet_lattice(std::uint64_t(o.id), nrm, nrm.dot(p0)));
      }
    }
  }
  // The mirror's true state per frame: commanded + drift over the nominal 10 ms frame clock +
  // jitter (a temporal process, so drawn from the capture seed). Zero jitter and drift give
  // exactly the commanded state.
  mirror_.resize(F_);
  for (int f = 0; f < F_; ++f) {
    MirrorFrame& m = mirror_[f];
    m.commanded_tilt_rad = proj.patterns[f].tilt_rad;
    m.commanded_piston_m = proj.piston_for_phase(proj.patterns[f].phase_rad);
    Rng rng(hash_coords({scene.seed, 0x4d454d53ull, std::uint64_t(f)}));  // "MEMS"
    const double t = f * 10e-3;
    m.tilt_rad = m.commanded_tilt_rad + 1e-6 * (proj.tilt_drift_urad_per_s * t + proj.tilt_jitter_urad * rng.normal());
    m.piston_m = m.commanded_piston_m + 1e-9 * (proj.piston_drift_nm_per_s * t + proj.piston_jitter_nm * rng.normal());
  }
}

const OtfFilter& StackRenderer::otf(bool sun, double defocus_waves) {
  const long q = std::lround(defocus_waves * 32);
  const std::lock_guard lock(otf_mutex_);
  auto& f = otf_[{sun, q}];
  if (!f)
    f = std::make_unique<const OtfFilter>(W_ * n_, H_ * n_, rig_.sensor.pitch_um * 1e-6 / n_,
                                          sun ? rig_.filter.centre_nm * 1e-9 : lambda_laser_, rig_.f_number, q / 32.0);
  return *f;
}

void StackRenderer::row_ray_dirs(int c, int y, Eigen::Vector3d* out) const {
  const int n = n_, nss = nss_;
  const calib::CameraIntrinsics& K = K_[c];
  // Supersamples on a stratified n x n grid over each pixel [x-0.5, x+0.5]^2. Undistortion
  // starts from the linear extrapolation of the two solutions to the left along the same
  // supersample row (one Newton step instead of four; 40 % less time).
  std::vector<Eigen::Vector2d> last(static_cast<std::size_t>(n)), before(static_cast<std::size_t>(n));
  for (int x = 0; x < W_; ++x)
    for (int sub = 0; sub < nss; ++sub) {
      const int sx = sub % n, sy = sub / n, i = x * n + sx;  // i: supersample column
      const Eigen::Vector2d px(x - 0.5 + (sx + 0.5) / n, y - 0.5 + (sy + 0.5) / n);
      Eigen::Vector2d& a = last[std::size_t(sy)];
      Eigen::Vector2d& b = before[std::size_t(sy)];
      const Eigen::Vector2d u = i == 0   ? calib::undistort_normalized(K, px)
                                : i == 1 ? calib::undistort_normalized(K, px, a + Eigen::Vector2d(1.0 / (n * K.fx), 0))
                                         : calib::undistort_normalized(K, px, 2 * a - b);
      b = a;
      a = u;
      out[x * nss + sub] = Eigen::Vector3d(u.x(), u.y(), 1.0).normalized();
    }
}

double StackRenderer::sun_in_band(double chief) const {
  if (sun_table_.size() == 1) return sun_table_[0];
  const double u = chief / sun_table_step_;
  const int i = std::min(int(u), int(sun_table_.size()) - 2);
  return sun_table_[i] + (u - i) * (sun_table_[i + 1] - sun_table_[i]);
}

double StackRenderer::max_blur_px(const std::vector<int>& frames, double period, double exposure) const {
  std::vector<std::vector<Eigen::Vector3d>> probes;
  for (const auto& o : scene_.objects) {
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e30), hi = -lo;
    for (const auto& p : o.mesh.positions) {
      lo = lo.cwiseMin(p.cast<double>());
      hi = hi.cwiseMax(p.cast<double>());
    }
    std::vector<Eigen::Vector3d> pts{0.5 * (lo + hi)};
    for (int k = 0; k < 8; ++k) pts.push_back({k & 1 ? hi.x() : lo.x(), k & 2 ? hi.y() : lo.y(), k & 4 ? hi.z() : lo.z()});
    probes.push_back(pts);
  }
  double worst = 0;
  for (int f : frames) {
    const PoseSet a = poses_at(f * period), b = poses_at(f * period + exposure);
    for (int c = 0; c < 2; ++c)
      for (std::size_t o = 0; o < probes.size(); ++o)
        for (const auto& p : probes[o]) {
          const Eigen::Vector3d xa = a.cam_from_world[c] * (a.world_from_object[o] * p);
          const Eigen::Vector3d xb = b.cam_from_world[c] * (b.world_from_object[o] * p);
          if (xa.z() <= 0 || xb.z() <= 0) continue;
          const Eigen::Vector2d pa = calib::project<double>(K_[c], xa), pb = calib::project<double>(K_[c], xb);
          // Points far outside the image (corners of a large backdrop) do not count.
          if (std::abs(pa.x() - 0.5 * W_) > W_ || std::abs(pa.y() - 0.5 * H_) > H_) continue;
          worst = std::max(worst, (pb - pa).norm());
        }
  }
  return worst;
}

StackRenderer::PoseSet StackRenderer::poses_at(double t) const {
  PoseSet ps;
  const Pose world_from_device = scene_.device_motion.at(t);
  for (int c = 0; c < 2; ++c) {
    ps.world_from_cam[c] = world_from_device * device_from_cam_[c];
    ps.cam_from_world[c] = ps.world_from_cam[c].inverse();
  }
  const Pose world_from_projector = world_from_device * rig_.device_from_projector;
  ps.projector_from_world = world_from_projector.inverse();
  ps.projector_center = world_from_projector.translation();
  for (const auto& o : scene_.objects) {
    ps.world_from_object.push_back(o.motion.at(t));
    ps.object_from_world.push_back(ps.world_from_object.back().inverse());
  }
  return ps;
}

// Is the world point x (with unit normal n facing the viewer) lit by the projector?
// Returns the mean irradiance (W/m^2, fringe factor 1), 0 when facing away or shadowed.
double StackRenderer::projector_irradiance(const RayScene& rays, const PoseSet& ps, const Eigen::Vector3d& x,
                                           const Eigen::Vector3d& n, double t, long& count) const {
  const double e = projector_unshadowed(ps, x, n);
  if (e <= 0) return 0;
  ++count;
  const ShadowRay r = projector_shadow_ray(ps, x);
  if (rays.occluded(r.o, r.d, r.tnear, r.tfar, t)) return 0;
  return e;
}

double StackRenderer::projector_unshadowed(const PoseSet& ps, const Eigen::Vector3d& x, const Eigen::Vector3d& n) const {
  return calib::mean_irradiance(rig_.projector, ps.projector_from_world * x, ps.projector_from_world.linear() * n);
}

ShadowRay StackRenderer::projector_shadow_ray(const PoseSet& ps, const Eigen::Vector3d& x) const {
  const Eigen::Vector3d to = ps.projector_center - x;
  const double dist = to.norm();
  const float eps = 1e-5f * float(1.0 + x.norm());
  return {x.cast<float>(), (to / dist).cast<float>(), eps, float(dist) - eps};
}

// Shading frame at a hit: the normal, and the object's local x axis (else y) projected into the
// tangent plane as the anisotropy direction (brushing); surface coordinates in metres along
// those axes in the object frame; the spatially varying material resolved there.
materials::SurfacePoint StackRenderer::surface_point(const PoseSet& ps, int mesh, const Eigen::Vector3d& X,
                                                     const Eigen::Vector3d& nrm, double footprint_m) const {
  const auto& obj = scene_.objects[mesh];
  const materials::Material& mat = scene_.materials[obj.material_id - 1];
  const Eigen::Matrix3d Rw = ps.world_from_object[mesh].linear();
  Eigen::Vector3d t = Rw.col(0) - nrm * nrm.dot(Rw.col(0));
  if (t.norm() < 1e-3) t = Rw.col(1) - nrm * nrm.dot(Rw.col(1));
  const materials::Frame frame = materials::make_frame(nrm, t.normalized());
  const Eigen::Vector3d local = ps.object_from_world[mesh] * X;
  const Eigen::Vector2d uv(local.dot(Rw.transpose() * frame.t), local.dot(Rw.transpose() * frame.b));
  materials::SurfacePoint sp =
      materials::at_surface_point(mat.bsdf, frame, uv, hash_coords({0x5a7fu, std::uint64_t(obj.id)}), footprint_m);
  // A calibration board's print, looked up at the board-frame point.
  if (obj.board) sp.bsdf = materials::Lambertian{calib::board_albedo(*obj.board, local.head<2>())};
  return sp;
}

double StackRenderer::board_albedo_over_cell(const PoseSet& ps, int mesh, const calib::CameraIntrinsics& K,
                                             const Eigen::Vector3d& origin, const Eigen::Matrix3d& R,
                                             const Eigen::Vector2d& px, double cell, const Eigen::Vector3d& X,
                                             const Eigen::Vector3d& nrm) const {
  // The cell's rays, linear in the pixel position about its centre (the lens distortion
  // changes over many pixels, not within one), meet the board's plane through X.
  constexpr int k = 4;
  const Eigen::Vector3d d0 = calib::unproject(K, px);
  const Eigen::Vector3d du = calib::unproject(K, Eigen::Vector2d(px.x() + cell, px.y())) - d0;
  const Eigen::Vector3d dv = calib::unproject(K, Eigen::Vector2d(px.x(), px.y() + cell)) - d0;
  const double plane = (X - origin).dot(nrm);
  const calib::Board& board = *scene_.objects[mesh].board;
  double sum = 0;
  for (int j = 0; j < k; ++j)
    for (int i = 0; i < k; ++i) {
      const Eigen::Vector3d dw = R * (d0 + ((i + 0.5) / k - 0.5) * du + ((j + 0.5) / k - 0.5) * dv);
      const double den = dw.dot(nrm);
      const Eigen::Vector3d Xs = std::abs(den) > 1e-12 ? Eigen::Vector3d(origin + (plane / den) * dw) : X;
      sum += calib::board_albedo(board, (ps.object_from_world[mesh] * Xs).head<2>());
    }
  return sum / (k * k);
}

bool StackRenderer::footprint_field(const PoseSet& ps, int mesh, int prim, const Eigen::Vector3d& X,
                                    const Eigen::Vector3d& o, double t_d, const Eigen::Vector3d& d,
                                    const Eigen::Vector3d& dd_x, const Eigen::Vector3d& dd_y,
                                    const Eigen::Vector3d& nrm, const Eigen::Vector3d& wi, const Eigen::Vector3d& wo,
                                    int bn, const double* rates, std::complex<float>* acc) const {
  const FacetLattice& L = lattices_[std::size_t(mesh)][std::size_t(prim)];
  const Pose& wfo = ps.world_from_object[mesh];
  const Eigen::Vector3d T1 = wfo.linear() * L.t1, T2 = wfo.linear() * L.t2, m = T1.cross(T2);
  // The footprint: the ray X(g) = o + t(g) d(g) meets the facet's plane, so per grid cell it
  // moves by t (dd - d (dd.m) / (d.m)); in plane coordinates that is the Jacobian J.
  const double dm = d.dot(m);
  const Eigen::Vector3d gx = t_d * (dd_x - d * (dd_x.dot(m) / dm)), gy = t_d * (dd_y - d * (dd_y.dot(m) / dm));
  Eigen::Matrix2d J;
  J << T1.dot(gx), T1.dot(gy), T2.dot(gx), T2.dot(gy);
  const double area = std::abs(J.determinant());  // per grid cell
  const Eigen::Vector3d Xl = ps.object_from_world[mesh] * X;
  const double u = L.t1.dot(Xl), v = L.t2.dot(Xl);
  // The lattice cells that can hold a scatterer of the footprint.
  const double s = speckle_.cell_m, half = 0.5 * bn;
  const double hu = half * (std::abs(J(0, 0)) + std::abs(J(0, 1))), hv = half * (std::abs(J(1, 0)) + std::abs(J(1, 1)));
  constexpr double kHalf = 0.5 * limits::kMaxSpeckleFootprintCells;
  if (!(area > 0) || !std::isfinite(area) || hu > kHalf * s || hv > kHalf * s) return false;
  const Eigen::Matrix2d Ji = J.inverse();
  const double obliquity = wi.dot(nrm) + wo.dot(nrm);
  // The paths of a scatterer at plane offset (du, dv) from the hit, to the projector centre and
  // to the camera centre, as a quadratic in the offset about the hit's exact point X0 on the
  // plane: |X0 + D - P| = r + D.e + (|D|^2 - (D.e)^2) / (2 r) + O(|D|^3 / r^2), e = (X0 - P) / r,
  // D = du T1 + dv T2 (|D|^2 = du^2 + dv^2). The rest, about |D|^3 / (2 r^2), is below 1e-11 m
  // for a pixel's footprint (0.5 mm) at 0.9 m near normal incidence (1e-4 rad of phase), and
  // about 7e-9 m (0.05 rad) for the largest footprint allowed (64 cells of 50 um).
  const Eigen::Vector3d X0 = wfo * L.point(u, v);
  double c0 = 0, b1 = 0, b2 = 0, q11 = 0, q12 = 0, q22 = 0;
  for (const Eigen::Vector3d* P : {&ps.projector_center, &o}) {
    const Eigen::Vector3d dx = X0 - *P;
    const double r = dx.norm(), a1 = T1.dot(dx) / r, a2 = T2.dot(dx) / r, h2 = 0.5 / r;
    c0 += r;
    b1 += a1;
    b2 += a2;
    q11 += (1 - a1 * a1) * h2;
    q12 -= a1 * a2 * h2;
    q22 += (1 - a2 * a2) * h2;
  }
  const std::int64_t i0 = std::int64_t(std::floor((u - hu) / s)), i1 = std::int64_t(std::floor((u + hu) / s));
  const std::int64_t j0 = std::int64_t(std::floor((v - hv) / s)), j1 = std::int64_t(std::floor((v + hv) / s));
  const FootprintCoef fc{&speckle_, &L, u, v, Ji(0, 0), Ji(0, 1), Ji(1, 0), Ji(1, 1), half, obliquity,
                         c0, b1, b2, q11, q12, q22, k_laser_};
  const int ni = int(i1 - i0 + 1), cells = ni * int(j1 - j0 + 1);
  thread_local std::vector<std::int64_t> I, Jc;
  thread_local std::vector<float> ar, ai, gxs, gys, w[8], amp;
  thread_local std::vector<int> idx;
  I.resize(std::size_t(cells));
  Jc.resize(std::size_t(cells));
  idx.resize(std::size_t(cells));
  for (auto* b : {&ar, &ai, &gxs, &gys}) b->resize(std::size_t(cells));
  for (auto& b : w) b.resize(std::size_t(cells));
  for (std::size_t t = 0, jj = 0; jj <= std::size_t(j1 - j0); ++jj)
    for (int ii = 0; ii < ni; ++ii, ++t) {
      I[t] = i0 + ii;
      Jc[t] = j0 + std::int64_t(jj);
    }
  // Amplitude sqrt(rate x cell area / footprint area), per grid cell of the block.
  amp.resize(std::size_t(bn) * bn);
  for (int k = 0; k < bn * bn; ++k) amp[std::size_t(k)] = float(std::sqrt(rates[k] * s * s / area));
  footprint_cells(fc, cells, I.data(), Jc.data(), ar.data(), ai.data(), gxs.data(), gys.data());
  footprint_deposits(cells, bn, ar.data(), ai.data(), gxs.data(), gys.data(), amp.data(), idx.data(), w[0].data(),
                     w[1].data(), w[2].data(), w[3].data(), w[4].data(), w[5].data(), w[6].data(), w[7].data());
  // The scatter-add, into four partial blocks in rotation: consecutive scatterers mostly land
  // in the same cells, and with one block every add would wait for the previous one's store.
  // The partial blocks are then added in a fixed order.
  const int stride = bn + 2, nb = stride * stride;
  thread_local std::vector<float> part;
  part.assign(std::size_t(8) * nb, 0.f);
  for (std::size_t t = 0; t < std::size_t(cells); ++t) {  // zero deposits outside the block
    float* q = part.data() + 2 * (int(t & 3) * nb + idx[t]);
    q[0] += w[0][t];
    q[1] += w[1][t];
    q[2] += w[2][t];
    q[3] += w[3][t];
    q[2 * stride] += w[4][t];
    q[2 * stride + 1] += w[5][t];
    q[2 * stride + 2] += w[6][t];
    q[2 * stride + 3] += w[7][t];
  }
  const float* p0 = part.data();
  for (int i = 0; i < nb; ++i) {
    const float* q = p0 + 2 * i;
    const float re = (q[0] + q[2 * nb]) + (q[4 * nb] + q[6 * nb]), im = (q[1] + q[2 * nb + 1]) + (q[4 * nb + 1] + q[6 * nb + 1]);
    acc[i] += std::complex<float>(re, im);
  }
  return true;
}

std::complex<float> StackRenderer::surface_field(int object, const PoseSet& ps, int mesh, const Eigen::Vector3d& X,
                                                 const Eigen::Vector3d& nrm, const Eigen::Vector3d& wi,
                                                 const Eigen::Vector3d& wo, double path_m, double rate) const {
  // Surface micro-height (object-local, hashed by the object), the path from the projector
  // centre and the path back to the camera centre.
  const double hgt = micro_height(speckle_, std::uint64_t(object), ps.object_from_world[mesh] * X);
  const double path = hgt * (wi.dot(nrm) + wo.dot(nrm)) + (X - ps.projector_center).norm() + path_m;
  // The phase is reduced in double (about 1e-9 rad of rounding at a metre) before the field is
  // rounded to float.
  const SinCos e = sincos_phase(k_laser_ * path);
  const double a = std::sqrt(rate);
  return {float(a * e.c), float(a * e.s)};
}

bool StackRenderer::chains(const materials::Bsdf& b) {
  // Diffuse-only surfaces (Lambertian, Oren-Nayar) end a chain: their multi-bounce light is left out.
  return !std::holds_alternative<materials::Lambertian>(b) && !std::holds_alternative<materials::OrenNayar>(b);
}

void StackRenderer::interreflect_row(const RayScene& rays, const PoseSet& ps, double t, int c, int y,
                                     std::vector<Chain>& chain, std::vector<IndirectSample>& out, long& count) const {
  const int depth = scene_.render.interreflection_depth;
  const Eigen::Vector3d& to_sun = scene_.sun.direction_to_sun;
  // Chains alive at this depth (indices into `chain`, in row order), the rays of the depth, the
  // shadow rays, and the lit vertices' samples keyed by (chain, depth) to be put in chain order.
  std::vector<int> live(chain.size());
  for (std::size_t i = 0; i < chain.size(); ++i) live[i] = int(i);
  std::vector<ShadowRay> ray, sun_rays, proj_rays;
  std::vector<Hit> hit;
  std::vector<std::uint8_t> sun_blocked, proj_blocked;
  std::vector<std::pair<std::uint64_t, IndirectSample>> lit;
  for (int d = 0; d < depth && !live.empty(); ++d) {
    // One BSDF sample per vertex: it picks a delta lobe (MLI film, cover glass, mirror) or the
    // glossy part with their probabilities and weights the choice, so a chain never branches.
    std::size_t m = 0;
    ray.clear();
    for (int i : live) {
      Chain& ch = chain[std::size_t(i)];
      const Eigen::Vector3d u = ch.rng.uniform3();
      const materials::BsdfSample bs = materials::sample(ch.sp.bsdf, ch.sp.frame, ch.wo, u.x(), u.y(), u.z());
      ch.thr *= bs.weight;
      if (!(ch.thr > 1e-4)) continue;
      ch.wi = bs.wi;
      const float eps = 1e-5f * float(1.0 + ch.X.norm());
      ray.push_back({ch.X.cast<float>(), ch.wi.cast<float>(), eps, 1e30f});
      live[m++] = i;
    }
    live.resize(m);
    hit.resize(ray.size());
    rays.intersect_rays(ray.data(), int(ray.size()), t, hit.data());
    count += long(ray.size());
    m = 0;
    sun_rays.clear();
    proj_rays.clear();
    for (std::size_t r = 0; r < live.size(); ++r) {
      Chain& ch = chain[std::size_t(live[r])];
      const Hit& h = hit[r];
      if (!h.valid) continue;
      ch.X = ch.X + double(h.t) * ch.wi;
      ch.nrm = rays.shading_normal(h, t).cast<double>();
      if (ch.nrm.dot(ch.wi) > 0) ch.nrm = -ch.nrm;
      ch.sp = surface_point(ps, h.mesh, ch.X, ch.nrm, 0.0);
      const Eigen::Vector3d& sn = ch.sp.frame.n;
      ch.wo = -ch.wi;
      ch.path += double(h.t);
      ch.sun_ray = ch.proj_ray = -1;
      if (ch.sun_cell && sn.dot(to_sun) > 0 && ch.nrm.dot(to_sun) > 0) {
        ch.sun_ray = int(sun_rays.size());
        sun_rays.push_back({ch.X.cast<float>(), to_sun.cast<float>(), 1e-5f * float(1.0 + ch.X.norm()), 1e30f});
      }
      ch.e = sn.dot(ps.projector_center - ch.X) > 0 ? projector_unshadowed(ps, ch.X, sn) : 0.0;
      if (ch.e > 0) {
        ch.proj_ray = int(proj_rays.size());
        proj_rays.push_back(projector_shadow_ray(ps, ch.X));
      }
      ch.mesh = h.mesh;
      live[m++] = live[r];
    }
    live.resize(m);
    sun_blocked.resize(sun_rays.size());
    proj_blocked.resize(proj_rays.size());
    rays.occluded_many(sun_rays.data(), int(sun_rays.size()), t, sun_blocked.data());
    rays.occluded_many(proj_rays.data(), int(proj_rays.size()), t, proj_blocked.data());
    count += long(sun_rays.size() + proj_rays.size());
    m = 0;
    for (int i : live) {
      Chain& ch = chain[std::size_t(i)];
      const Eigen::Vector3d& sn = ch.sp.frame.n;
      if (ch.sun_ray >= 0 && !sun_blocked[std::size_t(ch.sun_ray)])
        *ch.sun_cell += float(ch.thr * materials::eval(ch.sp.bsdf, ch.sp.frame, to_sun, ch.wo) * sn.dot(to_sun) *
                              sun_in_band(chief_[c](ch.x, y)) * sun_e_per_radiance_ * ch.cos4);
      const double e = ch.proj_ray >= 0 && !proj_blocked[std::size_t(ch.proj_ray)] ? ch.e : 0.0;
      if (e > 0) {
        const Eigen::Vector3d wl = (ps.projector_center - ch.X).normalized();
        const double rate = ch.thr * materials::eval(ch.sp.bsdf, ch.sp.frame, wl, ch.wo) * e * e_per_radiance_ * ch.cos4 *
                            laser_filter_[c](ch.x, y);
        if (rate > 0) {
          IndirectSample is{std::uint32_t(ch.x * nss_ + ch.sub),
                            {(ps.projector_from_world * ch.X).cast<float>(), float(rate), {0.f, 0.f}}};
          if (speckle_.enabled)
            is.s.field = surface_field(scene_.objects[std::size_t(ch.mesh)].id, ps, ch.mesh, ch.X, ch.nrm, wl, ch.wo,
                                       ch.path, rate);
          lit.push_back({std::uint64_t(i) * std::uint64_t(depth) + std::uint64_t(d), is});
        }
      }
      // A diffuse vertex ends its chain.
      if (chains(ch.sp.bsdf)) live[m++] = i;
    }
    live.resize(m);
  }
  std::sort(lit.begin(), lit.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  for (auto& [key, is] : lit) out.push_back(is);
  chain.clear();
}

void StackRenderer::trace(const RayScene& rays, int c, const RowTime& row_time, Instant& out, CameraTruth* truth,
                          long& count, bool shade_samples) {
  const int W = W_, H = H_, n = n_, nss = n_ * n_;
  const auto& K = K_[c];
  out.samples.assign(std::size_t(W) * H * nss, Sample{Eigen::Vector3f::Zero(), 0.f, {0.f, 0.f}});
  out.indirect.resize(H);
  for (auto& row : out.indirect) row.clear();
  out.sun = ImageF(W, H, 0.f);
  out.defocus.assign(defocus_per_inv_m_[c] > 0 ? std::size_t(W) * n * H * n : 0, 0.f);
  const bool sun = scene_.sun.enabled && shade_samples;
  const bool ambient = sun && ambient_ > 0;
  const Eigen::Vector3d to_sun = scene_.sun.direction_to_sun;
  // Sunlight per supersample, blurred by the incoherent (Airy) PSF before pixel integration.
  std::vector<float> sun_grid(sun ? std::size_t(W) * n * H * n : 0, 0.f);
  ImageU8 pure_px(W, H, 0);
  Image<int> mesh_px(W, H, -1);
  if (truth) {
    CameraTruth& tr = *truth;
    tr.depth = ImageF(W, H);
    tr.nx = ImageF(W, H);
    tr.ny = ImageF(W, H);
    tr.nz = ImageF(W, H);
    tr.object_id = ImageU16(W, H);
    tr.material_id = ImageU16(W, H);
    tr.valid = ImageU8(W, H);
  }
  std::vector<long> row_count(H, 0);
  // Speckle: each row's deposits onto the grid rows just above and below it, and which grid
  // cells have a hit (only those take deposits).
  const bool deposits = speckle_.enabled && shade_samples;
  std::vector<std::vector<std::complex<float>>> halo(deposits ? 2 * std::size_t(H) : 0);
  std::vector<std::uint8_t>& hit_cell = out.hit;
  hit_cell.assign(deposits ? std::size_t(W) * n * H * n : 0, 0);
  // Per-thread row buffers, reused row after row (each is hundreds of kilobytes: fresh ones
  // would be mapped and faulted in per row).
  struct RowScratch {
    std::vector<Eigen::Vector3d> dc;
    std::vector<Eigen::Vector3f> dw;
    std::vector<Hit> hit;
    std::vector<RowPoint> pts;
    std::vector<materials::SurfacePoint> sp;
    std::vector<double> albedo;
    std::vector<ShadowRay> sun_rays, proj_rays;
    std::vector<std::uint8_t> sun_blocked, proj_blocked;
    std::vector<Chain> chains;
  };
  tbb::enumerable_thread_specific<RowScratch> row_scratch;
  arena_.execute([&] {
    tbb::parallel_for(0, H, [&](int y) {
      const double t = row_time(y);
      const PoseSet ps = poses_at(t);
      const Eigen::Vector3d origin = ps.world_from_cam[c].translation();
      const Eigen::Matrix3d R = ps.world_from_cam[c].linear();
      long rc = 0;
      // The row's camera rays, traced together in packets before any is shaded.
      const int row_rays = W * nss;
      RowScratch& scratch = row_scratch.local();
      std::vector<Eigen::Vector3d>& row_dc = scratch.dc;
      std::vector<Eigen::Vector3f>& row_dw = scratch.dw;
      std::vector<Hit>& row_hit = scratch.hit;
      row_dc.resize(row_rays);
      row_dw.resize(row_rays);
      row_hit.resize(row_rays);
      if (ray_dirs_[c].empty())
        row_ray_dirs(c, y, row_dc.data());
      else
        std::copy_n(ray_dirs_[c].begin() + std::ptrdiff_t(std::size_t(y) * W * nss), row_rays, row_dc.begin());
      for (int k = 0; k < row_rays; ++k) row_dw[k] = (R * row_dc[k]).cast<float>();
      rays.intersect_many(origin.cast<float>(), row_dw.data(), row_rays, t, row_hit.data());
      rc += row_rays;
      if (deposits) {
        halo[2 * std::size_t(y)].assign(std::size_t(W) * n, 0.f);
        halo[2 * std::size_t(y) + 1].assign(std::size_t(W) * n, 0.f);
      }
      // Every hit's point and material first, with the shadow rays toward the sun and the
      // projector collected per source; then the shadow rays in packets; then the shading,
      // supersample by supersample in the same order.
      std::vector<RowPoint>& pts = scratch.pts;
      pts.assign(row_rays, RowPoint{});
      std::vector<materials::SurfacePoint>& row_sp = scratch.sp;
      std::vector<double>& row_albedo = scratch.albedo;  // per row_sp entry: its directional albedo (ambient on)
      std::vector<ShadowRay>& sun_rays = scratch.sun_rays;
      std::vector<ShadowRay>& proj_rays = scratch.proj_rays;
      std::vector<Chain>& row_chains = scratch.chains;
      row_chains.clear();
      row_sp.clear();
      row_albedo.clear();
      sun_rays.clear();
      proj_rays.clear();
      for (int x = 0; x < W; ++x) {
        int sp_mesh = -1;
        Eigen::Vector3d sp_normal = Eigen::Vector3d::Zero();
        for (int sy = 0; sy < n; ++sy)
          for (int sx = 0; sx < n; ++sx) {
            const int sub = sy * n + sx;
            const Eigen::Vector3d& dc = row_dc[x * nss + sub];
            const Eigen::Vector3d dw = R * dc;
            const Hit& h = row_hit[x * nss + sub];
            if (!h.valid) continue;
            if (deposits) hit_cell[std::size_t(y * n + sy) * (W * n) + (x * n + sx)] = 1;
            RowPoint& pt = pts[x * nss + sub];
            const Eigen::Vector3d X = origin + double(h.t) * dw;
            Eigen::Vector3d nrm = rays.shading_normal(h, t).cast<double>();
            if (nrm.dot(dw) > 0) nrm = -nrm;
            pt.X = X;
            pt.nrm = nrm;
            if (!out.defocus.empty())
              out.defocus[std::size_t(y * n + sy) * (W * n) + (x * n + sx)] =
                  float(defocus_per_inv_m_[c] * (1.0 / (double(h.t) * dc.z()) - 1.0 / rig_.focus_distance_m));
            // The material at this point: spatially varying parts (MLI wrinkles, solar-cell
            // grid lines) resolved from the object-local surface coordinates and the object,
            // never from the capture seed. Lighting uses its (possibly wrinkled) normal.
            // Resolved once per pixel and flat facet: the wrinkle field varies over millimetres,
            // a pixel covers at most 0.5 mm in the working range, and grid lines are box-filtered
            // over the pixel's footprint.
            if (h.mesh != sp_mesh || (nrm - sp_normal).squaredNorm() > 1e-12 || scene_.objects[h.mesh].board) {
              row_sp.push_back(surface_point(ps, h.mesh, X, nrm, double(h.t) / K.fx));
              sp_mesh = h.mesh;
              sp_normal = nrm;
              // A board's print is integrated over the supersample's cell, as the pixel
              // integrates it: point samples would stair-step its edges by a twentieth of
              // a pixel and bias every corner the detector finds.
              if (scene_.objects[h.mesh].board)
                row_sp.back().bsdf = materials::Lambertian{board_albedo_over_cell(
                    ps, h.mesh, K, origin, R, Eigen::Vector2d(x - 0.5 + (sx + 0.5) / n, y - 0.5 + (sy + 0.5) / n),
                    1.0 / n, X, nrm)};
            }
            if (ambient && row_albedo.size() < row_sp.size())
              row_albedo.push_back(directional_albedo(
                  row_sp.back(), -dw, hash_coords({0xa1be'd0ull, std::uint64_t(c), std::uint64_t(y), std::uint64_t(x * nss + sub)})));
            pt.sp = int(row_sp.size()) - 1;
            const Eigen::Vector3d& sn = row_sp.back().frame.n;
            const float eps = 1e-5f * float(1.0 + X.norm());
            if (sun && sn.dot(to_sun) > 0 && nrm.dot(to_sun) > 0) {
              pt.sun_ray = int(sun_rays.size());
              sun_rays.push_back({X.cast<float>(), to_sun.cast<float>(), eps, 1e30f});
            }
            // The projector: facing it, inside its beam, then the shadow ray.
            if (sn.dot(ps.projector_center - X) > 0) {
              pt.e = projector_unshadowed(ps, X, sn);
              if (pt.e > 0) {
                pt.proj_ray = int(proj_rays.size());
                proj_rays.push_back(projector_shadow_ray(ps, X));
              }
            }
          }
      }
      std::vector<std::uint8_t>& sun_blocked = scratch.sun_blocked;
      std::vector<std::uint8_t>& proj_blocked = scratch.proj_blocked;
      sun_blocked.resize(sun_rays.size());
      proj_blocked.resize(proj_rays.size());
      rays.occluded_many(sun_rays.data(), int(sun_rays.size()), t, sun_blocked.data());
      rays.occluded_many(proj_rays.data(), int(proj_rays.size()), t, proj_blocked.data());
      rc += long(sun_rays.size() + proj_rays.size());
      // Speckle: the scatterers of pixel x's footprint onto the grid, after its supersamples are
      // shaded. A pixel whose supersamples all lit one facet plane is one footprint (n odd);
      // otherwise each lit supersample is its own, and one whose footprint is too large for
      // the lattice (grazing incidence) stands for it with its own point's field.
      const auto deposit_pixel = [&](int x) {
        // The ray's direction at unit camera-frame z and its change per grid cell, from the
        // pixel's supersamples (the pinhole's with one supersample).
        const auto unit_z = [&](int i, int j) {
          const Eigen::Vector3d& q = row_dc[x * nss + j * n + i];
          return Eigen::Vector3d(q.x() / q.z(), q.y() / q.z(), 1.0);
        };
        const auto sample = [&](int k) -> Sample& { return out.samples[(std::size_t(y) * W + x) * nss + k]; };
        // Adds a (bn + 2)^2 block whose first inner cell is supersample (sx0, sy0) of this pixel:
        // onto this row's cells that have a hit; the cells of the rows above and below go to
        // this row's halo, added after every row is done.
        const auto add_block = [&](int sx0, int sy0, int bn, const std::complex<float>* acc) {
          for (int by = 0; by < bn + 2; ++by)
            for (int bx = 0; bx < bn + 2; ++bx) {
              const std::complex<float> a = acc[by * (bn + 2) + bx];
              const int gxx = x * n + sx0 + bx - 1, syy = sy0 + by - 1;
              if (a == std::complex<float>(0.f) || gxx < 0 || gxx >= W * n) continue;
              if (syy < 0) {
                halo[2 * std::size_t(y)][std::size_t(gxx)] += a;
              } else if (syy >= n) {
                halo[2 * std::size_t(y) + 1][std::size_t(gxx)] += a;
              } else {
                const int xx = gxx / n, kk = syy * n + gxx % n;
                if (row_hit[xx * nss + kk].valid) out.samples[(std::size_t(y) * W + xx) * nss + kk].field += a;
              }
            }
        };
        const auto hit_of = [&](int k) -> const Hit& { return row_hit[x * nss + k]; };
        std::complex<float> acc[(kMaxSupersampling + 2) * (kMaxSupersampling + 2)];
        double rates[kMaxSupersampling * kMaxSupersampling];
        // One footprint for the pixel?
        bool whole = n % 2 == 1 && n > 1;
        for (int k = 0; k < nss && whole; ++k) {
          const Hit& hk = hit_of(k);
          whole = hk.valid && sample(k).rate > 0 && hk.mesh == hit_of(0).mesh &&
                  lattices_[std::size_t(hk.mesh)][std::size_t(hk.prim)].key ==
                      lattices_[std::size_t(hit_of(0).mesh)][std::size_t(hit_of(0).prim)].key;
          rates[k] = whole ? double(sample(k).rate) : 0.0;
        }
        const auto footprint = [&](int sx, int sy, int bn, const double* r) {
          const int k = sy * n + sx;
          const Hit& hk = hit_of(k);
          const RowPoint& pt = pts[x * nss + k];
          const Eigen::Vector3d dc = row_dc[x * nss + k];
          Eigen::Vector3d ddx(1.0 / K.fx, 0, 0), ddy(0, 1.0 / K.fy, 0);
          if (bn > 1) {  // centred differences across the pixel
            ddx = (unit_z(n - 1, sy) - unit_z(0, sy)) / double(n - 1);
            ddy = (unit_z(sx, n - 1) - unit_z(sx, 0)) / double(n - 1);
          } else if (n > 1) {  // to a neighbouring supersample of the pixel
            ddx = sx + 1 < n ? unit_z(sx + 1, sy) - unit_z(sx, sy) : unit_z(sx, sy) - unit_z(sx - 1, sy);
            ddy = sy + 1 < n ? unit_z(sx, sy + 1) - unit_z(sx, sy) : unit_z(sx, sy) - unit_z(sx, sy - 1);
          }
          const Eigen::Vector3d wi = (ps.projector_center - pt.X).normalized();
          const int cells = (bn + 2) * (bn + 2);
          std::fill_n(acc, cells, std::complex<float>(0.f));
          return footprint_field(ps, hk.mesh, hk.prim, pt.X, origin, double(hk.t) * dc.z(), R * unit_z(sx, sy), R * ddx,
                                 R * ddy, pt.nrm, wi, -(R * dc), bn, r, acc);
        };
        if (whole && footprint(n / 2, n / 2, n, rates)) {
          add_block(0, 0, n, acc);
          return;
        }
        for (int sy = 0; sy < n; ++sy)
          for (int sx = 0; sx < n; ++sx) {
            const int k = sy * n + sx;
            if (!hit_of(k).valid || !(sample(k).rate > 0)) continue;
            const double r = sample(k).rate;
            if (!footprint(sx, sy, 1, &r)) {
              // The point's own field, at a hashed random place in its cell and spread by
              // bilinear weights like the lattice's scatterers (the pupil's equaliser expects
              // that spectrum). It is camera-fixed, as the whole field was before.
              const RowPoint& pt = pts[x * nss + k];
              const Eigen::Vector3d dw = R * row_dc[x * nss + k];
              const std::complex<float> f = surface_field(scene_.objects[hit_of(k).mesh].id, ps, hit_of(k).mesh, pt.X,
                                                          pt.nrm, (ps.projector_center - pt.X).normalized(), -dw,
                                                          double(hit_of(k).t), r);
              Rng rng(hash_coords({0xfa11'bac4ull, std::uint64_t(c), std::uint64_t(y), std::uint64_t(x), std::uint64_t(k)}));
              const Eigen::Vector2d off = rng.uniform2();
              const Bilinear b = bilinear_at(0.5 + off.x(), 0.5 + off.y());  // the cell's centre is at 1
              std::fill_n(acc, 9, std::complex<float>(0.f));
              for (int q = 0; q < 4; ++q) acc[(b.by + q / 2) * 3 + b.bx + q % 2] += b.w[q] * f;
            }
            add_block(sx, sy, 1, acc);
          }
      };
      for (int x = 0; x < W; ++x) {
        // Supersamples on a stratified n x n grid over the pixel [x-0.5, x+0.5]^2.
        // A pixel is "pure" when every supersample sees the same lit object: only then does
        // it have one true depth (mixed pixels at occlusion edges do not).
        int first_mesh = -2;
        bool pure = true;
        for (int sy = 0; sy < n; ++sy)
          for (int sx = 0; sx < n; ++sx) {
            const int sub = sy * n + sx;
            const Eigen::Vector3d& dc = row_dc[x * nss + sub];
            const Eigen::Vector3d dw = R * dc;
            Sample& s = out.samples[(std::size_t(y) * W + x) * nss + sub];
            const Hit& h = row_hit[x * nss + sub];
            if (first_mesh == -2) first_mesh = h.valid ? h.mesh : -1;
            if (!h.valid || h.mesh != first_mesh) pure = false;
            if (!h.valid) continue;
            const RowPoint& pt = pts[x * nss + sub];
            const Eigen::Vector3d& X = pt.X;
            const Eigen::Vector3d& nrm = pt.nrm;
            const materials::SurfacePoint& sp = row_sp[std::size_t(pt.sp)];
            const Eigen::Vector3d& sn = sp.frame.n;
            const double z2 = dc.z() * dc.z(), cos4 = z2 * z2;
            float* sun_cell = sun ? &sun_grid[std::size_t(y * n + sy) * (W * n) + (x * n + sx)] : nullptr;
            if (pt.sun_ray >= 0 && !sun_blocked[std::size_t(pt.sun_ray)]) {
              // Incoherent sunlight: shadowed, reflected through the BRDF, in-band through
              // this pixel's filter cone; no speckle.
              const double L = materials::eval(sp.bsdf, sp.frame, to_sun, -dw) * sn.dot(to_sun) *
                               sun_in_band(chief_[c](x, y));
              *sun_cell = float(L * sun_e_per_radiance_ * cos4);
            }
            if (ambient)  // isotropic radiance fraction * E / pi, reflected with the albedo
              *sun_cell += float(row_albedo[std::size_t(pt.sp)] * ambient_ / M_PI * sun_in_band(chief_[c](x, y)) *
                                 sun_e_per_radiance_ * cos4);
            if (shade_samples && scene_.render.interreflection_depth > 0) {
              // The chain's samples are fixed per supersample (not drawn per capture or instant),
              // so a static scene renders the same estimate every time, as the light is.
              // Traced with the row's other chains once the row is shaded (interreflect_row).
              if (chains(sp.bsdf))
                row_chains.push_back(Chain{x, sub, X, nrm, -dw, sp, 1.0, double(h.t), cos4,
                                           Rng(hash_coords({0x1e7e'4f1ecull, std::uint64_t(c), std::uint64_t(y),
                                                            std::uint64_t(x), std::uint64_t(sub)})),
                                           sun_cell, Eigen::Vector3d::Zero()});
            }
            // Every hit's place, lit or not: speckle deposits from lit neighbours reach it.
            s.xp = (ps.projector_from_world * X).cast<float>();
            const double e = pt.proj_ray >= 0 && !proj_blocked[std::size_t(pt.proj_ray)] ? pt.e : 0.0;
            if (e <= 0) {
              pure = false;
              continue;
            }
            const Eigen::Vector3d wi = (ps.projector_center - X).normalized();
            const double radiance = materials::eval(sp.bsdf, sp.frame, wi, -dw) * e;
            s.rate = float(radiance * e_per_radiance_ * cos4 * laser_filter_[c](x, y));
          }
        if (deposits) deposit_pixel(x);
        pure_px(x, y) = pure ? 1 : 0;
        mesh_px(x, y) = first_mesh;
        if (!truth) continue;
        // Truth: the ray through the pixel centre.
        CameraTruth& tr = *truth;
        const Eigen::Vector3d dc = calib::unproject(K, Eigen::Vector2d(x, y)).normalized();
        const Eigen::Vector3d dw = R * dc;
        const Hit h = rays.intersect(origin.cast<float>(), dw.cast<float>(), 0.f, 1e30f, t);
        ++rc;
        if (!h.valid) continue;
        const Eigen::Vector3d X = origin + double(h.t) * dw;
        Eigen::Vector3d nrm = rays.shading_normal(h, t).cast<double>();
        if (nrm.dot(dw) > 0) nrm = -nrm;
        const Eigen::Vector3d Xc = ps.cam_from_world[c] * X;
        const Eigen::Vector3d nc = ps.cam_from_world[c].linear() * nrm;
        tr.depth(x, y) = float(Xc.z());
        tr.nx(x, y) = float(nc.x());
        tr.ny(x, y) = float(nc.y());
        tr.nz(x, y) = float(nc.z());
        tr.object_id(x, y) = static_cast<unsigned short>(scene_.objects[h.mesh].id);
        tr.material_id(x, y) = static_cast<unsigned short>(scene_.objects[h.mesh].material_id);
        bool ok = Xc.z() >= rig_.z_min_m && Xc.z() <= rig_.z_max_m && projector_irradiance(rays, ps, X, nrm, t, rc) > 0;
        if (ok) {
          const Eigen::Vector3d Xo = ps.cam_from_world[1 - c] * X;
          ok = Xo.z() > 0;
          if (ok) {
            const Eigen::Vector2d po = calib::project<double>(K_[1 - c], Xo);
            ok = po.x() >= 0.5 && po.x() <= K_[1 - c].width - 1.5 && po.y() >= 0.5 && po.y() <= K_[1 - c].height - 1.5;
          }
          if (ok) {
            const Eigen::Vector3d oo = ps.world_from_cam[1 - c].translation();
            const Eigen::Vector3d to = X - oo;
            const double dist = to.norm();
            const float eps = 1e-5f * float(1.0 + dist);
            ok = !rays.occluded(oo.cast<float>(), (to / dist).cast<float>(), 0.f, float(dist) - eps, t);
            ++rc;
          }
        }
        tr.valid(x, y) = ok ? 255 : 0;
      }
      if (!row_chains.empty()) interreflect_row(rays, ps, t, c, y, row_chains, out.indirect[y], rc);
      row_count[y] = rc;
      if (progress_) progress_->add();
    });
  });
  for (long r : row_count) count += r;
  // The halos, row by row in a fixed order (the same sums whatever the threads).
  for (int y = 0; y < H && deposits; ++y)
    for (int side = 0; side < 2; ++side) {
      const int gy = side == 0 ? y * n - 1 : (y + 1) * n;
      if (gy < 0 || gy >= H * n) continue;
      const std::vector<std::complex<float>>& row = halo[2 * std::size_t(y) + side];
      for (int gx = 0; gx < W * n; ++gx)
        if (row[gx] != std::complex<float>(0.f) && hit_cell[std::size_t(gy) * (W * n) + gx])
          out.samples[(std::size_t(gy / n) * W + gx / n) * nss + (gy % n) * n + gx % n].field += row[gx];
    }
  if (sun) {
    if (lens_psf_)
      filter_by_defocus_layer(sun_grid, out.defocus, max_layers_, [&](std::vector<float>& g, double w20) { otf(true, w20).apply(g); });
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        double sum = 0;
        for (int k = 0; k < nss; ++k) sum += sun_grid[std::size_t(y * n + k / n) * (W * n) + (x * n + k % n)];
        out.sun(x, y) = float(sum / nss);
      }
  }
  if (!truth) return;
  // Rectification interpolates over 2x2 raw pixels, so a pixel next to a mixed one has no
  // clean code either: the truth mask keeps pixels whose 3x3 neighbourhood is pure and on
  // one object.
  CameraTruth& tr = *truth;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      if (!tr.valid(x, y)) continue;
      bool clean = true;
      for (int dy = -1; dy <= 1 && clean; ++dy)
        for (int dx = -1; dx <= 1 && clean; ++dx) {
          const int xx = std::clamp(x + dx, 0, W - 1), yy = std::clamp(y + dy, 0, H - 1);
          clean = pure_px(xx, yy) && mesh_px(xx, yy) == mesh_px(x, y);
        }
      if (!clean) tr.valid(x, y) = 0;
    }
}

// The noise-free signal rate of the given frames from one instant, from the exact two-source
// path difference. |x-p1| - |x-p2| = 2 x.(p2-p1) / (|x-p1| + |x-p2|) for p1 = -p2, which keeps
// full precision in single-precision hit points.
void StackRenderer::shade(const Instant inst[2], const std::vector<int>& frames, std::vector<ImageF> out[2]) {
  const int W = W_, H = H_, n = n_, nss = nss_;
  const auto& proj = rig_.projector;
  // Fringe visibility against the path difference of the two arms, |gamma| = exp(-|dL|/L_c);
  // below 1e-4 the first order is exact in float and spares the exponential.
  auto coherence = [&](double dpath) {
    const double x = std::abs(dpath) / rig_.laser.coherence_length_m;
    return x < 1e-4 ? 1.0 - x : coherence_visibility(rig_.laser, dpath);
  };
  for (int c = 0; c < 2; ++c)
    for (int f : frames) out[c][f] = ImageF(W, H);
  // Frames by mirror tilt (source separation): the frames of one tilt differ only by the
  // piston phase between the two sources.
  std::map<double, std::vector<int>> by_tilt;
  for (int f : frames) by_tilt[mirror_[f].tilt_rad].push_back(f);
  if (speckle_.enabled) {
    // Coherent: per camera and per source separation (frequency), the field of each source
    // through the pupil; the phase steps of that frequency reuse both fields.
    std::vector<std::pair<int, double>> jobs;
    for (int c = 0; c < 2; ++c)
      for (const auto& [tilt, fs] : by_tilt) jobs.push_back({c, tilt});
    // Per-thread grids, reused by the jobs a thread runs (fresh pages cost a fault each).
    struct CoherentScratch {
      Field f1, f2;
      std::vector<float> vis;
      RowPhases row;
    };
    tbb::enumerable_thread_specific<CoherentScratch> coherent_scratch;
    arena_.execute([&] {
      tbb::parallel_for(0, int(jobs.size()), [&](int j) {
        const int c = jobs[j].first;
        const double tilt = jobs[j].second;
        calib::FringeSources src = calib::fringe_sources(proj, tilt, 0.0);
        src.k = k_laser_;
        const int gw = W * n;
        const std::size_t gsize = std::size_t(gw) * H * n;
        CoherentScratch& cs = coherent_scratch.local();
        Field& f1 = cs.f1;
        Field& f2 = cs.f2;
        std::vector<float>& vis = cs.vis;  // visibility of the cross term per supersample
        f1.assign(gsize, {0.f, 0.f});
        f2.assign(gsize, {0.f, 0.f});
        vis.assign(gsize, 0.f);
        const float amp = float(M_SQRT1_2);
        for (int y = 0; y < H; ++y) {
          // The row's lit supersamples (direct light, then the row's chains, in a fixed
          // order), their phases from both sources in one pass, then their fields added.
          RowPhases& b = cs.row;
          b.clear();
          for (int x = 0; x < W; ++x)
            for (int k = 0; k < nss; ++k) {
              const Sample& sm = inst[c].samples[(std::size_t(y) * W + x) * nss + k];
              if (sm.field != std::complex<float>(0.f)) b.push(sm, std::size_t(y * n + k / n) * gw + (x * n + k % n));
            }
          const std::vector<IndirectSample>& chains = inst[c].indirect[y];
          for (std::size_t q = 0, nth = 0; q < chains.size(); ++q) {
            // A chain's end point is one scatterer at a random place in its supersample's
            // cell, deposited by bilinear weights as the surfaces' scatterers are; the place
            // is hashed from the supersample and the chain's rank among its chains (stable when
            // other supersamples gain or lose chains). A weight that would land on a cell
            // without a hit stays in the chain's own cell.
            const IndirectSample& is = chains[q];
            nth = q > 0 && chains[q - 1].k == is.k ? nth + 1 : 0;
            const int x = int(is.k) / nss, k = int(is.k) % nss;
            const int gx0 = x * n + k % n, gy0 = y * n + k / n;
            Rng rng(hash_coords({0xc4a1'5ca7ull, std::uint64_t(c), std::uint64_t(y), std::uint64_t(is.k), std::uint64_t(nth)}));
            const Eigen::Vector2d off = rng.uniform2();
            const Bilinear bw = bilinear_at(gx0 + off.x() - 0.5, gy0 + off.y() - 0.5);
            float own = 0;
            for (int qq = 0; qq < 4; ++qq) {
              const int gx = bw.bx + qq % 2, gy = bw.by + qq / 2;
              const bool target = gx >= 0 && gx < gw && gy >= 0 && gy < H * n &&
                                  inst[c].hit[std::size_t(gy) * gw + gx] && (gx != gx0 || gy != gy0);
              if (!target) {
                own += bw.w[qq];
                continue;
              }
              Sample part = is.s;
              part.field *= bw.w[qq];
              b.push(part, std::size_t(gy) * gw + gx);
            }
            Sample part = is.s;
            part.field *= own;
            b.push(part, std::size_t(gy0) * gw + gx0);
          }
          b.phases(src);
          for (std::size_t i = 0; i < b.g.size(); ++i) {
            const std::size_t g = b.g[i];
            const std::complex<float> fd = b.field[i];
            const float c1 = amp * float(b.c1[i]), s1 = amp * float(b.s1[i]);
            const float c2 = amp * float(b.c2[i]), s2 = amp * float(b.s2[i]);
            f1[g] += std::complex<float>(fd.real() * c1 - fd.imag() * s1, fd.real() * s1 + fd.imag() * c1);
            f2[g] += std::complex<float>(fd.real() * c2 - fd.imag() * s2, fd.real() * s2 + fd.imag() * c2);
            // Paths of different lengths share the supersample: the direct one sets the
            // visibility of the cross term (the chains' own arm difference is close to it).
            if (vis[g] == 0.f) vis[g] = float(src.visibility * coherence(b.dr[i]));
          }
        }
        const auto pupil = [&](Field& g, double w20) { pupil_->apply(g, w20); };
        filter_by_defocus_layer(f1, inst[c].defocus, max_layers_, pupil);
        filter_by_defocus_layer(f2, inst[c].defocus, max_layers_, pupil);
        // The phase steps of this frequency differ only by the piston phase e^{i phi}, and the
        // pixel's intensity is linear in it: sum_k |a|^2 + |b|^2 + 2 V Re(a b* e^{i phi}) =
        // P + 2 Re(Q e^{i phi}). P and Q are summed over the supersamples once per frequency.
        std::vector<double> P(std::size_t(W) * H);
        std::vector<std::complex<double>> Q(P.size());
        for (int y = 0; y < H; ++y)
          for (int sy = 0; sy < n; ++sy) {
            const std::size_t row = std::size_t(y * n + sy) * gw;
            for (int x = 0; x < W; ++x) {
              double p = 0;
              std::complex<double> q = 0;
              for (int sx = 0; sx < n; ++sx) {
                const std::size_t g = row + x * n + sx;
                const float ar = f1[g].real(), ai = f1[g].imag(), br = f2[g].real(), bi = f2[g].imag();
                p += double(ar * ar + ai * ai) + double(br * br + bi * bi);
                // a b*, written out: std::complex's product checks for NaN and defeats vectorization.
                q += double(vis[g]) * std::complex<double>(ar * br + ai * bi, ai * br - ar * bi);
              }
              P[std::size_t(y) * W + x] += p;
              Q[std::size_t(y) * W + x] += q;
            }
          }
        for (int f : by_tilt.at(tilt)) {
          const std::complex<double> piston = std::polar(1.0, proj.phase_for_piston(mirror_[f].piston_m));
          float* o = out[c][f].data.data();
          for (std::size_t i = 0; i < P.size(); ++i) o[i] = float((P[i] + 2.0 * (Q[i] * piston).real()) / nss);
        }
      });
    });
    if (progress_) progress_->add(2L * long(frames.size()));
  } else {
    // Incoherent: each supersample's light is rate (1 + V cos(k dpath + phi0)), and the frames
    // of one tilt differ only by the piston phase phi0. On the supersample grid, D = sum rate
    // and C = sum rate V e^{i k dpath} give every frame of the tilt as D + Re(C e^{i phi0}).
    // Both are linear in the intensity, so the lens's OTF (per defocus layer, at the emitted
    // wavelength) filters D once per camera (it does not depend on the tilt) and the real and
    // imaginary parts of C once per camera and tilt, before each pixel integrates its
    // supersamples.
    const int gw = W * n;
    const std::size_t gsize = std::size_t(gw) * H * n, npx = std::size_t(W) * H;
    auto cell = [&](int x, int y, int k) { return std::size_t(y * n + k / n) * gw + (x * n + k % n); };
    // Every lit supersample's direct light, then the chains of its row, in a fixed order.
    auto for_each_sample = [&](int c, auto&& fn) {
      for (int y = 0; y < H; ++y) {
        for (int x = 0; x < W; ++x)
          for (int k = 0; k < nss; ++k) {
            const Sample& sm = inst[c].samples[(std::size_t(y) * W + x) * nss + k];
            if (sm.rate > 0) fn(sm, cell(x, y, k));
          }
        for (const IndirectSample& is : inst[c].indirect[y]) fn(is.s, cell(int(is.k) / nss, y, int(is.k) % nss));
      }
    };
    // The defocus layers of each camera's lit supersamples, shared by D and every C (whose
    // nonzero cells are among them).
    DefocusLayers layers[2];
    if (lens_psf_)
      arena_.execute([&] {
        tbb::parallel_for(0, 2, [&](int c) {
          std::vector<std::uint8_t> lit(inst[c].defocus.empty() ? 0 : gsize, 0);
          if (!lit.empty()) for_each_sample(c, [&](const Sample&, std::size_t g) { lit[g] = 1; });
          layers[c] = defocus_layers(inst[c].defocus, gsize, max_layers_, [&](std::size_t i) { return lit[i] != 0; });
        });
      });
    // Per-thread grids, reused by the jobs a thread runs (fresh pages cost a fault each).
    struct Scratch {
      std::vector<float> a, b, part, sum;
    };
    tbb::enumerable_thread_specific<Scratch> scratch;
    auto lens = [&](std::vector<float>& g, int c, Scratch& s) {
      if (lens_psf_)
        filter_by_layers(g, layers[c], [&](std::vector<float>& part, double w20) { otf(false, w20).apply(part); }, s.part,
                         s.sum);
    };
    // The sum over each pixel's n x n supersamples (the mean times nss).
    auto integrate = [&](const std::vector<float>& g, std::vector<double>& px) {
      px.assign(npx, 0.0);
      for (int y = 0; y < H; ++y)
        for (int sy = 0; sy < n; ++sy) {
          const float* row = &g[std::size_t(y * n + sy) * gw];
          for (int x = 0; x < W; ++x) {
            double sum = 0;
            for (int sx = 0; sx < n; ++sx) sum += double(row[x * n + sx]);
            px[std::size_t(y) * W + x] += sum;
          }
        }
    };
    // Jobs 0 and 1: D of each camera; then C per camera and tilt.
    struct Job {
      int c;
      double tilt;
      const std::vector<int>* frames;  // nullptr: the D job
    };
    std::vector<Job> jobs{{0, 0.0, nullptr}, {1, 0.0, nullptr}};
    for (int c = 0; c < 2; ++c)
      for (const auto& [tilt, fs] : by_tilt) jobs.push_back({c, tilt, &fs});
    std::vector<double> d_px[2];
    std::vector<std::vector<double>> c_re(jobs.size()), c_im(jobs.size());
    arena_.execute([&] {
      tbb::parallel_for(0, int(jobs.size()), [&](int j) {
        const int c = jobs[j].c;
        Scratch& s = scratch.local();
        if (!jobs[j].frames) {
          std::vector<float>& D = s.a;
          D.assign(gsize, 0.f);
          for_each_sample(c, [&](const Sample& sm, std::size_t g) { D[g] += sm.rate; });
          lens(D, c, s);
          integrate(D, d_px[c]);
          return;
        }
        calib::FringeSources src = calib::fringe_sources(proj, jobs[j].tilt, 0.0);
        src.k = k_laser_;
        const Eigen::Vector3d d21 = src.p2 - src.p1;
        std::vector<float>& re = s.a;
        std::vector<float>& im = s.b;
        re.assign(gsize, 0.f);
        im.assign(gsize, 0.f);
        bool fringes = false;
        for_each_sample(c, [&](const Sample& sm, std::size_t g) {
          const Eigen::Vector3d xp = sm.xp.cast<double>();
          const double dpath = 2.0 * xp.dot(d21) / ((xp - src.p1).norm() + (xp - src.p2).norm());
          const double a = double(sm.rate) * src.visibility * coherence(dpath);
          if (a == 0) return;
          fringes = true;
          const SinCos e = sincos_phase(src.k * dpath);
          re[g] = float(double(re[g]) + a * e.c);
          im[g] = float(double(im[g]) + a * e.s);
        });
        if (fringes) {  // an all-zero C (visibility 0) stays zero through the lens
          lens(re, c, s);
          lens(im, c, s);
        }
        integrate(re, c_re[j]);
        integrate(im, c_im[j]);
      });
    });
    // Each frame: D + Re(C e^{i phi0}), phi0 from the frame's true piston.
    arena_.execute([&] {
      tbb::parallel_for(2, int(jobs.size()), [&](int j) {
        const int c = jobs[j].c;
        const std::vector<double>& D = d_px[c];
        const std::vector<double>& re = c_re[j];
        const std::vector<double>& im = c_im[j];
        for (int f : *jobs[j].frames) {
          const double phi0 = calib::fringe_sources(proj, jobs[j].tilt, mirror_[f].piston_m).phase0;
          const double cs = std::cos(phi0), sn = std::sin(phi0);
          float* o = out[c][f].data.data();
          for (std::size_t i = 0; i < npx; ++i) o[i] = float((D[i] + re[i] * cs - im[i] * sn) / nss);
          if (progress_) progress_->add();
        }
      });
    });
  }
  if (scene_.sun.enabled)
    for (int c = 0; c < 2; ++c)
      for (int f : frames)
        for (std::size_t i = 0; i < out[c][f].size(); ++i) out[c][f].data[i] += inst[c].sun.data[i];
}

namespace {
// Traces a pass's recorded rays again as bare packets (RenderOptions::ray_bound) and adds the
// pass to `out`: per ray kind the rays traced and kept, and the bound scaled to all of them.
void measure_ray_bound(const RayScene& rays, const RayLog& log, const std::string& pass, int threads, nlohmann::json& out) {
  const auto t0 = Clock::now();
  if (out.is_null()) out = {{"passes", nlohmann::json::array()}, {"bound_ms", 0.0}, {"measure_ms", 0.0}, {"rays", 0L}};
  nlohmann::json kinds = nlohmann::json::object();
  double total = 0;
  long traced = 0;
  for (int k = 0; k < RayLog::kinds; ++k) {
    const long n = log.traced(k);
    if (n == 0) continue;
    const std::vector<RayLog::Ray> v = log.rays(k);
    const bool occlusion = k == RayLog::shadow || k == RayLog::single_occluded;
    // Scaled from the rays kept to every ray of the kind.
    const double ms = v.empty() ? 0.0 : rays.retrace_ms(v, occlusion, threads, 5) * double(n) / double(v.size());
    kinds[RayLog::kind_name(k)] = {{"traced", n}, {"kept", v.size()}, {"bound_ms", ms}};
    total += ms;
    traced += n;
  }
  out["passes"].push_back({{"pass", pass}, {"kinds", kinds}, {"bound_ms", total}});
  out["bound_ms"] = out["bound_ms"].get<double>() + total;
  out["rays"] = out["rays"].get<long>() + traced;
  out["measure_ms"] = out["measure_ms"].get<double>() + ms_since(t0);
}
}  // namespace

RenderResult StackRenderer::run() {
  const auto t_start = Clock::now();
  RenderResult res;
  const auto& rig = rig_;
  const auto& proj = rig.projector;
  const int W = W_, H = H_, F = F_;
  const bool motion = scene_.has_motion();
  int S = motion ? scene_.render.motion_samples : 1;
  const double readout = rig.sensor.rolling_shutter_readout_s;
  res.mirror = mirror_;
  std::vector<int> all_frames = opt_.frames;
  if (all_frames.empty())
    for (int f = 0; f < F; ++f) all_frames.push_back(f);
  for (int f : all_frames)
    if (f < 0 || f >= F) throw std::invalid_argument("render: frame index " + std::to_string(f) + " out of range");
  const long nf = long(all_frames.size());
  // Progress: the t = 0 pass (trace + shade); under motion a second bar counts every frame's
  // instants and the truth pass.
  const bool meter = !motion || rig.sensor.fixed_exposure_s <= 0;
  if (meter) progress_ = std::make_unique<Progress>(motion ? "render (metering)" : "render", 2L * H + 2L * nf, opt_.progress);

  // 1. The scene at t = 0 with every pattern: the whole stack of a static scene, or the
  // metering capture of a moving one (the auto-exposure of a real camera meters on the
  // capture before).
  std::vector<ImageF> rate[2];
  for (int c = 0; c < 2; ++c) rate[c].assign(F, ImageF(W, H));
  auto t0 = Clock::now();
  if (meter) {
    std::vector<mesh::TriangleMesh> world;
    for (const auto& o : scene_.objects) {
      mesh::TriangleMesh m = o.mesh;
      m.transform(o.world_from_object);
      world.push_back(std::move(m));
    }
    RayScene rays(std::move(world));
    res.timings_ms["build_bvh"] = ms_since(t0);
    RayLog log(opt_.ray_bound_fraction);
    if (opt_.ray_bound) rays.set_log(&log);
    t0 = Clock::now();
    Instant inst[2];
    for (int c = 0; c < 2; ++c)
      trace(rays, c, [](int) { return 0.0; }, inst[c], motion ? nullptr : &res.truth[c], res.rays);
    res.timings_ms["trace"] = ms_since(t0);
    if (opt_.ray_bound) measure_ray_bound(rays, log, "t = 0", opt_.threads, res.ray_bound);
    t0 = Clock::now();
    shade(inst, all_frames, rate);
    res.timings_ms["shade"] = ms_since(t0);
  }
  double exposure = rig.sensor.fixed_exposure_s;
  if (meter) {
    std::vector<float> all;
    all.reserve(std::size_t(2) * nf * W * H);
    for (int c = 0; c < 2; ++c)
      for (int f : all_frames) all.insert(all.end(), rate[c][f].data.begin(), rate[c][f].data.end());
    const std::size_t k = std::min(all.size() - 1,
        std::size_t(std::floor(rig.sensor.autoexposure_percentile / 100.0 * double(all.size() - 1))));
    std::nth_element(all.begin(), all.begin() + k, all.end());
    res.percentile_rate_e_per_s = all[k];
    exposure = auto_exposure(rig.sensor, res.percentile_rate_e_per_s);
  }
  const double period = std::max(10e-3, exposure + 2e-3);
  // Row y of frame f is exposed over [f period + readout y / H, ... + exposure].
  auto row_start = [&](int f, int y) { return f * period + readout * y / H; };
  const int mid_frame = F / 2;
  const double t_end = row_start(F - 1, H - 1) + exposure;
  double blur_px = 0;
  if (motion) {
    blur_px = max_blur_px(all_frames, period, exposure);
    if (S == 0) S = std::clamp(int(std::ceil(blur_px / 0.5)), 1, 16);
    if (progress_) progress_->finish();
    progress_ = std::make_unique<Progress>("render (motion, " + std::to_string(S) + " instants per frame)",
                                           nf * S * (2L * H + 2) + 2L * H, opt_.progress);
  }

  // 2. Under motion: every frame is the mean of S instants at the midpoints of S equal parts of
  // its exposure, each traced with the geometry and the rig at that time; the truth is traced
  // at mid-exposure of the middle frame.
  if (motion) {
    t0 = Clock::now();
    for (int c = 0; c < 2; ++c) {
      std::vector<Eigen::Vector3d> dirs(std::size_t(W) * H * nss_);
      arena_.execute([&] {
        tbb::parallel_for(0, H, [&](int y) { row_ray_dirs(c, y, &dirs[std::size_t(y) * W * nss_]); });
      });
      ray_dirs_[c] = std::move(dirs);
    }
    std::vector<MovingMesh> moving;
    for (const auto& o : scene_.objects) moving.push_back({o.mesh, o.motion});
    RayScene rays(moving, 0.0, t_end);
    res.timings_ms["build_bvh_motion"] = ms_since(t0);
    RayLog log(opt_.ray_bound_fraction);
    if (opt_.ray_bound) rays.set_log(&log);
    double t_trace = 0, t_shade = 0;
    std::vector<Image<double>> acc[2];
    for (int c = 0; c < 2; ++c) acc[c].assign(F, Image<double>(W, H, 0.0));
    // The instants' grids keep their capacity from one instant to the next (fresh pages cost a
    // fault each).
    Instant inst[2];
    for (int f : all_frames)
      for (int s = 0; s < S; ++s) {
        auto tt = Clock::now();
        const double u = (s + 0.5) / S * exposure;
        for (int c = 0; c < 2; ++c)
          trace(rays, c, [&](int y) { return row_start(f, y) + u; }, inst[c], nullptr, res.rays);
        t_trace += ms_since(tt);
        tt = Clock::now();
        std::vector<ImageF> one[2];
        for (int c = 0; c < 2; ++c) one[c].resize(F);
        shade(inst, {f}, one);
        for (int c = 0; c < 2; ++c)
          for (std::size_t i = 0; i < one[c][f].size(); ++i) acc[c][f].data[i] += double(one[c][f].data[i]);
        t_shade += ms_since(tt);
      }
    for (int c = 0; c < 2; ++c)
      for (int f : all_frames)
        for (std::size_t i = 0; i < rate[c][f].size(); ++i) rate[c][f].data[i] = float(acc[c][f].data[i] / S);
    auto tt = Clock::now();
    for (int c = 0; c < 2; ++c) {
      Instant scratch;
      trace(rays, c, [&](int y) { return row_start(mid_frame, y) + 0.5 * exposure; }, scratch, &res.truth[c], res.rays,
            false);
    }
    t_trace += ms_since(tt);
    res.timings_ms["trace_motion"] = t_trace;
    res.timings_ms["shade_motion"] = t_shade;
    if (opt_.ray_bound) measure_ray_bound(rays, log, "motion instants and truth", opt_.threads, res.ray_bound);
  }

  // 3. The sensor chain with hashed noise streams.
  const auto t_sensor = Clock::now();
  for (int c = 0; c < 2; ++c) {
    auto& out = c == 0 ? res.left : res.right;
    out.assign(F, ImageU16(W, H));
    expose_frames(rig.sensor, rate[c], exposure, scene_.seed, c, all_frames, out, arena_);
  }
  res.timings_ms["sensor"] = ms_since(t_sensor);
  if (opt_.keep_signal) {
    res.signal[0] = std::move(rate[0]);
    res.signal[1] = std::move(rate[1]);
  }
  progress_->finish();

  StackMeta& m = res.meta;
  m.source = "sim";
  m.seed = scene_.seed;
  m.width = W;
  m.height = H;
  m.bit_depth = rig.sensor.bit_depth;
  m.exposure_s = exposure;
  m.frame_period_s = period;
  m.wavelength_m = lambda_laser_;
  for (int f = 0; f < F; ++f) {
    FrameInfo fi;
    fi.index = f;
    fi.timestamp_s = f * period;
    fi.exposure_s = exposure;
    fi.projector.tilt_rad = proj.patterns[f].tilt_rad;
    fi.projector.piston_m = proj.piston_for_phase(proj.patterns[f].phase_rad);
    fi.projector.frequency_cycles_per_rad = proj.frequency_cycles_per_rad(proj.patterns[f].tilt_rad);
    fi.projector.phase_rad = proj.patterns[f].phase_rad;
    m.frames.push_back(fi);
  }
  m.extra = {{"scene", scene_.file},
             {"rig", rig.name},
             {"supersampling", n_},
             {"speckle", speckle_.enabled},
             {"speckle_grid", [&] {
                if (!speckle_.enabled) return nlohmann::json(nullptr);  // nothing to resolve
                const SpeckleGrid g = speckle_grid(scene_);
                return nlohmann::json{{"supersample_pitch_um", g.supersample_pitch_um},
                                      {"required_pitch_um", g.required_pitch_um},
                                      {"resolved", g.resolved}};
              }()},
             {"lens_psf", lens_psf_},
             {"interreflection_depth", scene_.render.interreflection_depth},
             {"laser_wavelength_nm", lambda_laser_ * 1e9},
             {"telecentric", rig.telecentric},
             {"rolling_shutter_readout_s", readout},
             {"motion", motion},
             {"motion_samples", S},
             {"max_blur_px", blur_px},
             {"truth_time_s", motion ? row_start(mid_frame, 0) + 0.5 * exposure : 0.0},
             {"brightest_rate_e_per_s", res.percentile_rate_e_per_s}};
  if (scene_.sun.enabled)
    m.extra["sun"] = {{"direction_to_sun_world", {scene_.sun.direction_to_sun.x(), scene_.sun.direction_to_sun.y(),
                                                   scene_.sun.direction_to_sun.z()}},
                      {"spectrum", scene_.sun.spectrum},
                      {"scale", scene_.sun.scale},
                      {"in_band_irradiance_on_axis_w_m2", sun_table_.empty() ? 0.0 : sun_table_[0]},
                      {"ambient_fraction", scene_.sun.ambient_fraction}};
  res.calib = calib::calibration_from_rig(rig);
  res.timings_ms["total"] = ms_since(t_start);
  return res;
}

}  // namespace

namespace {
std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

// The lens PSF's FFT area for the supersample grid of the scene with this pitch and f-number
// (0 beyond limits::kMaxFftSide).
std::int64_t psf_fft_area(const scenes::Scene& s, double pitch_um, double f_number) {
  const int n = s.render.supersampling;
  const double pitch = pitch_um * 1e-6 / n;
  const double lambda = std::max(laser_wavelength_nm(s.rig), s.rig.filter.centre_nm) * 1e-9;
  return psf_fft_size(s.rig.left.width * n, pitch, lambda, f_number) *
         psf_fft_size(s.rig.left.height * n, pitch, lambda, f_number);
}
bool fft_fits(std::int64_t area) { return area > 0 && area <= limits::kMaxFftSamples; }

RenderResult render_checked(const scenes::Scene& scene, const RenderOptions& opt);

// The DefocusLayerOverflow of a render of this scene as the InputError the user can act on.
[[noreturn]] void throw_defocus_overflow(const scenes::Scene& s, const DefocusLayerOverflow& e) {
  const auto& rig = s.rig;
  const double aperture_mm = rig.left.fx * rig.sensor.pitch_um * 1e-3 / rig.f_number;
  const double span = e.w20_hi - e.w20_lo;  // waves; layers are 1/32 wave apart
  const std::int64_t area = psf_fft_area(s, rig.sensor.pitch_um, rig.f_number);
  const int limit = max_defocus_layers(area);
  // W20 scales with 1/F#^2: the f-number that brings the span seen within the limit.
  const double f_fit = rig.f_number * std::sqrt(span * 32 / std::max(1, limit - 1));
  throw_input(s.file, "lens.f_number",
              "the depths seen span more than " + std::to_string(e.layers - 1) + " defocus layers of 1/32 wave (W20 from " +
                  num(e.w20_lo) + " to " + num(e.w20_hi) + " waves at f/" + num(rig.f_number) + ", aperture " +
                  num(aperture_mm) + " mm, focus " + num(rig.focus_distance_m) + " m), beyond the limit of " +
                  std::to_string(limit) + " for an FFT of " + std::to_string(area) + " samples (" +
                  std::to_string(limits::kMaxDefocusLayers) + " layers and " +
                  std::to_string(limits::kMaxDefocusLayerSamples) +
                  " layer samples, docs/limits.md); lens.f_number >= " + num(std::ceil(f_fit * 10) / 10) +
                  " fits these depths, or lens.focus_distance_m: 0 renders all in focus");
}
}  // namespace

void check_render_limits(const scenes::Scene& s) {
  const auto& rig = s.rig;
  const int n = s.render.supersampling;
  const std::int64_t W = rig.left.width, H = rig.left.height;
  // The supersample grid of each camera.
  if (W * H * n * n > limits::kMaxSupersamples) {
    const int fit = int(std::floor(std::sqrt(double(limits::kMaxSupersamples) / double(W * H))));
    throw_input(s.file, "render.supersampling",
                "supersampling " + std::to_string(n) + " gives a grid of " + std::to_string(W * n) + " x " +
                    std::to_string(H * n) + " supersamples per camera, beyond the limit of " +
                    std::to_string(limits::kMaxSupersamples) + " (docs/limits.md)" +
                    (fit >= 1 ? "; supersampling " + std::to_string(fit) + " or less fits these " + std::to_string(W) +
                                    " x " + std::to_string(H) + " px"
                              : std::string("; the image itself is too large")));
  }
  // The stack the render holds in memory (the frames as floats and as 16-bit samples).
  limits::check_stack_size(s.file, "projector.patterns", W, H, std::int64_t(rig.projector.patterns.size()));
  // The lens PSF's FFT: the grid padded by 8 x 1.22 lambda F# in supersamples of pitch / n.
  if (s.render.lens_psf) {
    const std::int64_t area = psf_fft_area(s, rig.sensor.pitch_um, rig.f_number);
    if (!fft_fits(area)) {
      // The smallest pitch and the largest f-number that fit, the other held (bisection on the
      // fast FFT lengths, which do not grow smoothly).
      double lo = rig.sensor.pitch_um, hi = 1e6;
      for (int i = 0; i < 100; ++i) {
        const double mid = std::sqrt(lo * hi);
        (fft_fits(psf_fft_area(s, mid, rig.f_number)) ? hi : lo) = mid;
      }
      const double pitch_fit = hi;
      double flo = 1e-9, fhi = rig.f_number;
      for (int i = 0; i < 100; ++i) {
        const double mid = std::sqrt(flo * fhi);
        (fft_fits(psf_fft_area(s, rig.sensor.pitch_um, mid)) ? flo : fhi) = mid;
      }
      const double f_fit = flo;
      const double reach_um = 8 * 1.22 * laser_wavelength_nm(rig) * 1e-3 * rig.f_number;
      const std::string fits =
          fft_fits(psf_fft_area(s, pitch_fit, rig.f_number))
              ? "; with lens.f_number " + num(rig.f_number) + ", sensor.pitch_um >= " + num(pitch_fit * 1.001) + " fits" +
                    (f_fit >= 1 ? ", or with this pitch lens.f_number <= " + num(f_fit * 0.999) : std::string())
              : std::string();
      throw_input(s.file, "sensor.pitch_um",
                  "the lens PSF reaches " + num(reach_um) + " um (8 x 1.22 lambda F# at f/" + num(rig.f_number) + "), " +
                      num(reach_um / (rig.sensor.pitch_um / n)) + " supersamples of " + num(rig.sensor.pitch_um / n) +
                      " um (sensor.pitch_um " + num(rig.sensor.pitch_um) + " / render.supersampling " + std::to_string(n) +
                      "): its FFT over the " + std::to_string(W * n) + " x " + std::to_string(H * n) +
                      " grid is beyond the limit of " + std::to_string(limits::kMaxFftSide) + " a side and " +
                      std::to_string(limits::kMaxFftSamples) + " samples (docs/limits.md)" + fits);
    }
  }
}

RenderResult render(const scenes::Scene& scene, const RenderOptions& opt) {
  // The command line's bound (docs/limits.md), for every caller: more TBB workers than this
  // crashed inside tbbmalloc.
  if (opt.threads < 0 || opt.threads > 256) throw_input("<options>", "threads", "must be in [0, 256] (0: all hardware threads)");
  check_render_limits(scene);
  try {
    return render_checked(scene, opt);
  } catch (const DefocusLayerOverflow& e) {
    throw_defocus_overflow(scene, e);
  }
}

namespace {
RenderResult render_checked(const scenes::Scene& scene, const RenderOptions& opt) {
  if (scene.capture_start_s == 0) {
    StackRenderer r(scene, opt);
    return r.run();
  }
  // The renderer's clock starts at the capture: it renders the scene with every trajectory
  // advanced by capture_start_s, and the stack's times are put back on the scene's clock.
  scenes::Scene local = scene;
  local.device_motion = scene.device_motion.shifted(scene.capture_start_s);
  local.world_from_device = local.device_motion.at(0);
  for (auto& o : local.objects) {
    o.motion = o.motion.shifted(scene.capture_start_s);
    o.world_from_object = o.motion.at(0);
  }
  local.capture_start_s = 0;
  StackRenderer r(local, opt);
  RenderResult res = r.run();
  for (auto& f : res.meta.frames) f.timestamp_s += scene.capture_start_s;
  if (res.meta.extra.contains("truth_time_s"))
    res.meta.extra["truth_time_s"] = res.meta.extra["truth_time_s"].get<double>() + scene.capture_start_s;
  res.meta.extra["capture_start_s"] = scene.capture_start_s;
  return res;
}
}  // namespace

void write_stack(const std::filesystem::path& dir, const scenes::Scene& scene, const RenderResult& r) {
  OutputDir out(dir, output_kinds::stack());
  StackMeta meta = r.meta;
  meta.written_by = "render";
  write_stack_frames(out.tmp(), meta, r.left, r.right);
  calib::write_calibration(out / "calib.yaml", r.calib);
  const std::filesystem::path truth = out / "truth";
  std::filesystem::create_directories(truth);
  const char* names[2] = {"left", "right"};
  for (int c = 0; c < 2; ++c) {
    const CameraTruth& t = r.truth[c];
    const std::string s = names[c];
    write_exr(truth / ("depth_" + s + ".exr"), t.depth, "Z");
    write_exr(truth / ("normals_" + s + ".exr"), {&t.nx, &t.ny, &t.nz}, {"X", "Y", "Z"});
    write_png16(truth / ("object_id_" + s + ".png"), t.object_id);
    write_png16(truth / ("material_id_" + s + ".png"), t.material_id);
    write_png8(truth / ("valid_" + s + ".png"), t.valid);
  }
  nlohmann::json poses;
  poses["frame"] = "world";
  poses["world_from_rig"] = pose_to_json(scene.world_from_left());
  poses["world_from_device"] = pose_to_json(scene.world_from_device);
  poses["left_from_right"] = pose_to_json(scene.world_from_left().inverse() * scene.world_from_right());
  poses["left_from_projector"] = pose_to_json(scene.world_from_left().inverse() * scene.world_from_projector());
  nlohmann::json objs = nlohmann::json::array();
  for (const auto& o : scene.objects)
    objs.push_back({{"name", o.name}, {"id", o.id}, {"type", o.type}, {"material", o.material},
                    {"world_from_object", pose_to_json(o.world_from_object)}});
  poses["objects"] = objs;
  // Per frame at mid-exposure (row 0 under a rolling shutter): where the rig and every object
  // were. The trajectories themselves follow.
  nlohmann::json frames = nlohmann::json::array();
  for (const auto& f : r.meta.frames) {
    const double t = f.timestamp_s + 0.5 * f.exposure_s;
    const Pose world_from_device = scene.device_motion.at(t);
    nlohmann::json fo = nlohmann::json::array();
    for (const auto& o : scene.objects) fo.push_back({{"id", o.id}, {"world_from_object", pose_to_json(o.motion.at(t))}});
    frames.push_back({{"index", f.index}, {"time_s", t},
                      {"world_from_rig", pose_to_json(world_from_device * scene.rig.device_from_left)},
                      {"world_from_device", pose_to_json(world_from_device)},
                      {"objects", fo}});
  }
  nlohmann::json traj = {{"device", scene.device_motion.to_json()}};
  for (const auto& o : scene.objects) traj[o.name] = o.motion.to_json();
  poses["trajectories"] = traj;
  poses["truth_time_s"] = r.meta.extra.value("truth_time_s", 0.0);
  poses["frames"] = frames;
  write_json(truth / "poses.json", poses);
  nlohmann::json mats = nlohmann::json::array();
  for (std::size_t i = 0; i < scene.materials.size(); ++i)
    mats.push_back({{"id", i + 1}, {"name", scene.materials[i].name}});
  write_json(truth / "materials.json", mats);
  nlohmann::json mirror = nlohmann::json::array();
  for (std::size_t f = 0; f < r.mirror.size(); ++f) {
    const MirrorFrame& m = r.mirror[f];
    mirror.push_back({{"index", f},
                      {"commanded", {{"tilt_rad", m.commanded_tilt_rad}, {"piston_m", m.commanded_piston_m}}},
                      {"true", {{"tilt_rad", m.tilt_rad}, {"piston_m", m.piston_m}}}});
  }
  write_json(truth / "mirror.json", {{"frames", mirror},
                                     {"note", "MEMS mirror per frame: commanded (as in stack.json) and true state"}});
  write_text_atomic(truth / "scene.yaml", scenes::resolved_yaml(scene));
  out.commit();
}

SpeckleGrid speckle_grid(const scenes::Scene& scene) {
  const calib::RigDefinition& rig = scene.rig;
  SpeckleGrid g;
  g.supersample_pitch_um = rig.sensor.pitch_um / scene.render.supersampling;
  g.required_pitch_um = 0.5 * laser_wavelength_nm(rig) * 1e-3 * rig.f_number;
  g.min_supersampling = int(std::ceil(rig.sensor.pitch_um / g.required_pitch_um - 1e-9));
  g.resolved = g.supersample_pitch_um <= g.required_pitch_um * (1 + 1e-9);
  return g;
}

std::string speckle_grid_warning(const scenes::Scene& scene) {
  if (!scene.render.speckle) return {};
  const SpeckleGrid g = speckle_grid(scene);
  if (g.resolved) return {};
  char fix[96];
  if (g.min_supersampling <= kMaxSupersampling)
    std::snprintf(fix, sizeof fix, "supersampling >= %d resolves it", g.min_supersampling);
  else
    std::snprintf(fix, sizeof fix, "no supersampling up to %d resolves it (%d needed)", kMaxSupersampling,
                  g.min_supersampling);
  // The scene's path goes in as a string: a fixed buffer would cut a long one short.
  char buf[400];
  std::snprintf(buf, sizeof buf,
                ": render.supersampling %d with speckle on: the supersample pitch %.2f um exceeds "
                "lambda F#/2 = %.2f um, so the grid does not resolve the speckle (grain size and contrast are off); %s",
                scene.render.supersampling, g.supersample_pitch_um, g.required_pitch_um, fix);
  return "warning: " + scene.file + buf;
}

}  // namespace sltwin::sim
