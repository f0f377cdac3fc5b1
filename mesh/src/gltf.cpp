// glTF 2.0 import and export through tinygltf (linked as a shared library).
#include <tiny_gltf.h>

#include <Eigen/Geometry>
#include <cstring>
#include <filesystem>
#include <functional>
#include <optional>

#include "sltwin/core/error.h"
#include "sltwin/core/input_file.h"
#include "sltwin/core/io.h"
#include "sltwin/core/limits.h"
#include "sltwin/mesh/mesh.h"

namespace sltwin::mesh {

namespace {

// The triangles and vertices a primitive adds, against the mesh limits, before they are read.
void check_mesh_size(const TriangleMesh& out, std::size_t vertices, std::size_t triangles, const std::string& file,
                     const char* note = "") {
  if (out.positions.size() + vertices > std::size_t(limits::kMaxMeshVertices) ||
      out.triangles.size() + triangles > std::size_t(limits::kMaxMeshTriangles))
    throw_input(file, "meshes",
                "the mesh grows beyond the limit of " + std::to_string(limits::kMaxMeshTriangles) + " triangles and " +
                    std::to_string(limits::kMaxMeshVertices) + " vertices (docs/limits.md; nodes that repeat a mesh count each time" +
                    note + ")");
}

// Reads accessor element i as up to 3 floats or one index.
struct AccessorView {
  const tinygltf::Accessor* acc;
  const unsigned char* base;
  std::size_t stride;
};

AccessorView view(const tinygltf::Model& m, int index, const std::string& file, const char* what) {
  if (index < 0 || index >= int(m.accessors.size()))
    throw_input(file, what, "accessor index out of range");
  const auto& acc = m.accessors[index];
  if (acc.bufferView < 0 || acc.bufferView >= int(m.bufferViews.size()))
    throw_input(file, what, "accessor has no buffer view (sparse accessors are not supported)");
  const auto& bv = m.bufferViews[acc.bufferView];
  if (bv.buffer < 0 || bv.buffer >= int(m.buffers.size())) throw_input(file, what, "buffer index out of range");
  const auto& buf = m.buffers[bv.buffer];
  const int comp_i = tinygltf::GetComponentSizeInBytes(acc.componentType);
  const int ncomp_i = tinygltf::GetNumComponentsInType(acc.type);
  if (comp_i <= 0 || ncomp_i <= 0) throw_input(file, what, "unknown component type or accessor type");
  const std::size_t elem = std::size_t(comp_i) * std::size_t(ncomp_i);
  const std::size_t stride = bv.byteStride ? bv.byteStride : elem;
  if (stride < elem) throw_input(file, what, "byteStride is smaller than one element");
  // In 128 bits: a huge count or offset must not wrap around and pass the check.
  const unsigned __int128 start = (unsigned __int128)bv.byteOffset + acc.byteOffset;
  if (acc.count > 0 && start + (unsigned __int128)stride * (acc.count - 1) + elem > buf.data.size())
    throw_input(file, what, "accessor runs past the end of its buffer");
  if (acc.count > 0 && (unsigned __int128)bv.byteOffset + bv.byteLength > buf.data.size())
    throw_input(file, what, "buffer view runs past the end of its buffer");
  return {&acc, buf.data.data() + std::size_t(start), stride};
}

Eigen::Matrix4d node_matrix(const tinygltf::Node& n) {
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  if (n.matrix.size() == 16) {
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) M(r, c) = n.matrix[c * 4 + r];  // column-major
    return M;
  }
  Eigen::Affine3d T = Eigen::Affine3d::Identity();
  if (n.translation.size() == 3) T.translate(Eigen::Vector3d(n.translation[0], n.translation[1], n.translation[2]));
  if (n.rotation.size() == 4)
    T.rotate(Eigen::Quaterniond(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]));
  if (n.scale.size() == 3) T.scale(Eigen::Vector3d(n.scale[0], n.scale[1], n.scale[2]));
  return T.matrix();
}

// Without a NORMAL attribute the glTF 2.0 specification (3.7.2.1) requires flat normals. The
// mesh stores normals per vertex, and every consumer (the renderer's shading, the pose model's
// sampler) interpolates them, so such a primitive is unwelded: each triangle gets three
// vertices of its own carrying its face normal. Given normals are kept as they are (smooth).
void add_primitive(const tinygltf::Model& m, const tinygltf::Primitive& prim,
                   const Eigen::Matrix4d& M, const std::string& file, TriangleMesh& out) {
  if (prim.mode != TINYGLTF_MODE_TRIANGLES && prim.mode != -1) return;
  const auto pos_it = prim.attributes.find("POSITION");
  if (pos_it == prim.attributes.end()) throw_input(file, "POSITION", "primitive has no positions");
  const AccessorView pv = view(m, pos_it->second, file, "POSITION");
  if (pv.acc->componentType != TINYGLTF_COMPONENT_TYPE_FLOAT || pv.acc->type != TINYGLTF_TYPE_VEC3)
    throw_input(file, "POSITION", "expected float VEC3 positions");
  const Eigen::Matrix3d L = M.topLeftCorner<3, 3>();
  const Eigen::Matrix3d Ln = L.inverse().transpose();
  check_mesh_size(out, pv.acc->count, 0, file);
  std::vector<Eigen::Vector3f> pos;
  pos.reserve(pv.acc->count);
  for (std::size_t i = 0; i < pv.acc->count; ++i) {
    float p[3];
    std::memcpy(p, pv.base + i * pv.stride, sizeof p);
    const Eigen::Vector3d q = L * Eigen::Vector3d(p[0], p[1], p[2]) + M.topRightCorner<3, 1>();
    if (!q.allFinite() || !(q.cwiseAbs().maxCoeff() < 1e6))
      throw_input(file, "POSITION", "a vertex is not finite or lies beyond 1000 km (after the node transforms)");
    pos.push_back(q.cast<float>());
  }
  const auto nit = prim.attributes.find("NORMAL");
  const bool have_normals = nit != prim.attributes.end();
  std::vector<Eigen::Vector3f> nrm;
  if (have_normals) {
    const AccessorView nv = view(m, nit->second, file, "NORMAL");
    if (nv.acc->componentType != TINYGLTF_COMPONENT_TYPE_FLOAT || nv.acc->type != TINYGLTF_TYPE_VEC3)
      throw_input(file, "NORMAL", "expected float VEC3 normals (glTF 2.0, 3.7.2.1); without NORMAL the normals are flat");
    if (nv.acc->count != pv.acc->count)
      throw_input(file, "NORMAL", std::to_string(nv.acc->count) + " normals for " + std::to_string(pv.acc->count) +
                                      " positions: expected one per position");
    nrm.reserve(nv.acc->count);
    for (std::size_t i = 0; i < nv.acc->count; ++i) {
      float n[3];
      std::memcpy(n, nv.base + i * nv.stride, sizeof n);
      const Eigen::Vector3d d = Ln * Eigen::Vector3d(n[0], n[1], n[2]);
      if (!d.allFinite()) throw_input(file, "NORMAL", "a normal is not finite");
      nrm.push_back(d.normalized().cast<float>());
    }
  }
  std::vector<int> idx;
  if (prim.indices >= 0) {
    const AccessorView iv = view(m, prim.indices, file, "indices");
    if (iv.acc->type != TINYGLTF_TYPE_SCALAR) throw_input(file, "indices", "indices must be SCALAR");
    check_mesh_size(out, 0, iv.acc->count / 3, file);
    for (std::size_t i = 0; i < iv.acc->count; ++i) {
      const unsigned char* p = iv.base + i * iv.stride;
      switch (iv.acc->componentType) {
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: idx.push_back(*p); break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
          std::uint16_t v;
          std::memcpy(&v, p, 2);
          idx.push_back(v);
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
          std::uint32_t v;
          std::memcpy(&v, p, 4);
          idx.push_back(int(v));
          break;
        }
        default: throw_input(file, "indices", "unsupported index type");
      }
    }
  } else {
    check_mesh_size(out, 0, pv.acc->count / 3, file);
    for (std::size_t i = 0; i < pv.acc->count; ++i) idx.push_back(int(i));
  }
  if (idx.size() % 3) throw_input(file, "indices", "index count is not a multiple of 3");
  for (const int i : idx)
    if (i < 0 || std::size_t(i) >= pv.acc->count) throw_input(file, "indices", "index out of range");
  const int base = int(out.positions.size());
  if (have_normals) {
    out.positions.insert(out.positions.end(), pos.begin(), pos.end());
    out.normals.insert(out.normals.end(), nrm.begin(), nrm.end());
    for (std::size_t i = 0; i < idx.size(); i += 3)
      out.triangles.emplace_back(base + idx[i], base + idx[i + 1], base + idx[i + 2]);
    return;
  }
  check_mesh_size(out, idx.size(), 0, file, "; a primitive without NORMAL has flat normals and three vertices per triangle");
  // Front faces wind counter-clockwise, or clockwise where the node's global transform mirrors
  // (a negative determinant, as glTF 2.0 specifies): the normal follows that winding.
  const double side = L.determinant() < 0 ? -1.0 : 1.0;
  for (std::size_t i = 0; i < idx.size(); i += 3) {
    const Eigen::Vector3f& a = pos[idx[i]];
    const Eigen::Vector3f& b = pos[idx[i + 1]];
    const Eigen::Vector3f& c = pos[idx[i + 2]];
    const Eigen::Vector3d e = (b.cast<double>() - a.cast<double>()).cross(c.cast<double>() - a.cast<double>());
    // A degenerate triangle (never hit, never sampled) keeps a zero normal.
    const Eigen::Vector3f n = e.norm() > 0 ? Eigen::Vector3f((side * e.normalized()).cast<float>()) : Eigen::Vector3f::Zero();
    const int v = int(out.positions.size());
    for (const Eigen::Vector3f* p : {&a, &b, &c}) {
      out.positions.push_back(*p);
      out.normals.push_back(n);
    }
    out.triangles.emplace_back(v, v + 1, v + 2);
  }
}

}  // namespace

namespace {
// tinygltf reads external buffers (and images) through these: each one bounded as the main file
// is (core/input_file.h), its refusal kept to be thrown as it is.
struct BoundedFs {
  std::optional<InputError> refused;
};

bool read_bounded(std::vector<unsigned char>* out, std::string* err, const std::string& file, void* user) {
  try {
    const std::string bytes = read_input_file(file, FileKind::gltf);
    out->assign(bytes.begin(), bytes.end());
    return true;
  } catch (const InputError& e) {
    auto* fs = static_cast<BoundedFs*>(user);
    if (!fs->refused) fs->refused = e;
    if (err) *err = e.what();
    return false;
  }
}

// Without opening the file: tinygltf's own test opens it, which blocks on a FIFO nobody writes to.
bool exists_unopened(const std::string& file, void*) { return path_exists(file); }

// Images are not used (a mesh's material comes from the scene): not decoded.
bool skip_image(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int, void*) {
  return true;
}

}  // namespace

TriangleMesh load_gltf(const std::string& path) {
  if (!path_exists(path)) throw_input(path, "", "glTF file is missing");
  const std::string bytes = read_input_file(path, FileKind::gltf);
  tinygltf::TinyGLTF loader;
  BoundedFs bounded;
  loader.SetFsCallbacks({&exists_unopened, &tinygltf::ExpandFilePath, &read_bounded, &tinygltf::WriteWholeFile, &bounded});
  loader.SetImageLoader(&skip_image, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  const bool binary = std::filesystem::path(path).extension() == ".glb";
  const std::string base_dir = std::filesystem::path(path).parent_path().string();
  if (bytes.empty()) throw_input(path, "", "file is empty");
  const bool ok =
      binary ? loader.LoadBinaryFromMemory(&model, &err, &warn, reinterpret_cast<const unsigned char*>(bytes.data()),
                                           static_cast<unsigned int>(bytes.size()), base_dir)
             : loader.LoadASCIIFromString(&model, &err, &warn, bytes.data(), static_cast<unsigned int>(bytes.size()), base_dir);
  if (!ok && bounded.refused) throw *bounded.refused;
  if (!ok) throw_input(path, "", "cannot load glTF: " + err);
  TriangleMesh out;
  // glTF's nodes form disjoint trees: a node reached twice (a cycle, or a second parent, which
  // could multiply a mesh exponentially) is refused, and so is a hierarchy deeper than 256.
  std::vector<char> visited(model.nodes.size(), 0);
  int depth = 0;
  std::function<void(int, const Eigen::Matrix4d&)> visit = [&](int ni, const Eigen::Matrix4d& parent) {
    if (ni < 0 || ni >= int(model.nodes.size())) throw_input(path, "nodes", "node index out of range");
    if (visited[ni])
      throw_input(path, "nodes[" + std::to_string(ni) + "]", "the node is reached twice (a cycle or a second parent)");
    if (++depth > 256) throw_input(path, "nodes", "the node hierarchy is deeper than 256");
    visited[ni] = 1;
    const auto& node = model.nodes[ni];
    const Eigen::Matrix4d M = parent * node_matrix(node);
    if (node.mesh >= 0) {
      if (node.mesh >= int(model.meshes.size())) throw_input(path, "meshes", "mesh index out of range");
      for (const auto& prim : model.meshes[node.mesh].primitives) add_primitive(model, prim, M, path, out);
    }
    for (int c : node.children) visit(c, M);
    --depth;
  };
  if (!model.scenes.empty()) {
    const int s = model.defaultScene >= 0 ? model.defaultScene : 0;
    if (s >= int(model.scenes.size())) throw_input(path, "scene", "default scene index out of range");
    for (int n : model.scenes[s].nodes) visit(n, Eigen::Matrix4d::Identity());
  } else {
    for (const auto& mesh : model.meshes)
      for (const auto& prim : mesh.primitives) add_primitive(model, prim, Eigen::Matrix4d::Identity(), path, out);
  }
  if (out.triangles.empty()) throw_input(path, "meshes", "the file holds no triangles");
  return out;
}

void write_gltf(const std::string& path, const TriangleMesh& mesh) {
  tinygltf::Model model;
  tinygltf::Buffer buf;
  const std::size_t nv = mesh.positions.size(), nt = mesh.triangles.size();
  buf.data.resize(nv * 12 * 2 + nt * 12);
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(1e30f), hi = -lo;
  for (std::size_t i = 0; i < nv; ++i) {
    std::memcpy(buf.data.data() + i * 12, mesh.positions[i].data(), 12);
    std::memcpy(buf.data.data() + nv * 12 + i * 12, mesh.normals[i].data(), 12);
    lo = lo.cwiseMin(mesh.positions[i]);
    hi = hi.cwiseMax(mesh.positions[i]);
  }
  for (std::size_t t = 0; t < nt; ++t) {
    const std::uint32_t tri[3] = {std::uint32_t(mesh.triangles[t][0]), std::uint32_t(mesh.triangles[t][1]),
                                  std::uint32_t(mesh.triangles[t][2])};
    std::memcpy(buf.data.data() + nv * 24 + t * 12, tri, 12);
  }
  model.buffers.push_back(buf);
  auto add_view = [&](std::size_t off, std::size_t len, int target) {
    tinygltf::BufferView v;
    v.buffer = 0;
    v.byteOffset = off;
    v.byteLength = len;
    v.target = target;
    model.bufferViews.push_back(v);
    return int(model.bufferViews.size() - 1);
  };
  const int v_pos = add_view(0, nv * 12, TINYGLTF_TARGET_ARRAY_BUFFER);
  const int v_nrm = add_view(nv * 12, nv * 12, TINYGLTF_TARGET_ARRAY_BUFFER);
  const int v_idx = add_view(nv * 24, nt * 12, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
  auto add_acc = [&](int bv, int comp, std::size_t count, int type) {
    tinygltf::Accessor a;
    a.bufferView = bv;
    a.componentType = comp;
    a.count = count;
    a.type = type;
    model.accessors.push_back(a);
    return int(model.accessors.size() - 1);
  };
  const int a_pos = add_acc(v_pos, TINYGLTF_COMPONENT_TYPE_FLOAT, nv, TINYGLTF_TYPE_VEC3);
  model.accessors[a_pos].minValues = {lo.x(), lo.y(), lo.z()};
  model.accessors[a_pos].maxValues = {hi.x(), hi.y(), hi.z()};
  const int a_nrm = add_acc(v_nrm, TINYGLTF_COMPONENT_TYPE_FLOAT, nv, TINYGLTF_TYPE_VEC3);
  const int a_idx = add_acc(v_idx, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, nt * 3, TINYGLTF_TYPE_SCALAR);
  tinygltf::Primitive prim;
  prim.attributes["POSITION"] = a_pos;
  prim.attributes["NORMAL"] = a_nrm;
  prim.indices = a_idx;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  tinygltf::Mesh m;
  m.primitives.push_back(prim);
  model.meshes.push_back(m);
  tinygltf::Node node;
  node.mesh = 0;
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  model.scenes.push_back(scene);
  model.defaultScene = 0;
  model.asset.version = "2.0";
  model.asset.generator = "sltwin";
  tinygltf::TinyGLTF writer;
  if (!writer.WriteGltfSceneToFile(&model, path, true, true, true, false))
    throw std::runtime_error("cannot write " + path);
}

}  // namespace sltwin::mesh
