// Rigid trajectories for scene objects and the rig (PHYSICS.md, "Motion"): a fixed pose,
// constant linear and angular velocity, or timed waypoints (linear in position, slerp in
// rotation). Times are seconds from the start of the capture (the first frame's exposure).
#pragma once
#include <vector>

#include <nlohmann/json.hpp>

#include "sltwin/core/transform.h"

namespace sltwin {

class YamlReader;

struct Waypoint {
  double t_s = 0;
  Pose pose = Pose::Identity();
};

class Trajectory {
 public:
  Trajectory() = default;  // fixed at the identity
  static Trajectory fixed(const Pose& p);
  // world_from_object(t) = [exp([w]x t) R0 | p0 + v t]: v in m/s and w in rad/s, both in the
  // world frame, the rotation about the object's origin.
  static Trajectory constant_velocity(const Pose& p0, const Eigen::Vector3d& v, const Eigen::Vector3d& w);
  // At least two waypoints with strictly increasing times; held at the end poses outside.
  static Trajectory waypoints(std::vector<Waypoint> w);

  Pose at(double t) const;
  // The same motion with its clock advanced by dt: shifted(dt).at(t) == at(t + dt).
  Trajectory shifted(double dt) const;
  // True when at(t) is the same pose for every t (zero velocity, or all waypoints equal).
  bool is_static() const { return static_; }
  bool has_motion_section() const { return kind_ != Kind::fixed; }
  nlohmann::json to_json() const;

 private:
  enum class Kind { fixed, velocity, waypoints };
  Kind kind_ = Kind::fixed;
  bool static_ = true;
  Pose p0_ = Pose::Identity();
  Eigen::Vector3d v_ = Eigen::Vector3d::Zero(), w_ = Eigen::Vector3d::Zero();
  std::vector<Waypoint> wp_;
};

// Reads a `motion:` section. Either {velocity_m_s, angular_velocity_deg_s} (both optional,
// starting from `start`, the object's `pose`), or {waypoints: [{t_s, position, rotation_deg}]}.
Trajectory read_trajectory(const YamlReader& section, const Pose& start, bool has_start_pose);

}  // namespace sltwin
