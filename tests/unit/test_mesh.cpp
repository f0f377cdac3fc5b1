#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>

#include "sltwin/core/error.h"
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
  for (const char* s : {"plane_600mm.yaml", "satellite_mockup.yaml"}) {
    INFO(s);
    const auto scene = scenes::load_scene(scenes::scenes_dir() + "/" + s);
    CHECK(!scene.objects.empty());
    CHECK(scene.rig.projector.patterns.size() == 15);
  }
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
