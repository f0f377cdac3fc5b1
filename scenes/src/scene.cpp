#include "sltwin/scenes/scene.h"

#include <cmath>
#include <filesystem>
#include <sstream>
#include <stdexcept>
#include <unordered_map>
#include <unordered_set>

#include "sltwin/core/input_file.h"
#include "sltwin/core/io.h"
#include "sltwin/core/limits.h"
#include "sltwin/core/yaml.h"

namespace sltwin::scenes {

std::string scenes_dir() { return std::string(SLTWIN_DATA_DIR) + "/scenes"; }

materials::Material board_material(const calib::Board& board) {
  return {"board_print", "matte print (white " + std::to_string(board.albedo_white) + ", black " +
                             std::to_string(board.albedo_black) + ")",
          materials::Lambertian{board.albedo_white}};
}

void RenderSettings::check() const {
  if (supersampling < 1 || supersampling > kMaxSupersampling)
    throw std::invalid_argument("render.supersampling: must be 1.." + std::to_string(kMaxSupersampling));
  if (!(speckle_cell_um > 0 && speckle_cell_um <= 1000))
    throw std::invalid_argument("render.speckle_cell_um: must be in (0, 1000]");
  if (!(speckle_height_range_um > 0 && speckle_height_range_um <= 1000))
    throw std::invalid_argument("render.speckle_height_range_um: must be in (0, 1000]");
  if (speckle && !lens_psf)
    throw std::invalid_argument("render.lens_psf: must be true with speckle: true (the pupil forms the speckle)");
  if (interreflection_depth < 0 || interreflection_depth > 8)
    throw std::invalid_argument("render.interreflection_depth: must be 0..8");
  if (motion_samples < 0 || motion_samples > 64)
    throw std::invalid_argument("render.motion_samples: must be 0 (auto) or 1..64");
}

namespace {

// Object dimensions and positions (docs/limits.md, "Parameter ranges"): the renderer's float
// geometry resolves about 1e-7 of a coordinate, 1 mm at 10 km.
constexpr double kMinSizeM = 1e-5, kMaxSizeM = 1000, kMaxPositionM = 1e4;

double positive(const YamlReader& r, const std::string& key) {
  const double v = r.get<double>(key);
  if (!(v > 0)) r.fail(key, "must be positive");
  if (!(v >= kMinSizeM && v <= kMaxSizeM)) r.fail(key, "must be in [1e-5, 1000] m (docs/limits.md, \"Parameter ranges\")");
  return v;
}

}  // namespace

mesh::TriangleMesh make_board_mesh(const calib::Board& board) {
  const Eigen::Vector2d size = calib::board_size_m(board), origin = calib::board_origin_m(board);
  mesh::TriangleMesh m = mesh::make_plane(size.x(), size.y());
  const Eigen::Vector3f shift(float(origin.x() + 0.5 * size.x()), float(origin.y() + 0.5 * size.y()), 0.f);
  for (auto& p : m.positions) p += shift;
  return m;
}

namespace {

SceneObject read_object(const YamlReader& o, const std::string& scene_file) {
  SceneObject obj;
  obj.name = o.get<std::string>("name");
  obj.type = o.get<std::string>("type");
  if (obj.type == "board") {
    if (o.has("material")) o.fail("material", "a board's reflectance is its print: remove 'material'");
    obj.material = "board_print";
  } else {
    obj.material = o.get<std::string>("material");
  }
  if (auto p = o.opt_child("pose")) {
    obj.world_from_object = read_pose(*p);
    if (!(obj.world_from_object.translation().norm() <= kMaxPositionM))
      p->fail("position", "must lie within 10000 m of the origin (docs/limits.md, \"Parameter ranges\")");
  }
  obj.motion = Trajectory::fixed(obj.world_from_object);
  if (auto m = o.opt_child("motion")) {
    obj.motion = read_trajectory(*m, obj.world_from_object, o.has("pose"));
    obj.world_from_object = obj.motion.at(0.0);
  }
  std::ostringstream d;
  if (obj.type == "plane") {
    const Eigen::Vector2d s = o.vec2("size");
    if (!(s.x() > 0 && s.y() > 0)) o.fail("size", "must be positive");
    if (!(s.minCoeff() >= kMinSizeM && s.maxCoeff() <= kMaxSizeM)) o.fail("size", "must be in [1e-5, 1000] m");
    obj.mesh = mesh::make_plane(s.x(), s.y());
    d << "plane " << s.x() << " x " << s.y() << " m";
  } else if (obj.type == "box") {
    const Eigen::Vector3d s = o.vec3("size");
    if (!(s.minCoeff() > 0)) o.fail("size", "must be positive");
    if (!(s.minCoeff() >= kMinSizeM && s.maxCoeff() <= kMaxSizeM)) o.fail("size", "must be in [1e-5, 1000] m");
    obj.mesh = mesh::make_box(s);
    d << "box " << s.x() << " x " << s.y() << " x " << s.z() << " m";
  } else if (obj.type == "sphere") {
    const double r = positive(o, "radius");
    int seg = 256;
    o.opt("segments", seg);
    if (seg < 8 || seg > 4096) o.fail("segments", "must be 8..4096");
    obj.mesh = mesh::make_sphere(r, seg);
    d << "sphere r=" << r << " m";
  } else if (obj.type == "ring") {
    const double ro = positive(o, "outer_radius"), ri = positive(o, "inner_radius");
    const double h = positive(o, "height");
    if (!(ri < ro)) o.fail("inner_radius", "must be smaller than outer_radius");
    int seg = 512;
    o.opt("segments", seg);
    if (seg < 8 || seg > 8192) o.fail("segments", "must be 8..8192");
    obj.mesh = mesh::make_ring(ro, ri, h, seg);
    d << "ring r=" << ri << ".." << ro << " m, h=" << h << " m";
  } else if (obj.type == "pyramid") {
    const double b = positive(o, "base"), h = positive(o, "height");
    obj.mesh = mesh::make_pyramid(b, h);
    d << "pyramid base " << b << " m, height " << h << " m";
  } else if (obj.type == "board") {
    const std::string f = o.get<std::string>("board");
    const std::string path = resolve_relative(scene_file, f).string();
    if (!path_exists(path)) o.fail("board", "board file '" + path + "' does not exist");
    if (const std::string p = input_file_problem(path, FileKind::yaml); !p.empty())
      o.fail("board", "board file '" + path + "' " + p);
    auto board = std::make_shared<calib::Board>(calib::load_board(path));
    obj.mesh = make_board_mesh(*board);
    obj.board = std::move(board);
    d << "board " << f;
  } else if (obj.type == "mesh") {
    const std::string f = o.get<std::string>("file");
    const std::string path = resolve_relative(scene_file, f).string();
    if (!path_exists(path))
      o.fail("file", "glTF file '" + path + "' does not exist");
    if (const std::string p = input_file_problem(path, FileKind::gltf); !p.empty())
      o.fail("file", "glTF file '" + path + "' " + p);
    double scale = 1.0;
    o.opt("scale", scale);
    if (!(scale >= 1e-6 && scale <= 1e6)) o.fail("scale", "must be in [1e-6, 1e6]");
    obj.mesh = mesh::load_gltf(path);
    if (scale != 1.0)
      for (auto& p : obj.mesh.positions) p *= float(scale);
    d << "mesh " << f << " (" << obj.mesh.triangles.size() << " triangles)";
  } else {
    o.fail("type", "unknown object type '" + obj.type +
                       "' (plane, box, sphere, ring, pyramid, mesh, board)");
  }
  obj.description = d.str();
  o.finish();
  return obj;
}

}  // namespace

namespace {
Scene load_scene_from(const YamlReader& r, const std::string& path) {
  Scene s;
  s.file = path;
  s.seed = r.get<std::uint64_t>("seed");
  // Within 1e6 s (11.6 days) a double still resolves a time to 1e-10 s, and a trajectory at
  // the velocity limit stays within 1e8 m (docs/limits.md, "Parameter ranges").
  if (r.opt("capture_start_s", s.capture_start_s) && !(std::abs(s.capture_start_s) <= 1e6))
    r.fail("capture_start_s", "must be a time in [-1e6, 1e6] s");
  const YamlReader rig = r.child("rig");
  const std::string cam = rig.get<std::string>("camera");
  const std::string cam_path = resolve_relative(path, cam).string();
  if (!path_exists(cam_path))
    rig.fail("camera", "camera definition '" + cam_path + "' does not exist");
  if (const std::string p = input_file_problem(cam_path, FileKind::yaml); !p.empty())
    rig.fail("camera", "camera definition '" + cam_path + "' " + p);
  if (rig.has("camera_overrides"))
    s.rig = calib::load_rig(cam_path, rig.node()["camera_overrides"], r.file(), rig.field("camera_overrides"));
  else
    s.rig = calib::load_rig(cam_path);
  if (auto p = rig.opt_child("pose")) {
    s.world_from_device = read_pose(*p);
    if (!(s.world_from_device.translation().norm() <= kMaxPositionM))
      p->fail("position", "must lie within 10000 m of the origin (docs/limits.md, \"Parameter ranges\")");
  }
  s.device_motion = Trajectory::fixed(s.world_from_device);
  if (auto m = rig.opt_child("motion")) {
    s.device_motion = read_trajectory(*m, s.world_from_device, rig.has("pose"));
    s.world_from_device = s.device_motion.at(0.0);
  }
  rig.finish();
  if (auto sec = r.opt_child("sensor")) calib::read_sensor(*sec, s.rig.sensor);
  if (auto sec = r.opt_child("laser")) calib::read_laser(*sec, s.rig.laser);
  if (auto sec = r.opt_child("lens")) {  // overrides of the camera definition's lens keys
    calib::read_lens_options(*sec, s.rig);
    sec->finish();
  }
  if (auto sec = r.opt_child("sun")) {
    s.sun.enabled = true;
    sec->opt("enabled", s.sun.enabled);
    const Eigen::Vector3d d = sec->vec3("direction_to_sun");
    if (!(d.norm() > 0)) sec->fail("direction_to_sun", "must be a non-zero vector");
    s.sun.direction_to_sun = d.normalized();
    sec->opt("spectrum", s.sun.spectrum);
    if (s.sun.spectrum != "AM0" && s.sun.spectrum != "AM1.5G") sec->fail("spectrum", "must be AM0 or AM1.5G");
    sec->opt("scale", s.sun.scale);
    if (!(s.sun.scale >= 0 && s.sun.scale <= 100)) sec->fail("scale", "must be in [0, 100]");
    sec->opt("ambient_fraction", s.sun.ambient_fraction);
    if (!(s.sun.ambient_fraction >= 0 && s.sun.ambient_fraction <= 1))
      sec->fail("ambient_fraction", "must be in [0, 1] (Earth albedo is at most about 0.4)");
    sec->finish();
  }
  if (auto sec = r.opt_child("projector")) calib::read_projector(*sec, s.rig.projector);
  if (r.has("working_range_m")) {
    const Eigen::Vector2d wr = r.vec2("working_range_m");
    if (!(wr.x() >= 1e-3 && wr.y() > wr.x() && wr.y() <= 1e4))
      r.fail("working_range_m", "expected [near, far] with 0.001 <= near < far <= 10000 m");
    s.rig.z_min_m = wr.x();
    s.rig.z_max_m = wr.y();
  }
  if (auto sec = r.opt_child("render")) {
    sec->opt("supersampling", s.render.supersampling);
    sec->opt("speckle", s.render.speckle);
    sec->opt("speckle_cell_um", s.render.speckle_cell_um);
    sec->opt("speckle_height_range_um", s.render.speckle_height_range_um);
    sec->opt("lens_psf", s.render.lens_psf);
    if (sec->has("motion_samples") && sec->node()["motion_samples"].IsScalar() &&
        sec->node()["motion_samples"].as<std::string>() == "auto")
      sec->get<std::string>("motion_samples");  // marks the key as read; 0 is auto
    else
      sec->opt("motion_samples", s.render.motion_samples);
    sec->opt("interreflection_depth", s.render.interreflection_depth);
    sec->finish();
    try {
      s.render.check();
    } catch (const std::invalid_argument& e) {
      // The message starts with "render.<key>:"; name that key.
      const std::string m = e.what();
      const auto dot = m.find('.'), colon = m.find(':');
      sec->fail(dot != std::string::npos && colon > dot ? m.substr(dot + 1, colon - dot - 1) : "render", e.what());
    }
  }
  std::vector<std::string> material_dirs{
      (std::filesystem::path(path).parent_path() / "materials").string(), materials::library_dir()};
  if (!r.has("objects")) r.fail("objects", "required list is missing");
  const YAML::Node objs = r.node()["objects"];
  if (!objs.IsSequence()) r.fail("objects", "expected a list");
  const std::size_t count = objs.size();
  if (count == 0) r.fail("objects", "a scene needs at least one object");
  // The count is checked before any object is read (docs/limits.md).
  if (std::int64_t(count) > limits::kMaxSceneObjects)
    r.fail("objects", std::to_string(count) + " objects is beyond the limit of " +
                          std::to_string(limits::kMaxSceneObjects) + " (docs/limits.md)");
  s.objects.reserve(count);
  // Names and materials seen so far, so that loading stays linear in the object count.
  std::unordered_set<std::string> names;
  names.reserve(count);
  std::unordered_map<std::string, int> material_by_name, material_by_ref;  // the last of a name; per reference
  std::int64_t triangles = 0;
  for (std::size_t i = 0; i < count; ++i) {
    // One object's reader at a time (not one per object held to the end).
    const std::string at = r.field("objects") + "[" + std::to_string(i) + "]";
    const YamlReader o(objs[i], r.file(), at);
    SceneObject obj = read_object(o, path);
    triangles += std::int64_t(obj.mesh.triangles.size());
    if (triangles > limits::kMaxSceneTriangles)
      throw_input(r.file(), at,
                  "the objects up to this one hold " + std::to_string(triangles) + " triangles, beyond the limit of " +
                      std::to_string(limits::kMaxSceneTriangles) + " for a scene (docs/limits.md)",
                  objs[i].Mark().line >= 0 ? objs[i].Mark().line + 1 : -1);
    if (!names.insert(obj.name).second) o.fail("name", "duplicate object name '" + obj.name + "'");
    obj.id = int(s.objects.size()) + 1;
    int mid = 0;
    if (const auto it = material_by_name.find(obj.material); it != material_by_name.end()) mid = it->second;
    else if (const auto jt = material_by_ref.find(obj.material); jt != material_by_ref.end()) mid = jt->second;
    if (!mid && obj.board) {
      s.materials.push_back(board_material(*obj.board));
      mid = int(s.materials.size());
    }
    if (!mid) {
      s.materials.push_back(materials::find_material(obj.material, material_dirs, path,
                                                     o.field("material"), o.line("material")));
      mid = int(s.materials.size());
    }
    if (mid == int(s.materials.size())) material_by_name[s.materials.back().name] = mid;
    material_by_ref.emplace(obj.material, mid);
    obj.material_id = mid;
    s.objects.push_back(std::move(obj));
  }
  r.finish();
  return s;
}
}  // namespace

Scene load_scene(const std::string& path) { return load_scene_from(YamlReader::load_file(path), path); }

Scene load_scene_text(const std::string& text, const std::string& relative_to, const std::string& name) {
  return load_scene_from(YamlReader::load_string(text, name), relative_to);
}

std::string resolved_yaml(const Scene& s) {
  YAML::Emitter e;
  auto vec = [&](const Eigen::Vector3d& v) {
    e << YAML::Flow << YAML::BeginSeq << v.x() << v.y() << v.z() << YAML::EndSeq;
  };
  auto pose = [&](const Pose& p) {
    e << YAML::BeginMap << YAML::Key << "position" << YAML::Value;
    vec(p.translation());
    const Eigen::Vector3d rz = p.linear().eulerAngles(2, 1, 0) * (180.0 / M_PI);
    e << YAML::Key << "rotation_deg" << YAML::Value;
    vec(Eigen::Vector3d(rz.z(), rz.y(), rz.x()));
    e << YAML::EndMap;
  };
  const auto& sn = s.rig.sensor;
  const auto& pr = s.rig.projector;
  e << YAML::BeginMap;
  e << YAML::Key << "source_file" << YAML::Value << s.file;
  e << YAML::Key << "seed" << YAML::Value << s.seed;
  e << YAML::Key << "capture_start_s" << YAML::Value << s.capture_start_s;
  e << YAML::Key << "rig" << YAML::Value << YAML::BeginMap << YAML::Key << "camera" << YAML::Value
    << s.rig.file << YAML::Key << "pose" << YAML::Value;
  pose(s.world_from_device);
  e << YAML::EndMap;
  e << YAML::Key << "sensor" << YAML::Value << YAML::BeginMap << YAML::Key << "pitch_um" << YAML::Value
    << sn.pitch_um << YAML::Key << "qe" << YAML::Value << sn.qe << YAML::Key << "full_well_e"
    << YAML::Value << sn.full_well_e << YAML::Key << "read_noise_e" << YAML::Value << sn.read_noise_e
    << YAML::Key << "dark_current_e_per_s" << YAML::Value << sn.dark_current_e_per_s << YAML::Key
    << "gain_dn_per_e" << YAML::Value << sn.gain_dn_per_e << YAML::Key << "black_level_dn"
    << YAML::Value << sn.black_level_dn << YAML::Key << "bit_depth" << YAML::Value << sn.bit_depth
    << YAML::Key << "shot_noise" << YAML::Value << sn.shot_noise << YAML::Key << "read_noise"
    << YAML::Value << sn.read_noise << YAML::Key << "min_exposure_s" << YAML::Value
    << sn.min_exposure_s << YAML::Key << "max_exposure_s" << YAML::Value << sn.max_exposure_s
    << YAML::Key << "autoexposure_fraction" << YAML::Value << sn.autoexposure_fraction << YAML::Key
    << "autoexposure_percentile" << YAML::Value << sn.autoexposure_percentile << YAML::Key
    << "fixed_exposure_s" << YAML::Value << sn.fixed_exposure_s << YAML::Key << "rolling_shutter_readout_s"
    << YAML::Value << sn.rolling_shutter_readout_s << YAML::EndMap;
  e << YAML::Key << "projector" << YAML::Value << YAML::BeginMap << YAML::Key << "wavelength_nm"
    << YAML::Value << pr.wavelength_m * 1e9 << YAML::Key << "power_w" << YAML::Value << pr.power_w
    << YAML::Key << "efficiency" << YAML::Value << pr.efficiency << YAML::Key
    << "beam_half_angle_deg" << YAML::Value << pr.beam_half_angle_deg << YAML::Key << "visibility"
    << YAML::Value << pr.visibility << YAML::Key << "separation_per_tilt_mm" << YAML::Value
    << pr.separation_per_tilt_m * 1e3 << YAML::Key << "max_tilt_mrad" << YAML::Value
    << pr.max_tilt_mrad << YAML::Key << "tilt_jitter_urad" << YAML::Value << pr.tilt_jitter_urad << YAML::Key
    << "piston_jitter_nm" << YAML::Value << pr.piston_jitter_nm << YAML::Key << "tilt_drift_urad_per_s" << YAML::Value
    << pr.tilt_drift_urad_per_s << YAML::Key << "piston_drift_nm_per_s" << YAML::Value << pr.piston_drift_nm_per_s
    << YAML::Key << "patterns" << YAML::Value << YAML::BeginMap << YAML::Key << "name" << YAML::Value << pr.patterns_file
    << YAML::Key << "frames" << YAML::Value << YAML::BeginSeq;
  for (const calib::PatternStep& st : pr.patterns)
    e << YAML::Flow << YAML::BeginMap << YAML::Key << "tilt_mrad" << YAML::Value << st.tilt_rad * 1e3 << YAML::Key << "phase_deg"
      << YAML::Value << st.phase_rad * 180.0 / M_PI << YAML::EndMap;
  e << YAML::EndSeq << YAML::EndMap << YAML::EndMap;
  e << YAML::Key << "working_range_m" << YAML::Value << YAML::Flow << YAML::BeginSeq << s.rig.z_min_m
    << s.rig.z_max_m << YAML::EndSeq;
  e << YAML::Key << "render" << YAML::Value << YAML::BeginMap << YAML::Key << "supersampling"
    << YAML::Value << s.render.supersampling << YAML::Key << "speckle" << YAML::Value << s.render.speckle
    << YAML::Key << "speckle_cell_um" << YAML::Value << s.render.speckle_cell_um << YAML::Key
    << "speckle_height_range_um" << YAML::Value << s.render.speckle_height_range_um << YAML::Key
    << "lens_psf" << YAML::Value << s.render.lens_psf << YAML::Key
    << "motion_samples" << YAML::Value << s.render.motion_samples << YAML::Key << "interreflection_depth"
    << YAML::Value << s.render.interreflection_depth << YAML::EndMap;
  if (s.sun.enabled)
    e << YAML::Key << "sun" << YAML::Value << YAML::BeginMap << YAML::Key << "direction_to_sun" << YAML::Value
      << YAML::Flow << YAML::BeginSeq << s.sun.direction_to_sun.x() << s.sun.direction_to_sun.y()
      << s.sun.direction_to_sun.z() << YAML::EndSeq << YAML::Key << "spectrum" << YAML::Value << s.sun.spectrum
      << YAML::Key << "scale" << YAML::Value << s.sun.scale << YAML::Key << "ambient_fraction" << YAML::Value
      << s.sun.ambient_fraction << YAML::EndMap;
  e << YAML::Key << "objects" << YAML::Value << YAML::BeginSeq;
  for (const auto& o : s.objects) {
    e << YAML::BeginMap << YAML::Key << "name" << YAML::Value << o.name << YAML::Key << "id"
      << YAML::Value << o.id << YAML::Key << "type" << YAML::Value << o.type << YAML::Key
      << "geometry" << YAML::Value << o.description << YAML::Key << "material" << YAML::Value
      << o.material << YAML::Key << "pose" << YAML::Value;
    pose(o.world_from_object);
    e << YAML::EndMap;
  }
  e << YAML::EndSeq << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

}  // namespace sltwin::scenes
