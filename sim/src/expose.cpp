#include "sltwin/sim/expose.h"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <stdexcept>
#include <vector>

#include "sltwin/core/rng.h"
#include "sltwin/sim/sensor.h"

namespace sltwin::sim {

namespace {
constexpr double kMaxSignalE = 1e15;  // electrons per exposure, beyond every full well
}

void expose_frames(const calib::SensorParams& sensor, const std::vector<ImageF>& rate, double exposure,
                   std::uint64_t seed, int c, const std::vector<int>& frames, std::vector<ImageU16>& out,
                   tbb::task_arena& arena) {
  if (frames.empty()) return;
  const int W = rate[std::size_t(frames[0])].width, H = rate[std::size_t(frames[0])].height;
  // The fixed pattern is the same in every frame: drawn once per pixel.
  std::vector<PixelFpn> fpn(std::size_t(W) * H);
  arena.execute([&] {
    tbb::parallel_for(0, H, [&](int y) {
      for (int x = 0; x < W; ++x) fpn[std::size_t(y) * W + x] = pixel_fpn(sensor, std::uint64_t(c), x, y);
    });
  });
  arena.execute([&] {
    tbb::parallel_for(0, int(frames.size()) * H, [&](int fy) {
      const int f = frames[std::size_t(fy / H)], y = fy % H;
      const std::uint64_t row = hash_coords({seed, std::uint64_t(c), std::uint64_t(f), std::uint64_t(y)});
      for (int x = 0; x < W; ++x) {
        Rng rng(hash_extend(row, std::uint64_t(x)));
        // The Poisson draw is a 64-bit integer: a mean beyond ~9e18 e- overflowed it to a
        // negative count (0 DN). Capped at 1e15 e-, far past any full well, it saturates as
        // it should; a signal below the cap is exposed exactly as before.
        const double r = std::min(double(rate[std::size_t(f)](x, y)), kMaxSignalE / exposure);
        out[std::size_t(f)](x, y) = expose_pixel(sensor, r, exposure, rng, fpn[std::size_t(y) * W + x]);
      }
    });
  });
}

Stack reexpose(const scenes::Scene& scene, const RenderResult& r, std::uint64_t capture_seed, int threads) {
  if (scene.has_motion()) throw std::invalid_argument("reexpose: the scene moves; render each capture instead");
  const auto& proj = scene.rig.projector;
  if (proj.tilt_jitter_urad != 0 || proj.piston_jitter_nm != 0)
    throw std::invalid_argument("reexpose: the mirror jitters, which is drawn from the capture seed; render each capture instead");
  const int F = int(r.left.size());
  if (int(r.signal[0].size()) != F || int(r.signal[1].size()) != F || F == 0)
    throw std::invalid_argument("reexpose: the render kept no signal (RenderOptions::keep_signal)");
  const calib::SensorParams& sensor = scene.rig.sensor;
  const double exposure = r.meta.exposure_s;
  Stack s;
  s.meta = r.meta;
  tbb::task_arena arena(threads > 0 ? threads : tbb::task_arena::automatic);
  for (int c = 0; c < 2; ++c)
    for (const ImageF& img : r.signal[c])
      if (img.width != r.meta.width || img.height != r.meta.height)
        throw std::invalid_argument("reexpose: the render did not shade every frame (RenderOptions::frames)");
  std::vector<int> frames(static_cast<std::size_t>(F));
  for (int f = 0; f < F; ++f) frames[std::size_t(f)] = f;
  for (int c = 0; c < 2; ++c) {
    auto& out = c == 0 ? s.left : s.right;
    out.assign(F, ImageU16(r.signal[c][0].width, r.signal[c][0].height));
    expose_frames(sensor, r.signal[c], exposure, capture_seed, c, frames, out, arena);
  }
  return s;
}

}  // namespace sltwin::sim
