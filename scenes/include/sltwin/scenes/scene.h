// Scene description: plain data loaded from YAML (schema in scenes/README.md).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "sltwin/calib/rig.h"
#include "sltwin/materials/material.h"
#include "sltwin/mesh/mesh.h"

namespace sltwin::scenes {

struct SceneObject {
  std::string name;
  std::string type;  // plane | box | sphere | ring | pyramid | mesh
  int id = 0;        // 1-based; 0 means "no object" in the truth id images
  Pose world_from_object = Pose::Identity();
  std::string material;
  int material_id = 0;  // 1-based index into Scene::materials
  mesh::TriangleMesh mesh;  // in the object frame
  std::string description;  // resolved parameters, for reports
};

struct RenderSettings {
  int supersampling = 3;  // n x n stratified samples per pixel
  void check() const;
};

struct Scene {
  std::string file;
  std::uint64_t seed = 1;
  calib::RigDefinition rig;
  Pose world_from_device = Pose::Identity();
  std::vector<SceneObject> objects;
  std::vector<materials::Material> materials;
  RenderSettings render;

  Pose world_from_left() const { return world_from_device * rig.device_from_left; }
  Pose world_from_right() const { return world_from_device * rig.device_from_right; }
  Pose world_from_projector() const { return world_from_device * rig.device_from_projector; }
};

// Loads and validates a scene; every error names the file, line and field.
Scene load_scene(const std::string& path);
// The resolved scene (all defaults filled in) as YAML text, for truth/scene.yaml.
std::string resolved_yaml(const Scene& s);
// Directory of the shipped scenes.
std::string scenes_dir();

}  // namespace sltwin::scenes
