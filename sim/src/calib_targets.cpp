#include "sltwin/sim/calib_targets.h"

#include "sltwin/core/progress.h"
#include "sltwin/scenes/scene.h"

namespace sltwin::sim {

CalibrationCapture render_calibration_views(const calib::RigDefinition& rig,
                                            std::shared_ptr<const calib::Board> board,
                                            const std::vector<Pose>& poses, std::uint64_t seed,
                                            const RenderOptions& options) {
  CalibrationCapture cap;
  scenes::Scene s;
  s.file = "<calibration capture of " + rig.name + ">";
  s.rig = rig;
  s.rig.projector.visibility = 0;
  s.render.speckle = false;
  s.render.interreflection_depth = 0;  // a matte board alone in the scene
  s.materials = {scenes::board_material(*board)};
  scenes::SceneObject obj;
  obj.name = "board";
  obj.type = "board";
  obj.id = 1;
  obj.material = s.materials[0].name;
  obj.material_id = 1;
  obj.mesh = scenes::make_board_mesh(*board);
  obj.board = board;
  obj.description = "calibration board";
  s.objects = {obj};
  RenderOptions ro = options;
  ro.frames = {0};
  ro.progress = false;
  Progress progress("calibration views", long(poses.size()), options.progress);
  for (std::size_t i = 0; i < poses.size(); ++i) {
    s.seed = seed + i;
    s.objects[0].world_from_object = s.world_from_left() * poses[i];
    s.objects[0].motion = Trajectory::fixed(s.objects[0].world_from_object);
    RenderResult r = render(s, ro);
    char name[32];
    std::snprintf(name, sizeof name, "%03zu", i);
    cap.views.push_back({name, std::move(r.left[0]), std::move(r.right[0])});
    cap.exposures_s.push_back(r.meta.exposure_s);
    progress.add();
  }
  progress.finish();
  return cap;
}

}  // namespace sltwin::sim
