#pragma once
#include <nlohmann/json.hpp>
#include <string>

#include "sltwin/calib/stereo.h"
#include "sltwin/core/stack.h"
#include "sltwin/recon/recon.h"

namespace sltwin::app {
nlohmann::json bench_recon(const Stack& stack, const calib::StereoCalibration& cal, recon::ReconOptions opt,
                           int repeats);
// Time of the ZNCC stage against resolution, disparities and frames (synthetic codes).
nlohmann::json bench_scaling(const std::string& isa, int threads, int repeats);
// Point-to-plane ICP (20k scene points, 20k-point model, 2 mm / 1 deg start) against PCL's
// IterativeClosestPointWithNormals on the same data, median over `repeats` starts.
nlohmann::json bench_icp(int threads, int repeats);
#ifdef SLTWIN_HAVE_SIM
// Renders the shipped plane scenes with and without sensor noise, reconstructs each with every
// subpixel method and evaluates against the rendered truth.
nlohmann::json bench_subpixel();
// Render time of a stack for the scene with each physical effect switched on in turn (median
// over `repeats`), with ray throughput and the stage times.
// variants: indices into the variant table (empty: all of them); an index out of range throws
// InputError.
nlohmann::json bench_render(const std::string& scene_file, int threads, int repeats, const std::vector<int>& variants = {});
// Loading time and peak resident set of a generated scene of `objects` small planes, and of one
// of a tenth of them, each in its own process, so that the scaling with the object count shows.
nlohmann::json bench_scene(int objects);
// The twin as a camera (render, reconstruct, localize per stack, in memory, nothing written):
// stacks per second for the scene as given and with interreflection_depth 0, each over
// `stacks` captures with fresh capture seeds, after one warm-up stack.
nlohmann::json bench_twin_loop(const std::string& scene_file, int threads, int stacks);
#endif
}
