// Simulator v1: renders the interferometric fringe stack of a scene with Embree, in physical
// units, and the ground truth beside it. Static geometry is traced once per stack and shaded
// for every frame.
#pragma once
#include <filesystem>
#include <vector>

#include <nlohmann/json.hpp>

#include "sltwin/calib/stereo.h"
#include "sltwin/core/image.h"
#include "sltwin/core/stack.h"
#include "sltwin/scenes/scene.h"

namespace sltwin::sim {

struct RenderOptions {
  int threads = 0;           // 0: all hardware threads. Output does not depend on it.
  bool keep_signal = false;  // keep the noise-free signal rates (e-/s) of every frame
  bool progress = true;
  // Only these frame indices are shaded and exposed (the others stay zero); empty: all. For
  // studies and tests that need a few frames of a long motion capture.
  std::vector<int> frames;
  // The ray-only bound (sltwin bench render): every geometry pass records the rays it traces
  // (each batch kept with probability ray_bound_fraction) and, before its geometry is freed,
  // traces them again as bare 16-wide packets, 5 times; RenderResult::ray_bound has the median
  // times per ray kind, scaled to every ray traced. The render's own time excludes this
  // measurement (ray_bound["measure_ms"]).
  bool ray_bound = false;
  double ray_bound_fraction = 1.0;
};

struct CameraTruth {
  ImageF depth;            // z in this camera's frame (m); 0 where nothing is hit
  ImageF nx, ny, nz;       // unit normal in this camera's frame, facing the camera
  ImageU16 object_id;      // Scene object id, 0 = background
  ImageU16 material_id;    // 1-based material index, 0 = background
  // 255 where the pixel has one true depth and recon can be held to it: the whole footprint
  // sees one lit object, the centre point is in the working range and seen by the other camera.
  ImageU8 valid;
};

// The MEMS mirror in one frame: what was commanded (also in stack.json) and what the mirror did.
struct MirrorFrame {
  double commanded_tilt_rad = 0, commanded_piston_m = 0;
  double tilt_rad = 0, piston_m = 0;
};

struct RenderResult {
  StackMeta meta;
  std::vector<ImageU16> left, right;
  CameraTruth truth[2];
  calib::StereoCalibration calib;  // ground-truth calibration of the rig
  std::vector<ImageF> signal[2];   // e-/s per frame (keep_signal only)
  double percentile_rate_e_per_s = 0;
  nlohmann::json timings_ms = nlohmann::json::object();
  long rays = 0;  // camera, shadow and visibility rays traced
  std::vector<MirrorFrame> mirror;  // per frame (truth/mirror.json)
  nlohmann::json ray_bound;         // RenderOptions::ray_bound only
};

// Throws InputError (the scene file and the key that drives it, with a value that would fit)
// when the render would need more than core/limits.h allows: the supersample grid, the lens
// PSF's FFT or the Stack in memory (docs/limits.md). render() calls it before any work; the
// defocus layers, which depend on the depths seen, are checked once the first instant is traced.
void check_render_limits(const scenes::Scene& scene);

RenderResult render(const scenes::Scene& scene, const RenderOptions& opt);

// The speckle intensity's band is 1/(lambda F#), so the supersample grid resolves it when the
// supersample pitch (pixel pitch / render.supersampling) is at most lambda F# / 2. The two
// pitches in um and whether they pass; the stack records them (stack.json extra.speckle_grid).
struct SpeckleGrid {
  double supersample_pitch_um = 0, required_pitch_um = 0;
  int min_supersampling = 1;
  bool resolved = true;
};
SpeckleGrid speckle_grid(const scenes::Scene& scene);
// A one-line warning when speckle is on and the grid does not resolve it; empty otherwise.
std::string speckle_grid_warning(const scenes::Scene& scene);

// The rendered frames as a Stack for the reconstruction, moved out of the result.
inline Stack take_stack(RenderResult& r) {
  Stack s;
  s.meta = r.meta;
  s.left = std::move(r.left);
  s.right = std::move(r.right);
  return s;
}

// Writes the Stack directory atomically (DIR.tmp-* then rename): stack.json, calib.yaml,
// left/, right/ and truth/.
void write_stack(const std::filesystem::path& dir, const scenes::Scene& scene, const RenderResult& r);

}  // namespace sltwin::sim
