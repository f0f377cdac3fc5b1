#pragma once
#include <nlohmann/json.hpp>

#include "sltwin/calib/stereo.h"
#include "sltwin/core/stack.h"
#include "sltwin/recon/recon.h"

namespace sltwin::app {
nlohmann::json bench_recon(const Stack& stack, const calib::StereoCalibration& cal, recon::ReconOptions opt,
                           int repeats);
}
