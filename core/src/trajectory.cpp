#include "sltwin/core/trajectory.h"

#include <cmath>

#include "sltwin/core/yaml.h"

namespace sltwin {

Trajectory Trajectory::fixed(const Pose& p) {
  Trajectory t;
  t.p0_ = p;
  return t;
}

Trajectory Trajectory::constant_velocity(const Pose& p0, const Eigen::Vector3d& v, const Eigen::Vector3d& w) {
  Trajectory t;
  t.kind_ = Kind::velocity;
  t.p0_ = p0;
  t.v_ = v;
  t.w_ = w;
  t.static_ = v.isZero(0) && w.isZero(0);
  return t;
}

Trajectory Trajectory::waypoints(std::vector<Waypoint> w) {
  Trajectory t;
  t.kind_ = Kind::waypoints;
  t.wp_ = std::move(w);
  t.p0_ = t.wp_.front().pose;
  t.static_ = true;
  for (const auto& p : t.wp_) t.static_ = t.static_ && p.pose.isApprox(t.p0_, 0.0);
  return t;
}

Trajectory Trajectory::shifted(double dt) const {
  Trajectory out = *this;
  if (kind_ == Kind::velocity) out.p0_ = at(dt);
  for (auto& w : out.wp_) w.t_s -= dt;
  return out;
}

Pose Trajectory::at(double t) const {
  if (static_) return p0_;
  Pose p = Pose::Identity();
  if (kind_ == Kind::velocity) {
    const double a = w_.norm() * t;
    const Eigen::Matrix3d R = a != 0 ? Eigen::AngleAxisd(a, w_.normalized()).toRotationMatrix()
                                     : Eigen::Matrix3d::Identity();
    p.linear() = R * p0_.linear();
    p.translation() = p0_.translation() + v_ * t;
    return p;
  }
  if (t <= wp_.front().t_s) return wp_.front().pose;
  if (t >= wp_.back().t_s) return wp_.back().pose;
  std::size_t i = 1;
  while (wp_[i].t_s < t) ++i;
  const Waypoint &a = wp_[i - 1], &b = wp_[i];
  const double u = (t - a.t_s) / (b.t_s - a.t_s);
  const Eigen::Quaterniond qa(a.pose.linear()), qb(b.pose.linear());
  p.linear() = qa.slerp(u, qb).toRotationMatrix();
  p.translation() = (1 - u) * a.pose.translation() + u * b.pose.translation();
  return p;
}

nlohmann::json Trajectory::to_json() const {
  switch (kind_) {
    case Kind::fixed:
      return {{"type", "fixed"}, {"pose", pose_to_json(p0_)}};
    case Kind::velocity:
      return {{"type", "constant_velocity"},
              {"start_pose", pose_to_json(p0_)},
              {"velocity_m_s", {v_.x(), v_.y(), v_.z()}},
              {"angular_velocity_rad_s", {w_.x(), w_.y(), w_.z()}}};
    case Kind::waypoints: {
      nlohmann::json w = nlohmann::json::array();
      for (const auto& p : wp_) w.push_back({{"t_s", p.t_s}, {"pose", pose_to_json(p.pose)}});
      return {{"type", "waypoints"}, {"waypoints", w}};
    }
  }
  return {};
}

Trajectory read_trajectory(const YamlReader& s, const Pose& start, bool has_start_pose) {
  if (s.has("waypoints")) {
    if (s.has("velocity_m_s") || s.has("angular_velocity_deg_s"))
      s.fail("waypoints", "give either waypoints or velocities, not both");
    if (has_start_pose) s.fail("waypoints", "with waypoints the poses come from them: remove the object's 'pose'");
    std::vector<Waypoint> w;
    for (const auto& p : s.seq("waypoints")) {
      Waypoint q;
      q.t_s = p.get<double>("t_s");
      // The same bounds as a scene's times and positions and a velocity's (docs/limits.md).
      if (!(std::abs(q.t_s) <= 1e6)) p.fail("t_s", "must be finite and within +-1e6 s");
      if (!w.empty() && !(q.t_s > w.back().t_s)) p.fail("t_s", "waypoint times must increase strictly");
      Pose pose = Pose::Identity();
      if (p.has("position")) pose.translation() = p.vec3("position");
      if (!(pose.translation().cwiseAbs().maxCoeff() <= 1e4)) p.fail("position", "must be within 1e4 m of the origin");
      if (p.has("rotation_deg")) pose.linear() = rotation_from_deg(p.vec3("rotation_deg"));
      p.finish();
      if (!w.empty()) {
        // Between waypoints the motion is linear and slerped: its speeds obey the velocity limits.
        const double dt = q.t_s - w.back().t_s;
        const double v = (pose.translation() - w.back().pose.translation()).norm() / dt;
        const double wdeg = Eigen::AngleAxisd(w.back().pose.linear().transpose() * pose.linear()).angle() * 180 / M_PI / dt;
        if (!(v <= 100)) p.fail("position", "moves at " + std::to_string(v) + " m/s from the waypoint before: at most 100 m/s");
        if (!(wdeg <= 36000)) p.fail("rotation_deg", "turns at " + std::to_string(wdeg) + " deg/s from the waypoint before: at most 36000 deg/s");
      }
      q.pose = pose;
      w.push_back(q);
    }
    if (w.size() < 2) s.fail("waypoints", "needs at least two waypoints");
    s.finish();
    return Trajectory::waypoints(std::move(w));
  }
  Eigen::Vector3d v = Eigen::Vector3d::Zero(), wdeg = Eigen::Vector3d::Zero();
  if (s.has("velocity_m_s")) v = s.vec3("velocity_m_s");
  if (s.has("angular_velocity_deg_s")) wdeg = s.vec3("angular_velocity_deg_s");
  if (!(v.norm() <= 100)) s.fail("velocity_m_s", "must be finite and at most 100 m/s");
  if (!(wdeg.norm() <= 36000)) s.fail("angular_velocity_deg_s", "must be finite and at most 36000 deg/s");
  s.finish();
  return Trajectory::constant_velocity(start, v, wdeg * (M_PI / 180.0));
}

}  // namespace sltwin
