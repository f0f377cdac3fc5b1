#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "sltwin/core/error.h"
#include "sltwin/core/limits.h"
#include "sltwin/mesh/mesh.h"
#include "sltwin/scenes/scene.h"
#include "support/text.h"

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

namespace {
using sltwin::test::base64;

template <class T>
void append_bytes(std::string& buf, const T* data, std::size_t count) {
  buf.append(reinterpret_cast<const char*>(data), count * sizeof(T));
}

// A one-primitive glTF with an embedded buffer, written by hand as an exporter would: float
// positions, uint32 indices, NORMAL only when `normals` is given; `node` adds node properties.
void write_test_gltf(const fs::path& path, const std::vector<Eigen::Vector3f>& positions,
                     const std::vector<Eigen::Vector3i>& triangles, const std::vector<Eigen::Vector3f>* normals,
                     const std::string& node = "") {
  std::string buf;
  append_bytes(buf, positions.data()->data(), 3 * positions.size());
  const std::size_t npos = buf.size();
  if (normals) append_bytes(buf, normals->data()->data(), 3 * normals->size());
  const std::size_t nnrm = buf.size() - npos;
  std::vector<std::uint32_t> idx;
  for (const auto& t : triangles)
    for (int k = 0; k < 3; ++k) idx.push_back(std::uint32_t(t[k]));
  append_bytes(buf, idx.data(), idx.size());
  Eigen::Vector3f lo = positions[0], hi = positions[0];
  for (const auto& p : positions) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  std::ostringstream j;
  j.precision(9);
  j << R"({"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0)" << node << "}], "
    << R"("meshes": [{"primitives": [{"attributes": {"POSITION": 0)" << (normals ? R"(, "NORMAL": 1)" : "")
    << R"(}, "indices": )" << (normals ? 2 : 1) << R"(, "mode": 4}]}], "buffers": [{"byteLength": )" << buf.size()
    << R"(, "uri": "data:application/octet-stream;base64,)" << base64(buf) << R"("}], "bufferViews": [{"buffer": 0, "byteLength": )"
    << npos << "}";
  if (normals) j << R"(, {"buffer": 0, "byteOffset": )" << npos << R"(, "byteLength": )" << nnrm << "}";
  j << R"(, {"buffer": 0, "byteOffset": )" << npos + nnrm << R"(, "byteLength": )" << 4 * idx.size() << "}], "
    << R"("accessors": [{"bufferView": 0, "componentType": 5126, "count": )" << positions.size()
    << R"(, "type": "VEC3", "min": [)" << lo.x() << ", " << lo.y() << ", " << lo.z() << "], \"max\": [" << hi.x() << ", "
    << hi.y() << ", " << hi.z() << "]}";
  if (normals) j << R"(, {"bufferView": 1, "componentType": 5126, "count": )" << normals->size() << R"(, "type": "VEC3"})";
  j << R"(, {"bufferView": )" << (normals ? 2 : 1) << R"(, "componentType": 5125, "count": )" << idx.size()
    << R"(, "type": "SCALAR"}]})";
  std::ofstream(path) << j.str();
}

// make_box's triangles on its 8 corners, shared by the faces that meet there (as CAD
// exporters write a cube), same order and winding.
void weld(const mesh::TriangleMesh& m, std::vector<Eigen::Vector3f>& corners, std::vector<Eigen::Vector3i>& triangles) {
  std::vector<int> at(m.positions.size());
  for (std::size_t i = 0; i < m.positions.size(); ++i) {
    const auto it = std::find(corners.begin(), corners.end(), m.positions[i]);
    at[i] = int(it - corners.begin());
    if (it == corners.end()) corners.push_back(m.positions[i]);
  }
  for (const auto& t : m.triangles) triangles.emplace_back(at[t[0]], at[t[1]], at[t[2]]);
}
}  // namespace

TEST_CASE("glTF without NORMAL: flat normals per triangle, outward, also under a mirroring node") {
  const fs::path dir = fs::path(SLTWIN_TEST_TMP) / "mesh_flat";
  fs::create_directories(dir);
  const mesh::TriangleMesh box = mesh::make_box(Eigen::Vector3d::Constant(0.1));
  std::vector<Eigen::Vector3f> corners;
  std::vector<Eigen::Vector3i> tris;
  weld(box, corners, tris);
  REQUIRE(corners.size() == 8);
  write_test_gltf(dir / "welded.gltf", corners, tris, nullptr);
  const mesh::TriangleMesh m = mesh::load_gltf((dir / "welded.gltf").string());
  REQUIRE(m.triangles.size() == box.triangles.size());
  CHECK(m.positions.size() == 3 * m.triangles.size());  // unwelded: each triangle its own corners
  REQUIRE(m.normals.size() == m.positions.size());
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    INFO("triangle " << t);
    const Eigen::Vector3i& a = m.triangles[t];
    const Eigen::Vector3i& b = box.triangles[t];
    for (int k = 0; k < 3; ++k) {
      // The same corners and, exactly, the per-face cube's normal (axis-aligned faces).
      CHECK(m.positions[a[k]] == box.positions[b[k]]);
      CHECK(m.normals[a[k]] == box.normals[b[k]]);
    }
    const Eigen::Vector3f centroid = (m.positions[a[0]] + m.positions[a[1]] + m.positions[a[2]]) / 3;
    CHECK(m.normals[a[0]].dot(centroid) > 0);  // outward
  }
  // A node that mirrors x reverses the winding (glTF: a negative determinant winds clockwise):
  // the normals still point out of the mirrored cube.
  write_test_gltf(dir / "mirrored.gltf", corners, tris, nullptr, R"(, "scale": [-1, 1, 1], "translation": [0.5, 0, 0])");
  const mesh::TriangleMesh mm = mesh::load_gltf((dir / "mirrored.gltf").string());
  REQUIRE(mm.triangles.size() == 12);
  for (const auto& t : mm.triangles) {
    const Eigen::Vector3f centroid = (mm.positions[t[0]] + mm.positions[t[1]] + mm.positions[t[2]]) / 3;
    CHECK(mm.normals[t[0]].dot(centroid - Eigen::Vector3f(0.5f, 0, 0)) > 0);
    CHECK(mm.normals[t[0]].norm() == Approx(1).epsilon(1e-6));
  }
}

TEST_CASE("glTF with NORMAL: an icosphere keeps its smooth normals and its shared vertices") {
  const fs::path dir = fs::path(SLTWIN_TEST_TMP) / "mesh_smooth";
  fs::create_directories(dir);
  // An icosahedron subdivided twice (162 vertices, 320 faces), outward winding, radius 0.05 m.
  const float g = (1 + std::sqrt(5.f)) / 2;
  std::vector<Eigen::Vector3f> v = {{-1, g, 0}, {1, g, 0}, {-1, -g, 0}, {1, -g, 0}, {0, -1, g}, {0, 1, g},
                                    {0, -1, -g}, {0, 1, -g}, {g, 0, -1}, {g, 0, 1}, {-g, 0, -1}, {-g, 0, 1}};
  std::vector<Eigen::Vector3i> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                                    {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                                    {3, 8, 9},  {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (auto& p : v) p.normalize();
  for (int level = 0; level < 2; ++level) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      if (const auto it = mid.find(key); it != mid.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      return mid[key] = int(v.size() - 1);
    };
    std::vector<Eigen::Vector3i> next;
    for (const auto& t : f) {
      const int a = midpoint(t[0], t[1]), b = midpoint(t[1], t[2]), c = midpoint(t[2], t[0]);
      next.insert(next.end(), {{t[0], a, c}, {t[1], b, a}, {t[2], c, b}, {a, b, c}});
    }
    f = next;
  }
  REQUIRE(v.size() == 162);
  std::vector<Eigen::Vector3f> positions;
  for (const auto& n : v) positions.push_back(0.05f * n);
  write_test_gltf(dir / "icosphere.gltf", positions, f, &v);
  const mesh::TriangleMesh m = mesh::load_gltf((dir / "icosphere.gltf").string());
  REQUIRE(m.positions.size() == v.size());  // welded as given
  REQUIRE(m.triangles.size() == f.size());
  double worst = 0, least_flat = 1;
  for (std::size_t i = 0; i < v.size(); ++i) worst = std::max(worst, double((m.normals[i] - v[i]).norm()));
  for (const auto& t : m.triangles) {
    const Eigen::Vector3f face = (m.positions[t[1]] - m.positions[t[0]]).cross(m.positions[t[2]] - m.positions[t[0]]).normalized();
    CHECK(face.dot(m.positions[t[0]]) > 0);  // outward winding, so the comparison below means something
    for (int k = 0; k < 3; ++k) least_flat = std::min(least_flat, double(m.normals[t[k]].dot(face)));
  }
  CHECK(worst < 1e-6);  // the file's normals, up to renormalisation
  // Smooth: at the corners the vertex normals lean away from the face normal (up to 11 degrees
  // at this subdivision), which flat normals would not.
  CHECK(least_flat < std::cos(3 * M_PI / 180));
}

TEST_CASE("glTF NORMAL that is not one float VEC3 per position is refused by name") {
  const fs::path dir = fs::path(SLTWIN_TEST_TMP) / "mesh_bad_normal";
  fs::create_directories(dir);
  const std::vector<Eigen::Vector3f> p = {{0, 0, 0}, {0.1f, 0, 0}, {0, 0.1f, 0}};
  const std::vector<Eigen::Vector3f> two = {{0, 0, 1}, {0, 0, 1}};
  write_test_gltf(dir / "m.gltf", p, {{0, 1, 2}}, &two);
  CHECK_THROWS_WITH(mesh::load_gltf((dir / "m.gltf").string()),
                    Catch::Contains("m.gltf") && Catch::Contains("NORMAL") && Catch::Contains("one per position"));
}
