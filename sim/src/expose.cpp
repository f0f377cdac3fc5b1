#include "sltwin/sim/expose.h"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <stdexcept>

#include "sltwin/core/rng.h"
#include "sltwin/sim/sensor.h"

namespace sltwin::sim {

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
  for (int c = 0; c < 2; ++c) {
    const std::vector<ImageF>& rate = r.signal[c];
    const int W = rate[0].width, H = rate[0].height;
    auto& out = c == 0 ? s.left : s.right;
    out.assign(F, ImageU16(W, H));
    // The same hashed noise streams as the renderer's sensor stage.
    arena.execute([&] {
      tbb::parallel_for(0, F * H, [&](int fy) {
        const int f = fy / H, y = fy % H;
        for (int x = 0; x < W; ++x) {
          Rng rng(hash_coords({capture_seed, std::uint64_t(c), std::uint64_t(f), std::uint64_t(y), std::uint64_t(x)}));
          out[f](x, y) = expose_pixel(sensor, rate[f](x, y), exposure, rng, pixel_fpn(sensor, std::uint64_t(c), x, y));
        }
      });
    });
  }
  return s;
}

}  // namespace sltwin::sim
