#include "sltwin/core/transform.h"

#include "sltwin/core/yaml.h"

namespace sltwin {

Eigen::Matrix3d rotation_from_deg(const Eigen::Vector3d& r) {
  const Eigen::Vector3d a = r * (M_PI / 180.0);
  return (Eigen::AngleAxisd(a.z(), Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(a.y(), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(a.x(), Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

Pose read_pose(const YamlReader& s) {
  Pose p = Pose::Identity();
  if (s.has("position")) p.translation() = s.vec3("position");
  if (s.has("rotation_deg")) p.linear() = rotation_from_deg(s.vec3("rotation_deg"));
  s.finish();
  return p;
}

nlohmann::json pose_to_json(const Pose& p) {
  nlohmann::json m = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) {
    nlohmann::json row = nlohmann::json::array();
    for (int c = 0; c < 4; ++c) row.push_back(p.matrix()(r, c));
    m.push_back(row);
  }
  return m;
}

Pose pose_from_json(const nlohmann::json& j) {
  Pose p = Pose::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) p.matrix()(r, c) = j.at(r).at(c).get<double>();
  return p;
}

}  // namespace sltwin
