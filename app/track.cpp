#include "track.h"

#include <tbb/global_control.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>

#include "localize.h"
#include "sltwin/calib/stereo.h"
#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
#include "sltwin/core/stack.h"
#include "sltwin/mesh/mesh.h"
#include "sltwin/pose/track.h"
#include "sltwin/recon/recon.h"

namespace fs = std::filesystem;

namespace sltwin::app {

namespace {
struct Input {
  fs::path dir;
  bool is_stack = false;
  fs::path stack_dir;  // the stack itself, or the one a reconstruction names in its provenance
};

// The rendered truth of the tracked object in the left-camera frame at the middle frame, if
// the stack has one.
std::optional<Pose> truth_pose(const fs::path& stack_dir, const std::string& object) {
  const fs::path file = stack_dir / "truth" / "poses.json";
  if (stack_dir.empty() || !path_exists(file)) return std::nullopt;
  const nlohmann::json j = read_json(file);
  const auto& objs = j.at("objects");
  int id = -1;
  for (const auto& o : objs)
    if (object.empty() || o.at("name").get<std::string>() == object) {
      id = o.at("id").get<int>();
      break;
    }
  if (id < 0) throw InputError(file.string(), "objects", "no object named '" + object + "'");
  const auto& frames = j.at("frames");
  const auto& f = frames.at(frames.size() / 2);
  for (const auto& o : f.at("objects"))
    if (o.at("id").get<int>() == id)
      return pose_from_json(f.at("world_from_rig")).inverse() * pose_from_json(o.at("world_from_object"));
  return std::nullopt;
}

std::string num(double v, int prec) {
  if (!std::isfinite(v)) return "";
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(prec);
  s << v;
  return s.str();
}
}  // namespace

double mid_exposure_s(const StackMeta& m) {
  const FrameInfo& f = m.frames[m.frames.size() / 2];
  return f.timestamp_s + 0.5 * f.exposure_s;
}

pose::TrackOptions track_options(const TrackArgs& a) {
  if (!(a.spacing_mm > 0 && a.voxel_mm >= 0 && a.crop_margin_mm >= 0 && a.max_distance_mm > 0 && a.max_rmse_mm > 0))
    throw InputError("<options>", "spacing/voxel/margin/max-distance/max-rmse", "must be positive (voxel and margin may be 0)");
  pose::TrackOptions to;
  to.constant_velocity = a.constant_velocity;
  to.max_rmse_m = a.max_rmse_mm * 1e-3;
  to.min_inliers = a.min_inliers;
  to.min_inlier_fraction = a.min_inlier_fraction;
  to.scene.voxel_m = a.voxel_mm * 1e-3;
  to.scene.crop_margin_m = a.crop_margin_mm * 1e-3;
  to.scene.min_score = a.min_score;
  to.icp.max_correspondence_m = a.max_distance_mm * 1e-3;
  to.icp.kernel = parse_kernel(a.kernel);
  to.check();
  return to;
}

nlohmann::json run_track(const TrackArgs& a) {
  if (a.inputs.empty()) throw InputError("<options>", "inputs", "give at least one stack or reconstruction directory");
  const pose::TrackOptions to = track_options(a);
  if (!path_exists(a.model)) throw InputError(a.model, "model", "file does not exist");
  const Pose init = read_initial_pose(a.init);
  // Every input is checked before anything runs or is written.
  std::vector<Input> inputs;
  for (const auto& d : a.inputs) {
    Input in;
    in.dir = d;
    if (path_exists(in.dir / "stack.json")) {
      in.is_stack = true;
      in.stack_dir = in.dir;
    } else if (path_exists(in.dir / "cloud.ply")) {
      const fs::path rj = in.dir / "recon.json";
      if (path_exists(rj)) {
        const nlohmann::json j = read_json(rj);
        if (j.contains("provenance") && j["provenance"].contains("stack")) in.stack_dir = j["provenance"]["stack"].get<std::string>();
        if (!in.stack_dir.empty() && !path_exists(in.stack_dir / "stack.json")) in.stack_dir.clear();
      }
    } else {
      throw InputError(d, "inputs", "neither a Stack (stack.json) nor a reconstruction (cloud.ply)");
    }
    inputs.push_back(in);
  }
  // The two outputs, before any work: the csv and the summary beside it.
  const fs::path summary_file = fs::path(a.out).replace_extension(".json");
  if (fs::path(a.out).extension() == ".json")
    throw InputError(a.out, "--out", "the summary goes beside the csv as NAME.json: name the csv NAME.csv");
  std::vector<fs::path> ins = {a.model, a.init, a.calib};
  for (const Input& in : inputs) ins.insert(ins.end(), {in.dir, in.stack_dir});
  check_output(a.out, output_kinds::track_csv(), ins);
  check_output(summary_file, output_kinds::track_json(), ins, "--out (the summary beside it)");

  std::unique_ptr<tbb::global_control> limit;
  if (a.threads > 0) limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, a.threads);

  const mesh::TriangleMesh model = mesh::load_gltf(a.model);
  check_model_samples(model, a.spacing_mm, a.model);
  pose::Tracker tracker(pose::sample_mesh(model, a.spacing_mm * 1e-3, 1), init, to);
  recon::ReconOptions ro;
  ro.threads = a.threads;
  std::ostringstream csv;
  csv << "frame,input,time_s,time_source,status,attempts,tx_m,ty_m,tz_m,qw,qx,qy,qz,rmse_um,inliers,scene_points,"
         "sigma_rx_mrad,sigma_ry_mrad,sigma_rz_mrad,sigma_tx_um,sigma_ty_um,sigma_tz_um,weak_directions,"
         "error_t_um,error_r_mrad,reason\n";
  int tracked = 0, reinit = 0, lost = 0, with_truth = 0;
  double sum_et2 = 0, sum_er2 = 0, max_et = 0, max_er = 0;
  for (std::size_t k = 0; k < inputs.size(); ++k) {
    const Input& in = inputs[k];
    SceneCloud cloud;
    double t = double(k);
    std::string time_source = "index";
    if (in.is_stack) {
      const Stack st = read_stack(in.dir);
      const calib::StereoCalibration cal = calib::read_calibration(a.calib.empty() ? in.dir / "calib.yaml" : fs::path(a.calib));
      cloud = cloud_of(recon::reconstruct(st, cal, ro));
      t = mid_exposure_s(st.meta);
      time_source = "stack";
    } else {
      cloud = read_recon_cloud(in.dir.string());
      if (!in.stack_dir.empty()) {
        t = mid_exposure_s(stack_meta_from_json(read_json(in.stack_dir / "stack.json"), (in.stack_dir / "stack.json").string()));
        time_source = "stack";
      }
    }
    const pose::TrackFrame fr = tracker.update(cloud.points, cloud.scores, t);
    const Pose& p = fr.scene_from_model;
    const Eigen::Quaterniond q(p.linear());
    const auto& c = fr.fit.covariance;
    std::string weak;
    for (const auto& w : fr.fit.weak_directions) weak += (weak.empty() ? "" : "; ") + w.description;
    double et = NAN, er = NAN;
    if (const auto truth = truth_pose(in.stack_dir, a.truth_object); truth && fr.status != pose::TrackStatus::lost) {
      const Pose d = truth->inverse() * p;
      et = d.translation().norm();
      er = Eigen::AngleAxisd(d.linear()).angle();
      ++with_truth;
      sum_et2 += et * et;
      sum_er2 += er * er;
      max_et = std::max(max_et, et);
      max_er = std::max(max_er, er);
    }
    (fr.status == pose::TrackStatus::tracked ? tracked : fr.status == pose::TrackStatus::reinitialized ? reinit : lost)++;
    const bool fit = fr.status != pose::TrackStatus::lost;
    // An unbounded variance (a singular information matrix) reads "inf", not blank as a lost frame.
    auto sig = [&](int i, double s) {
      return !fit ? std::string() : std::isinf(c(i, i)) ? std::string("inf") : num(std::sqrt(c(i, i)) * s, 4);
    };
    std::string reason = fr.reason;
    for (char& ch : reason)
      if (ch == ',' || ch == '"') ch = ';';
    csv << k << ',' << fs::absolute(in.dir).string() << ',' << num(t, 6) << ',' << time_source << ',' << pose::to_string(fr.status)
        << ',' << fr.attempts << ',' << num(p.translation().x(), 9) << ',' << num(p.translation().y(), 9) << ','
        << num(p.translation().z(), 9) << ',' << num(q.w(), 9) << ',' << num(q.x(), 9) << ',' << num(q.y(), 9) << ','
        << num(q.z(), 9) << ',' << (fit ? num(fr.fit.rmse_m * 1e6, 3) : "") << ',' << (fit ? std::to_string(fr.fit.inliers) : "")
        << ',' << fr.scene_points << ',' << sig(0, 1e3) << ',' << sig(1, 1e3) << ',' << sig(2, 1e3) << ',' << sig(3, 1e6) << ','
        << sig(4, 1e6) << ',' << sig(5, 1e6) << ',' << weak << ',' << num(et * 1e6, 3) << ',' << num(er * 1e3, 4) << ','
        << reason << '\n';
    std::fprintf(stderr, "track %zu/%zu: %s, t %.4f s, rmse %.1f um%s\n", k + 1, inputs.size(), pose::to_string(fr.status).c_str(), t,
                 fr.fit.rmse_m * 1e6, std::isfinite(et) ? (", error " + num(et * 1e6, 1) + " um").c_str() : "");
  }
  nlohmann::json summary = {
      {"frames", inputs.size()},
      {"tracked", tracked},
      {"reinitialized", reinit},
      {"lost", lost},
      {"frames_with_truth", with_truth},
      {"csv", fs::absolute(a.out).string()},
      {"frame", "left camera; scene_from_model as translation (m) and quaternion (w, x, y, z)"},
      {"options", {{"model", fs::absolute(a.model).string()}, {"init", fs::absolute(a.init).string()},
                   {"constant_velocity", a.constant_velocity}, {"spacing_mm", a.spacing_mm}, {"voxel_mm", a.voxel_mm},
                   {"crop_margin_mm", a.crop_margin_mm}, {"max_distance_mm", a.max_distance_mm},
                   {"max_rmse_mm", a.max_rmse_mm}, {"min_inliers", a.min_inliers},
                   {"min_inlier_fraction", a.min_inlier_fraction}, {"min_score", a.min_score}, {"kernel", a.kernel}}}};
  if (with_truth > 0)
    summary["error_vs_truth"] = {{"rms_translation_um", std::sqrt(sum_et2 / with_truth) * 1e6},
                                 {"max_translation_um", max_et * 1e6},
                                 {"rms_rotation_mrad", std::sqrt(sum_er2 / with_truth) * 1e3},
                                 {"max_rotation_mrad", max_er * 1e3}};
  summary["written_by"] = written_by("track");
  const OutputKind csv_kind = output_kinds::track_csv(), json_kind = output_kinds::track_json();
  write_text_atomic(a.out, csv.str(), &csv_kind);
  write_text_atomic(summary_file, summary.dump(2) + "\n", &json_kind);
  return summary;
}

}  // namespace sltwin::app
