// Further captures of a static scene from one render: the noise-free signal rates that a
// render kept (RenderOptions::keep_signal) exposed again through the sensor chain with another
// capture seed. For a static scene this equals rendering with that seed bit for bit (the
// geometry, speckle and signal do not depend on the capture seed; only the sensor noise does),
// at the cost of the sensor stage alone. Repeatability studies use it for many captures.
#pragma once
#include <cstdint>

#include "sltwin/core/stack.h"
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"

namespace sltwin::sim {

// Throws std::invalid_argument if the render kept no signal, if the scene moves (each
// capture's signal depends on its timing) or if the MEMS mirror jitters (the jitter is a
// temporal process drawn from the capture seed): those captures must be rendered.
Stack reexpose(const scenes::Scene& scene, const RenderResult& rendered, std::uint64_t capture_seed, int threads = 0);

}  // namespace sltwin::sim
