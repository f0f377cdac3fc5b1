// Scene description: plain data loaded from YAML (schema in scenes/README.md).
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "sltwin/calib/board.h"
#include "sltwin/calib/rig.h"
#include "sltwin/core/trajectory.h"
#include "sltwin/materials/material.h"
#include "sltwin/mesh/mesh.h"

namespace sltwin::scenes {

struct SceneObject {
  std::string name;
  std::string type;  // plane | box | sphere | ring | pyramid | mesh
  int id = 0;        // 1-based; 0 means "no object" in the truth id images
  Pose world_from_object = Pose::Identity();  // at t = 0
  Trajectory motion;                          // world_from_object(t); fixed unless `motion:` is given
  std::string material;
  int material_id = 0;  // 1-based index into Scene::materials
  mesh::TriangleMesh mesh;  // in the object frame
  // type board: the printed calibration target (the object frame is the board frame); its
  // albedo comes from the print over the Lambertian "board_print" material.
  std::shared_ptr<const calib::Board> board;
  std::string description;  // resolved parameters, for reports
};

constexpr int kMaxSupersampling = 16;  // render.supersampling's upper bound

struct RenderSettings {
  int supersampling = 3;  // n x n stratified samples per pixel, 1..kMaxSupersampling
  // Laser speckle by coherent summation (sim/speckle.h). The supersample grid must resolve the
  // speckle intensity: pixel pitch / n below lambda F# / 2 (n >= 3 for the prototype).
  bool speckle = false;
  double speckle_cell_um = 50;           // scatterer lattice cell on the surface
  double speckle_height_range_um = 3.24; // micro-heights uniform in [0, range)
  // The lens's incoherent PSF (diffraction-limited Airy OTF, with the thin-lens defocus) on the
  // speckle-free laser image and on the sun's. false images through an ideal lens (no
  // diffraction, no defocus); speckle is made by the pupil, so it needs true.
  bool lens_psf = true;
  // Specular and glossy chains from the camera (bounces), with next-event estimation toward
  // the projector and the sun at every vertex; 0 renders direct light only.
  int interreflection_depth = 3;
  // Instants per exposure under motion: 0 (auto) spaces them at most 0.5 px of image motion
  // apart (1, at mid-exposure, when the scene moves less than that during one exposure).
  int motion_samples = 0;
  void check() const;
};

// A directional sun (PHYSICS.md, "Sunlight and the 4 nm filter"): incoherent, shadowed,
// reflected through the BRDFs; its in-band irradiance comes from the ASTM G173 spectrum
// through each pixel's filter cone.
struct SunSettings {
  bool enabled = false;
  Eigen::Vector3d direction_to_sun = Eigen::Vector3d(0, 0, -1);  // world frame, unit
  std::string spectrum = "AM0";                                   // AM0 | AM1.5G
  double scale = 1.0;                                             // irradiance multiplier (e.g. eclipse, 1/r^2)
  // Earth albedo or other diffuse light: an isotropic in-band radiance from every direction
  // whose irradiance on a plane is this fraction of the sun's normal in-band irradiance.
  // Not shadowed, reflected once (each first hit's directional albedo), no speckle.
  double ambient_fraction = 0.0;
};

struct Scene {
  std::string file;
  std::uint64_t seed = 1;
  // Scene time (s) at which the first frame's exposure starts: trajectories are evaluated at
  // capture_start_s + the time within the capture, and the stack's timestamps carry it, so a
  // sequence of captures along one approach shares one clock.
  double capture_start_s = 0;
  calib::RigDefinition rig;
  Pose world_from_device = Pose::Identity();  // at t = 0
  Trajectory device_motion;                   // world_from_device(t)
  std::vector<SceneObject> objects;
  std::vector<materials::Material> materials;
  RenderSettings render;
  SunSettings sun;

  Pose world_from_left() const { return world_from_device * rig.device_from_left; }
  Pose world_from_right() const { return world_from_device * rig.device_from_right; }
  Pose world_from_projector() const { return world_from_device * rig.device_from_projector; }
  // True when any object or the rig has a `motion:` section (even at zero velocity): the
  // renderer then exposes every frame at its own time.
  bool has_motion() const {
    if (device_motion.has_motion_section()) return true;
    for (const auto& o : objects)
      if (o.motion.has_motion_section()) return true;
    return false;
  }
};

// Loads and validates a scene; every error names the file, line and field.
Scene load_scene(const std::string& path);
// The same from YAML text (a scene with overrides applied, say): relative paths resolve
// against `relative_to` as if the text were that file, and errors name `name`.
Scene load_scene_text(const std::string& text, const std::string& relative_to, const std::string& name);
// The resolved scene (all defaults filled in) as YAML text, for truth/scene.yaml.
std::string resolved_yaml(const Scene& s);
// Directory of the shipped scenes.
std::string scenes_dir();

// The board object: a rectangle spanning the board (margin included) in the board frame's
// z = 0, and its base material (the print's albedo is looked up per point by the renderer).
mesh::TriangleMesh make_board_mesh(const calib::Board& board);
materials::Material board_material(const calib::Board& board);

}  // namespace sltwin::scenes
