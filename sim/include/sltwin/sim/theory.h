// Closed forms the rendered chain must agree with (PHYSICS.md, "Precision theory").
#pragma once
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"

namespace sltwin::sim {

// Cramér–Rao limit of temporal-code matching per raw pixel, from a render kept with its
// noise-free signal (RenderOptions::keep_signal): for camera c at (x, y), with A the mean
// electrons per frame, B_i the fringe amplitude of frequency i (its phase steps) and f_i its
// local frequency along x (cycles per raw px, from the phase gradient),
//   var_x = (A + extra_e2) / (2 pi^2 sum_i n_i B_i^2 f_i^2)   (raw px^2),
// n_i the phase steps of frequency i (A drops out when the sensor's shot noise is off). The
// right camera is evaluated at the same pixel as the left: an approximation that holds where
// the two see the surface alike (a plane near the convergence distance). extra_e2 is the per-frame noise variance besides shot
// noise (read noise^2, dark signal, quantisation), in e-^2. Returns the left and right
// variances summed (a disparity's), averaged over the grid x0 <= x < x1, y0 <= y < y1 with the
// given step, over pixels where both cameras see a surface with nonzero modulation.
double code_disparity_variance_px2(const scenes::Scene& scene, const RenderResult& r, int x0, int x1, int y0, int y1,
                                   int step, double extra_e2);

// The per-frame noise variance (e-^2) of the scene's sensor besides shot noise, at the
// render's exposure: read noise^2 (when on), the dark signal and the ADC's quantisation.
double sensor_extra_variance_e2(const scenes::Scene& scene, const RenderResult& r);

}  // namespace sltwin::sim
