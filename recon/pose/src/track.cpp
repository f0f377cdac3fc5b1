#include "sltwin/pose/track.h"

#include <Eigen/Geometry>
#include <cmath>
#include <sstream>

#include "sltwin/core/error.h"

namespace sltwin::pose {

void TrackOptions::check() const {
  auto bad = [](const char* f, const char* m) { throw_input("<options>", f, m); };
  if (!(recull_angle_rad >= 0)) bad("recull_angle_rad", "must be >= 0");
  if (!(max_rmse_m > 0)) bad("max_rmse_m", "must be > 0");
  if (min_inliers < 6) bad("min_inliers", "must be >= 6");
  if (!(min_inlier_fraction >= 0 && min_inlier_fraction <= 1)) bad("min_inlier_fraction", "must be in [0, 1]");
  if (!(reinit_distance_factor >= 1)) bad("reinit_distance_factor", "must be >= 1");
  scene.check();
  icp.check();
}

std::string to_string(TrackStatus s) {
  switch (s) {
    case TrackStatus::tracked: return "tracked";
    case TrackStatus::reinitialized: return "reinitialized";
    case TrackStatus::lost: return "lost";
  }
  return "?";
}

Tracker::Tracker(PointModel model, const Pose& initial, const TrackOptions& options)
    : model_(std::move(model)), opt_(options), last_(initial) {
  opt_.check();
  if (model_.points.empty()) throw_input("<model>", "points", "the model has no points");
}

const ModelIndex& Tracker::index_for(const Pose& predicted) {
  const Eigen::Vector3d eye = predicted.inverse().translation();  // camera in the model frame
  const Eigen::Vector3d view = (eye - model_.center).normalized();
  if (!index_ || std::acos(std::clamp(view.dot(index_view_), -1.0, 1.0)) > opt_.recull_angle_rad) {
    index_.emplace(visible_from(model_, eye));
    index_view_ = view;
  }
  return *index_;
}

std::optional<std::string> Tracker::gate(const IcpResult& r, std::size_t n) const {
  std::ostringstream why;
  if (r.iterations == 0) why << "fewer than " << opt_.icp.min_correspondences << " pairs within the correspondence distance";
  else if (!r.converged) why << "not converged after " << r.iterations << " iterations";
  else if (r.inliers < opt_.min_inliers) why << r.inliers << " inliers < " << opt_.min_inliers;
  else if (n > 0 && double(r.inliers) < opt_.min_inlier_fraction * double(n))
    why << "inlier fraction " << double(r.inliers) / double(n) << " < " << opt_.min_inlier_fraction;
  else if (r.rmse_m > opt_.max_rmse_m) why << "rmse " << r.rmse_m * 1e6 << " um > " << opt_.max_rmse_m * 1e6 << " um";
  else return std::nullopt;
  return why.str();
}

namespace {
// Constant velocity in the scene (camera) frame: the origin moves on a line and the rotation
// turns at a fixed rate about a fixed axis, R(t) = exp(w t) R0. Exact for an object that
// translates and spins about its own origin, as along an approach.
Pose extrapolate(const Pose& previous, double t_prev, const Pose& last, double t_last, double t) {
  if (!(t_last > t_prev)) return last;
  const double s = (t - t_last) / (t_last - t_prev);
  const Eigen::AngleAxisd turn(last.linear() * previous.linear().transpose());
  Pose p = Pose::Identity();
  p.linear() = Eigen::AngleAxisd(turn.angle() * s, turn.axis()).toRotationMatrix() * last.linear();
  p.translation() = last.translation() + s * (last.translation() - previous.translation());
  return p;
}
}  // namespace

TrackFrame Tracker::update(std::span<const Eigen::Vector3d> points, std::span<const float> scores, double time_s) {
  if (frames_ > 0 && !(time_s > latest_time_))
    throw_input("<sequence>", "time_s", "frame times must increase (got " + std::to_string(time_s) + " s after " +
                                            std::to_string(latest_time_) + " s)");
  latest_time_ = time_s;
  TrackFrame out;
  out.index = frames_;
  out.time_s = time_s;
  // The first frame has no previous pose; frame 1 only the initial one, which is a guess, not
  // a measurement, so the velocity needs two accepted fits.
  const bool have_velocity = opt_.constant_velocity && accepted_ >= 2;
  out.predicted = have_velocity ? extrapolate(previous_, previous_time_, last_, last_time_, time_s) : last_;

  struct Attempt {
    Pose start;
    double distance_factor;
    const char* name;
  };
  std::vector<Attempt> attempts{{out.predicted, 1.0, "prediction"}};
  if (have_velocity) attempts.push_back({last_, 1.0, "last pose held"});
  attempts.push_back({last_, opt_.reinit_distance_factor, "last pose, widened correspondence distance"});

  std::string reasons;
  bool accepted = false;
  for (std::size_t k = 0; k < attempts.size() && !accepted; ++k) {
    const Attempt& a = attempts[k];
    const ModelIndex& index = index_for(a.start);
    SceneOptions so = opt_.scene;
    so.crop_margin_m *= a.distance_factor;
    const std::vector<Eigen::Vector3d> scene = prepare_scene(points, scores, index.model(), a.start, so);
    IcpOptions io = opt_.icp;
    io.max_correspondence_m *= a.distance_factor;
    out.attempts = int(k) + 1;
    out.scene_points = scene.size();
    if (scene.size() < std::size_t(io.min_correspondences)) {
      reasons += std::string(reasons.empty() ? "" : "; ") + a.name + ": " + std::to_string(scene.size()) + " scene points";
      continue;
    }
    out.fit = refine_pose(index, scene, a.start, io);
    if (const auto why = gate(out.fit, scene.size())) {
      reasons += std::string(reasons.empty() ? "" : "; ") + a.name + ": " + *why;
      continue;
    }
    accepted = true;
    out.status = k == 0 ? TrackStatus::tracked : TrackStatus::reinitialized;
  }
  out.reason = reasons;
  ++frames_;
  if (accepted) {
    // Tracked or re-initialized, the fit is a measurement: the velocity is taken from it and
    // the last accepted pose, across any lost frames between them.
    out.scene_from_model = out.fit.scene_from_model;
    previous_ = last_;
    previous_time_ = last_time_;
    last_ = out.scene_from_model;
    last_time_ = time_s;
    ++accepted_;
  } else {
    // Lost: report the prediction and keep the last accepted pose and velocity.
    out.status = TrackStatus::lost;
    out.scene_from_model = out.predicted;
  }
  return out;
}

}  // namespace sltwin::pose
