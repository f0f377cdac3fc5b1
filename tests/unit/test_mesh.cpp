#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>

#include "sltwin/core/error.h"
#include "sltwin/core/limits.h"
#include "sltwin/mesh/mesh.h"
#include "sltwin/scenes/scene.h"

using namespace sltwin;
namespace fs = std::filesystem;

TEST_CASE("primitive areas match closed forms") {
  CHECK(mesh::make_plane(0.3, 0.2).area() == Approx(0.06).epsilon(1e-6));
  CHECK(mesh::make_box({0.1, 0.2, 0.3}).area() == Approx(2 * (0.02 + 0.03 + 0.06)).epsilon(1e-6));
  CHECK(mesh::make_sphere(0.1, 512).area() == Approx(4 * M_PI * 0.01).epsilon(1e-3));
  const double ro = 0.06, ri = 0.05, h = 0.03;
  CHECK(mesh::make_ring(ro, ri, h, 2048).area() ==
        Approx(2 * M_PI * (ro + ri) * h + 2 * M_PI * (ro * ro - ri * ri)).epsilon(1e-4));
}

TEST_CASE("glTF write and load round trip, with node transform applied") {
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / "box.gltf";
  fs::create_directories(p.parent_path());
  const mesh::TriangleMesh box = mesh::make_box({0.1, 0.1, 0.1});
  mesh::write_gltf(p.string(), box);
  const mesh::TriangleMesh m = mesh::load_gltf(p.string());
  REQUIRE(m.triangles.size() == box.triangles.size());
  CHECK(m.area() == Approx(box.area()).epsilon(1e-6));
  CHECK_THROWS_AS(mesh::load_gltf((fs::path(SLTWIN_TEST_TMP) / "absent.gltf").string()), InputError);
}

TEST_CASE("shipped scenes load") {
  // Every scene shipped, so that a new bound on a value never leaves one of them invalid.
  int n = 0;
  for (const auto& e : fs::directory_iterator(scenes::scenes_dir())) {
    if (e.path().extension() != ".yaml") continue;
    INFO(e.path().string());
    const auto scene = scenes::load_scene(e.path().string());
    CHECK(!scene.objects.empty());
    CHECK(scene.rig.projector.patterns.size() >= 3);
    ++n;
  }
  CHECK(n >= 4);
  for (const char* s : {"plane_600mm.yaml", "satellite_mockup.yaml"})
    CHECK(scenes::load_scene(scenes::scenes_dir() + "/" + s).rig.projector.patterns.size() == 15);
}

TEST_CASE("scene errors name file, line and field") {
  const fs::path p = fs::path(SLTWIN_TEST_TMP) / "bad_scene.yaml";
  fs::create_directories(p.parent_path());
  auto write = [&](const std::string& text) { std::ofstream(p) << text; };
  const std::string head = "seed: 1\nrig:\n  camera: " + std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml\n";
  write(head + "objects:\n  - name: a\n    type: plane\n    size: [1, 1]\n    material: white_plastic\n    colour: red\n");
  CHECK_THROWS_WITH(scenes::load_scene(p.string()), Catch::Contains("objects[0].colour") && Catch::Contains(":9"));
  write(head + "objects:\n  - name: a\n    type: plane\n    size: [1, 1]\n    material: unobtainium\n");
  CHECK_THROWS_WITH(scenes::load_scene(p.string()), Catch::Contains("objects[0].material"));
  write(head + "objects:\n  - name: a\n    type: mesh\n    file: nothere.gltf\n    material: white_plastic\n");
  CHECK_THROWS_WITH(scenes::load_scene(p.string()), Catch::Contains("objects[0].file") && Catch::Contains("nothere.gltf"));
  write(head + "sensor:\n  qe: 1.5\nobjects:\n  - name: a\n    type: plane\n    size: [1, 1]\n    material: white_plastic\n");
  CHECK_THROWS_WITH(scenes::load_scene(p.string()), Catch::Contains("sensor.qe"));
  write("seed: 1\nobjects: [\n");
  CHECK_THROWS_WITH(scenes::load_scene(p.string()), Catch::Contains("malformed YAML"));
}

TEST_CASE("scene object count is limited before any object is read") {
  // One object, then aliases of it: a small text with more objects than the limit.
  std::string text = "seed: 1\nrig: {camera: " + std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml}\nobjects:\n"
                     "- &o {name: a, type: plane, size: [1, 1], material: white_plastic}\n";
  text.reserve(text.size() + 5 * std::size_t(limits::kMaxSceneObjects));
  for (std::int64_t i = 0; i < limits::kMaxSceneObjects; ++i) text += "- *o\n";
  CHECK(limits::kMaxSceneObjects >= 1000000);
  CHECK_THROWS_WITH(scenes::load_scene_text(text, scenes::scenes_dir() + "/x.yaml", "many.yaml"),
                    Catch::Contains("many.yaml") && Catch::Contains("objects") &&
                        Catch::Contains(std::to_string(limits::kMaxSceneObjects + 1) + " objects is beyond the limit"));
}

TEST_CASE("glTF buffers are read by the bounded reader; directories name their key") {
  const fs::path dir = fs::path(SLTWIN_TEST_TMP) / "mesh_bounded";
  fs::remove_all(dir);
  fs::create_directories(dir / "sub");
  const std::string gltf = R"({"asset": {"version": "2.0"}, "buffers": [{"uri": "BUF", "byteLength": 36}],
    "bufferViews": [{"buffer": 0, "byteLength": 36}],
    "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}], "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}]})";
  const auto with_buffer = [&](const std::string& uri) {
    std::string t = gltf;
    t.replace(t.find("BUF"), 3, uri);
    std::ofstream(dir / "m.gltf") << t;
  };
  // A buffer that is a device or a directory: refused by name, not read.
  fs::create_symlink("/dev/zero", dir / "zero.bin");
  with_buffer("zero.bin");
  CHECK_THROWS_WITH(mesh::load_gltf((dir / "m.gltf").string()), Catch::Contains("zero.bin") && Catch::Contains("character device"));
  with_buffer("sub");
  CHECK_THROWS_WITH(mesh::load_gltf((dir / "m.gltf").string()), Catch::Contains("sub") && Catch::Contains("is a directory"));
  // A real buffer loads.
  const float tri[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  std::ofstream(dir / "tri.bin", std::ios::binary).write(reinterpret_cast<const char*>(tri), sizeof tri);
  with_buffer("tri.bin");
  CHECK(mesh::load_gltf((dir / "m.gltf").string()).triangles.size() == 1);
  // The mesh file itself a directory: the scene loader names objects[0].file.
  const fs::path scene = dir / "s.yaml";
  std::ofstream(scene) << "seed: 1\nrig: {camera: " << SLTWIN_DATA_DIR << "/calib/prototype.yaml}\n"
                       << "objects: [{name: a, type: mesh, file: sub, material: white_plastic}]\n";
  CHECK_THROWS_WITH(scenes::load_scene(scene.string()), Catch::Contains("objects[0].file") && Catch::Contains("is a directory"));
}
