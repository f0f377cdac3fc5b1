// Rigid transforms. Names follow target_from_source (DESIGN.md, "Frames").
#pragma once
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

namespace sltwin {

class YamlReader;

using Pose = Eigen::Isometry3d;

// rotation_deg = [rx, ry, rz]: R = Rz(rz) * Ry(ry) * Rx(rx) (about fixed axes x, then y, then z).
Eigen::Matrix3d rotation_from_deg(const Eigen::Vector3d& rxyz_deg);
// Reads {position: [x,y,z] (m), rotation_deg: [rx,ry,rz]} from a YAML section.
Pose read_pose(const YamlReader& section);
nlohmann::json pose_to_json(const Pose& p);  // 4x4 row-major matrix
Pose pose_from_json(const nlohmann::json& j);

}  // namespace sltwin
