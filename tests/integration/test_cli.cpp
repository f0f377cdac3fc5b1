// The command line on bad input: exit code 2, a message naming the file and the field, and no
// output directory (or temporary) left behind.
#include <catch2/catch.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>
#include <sys/wait.h>

#include "support/cli_run.h"
#include "sltwin/calib/stereo.h"
#include "sltwin/core/io.h"
#include "sltwin/core/stack.h"
#include "sltwin/core/transform.h"
#include "sltwin/mesh/mesh.h"

#include <Eigen/Geometry>

using namespace sltwin;
namespace fs = std::filesystem;

namespace {
const fs::path kTmp = fs::path(SLTWIN_TEST_TMP) / "cli";

using test::Run;
Run run(const std::string& args) { return test::run_sltwin(kTmp, args); }

// Nothing named out or out.tmp-* exists.
bool no_output(const fs::path& out) {
  if (fs::exists(out)) return false;
  for (const auto& e : fs::directory_iterator(out.parent_path()))
    if (e.path().filename().string().rfind(out.filename().string() + ".tmp-", 0) == 0) return false;
  return true;
}

std::string write_scene(const std::string& name, const std::string& body) {
  const fs::path p = kTmp / name;
  std::ofstream(p) << body;
  return p.string();
}

const std::string kHead = "seed: 1\nrig:\n  camera: " + std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml\n";

// A small valid stack (flat frames) with the prototype calibration.
fs::path make_stack(const std::string& name) {
  const fs::path dir = kTmp / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  const auto rig = calib::load_rig(std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml");
  StackMeta m;
  m.width = rig.left.width;
  m.height = rig.left.height;
  m.exposure_s = 1e-3;
  m.frame_period_s = 1e-2;
  m.wavelength_m = 810e-9;
  std::vector<ImageU16> l, r;
  for (int i = 0; i < 15; ++i) {
    FrameInfo f;
    f.index = i;
    m.frames.push_back(f);
    l.emplace_back(m.width, m.height, static_cast<unsigned short>(100 + i));
    r.emplace_back(m.width, m.height, static_cast<unsigned short>(100 + i));
  }
  write_stack_frames(dir, m, l, r);
  calib::write_calibration(dir / "calib.yaml", calib::calibration_from_rig(rig));
  return dir;
}
}  // namespace

TEST_CASE("bad input exits 2, names file and field, leaves no output") {
  fs::remove_all(kTmp);
  fs::create_directories(kTmp);
  const fs::path out = kTmp / "out";

  SECTION("malformed YAML") {
    const auto s = write_scene("malformed.yaml", kHead + "objects:\n  - {name: a, type: plane\n");
    const Run r = run("render " + s + " --out " + out.string());
    CHECK(r.code == 2);
    CHECK_THAT(r.err, Catch::Contains("malformed.yaml") && Catch::Contains("malformed YAML"));
    CHECK(no_output(out));
  }
  SECTION("unknown key") {
    const auto s = write_scene("unknown.yaml", kHead + "objects:\n  - {name: a, type: plane, size: [1, 1], "
                                                       "material: white_plastic, albedo: 0.3}\n");
    const Run r = run("render " + s + " --out " + out.string());
    CHECK(r.code == 2);
    CHECK_THAT(r.err, Catch::Contains("unknown.yaml") && Catch::Contains("objects[0].albedo") &&
                          Catch::Contains("unknown key"));
    CHECK(no_output(out));
  }
  SECTION("bad physics keys: sun spectrum, speckle cell, mirror jitter, material value") {
    const std::string plane = "objects:\n  - {name: a, type: plane, size: [1, 1], pose: {position: [0, 0, 0.6]}, "
                              "material: white_plastic}\n";
    const struct {
      const char *file, *body, *field;
    } cases[] = {
        {"sun.yaml", "sun: {direction_to_sun: [0, 0, -1], spectrum: AM2}\n", "sun.spectrum"},
        {"cell.yaml", "render: {speckle: true, speckle_cell_um: -1}\n", "render.speckle_cell_um"},
        {"mems.yaml", "projector: {tilt_jitter_urad: -5}\n", "projector.tilt_jitter_urad"},
        {"bounces.yaml", "render: {interreflection_depth: 12}\n", "render.interreflection_depth"},
        {"instants.yaml", "render: {motion_samples: -2}\n", "render.motion_samples"},
        {"shutter.yaml", "sensor: {rolling_shutter_readout_s: 1}\n", "sensor.rolling_shutter_readout_s"},
    };
    for (const auto& c : cases) {
      INFO(c.file);
      const auto s = write_scene(c.file, kHead + c.body + plane);
      const Run r = run("render " + s + " --out " + out.string());
      CHECK(r.code == 2);
      CHECK_THAT(r.err, Catch::Contains(c.file) && Catch::Contains(c.field));
      CHECK(no_output(out));
    }
    const fs::path mats = kTmp / "materials";
    fs::create_directories(mats);
    std::ofstream(mats / "bad_metal.yaml") << "name: bad_metal\nmodel: conductor\nalpha: -0.1\nior_n: 2.7\nior_k: 8.2\n";
    const auto s = write_scene("badmat.yaml", kHead + "objects:\n  - {name: a, type: plane, size: [1, 1], "
                                                      "material: bad_metal}\n");
    const Run r = run("render " + s + " --out " + out.string());
    CHECK(r.code == 2);
    CHECK_THAT(r.err, Catch::Contains("bad_metal.yaml") && Catch::Contains("alpha"));
    CHECK(no_output(out));
  }
  SECTION("bad trajectories") {
    const struct {
      const char *file, *object_motion, *field;
    } cases[] = {
        {"fast.yaml", "{velocity_m_s: [1000, 0, 0]}", "objects[0].motion.velocity_m_s"},
        {"order.yaml", "{waypoints: [{t_s: 0.1, position: [0, 0, 0.6]}, {t_s: 0.05, position: [0, 0, 0.7]}]}",
         "objects[0].motion.waypoints[1].t_s"},
        {"one.yaml", "{waypoints: [{t_s: 0, position: [0, 0, 0.6]}]}", "objects[0].motion.waypoints"},
        {"typo.yaml", "{velocity: [0, 0, 1]}", "objects[0].motion.velocity"},
    };
    for (const auto& c : cases) {
      INFO(c.file);
      const auto s = write_scene(c.file, kHead + "objects:\n  - {name: a, type: plane, size: [1, 1], "
                                                 "material: white_plastic, motion: " + c.object_motion + "}\n");
      const Run r = run("render " + s + " --out " + out.string());
      CHECK(r.code == 2);
      CHECK_THAT(r.err, Catch::Contains(c.file) && Catch::Contains(c.field));
      CHECK(no_output(out));
    }
  }
  SECTION("calibrate: no corners, too few views, mixed image sizes, missing right image") {
    const std::string board = std::string(SLTWIN_DATA_DIR) + "/calib/boards/checker_9x7_10mm.yaml";
    auto images = [&](const std::string& name, int n, int w_right) {
      const fs::path d = kTmp / name;
      fs::create_directories(d / "left");
      fs::create_directories(d / "right");
      for (int i = 0; i < n; ++i) {
        const std::string f = "00" + std::to_string(i) + ".png";
        write_png16(d / "left" / f, ImageU16(500, 500, 800));
        write_png16(d / "right" / f, ImageU16(w_right, 500, 800));
      }
      return d;
    };
    const fs::path cal = out / "calib.yaml";
    {
      const Run r = run("calibrate " + images("blank", 6, 500).string() + " --board " + board + " --out " + cal.string());
      CHECK(r.code == 2);
      CHECK_THAT(r.err, Catch::Contains("views") && Catch::Contains("board not found"));
      CHECK(no_output(out));
    }
    {
      const Run r = run("calibrate " + images("sizes", 2, 400).string() + " --board " + board + " --out " + cal.string());
      CHECK(r.code == 2);
      CHECK_THAT(r.err, Catch::Contains("right/000.png") && Catch::Contains("image_size") && Catch::Contains("400x500"));
      CHECK(no_output(out));
    }
    {
      const fs::path d = images("unpaired", 2, 500);
      fs::remove(d / "right" / "001.png");
      const Run r = run("calibrate " + d.string() + " --board " + board + " --out " + cal.string());
      CHECK(r.code == 2);
      CHECK_THAT(r.err, Catch::Contains("right/001.png") && Catch::Contains("missing"));
      CHECK(no_output(out));
    }
    {
      const Run r = run("calibrate " + (kTmp / "nowhere").string() + " --board " + board + " --out " + cal.string());
      CHECK(r.code == 2);
      CHECK_THAT(r.err, Catch::Contains("IMAGES_DIR"));
      CHECK(no_output(out));
    }
  }
  SECTION("missing glTF file") {
    const auto s = write_scene("nogltf.yaml", kHead + "objects:\n  - {name: a, type: mesh, file: gone.gltf, "
                                                      "material: white_plastic}\n");
    const Run r = run("render " + s + " --out " + out.string());
    CHECK(r.code == 2);
    CHECK_THAT(r.err, Catch::Contains("nogltf.yaml") && Catch::Contains("objects[0].file") &&
                          Catch::Contains("gone.gltf"));
    CHECK(no_output(out));
  }
  SECTION("stack with a missing frame") {
    const fs::path st = make_stack("stack_missing");
    fs::remove(st / "right" / "007.png");
    const Run r = run("reconstruct " + st.string() + " --out " + out.string());
    CHECK(r.code == 2);
    CHECK_THAT(r.err, Catch::Contains("right/007.png") && Catch::Contains("missing"));
    CHECK(no_output(out));
  }
  SECTION("mismatched image sizes") {
    const fs::path st = make_stack("stack_size");
    write_png16(st / "left" / "003.png", ImageU16(320, 240, 100));
    const Run r = run("reconstruct " + st.string() + " --out " + out.string());
    CHECK(r.code == 2);
    CHECK_THAT(r.err, Catch::Contains("left/003.png") && Catch::Contains("image_size"));
    CHECK(no_output(out));
  }
  SECTION("calibration for another image size") {
    const fs::path st = make_stack("stack_calib");
    auto c = calib::read_calibration(st / "calib.yaml");
    c.left.width = c.right.width = 640;
    calib::write_calibration(st / "calib.yaml", c);
    const Run r = run("reconstruct " + st.string() + " --out " + out.string());
    CHECK(r.code == 2);
    CHECK_THAT(r.err, Catch::Contains("image_size"));
    CHECK(no_output(out));
  }
  SECTION("unknown option is a usage error") {
    const Run r = run("reconstruct --frobnicate");
    CHECK(r.code == 2);
  }
}

TEST_CASE("render, reconstruct and localize a cube through the command line") {
  const fs::path dir = kTmp.parent_path() / "cli_localize";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path scene = dir / "cube.yaml";
  std::ofstream(scene) << kHead << "objects:\n  - {name: cube, type: box, size: [0.1, 0.1, 0.1], material: white_plastic, "
                                   "pose: {position: [0.01, 0.0, 0.7], rotation_deg: [25, 35, 10]}}\n";
  REQUIRE(run("-q render " + scene.string() + " --out " + (dir / "stack").string()).code == 0);
  REQUIRE(run("-q reconstruct " + (dir / "stack").string() + " --out " + (dir / "rec").string()).code == 0);
  mesh::write_gltf((dir / "cube.gltf").string(), mesh::make_box(Eigen::Vector3d(0.1, 0.1, 0.1)));
  // Truth from the stack: left_from_cube = (world_from_rig)^-1 world_from_object.
  const nlohmann::json poses = read_json(dir / "stack" / "truth" / "poses.json");
  const Pose truth = pose_from_json(poses["world_from_rig"]).inverse() * pose_from_json(poses["objects"][0]["world_from_object"]);
  Pose init = truth;
  init.translation() += Eigen::Vector3d(0.003, -0.002, 0.003);
  init.linear() = Eigen::AngleAxisd(0.04, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix() * init.linear();
  write_json(dir / "init.json", {{"scene_from_model", pose_to_json(init)}});
  const Run r = run("-q localize " + (dir / "rec").string() + " --model " + (dir / "cube.gltf").string() + " --init " +
                    (dir / "init.json").string() + " --out " + (dir / "pose.json").string());
  INFO(r.err);
  REQUIRE(r.code == 0);
  const nlohmann::json p = read_json(dir / "pose.json");
  CHECK(p["converged"].get<bool>());
  const Pose d = truth.inverse() * pose_from_json(p["scene_from_model"]);
  INFO("error " << d.translation().norm() * 1e6 << " um, " << Eigen::AngleAxisd(d.linear()).angle() * 1e3 << " mrad");
  CHECK(d.translation().norm() < 0.5e-3);
  CHECK(Eigen::AngleAxisd(d.linear()).angle() < 3e-3);
  CHECK(p["weak_directions"].empty());
  // Bad input: no cloud in the directory, a malformed initial pose.
  const Run nocloud = run("localize " + dir.string() + " --model " + (dir / "cube.gltf").string() + " --init " +
                          (dir / "init.json").string() + " --out " + (dir / "p2.json").string());
  CHECK(nocloud.code == 2);
  CHECK_THAT(nocloud.err, Catch::Contains("cloud.ply"));
  std::ofstream(dir / "bad_init.json") << "{\"scene_from_model\": [[1, 0], [0, 1]]}";
  const Run badinit = run("localize " + (dir / "rec").string() + " --model " + (dir / "cube.gltf").string() + " --init " +
                          (dir / "bad_init.json").string() + " --out " + (dir / "p3.json").string());
  CHECK(badinit.code == 2);
  CHECK_THAT(badinit.err, Catch::Contains("bad_init.json") && Catch::Contains("scene_from_model"));
  CHECK(!fs::exists(dir / "p2.json"));
  CHECK(!fs::exists(dir / "p3.json"));
}

TEST_CASE("track a cube along an approach through the command line") {
  // Four captures, one per second, of a cube approaching at 20 mm/s and turning at 1 deg/s;
  // each capture is static, and capture_start_s puts it on the approach's clock.
  const fs::path dir = kTmp.parent_path() / "cli_track";
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::vector<std::string> stacks;
  for (int k = 0; k < 4; ++k) {
    const fs::path scene = dir / ("cube_" + std::to_string(k) + ".yaml");
    std::ofstream(scene) << kHead << "capture_start_s: " << k << "\nobjects:\n  - {name: cube, type: box, size: [0.1, 0.1, 0.1], "
                         << "material: brushed_aluminium, pose: {position: [0.01, 0.0, " << 0.8 - 0.02 * k
                         << "], rotation_deg: [25, " << 35 + k << ", 10]}}\n";
    stacks.push_back((dir / ("stack_" + std::to_string(k))).string());
    REQUIRE(run("-q render " + scene.string() + " --out " + stacks.back()).code == 0);
  }
  mesh::write_gltf((dir / "cube.gltf").string(), mesh::make_box(Eigen::Vector3d(0.1, 0.1, 0.1)));
  const nlohmann::json poses = read_json(fs::path(stacks[0]) / "truth" / "poses.json");
  const Pose truth0 = pose_from_json(poses["world_from_rig"]).inverse() * pose_from_json(poses["objects"][0]["world_from_object"]);
  Pose init = truth0;
  init.translation() += Eigen::Vector3d(0.002, -0.002, 0.001);
  init.linear() = Eigen::AngleAxisd(0.03, Eigen::Vector3d(1, -2, 1).normalized()).toRotationMatrix() * init.linear();
  write_json(dir / "init.json", {{"scene_from_model", pose_to_json(init)}});
  // The second frame is reconstructed first, to track a mix of reconstructions and stacks.
  REQUIRE(run("-q reconstruct " + stacks[1] + " --out " + (dir / "rec_1").string()).code == 0);
  const std::string inputs = stacks[0] + " " + (dir / "rec_1").string() + " " + stacks[2] + " " + stacks[3];
  const Run r = run("-q track " + inputs + " --model " + (dir / "cube.gltf").string() + " --init " + (dir / "init.json").string() +
                    " --out " + (dir / "track.csv").string());
  INFO(r.err);
  REQUIRE(r.code == 0);
  std::ifstream csv(dir / "track.csv");
  std::string line;
  std::getline(csv, line);
  CHECK(line.rfind("frame,input,time_s,time_source,status", 0) == 0);
  std::vector<std::vector<std::string>> rows;
  while (std::getline(csv, line)) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    rows.push_back(cells);
  }
  REQUIRE(rows.size() == 4);
  for (int k = 0; k < 4; ++k) {
    INFO("frame " << k << ": " << line);
    // Time: the capture start plus the middle frame's mid-exposure, from each stack (and from
    // the reconstruction's stack for frame 1).
    CHECK(rows[k][3] == "stack");
    CHECK(std::stod(rows[k][2]) > k);
    CHECK(std::stod(rows[k][2]) < k + 0.2);
    // Frame 1 starts from the held pose, 20 mm off (no velocity yet); from frame 2 on the
    // velocity predicts and the first attempt is accepted.
    CHECK(rows[k][4] != "lost");
    if (k >= 2) CHECK(rows[k][4] == "tracked");
    if (k >= 2) CHECK(rows[k][5] == "1");
    CHECK(std::stod(rows[k][23]) < 200.0);  // error_t_um against the rendered truth
    CHECK(std::stod(rows[k][24]) < 3.0);    // error_r_mrad
  }
  const nlohmann::json summary = read_json(dir / "track.json");
  CHECK(summary["lost"].get<int>() == 0);
  CHECK(summary["frames_with_truth"].get<int>() == 4);
  // Bad input: a directory that is neither, named, exit code 2, nothing written.
  // The same sequence through `sltwin live` (replayed stacks, the same tracker): every stack
  // localized, each pose within 0.5 mm of its rendered truth.
  const std::string replay = stacks[0] + "," + stacks[1] + "," + stacks[2] + "," + stacks[3];
  const Run lv = run("-q live --source replay:" + replay + " --model " + (dir / "cube.gltf").string() + " --init " +
                     (dir / "init.json").string() + " --every 1 --out " + (dir / "live").string());
  INFO(lv.err);
  REQUIRE(lv.code == 0);
  CHECK(lv.err.find("localize") != std::string::npos);
  for (int k = 0; k < 4; ++k) {
    char name[32];
    std::snprintf(name, sizeof name, "%06d_pose.json", k);
    const nlohmann::json pj = read_json(dir / "live" / name);
    INFO(name << ": " << pj.dump());
    CHECK(pj["status"] != "lost");
    const nlohmann::json pk = read_json(fs::path(stacks[std::size_t(k)]) / "truth" / "poses.json");
    const Pose tk = pose_from_json(pk["world_from_rig"]).inverse() * pose_from_json(pk["objects"][0]["world_from_object"]);
    CHECK((pose_from_json(pj["scene_from_model"]).translation() - tk.translation()).norm() < 0.5e-3);
  }
  const Run bad = run("track " + stacks[0] + " " + dir.string() + " --model " + (dir / "cube.gltf").string() + " --init " +
                      (dir / "init.json").string() + " --out " + (dir / "t2.csv").string());
  CHECK(bad.code == 2);
  CHECK_THAT(bad.err, Catch::Contains(dir.string()) && Catch::Contains("neither a Stack"));
  CHECK(!fs::exists(dir / "t2.csv"));
  CHECK(!fs::exists(dir / "t2.json"));
}
