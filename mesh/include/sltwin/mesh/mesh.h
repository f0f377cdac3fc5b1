// Triangle meshes: primitives, glTF 2.0 import (tinygltf), area-weighted sampling.
#pragma once
#include <Eigen/Core>
#include <string>
#include <vector>

#include "sltwin/core/transform.h"

namespace sltwin::mesh {

struct TriangleMesh {
  std::vector<Eigen::Vector3f> positions;
  std::vector<Eigen::Vector3f> normals;  // per vertex, unit; used for shading
  std::vector<Eigen::Vector3i> triangles;

  void append(const TriangleMesh& other);
  void transform(const Pose& to_from_self);
  double area() const;
};

// Primitives in their own object frame. All dimensions in metres.
TriangleMesh make_plane(double size_x, double size_y);  // z = 0, normal +z toward... -z
TriangleMesh make_box(const Eigen::Vector3d& size);      // centred on the origin
TriangleMesh make_sphere(double radius, int segments);   // UV sphere, smooth normals
// A tube (launch adapter ring): axis z, from z = 0 to z = height, with annular end caps.
TriangleMesh make_ring(double outer_radius, double inner_radius, double height, int segments);
// Square pyramid, base side `base` at z = 0 centred on the origin, apex at z = -height
// (pointing toward a camera looking along +z).
TriangleMesh make_pyramid(double base, double height);

// Loads every triangle primitive of the default scene of a glTF 2.0 file (.gltf or .glb),
// with node transforms applied. glTF is in metres, as is sltwin. A primitive's NORMAL
// attribute is kept (smooth shading where the file wants it); a primitive without one gets
// flat normals, as the glTF specification requires: it is unwelded, three vertices of its own
// per triangle, each carrying the face normal (outward by the winding). Throws InputError
// naming the file on failure.
TriangleMesh load_gltf(const std::string& path);
// Writes a mesh as a single-primitive .gltf with an embedded buffer.
void write_gltf(const std::string& path, const TriangleMesh& m);

// Fills in smooth per-vertex normals from the face normals (area weighted).
void compute_vertex_normals(TriangleMesh& m);

}  // namespace sltwin::mesh
