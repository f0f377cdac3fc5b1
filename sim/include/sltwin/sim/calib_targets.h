// Rendered calibration captures: a board at each pose of a set, imaged by both cameras of a
// rig under flood light, through the same sensor chain as every other render.
#pragma once
#include <memory>
#include <vector>

#include "sltwin/calib/board.h"
#include "sltwin/calib/rig.h"
#include "sltwin/calib/zhang.h"
#include "sltwin/core/transform.h"
#include "sltwin/sim/render.h"

namespace sltwin::sim {

struct CalibrationCapture {
  std::vector<calib::ViewPair> views;  // names 000, 001, ...
  std::vector<double> exposures_s;
};

// The flood light of unassisted stereo mode is the projector with its fringes off (visibility
// 0): the same source position, beam and power, in the filter band, incoherent (no speckle).
// One frame per view; the board is Lambertian (print albedo from calib::board_albedo). The
// view's capture seed is seed + view index. poses are left_camera_from_board.
CalibrationCapture render_calibration_views(const calib::RigDefinition& rig,
                                            std::shared_ptr<const calib::Board> board,
                                            const std::vector<Pose>& poses, std::uint64_t seed,
                                            const RenderOptions& options);

}  // namespace sltwin::sim
