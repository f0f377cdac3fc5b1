// Further captures of a static scene from one render: the noise-free signal rates that a
// render kept (RenderOptions::keep_signal) exposed again through the sensor chain with another
// capture seed. For a static scene this equals rendering with that seed bit for bit (the
// geometry, speckle and signal do not depend on the capture seed; only the sensor noise does),
// at the cost of the sensor stage alone. Repeatability studies use it for many captures.
#pragma once
#include <tbb/task_arena.h>

#include <cstdint>
#include <vector>

#include "sltwin/core/stack.h"
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"

namespace sltwin::sim {

// The sensor stage of one camera: `frames` of `rate` (e-/s) exposed into `out` (sized by the
// caller) with the noise streams hashed from (capture seed, camera, frame, row, column), so
// the result does not depend on the thread count. The renderer and reexpose share it.
void expose_frames(const calib::SensorParams& sensor, const std::vector<ImageF>& rate, double exposure_s,
                   std::uint64_t capture_seed, int camera, const std::vector<int>& frames, std::vector<ImageU16>& out,
                   tbb::task_arena& arena);

// Throws std::invalid_argument if the render kept no signal, if the scene moves (each
// capture's signal depends on its timing) or if the MEMS mirror jitters (the jitter is a
// temporal process drawn from the capture seed): those captures must be rendered.
Stack reexpose(const scenes::Scene& scene, const RenderResult& rendered, std::uint64_t capture_seed, int threads = 0);

}  // namespace sltwin::sim
