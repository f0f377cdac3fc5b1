#include "dataset.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "executor.h"
#include "study_core.h"
#include "sltwin/calib/rig.h"
#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
#include "sltwin/core/progress.h"
#include "sltwin/core/rng.h"
#include "sltwin/sim/render.h"

#ifndef SLTWIN_PROJECT_VERSION
#define SLTWIN_PROJECT_VERSION "unknown"
#endif
#ifndef SLTWIN_BUILD_ID
#define SLTWIN_BUILD_ID "unknown"
#endif

namespace sltwin::app {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr long kMaxCount = 1'000'000;
constexpr int kSampleFormat = 1;  // bump when a sample's meaning changes: all are re-rendered

struct Range {
  double lo = 0, hi = 0;
};

struct Config {
  std::string file, camera;
  std::uint64_t seed = 1;
  std::vector<YAML::Node> models;  // scene-object templates (type + its keys)
  std::vector<std::string> model_names;
  std::vector<std::string> materials;
  int objects_min = 1, objects_max = 3;
  Range distance{0.5, 1.3};
  double field_fraction = 0.6;
  double bg_probability = 0.5;
  Range bg_distance{1.4, 1.8};
  double bg_tilt_deg = 10;
  std::vector<std::string> bg_materials{"white_panel"};
  double sun_probability = 0.3;
  std::vector<std::string> sun_spectra{"AM0"};
  Range sun_scale{0.3, 1.0};
  double motion_probability = 0.1, max_speed = 0.05, max_angular = 20;
  YAML::Node render;     // passed to the scene's render: section
  YAML::Node overrides;  // dotted scene keys on every sample
};

Range read_range(const YamlReader& r, const std::string& key, Range def, double lo, double hi) {
  if (!r.has(key)) return def;
  const auto v = r.get<std::vector<double>>(key);
  if (v.size() != 2 || !(v[0] <= v[1]) || !(v[0] >= lo) || !(v[1] <= hi))
    r.fail(key, "expected [min, max] with " + format_number(lo) + " <= min <= max <= " + format_number(hi));
  return {v[0], v[1]};
}

double read_probability(const YamlReader& r, double def) {
  double p = def;
  if (r.opt("probability", p) && !(p >= 0 && p <= 1)) r.fail("probability", "must be in [0, 1]");
  return p;
}

// The keys present in `r` (the config or its quick: section) onto `c`.
void read_config(const YamlReader& r, Config& c) {
  if (r.has("seed")) c.seed = r.get<std::uint64_t>("seed");
  if (r.has("camera")) {
    c.camera = fs::absolute(resolve_relative(r.file(), r.get<std::string>("camera"))).lexically_normal().string();
    if (!path_exists(c.camera)) r.fail("camera", "camera definition '" + c.camera + "' does not exist");
  }
  if (r.has("models")) {
    const YAML::Node m = r.node()["models"];
    r.seq("models");  // checks that it is a list of maps, marks it read
    if (m.size() == 0) r.fail("models", "needs at least one model");
    c.models.clear();
    c.model_names.clear();
    for (std::size_t i = 0; i < m.size(); ++i) {
      YAML::Node t = YAML::Clone(m[i]);
      const std::string where = "models[" + std::to_string(i) + "]";
      for (const char* k : {"name", "pose", "material", "motion"})
        if (t[k]) throw_input(r.file(), where + "." + k, "is set per sample; a model gives the shape only");
      if (!t["type"]) throw_input(r.file(), where + ".type", "required (mesh, box, sphere, ring, pyramid, plane)");
      std::string label = t["type"].as<std::string>();
      if (t["file"]) {
        const std::string f = fs::absolute(resolve_relative(r.file(), t["file"].as<std::string>())).lexically_normal().string();
        if (!path_exists(f)) throw_input(r.file(), where + ".file", "model file '" + f + "' does not exist");
        t["file"] = f;
        label = fs::path(f).stem().string();
      }
      c.models.push_back(t);
      c.model_names.push_back(label);
    }
  }
  if (r.has("materials")) {
    c.materials = r.get<std::vector<std::string>>("materials");
    if (c.materials.empty()) r.fail("materials", "needs at least one material");
  }
  if (r.has("objects")) {
    const auto v = r.get<std::vector<double>>("objects");
    if (v.size() != 2 || v[0] < 1 || v[1] < v[0] || v[1] > 16 || v[0] != std::floor(v[0]) || v[1] != std::floor(v[1]))
      r.fail("objects", "expected [min, max] objects per scene, integers, 1 <= min <= max <= 16");
    c.objects_min = int(v[0]);
    c.objects_max = int(v[1]);
  }
  c.distance = read_range(r, "distance_m", c.distance, 0.2, 10);
  if (r.opt("field_fraction", c.field_fraction) && !(c.field_fraction >= 0 && c.field_fraction <= 1.5))
    r.fail("field_fraction", "must be in [0, 1.5]");
  if (auto b = r.opt_child("background")) {
    c.bg_probability = read_probability(*b, c.bg_probability);
    c.bg_distance = read_range(*b, "distance_m", c.bg_distance, 0.2, 20);
    if (b->opt("tilt_deg", c.bg_tilt_deg) && !(c.bg_tilt_deg >= 0 && c.bg_tilt_deg <= 60)) b->fail("tilt_deg", "must be in [0, 60]");
    if (b->has("materials")) {
      c.bg_materials = b->get<std::vector<std::string>>("materials");
      if (c.bg_materials.empty()) b->fail("materials", "needs at least one material");
    }
    b->finish();
  }
  if (auto s = r.opt_child("sun")) {
    c.sun_probability = read_probability(*s, c.sun_probability);
    if (s->has("spectrum")) {
      c.sun_spectra = s->get<std::vector<std::string>>("spectrum");
      if (c.sun_spectra.empty()) s->fail("spectrum", "needs at least one of AM0, AM1.5G");
      for (const auto& x : c.sun_spectra)
        if (x != "AM0" && x != "AM1.5G") s->fail("spectrum", "'" + x + "' is not AM0 or AM1.5G");
    }
    c.sun_scale = read_range(*s, "scale", c.sun_scale, 0, 100);
    s->finish();
  }
  if (auto m = r.opt_child("motion")) {
    c.motion_probability = read_probability(*m, c.motion_probability);
    if (m->opt("max_speed_m_s", c.max_speed) && !(c.max_speed >= 0 && c.max_speed <= 5)) m->fail("max_speed_m_s", "must be in [0, 5] m/s");
    if (m->opt("max_angular_deg_s", c.max_angular) && !(c.max_angular >= 0 && c.max_angular <= 3600))
      m->fail("max_angular_deg_s", "must be in [0, 3600] deg/s");
    m->finish();
  }
  if (r.has("render")) {
    r.child("render");  // must be a map; its keys are checked by the scene loader
    c.render = YAML::Clone(r.node()["render"]);
  }
  if (r.has("overrides")) {
    r.child("overrides");
    for (const auto& kv : r.node()["overrides"])
      if (!kv.first.IsScalar()) r.fail("overrides", "a key must be a dotted scene key, not a list or map");
    c.overrides = YAML::Clone(r.node()["overrides"]);
  }
}

// Uniform random rotation (Shoemake) as the scene's rotation_deg [rx, ry, rz], R = Rz Ry Rx.
Eigen::Vector3d random_rotation_deg(Rng& rng) {
  const double u1 = rng.uniform(), u2 = rng.uniform(), u3 = rng.uniform();
  const Eigen::Quaterniond q(std::sqrt(u1) * std::cos(2 * M_PI * u3), std::sqrt(1 - u1) * std::sin(2 * M_PI * u2),
                             std::sqrt(1 - u1) * std::cos(2 * M_PI * u2), std::sqrt(u1) * std::sin(2 * M_PI * u3));
  const Eigen::Vector3d zyx = q.toRotationMatrix().eulerAngles(2, 1, 0);
  return Eigen::Vector3d(zyx[2], zyx[1], zyx[0]) * (180.0 / M_PI);
}

Eigen::Vector3d random_unit(Rng& rng) {
  const double z = 2 * rng.uniform() - 1, phi = 2 * M_PI * rng.uniform(), s = std::sqrt(std::max(0.0, 1 - z * z));
  return {s * std::cos(phi), s * std::sin(phi), z};
}

// The double nearest to v printed with `decimals` decimals, so the scene text and the manifest
// read 0.93359, not 0.9335899999999999.
double round_dec(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  const double r = std::strtod(buf, nullptr);
  return r == 0 ? 0.0 : r;  // no -0
}

YAML::Node vec_node(const Eigen::Vector3d& v, int decimals) {
  return yaml_vec({round_dec(v.x(), decimals), round_dec(v.y(), decimals), round_dec(v.z(), decimals)});
}

json vec_json(const Eigen::Vector3d& v, int decimals) {
  return {round_dec(v.x(), decimals), round_dec(v.y(), decimals), round_dec(v.z(), decimals)};
}

struct Sample {
  std::string id, scene_text;
  json record;  // the manifest line, less what the render adds
};

Sample make_sample(const Config& c, long k, double half_field_tan) {
  Rng rng(hash_coords({c.seed, hash_string("sltwin dataset"), std::uint64_t(k)}));
  auto pick = [&](std::size_t n) { return std::size_t(std::min<double>(double(n) - 1, std::floor(rng.uniform() * double(n)))); };
  auto in = [&](Range r) { return r.lo + (r.hi - r.lo) * rng.uniform(); };
  char id[24];
  std::snprintf(id, sizeof id, "%06ld", k);
  Sample s;
  s.id = id;
  const std::uint64_t seed = hash_coords({c.seed, std::uint64_t(k)}) >> 11;  // a YAML-safe integer
  YAML::Node scene;
  scene["seed"] = seed;
  scene["rig"]["camera"] = c.camera;
  json objs = json::array();
  const int n = c.objects_min + int(pick(std::size_t(c.objects_max - c.objects_min + 1)));
  const bool moving = rng.uniform() < c.motion_probability;
  for (int i = 0; i < n; ++i) {
    const std::size_t m = pick(c.models.size());
    YAML::Node o = YAML::Clone(c.models[m]);
    const std::string name = "object" + std::to_string(i);
    const double z = in(c.distance);
    const double lim = c.field_fraction * z * half_field_tan;
    const Eigen::Vector2d u = rng.uniform2();
    const Eigen::Vector3d pos(lim * (2 * u.x() - 1), lim * (2 * u.y() - 1), z);
    const Eigen::Vector3d rot = random_rotation_deg(rng);
    const std::string mat = c.materials[pick(c.materials.size())];
    o["name"] = name;
    o["pose"]["position"] = vec_node(pos, 6);
    o["pose"]["rotation_deg"] = vec_node(rot, 4);
    o["material"] = mat;
    json oj = {{"name", name}, {"model", c.model_names[m]}, {"type", c.models[m]["type"].as<std::string>()}, {"material", mat},
               {"position_m", vec_json(pos, 6)}, {"rotation_deg", vec_json(rot, 4)}};
    if (moving) {
      const Eigen::Vector3d v = random_unit(rng) * (c.max_speed * rng.uniform());
      const Eigen::Vector3d w = random_unit(rng) * (c.max_angular * rng.uniform());
      o["motion"]["velocity_m_s"] = vec_node(v, 7);
      o["motion"]["angular_velocity_deg_s"] = vec_node(w, 5);
      oj["velocity_m_s"] = vec_json(v, 7);
      oj["angular_velocity_deg_s"] = vec_json(w, 5);
    }
    scene["objects"].push_back(o);
    objs.push_back(std::move(oj));
  }
  json bg = nullptr;
  if (rng.uniform() < c.bg_probability) {
    const double z = in(c.bg_distance);
    const double size = 2 * z * half_field_tan * 1.6 + 0.3;
    const Eigen::Vector2d u = rng.uniform2();
    const Eigen::Vector3d rot((2 * u.x() - 1) * c.bg_tilt_deg, (2 * u.y() - 1) * c.bg_tilt_deg, 0);
    const std::string mat = c.bg_materials[pick(c.bg_materials.size())];
    YAML::Node o;
    o["name"] = "background";
    o["type"] = "plane";
    o["size"] = yaml_vec({round_dec(size, 4), round_dec(size, 4)});
    o["pose"]["position"] = yaml_vec({0, 0, round_dec(z, 6)});
    o["pose"]["rotation_deg"] = vec_node(rot, 4);
    o["material"] = mat;
    scene["objects"].push_back(o);
    bg = {{"distance_m", round_dec(z, 6)}, {"rotation_deg", vec_json(rot, 4)}, {"material", mat}};
  }
  json sun = nullptr;
  if (rng.uniform() < c.sun_probability) {
    // Behind the camera (toward -z), within 45 deg of the axis: the sun lights what it sees.
    const Eigen::Vector2d u = rng.uniform2();
    const Eigen::Vector3d d = Eigen::Vector3d(u.x() * 2 - 1, u.y() * 2 - 1, -1).normalized();
    const std::string spec = c.sun_spectra[pick(c.sun_spectra.size())];
    const double scale = in(c.sun_scale);
    scene["sun"]["direction_to_sun"] = vec_node(d, 6);
    scene["sun"]["spectrum"] = spec;
    scene["sun"]["scale"] = round_dec(scale, 6);
    sun = {{"direction_to_sun", vec_json(d, 6)}, {"spectrum", spec}, {"scale", round_dec(scale, 6)}};
  }
  if (c.render) scene["render"] = YAML::Clone(c.render);
  BaseScene base(c.file, scene, c.file);
  std::vector<std::pair<std::string, YAML::Node>> sets;
  if (c.overrides)
    for (const auto& kv : c.overrides) sets.push_back({kv.first.as<std::string>(), kv.second});
  s.scene_text = base.text_with(sets);
  s.record = {{"index", k}, {"id", s.id}, {"stack", "samples/" + s.id}, {"truth", "samples/" + s.id + "/truth"},
              {"seed", seed}, {"objects", objs}, {"background", bg}, {"sun", sun}, {"moving", moving}};
  return s;
}

std::string sample_hash(const Sample& s, const std::string& resolved) {
  std::uint64_t h = hash_string(s.scene_text.c_str());
  h = hash_extend(h, hash_string(resolved.c_str()));
  h = hash_extend(h, hash_string((std::to_string(kSampleFormat) + " " + SLTWIN_PROJECT_VERSION + " " + SLTWIN_BUILD_ID).c_str()));
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

json read_record(const fs::path& file, const std::string& hash) {
  const json j = read_result_file(file);
  if (!j.is_object()) return nullptr;
  try {
    if (j.value("hash", "") == hash && j.value("status", "") == "done" && j.contains("manifest")) return j["manifest"];
  } catch (const std::exception&) {
  }
  return nullptr;
}

struct PreparedDataset {
  Config c;
  std::vector<Sample> samples;     // all of them, or only the one asked for
  std::vector<std::string> hashes;
  long count = 0;
};

PreparedDataset prepare(const DatasetArgs& args, long only = -1) {
  // The config by its absolute path: paths derived from it are part of each sample's hash, so a
  // worker reloading the plan's (absolute) config must see the same ones.
  DatasetArgs a = args;
  if (!a.config.empty()) a.config = fs::absolute(a.config).lexically_normal().string();
  if (a.config.empty()) throw_input("<args>", "CONFIG", "a dataset config is required");
  if (a.count < 1 || a.count > kMaxCount)
    throw_input("<args>", "--count", "must be in [1, " + std::to_string(kMaxCount) + "] samples");
  const YamlReader cfg = YamlReader::load_file(a.config);
  PreparedDataset p;
  p.count = a.count;
  Config& c = p.c;
  c.file = a.config;
  c.camera = std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml";
  c.materials = {"white_plastic", "brushed_aluminium", "mli", "black_paint"};
  read_config(cfg, c);
  const std::optional<YamlReader> q = cfg.opt_child("quick");
  if (q) {
    Config scratch = c;  // an unused quick: section is checked too
    read_config(*q, a.quick ? c : scratch);
    q->finish();
  }
  cfg.finish();
  if (c.models.empty()) cfg.fail("models", "needs at least one model (a glTF file or a built-in shape)");
  const calib::RigDefinition rig = calib::load_rig(c.camera);
  const double half_field_tan = 0.5 * rig.left.width / rig.left.fx;
  // Every sample's scene is generated and loaded before anything is written: a bad model,
  // material or render key fails here (exit 2) with the sample named.
  for (long k = 0; k < a.count; ++k) {
    if (only >= 0 && k != only) continue;
    p.samples.push_back(make_sample(c, k, half_field_tan));
    const scenes::Scene scene = scenes::load_scene_text(p.samples.back().scene_text, c.file, c.file + " [dataset sample " + p.samples.back().id + "]");
    p.hashes.push_back(sample_hash(p.samples.back(), scenes::resolved_yaml(scene)));
  }
  return p;
}

void write_plan(const PreparedDataset& p, const DatasetArgs& a, const fs::path& out) {
  fs::create_directories(out / "samples");
  write_json(out / "dataset.json", {{"version", SLTWIN_PROJECT_VERSION}, {"config", fs::absolute(a.config).string()},
                                    {"seed", p.c.seed}, {"count", a.count}, {"quick", a.quick}, {"camera", p.c.camera},
                                    {"models", p.c.model_names}, {"materials", p.c.materials}});
  json pts = json::array();
  for (std::size_t k = 0; k < p.samples.size(); ++k) pts.push_back({{"index", k}, {"id", p.samples[k].id}, {"hash", p.hashes[k]}});
  write_json(out / "plan.json", {{"kind", "dataset"}, {"config", fs::absolute(a.config).string()}, {"count", a.count}, {"quick", a.quick},
                                 {"version", SLTWIN_PROJECT_VERSION}, {"build", SLTWIN_BUILD_ID}, {"points", pts}});
}

// Renders sample i of p (index k of the dataset) and writes it; a failure is recorded, then rethrown.
json render_sample(const PreparedDataset& p, std::size_t i, const fs::path& out, int threads) {
  const Sample& s = p.samples[i];
  const fs::path dir = out / "samples";
  try {
    if (failing_on_purpose(s.id)) throw std::runtime_error("sample " + s.id + " fails on purpose ($SLTWIN_FAIL_POINTS)");
    const scenes::Scene scene = scenes::load_scene_text(s.scene_text, p.c.file, p.c.file + " [dataset sample " + s.id + "]");
    const sim::RenderResult r = render_point(scene, threads);
    // A stale or half-finished sample from an earlier run goes first; the stack is written
    // to a temporary name and renamed, then its record: a record means a whole sample.
    fs::remove(dir / (s.id + ".json"));
    fs::remove_all(dir / s.id);
    sim::write_stack(dir / s.id, scene, r);
    json line = s.record;
    line["exposure_ms"] = r.meta.exposure_s * 1e3;
    line["frames"] = r.left.size();
    line["hash"] = p.hashes[i];
    write_json(dir / (s.id + ".json"), {{"hash", p.hashes[i]}, {"status", "done"}, {"manifest", line}});
    return line;
  } catch (const std::exception& e) {
    write_failed(dir / (s.id + ".json"), s.id, p.hashes[i], e.what());
    throw;
  }
}

json done_record(const fs::path& out, const Sample& s, const std::string& hash) {
  json l = read_record(out / "samples" / (s.id + ".json"), hash);
  if (!l.is_null() && !path_exists(out / "samples" / s.id / "stack.json")) l = nullptr;
  return l;
}

json merge(const PreparedDataset& p, const fs::path& out) {
  std::ostringstream manifest;
  std::vector<std::string> missing;
  for (std::size_t i = 0; i < p.samples.size(); ++i) {
    const json l = done_record(out, p.samples[i], p.hashes[i]);
    if (l.is_null()) missing.push_back(p.samples[i].id);
    else manifest << l.dump() << "\n";
  }
  if (!missing.empty()) {
    std::string list;
    for (std::size_t i = 0; i < missing.size() && i < 20; ++i) list += " " + missing[i];
    throw InputError(out.string(), "samples", std::to_string(missing.size()) + " of " + std::to_string(p.samples.size()) +
                                                  " samples are not done:" + list + (missing.size() > 20 ? " ..." : ""));
  }
  write_text_atomic(out / "manifest.jsonl", manifest.str());
  return {{"count", p.samples.size()}, {"manifest", (out / "manifest.jsonl").string()}};
}

DatasetArgs planned_args(const DatasetArgs& a, const json& plan, const fs::path& dir) {
  if (plan.value("kind", "") != "dataset") throw_input((dir / "plan.json").string(), "kind", "not a dataset plan");
  DatasetArgs b = a;
  b.config = plan.value("config", "");
  b.count = plan.value("count", 0L);
  b.quick = plan.value("quick", false);
  return b;
}

void check_same_plan(const PreparedDataset& p, const json& plan, const fs::path& dir, long only = -1) {
  for (std::size_t i = 0; i < p.samples.size(); ++i) {
    const long k = only >= 0 ? only : long(i);
    const json& q = plan["points"][std::size_t(k)];
    if (q["id"] != p.samples[i].id || q["hash"] != p.hashes[i])
      throw_input((dir / "plan.json").string(), "points[" + std::to_string(k) + "]",
                  "sample " + p.samples[i].id + " is not the one planned: the config, a file it names or the build changed since; plan again");
  }
}

json submit(const fs::path& dir, const std::vector<long>& todo, const DatasetArgs& a) {
  const json jobs = submit_slurm({"dataset"}, dir, todo, a.exec.slurm);
  const std::string ids = array_job_ids(jobs);
  std::fprintf(stderr, "dataset: submitted array job %s (%zu tasks: samples %s) and merge job %s (after it succeeds); "
               "progress: sltwin dataset --status %s\n",
               ids.c_str(), todo.size(), jobs["points"].get<std::string>().c_str(), jobs["merge_job"].get<std::string>().c_str(),
               dir.string().c_str());
  return jobs;
}

// The plan's status; a record whose stack went missing is pending, not done (the merge refuses
// it, a resubmit renders it).
PlanStatus dataset_status(const fs::path& dir, const json& plan) {
  PlanStatus ps = plan_status(dir, plan, "samples");
  std::vector<long> done;
  for (long k : ps.done)
    (path_exists(dir / "samples" / plan["points"][std::size_t(k)]["id"].get<std::string>() / "stack.json") ? done : ps.pending).push_back(k);
  ps.done = done;
  std::sort(ps.pending.begin(), ps.pending.end());
  return ps;
}

std::vector<long> not_done(const fs::path& dir, const json& plan) { return dataset_status(dir, plan).not_done(); }

}  // namespace

json run_dataset(const DatasetArgs& a) {
  a.exec.check();
  // A planned directory's own stale temporaries (a worker or merge killed on this host) go first.
  if (a.mode == WorkMode::run_point || a.mode == WorkMode::merge || a.mode == WorkMode::resubmit)
    if (path_exists(fs::path(a.dir) / "plan.json")) sweep_stale_temporaries(a.dir, true);
  switch (a.mode) {
    case WorkMode::plan: {
      if (a.dir.empty()) throw_input("<args>", "--plan", "a plan directory is required");
      const PreparedDataset p = prepare(a);
      check_output(a.dir, output_kinds::dataset(), {a.config, p.c.camera}, "--plan");
      write_plan(p, a, a.dir);
      std::fprintf(stderr, "dataset: %zu samples planned in %s\n", p.samples.size(), a.dir.c_str());
      return {{"points", p.samples.size()}};
    }
    case WorkMode::run_point: {
      const json plan = read_plan(a.dir);
      const DatasetArgs b = planned_args(a, plan, a.dir);
      if (a.point < 0 || a.point >= long(plan["points"].size()))
        throw_input("<args>", "--run-point", "sample " + std::to_string(a.point) + " is not in the plan (0 to " +
                                                 std::to_string(long(plan["points"].size()) - 1) + ")");
      const PreparedDataset p = prepare(b, a.point);
      check_same_plan(p, plan, a.dir, a.point);
      if (!done_record(a.dir, p.samples[0], p.hashes[0]).is_null()) {
        std::fprintf(stderr, "dataset: sample %s is already done\n", p.samples[0].id.c_str());
        return {{"point", a.point}, {"computed", false}};
      }
      render_sample(p, 0, a.dir, a.threads);
      std::fprintf(stderr, "dataset: sample %s rendered\n", p.samples[0].id.c_str());
      return {{"point", a.point}, {"computed", true}};
    }
    case WorkMode::merge: {
      const json plan = read_plan(a.dir);
      const PreparedDataset p = prepare(planned_args(a, plan, a.dir));
      check_same_plan(p, plan, a.dir);
      return merge(p, a.dir);
    }
    case WorkMode::status: {
      const json plan = read_plan(a.dir);
      planned_args(a, plan, a.dir);
      const json st = dataset_status(a.dir, plan).to_json(plan);
      std::fprintf(stderr, "dataset: %zu samples: %zu done, %zu failed, %zu pending\n", st["points"].get<std::size_t>(),
                   st["done"].get<std::size_t>(), st["failed"].get<std::size_t>(), st["pending"].get<std::size_t>());
      for (const json& f : st["failed_points"])
        std::fprintf(stderr, "  failed: %s: %s\n", f["id"].get<std::string>().c_str(), f["error"].get<std::string>().c_str());
      return st;
    }
    case WorkMode::resubmit: {
      const json plan = read_plan(a.dir);
      const DatasetArgs b = planned_args(a, plan, a.dir);
      const std::vector<long> todo = not_done(a.dir, plan);
      if (todo.empty()) {
        std::fprintf(stderr, "dataset: every sample is done; nothing to resubmit\n");
        return {{"resubmitted", 0}};
      }
      if (a.exec.kind == "slurm") return submit(a.dir, todo, b);
      const int per = threads_per_worker(a.threads, a.exec.jobs);
      const std::vector<long> failed = run_local_pool({"dataset"}, a.dir, todo, a.exec.jobs, per);
      if (!failed.empty()) throw std::runtime_error(std::to_string(failed.size()) + " samples failed again (sltwin dataset --status " + a.dir + ")");
      return merge(prepare(b), a.dir);
    }
    case WorkMode::run:
      break;
  }
  if (a.out.empty()) throw_input("<args>", "--out", "an output directory is required");
  const PreparedDataset p = prepare(a);
  check_output(a.out, output_kinds::dataset(), {a.config, p.c.camera});
  const fs::path out(a.out);
  write_plan(p, a, out);
  std::vector<long> todo;
  for (std::size_t i = 0; i < p.samples.size(); ++i)
    if (done_record(out, p.samples[i], p.hashes[i]).is_null()) todo.push_back(long(i));
  const long reused = long(p.samples.size() - todo.size());
  if (a.exec.kind == "slurm") {
    if (todo.empty()) return merge(p, out);
    return submit(out, todo, a);
  }
  const auto t0 = std::chrono::steady_clock::now();
  if (!todo.empty() && a.exec.jobs > 1) {
    const int per = threads_per_worker(a.threads, a.exec.jobs);
    const std::vector<long> failed = run_local_pool({"dataset"}, out, todo, a.exec.jobs, per);
    if (!failed.empty())
      throw std::runtime_error(std::to_string(failed.size()) + " samples failed (sltwin dataset --status " + a.out + " lists them; rerun to retry)");
  } else if (!todo.empty()) {
    Progress bar("dataset", long(todo.size()));
    for (long k : todo) {
      render_sample(p, std::size_t(k), out, a.threads);
      bar.add();
    }
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  json res = merge(p, out);
  std::fprintf(stderr, "dataset: %zu samples rendered (%.1f s), %ld reused, manifest %s\n", todo.size(), secs, reused,
               (out / "manifest.jsonl").string().c_str());
  return {{"count", a.count}, {"rendered", todo.size()}, {"reused", reused}, {"seconds", secs}};
}

}  // namespace sltwin::app
