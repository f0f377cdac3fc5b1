#include <cmath>

#include "sltwin/mesh/mesh.h"

namespace sltwin::mesh {

void TriangleMesh::append(const TriangleMesh& o) {
  const int base = int(positions.size());
  positions.insert(positions.end(), o.positions.begin(), o.positions.end());
  normals.insert(normals.end(), o.normals.begin(), o.normals.end());
  for (const auto& t : o.triangles) triangles.push_back(t + Eigen::Vector3i::Constant(base));
}

void TriangleMesh::transform(const Pose& T) {
  const Eigen::Matrix3d R = T.linear();
  for (auto& p : positions) p = (T * p.cast<double>()).cast<float>();
  for (auto& n : normals) n = (R * n.cast<double>()).normalized().cast<float>();
}

double TriangleMesh::area() const {
  double a = 0;
  for (const auto& t : triangles)
    a += 0.5 * (positions[t[1]] - positions[t[0]]).cross(positions[t[2]] - positions[t[0]]).norm();
  return a;
}

void compute_vertex_normals(TriangleMesh& m) {
  m.normals.assign(m.positions.size(), Eigen::Vector3f::Zero());
  for (const auto& t : m.triangles) {
    const Eigen::Vector3f n =
        (m.positions[t[1]] - m.positions[t[0]]).cross(m.positions[t[2]] - m.positions[t[0]]);
    for (int k = 0; k < 3; ++k) m.normals[t[k]] += n;
  }
  for (auto& n : m.normals) n.normalize();
}

namespace {
// A flat quad with its own vertices (sharp edges), normal n, corners in order.
void add_quad(TriangleMesh& m, const Eigen::Vector3f& a, const Eigen::Vector3f& b,
              const Eigen::Vector3f& c, const Eigen::Vector3f& d) {
  const int base = int(m.positions.size());
  const Eigen::Vector3f n = (b - a).cross(c - a).normalized();
  for (const auto& p : {a, b, c, d}) {
    m.positions.push_back(p);
    m.normals.push_back(n);
  }
  m.triangles.emplace_back(base, base + 1, base + 2);
  m.triangles.emplace_back(base, base + 2, base + 3);
}
void add_tri(TriangleMesh& m, const Eigen::Vector3f& a, const Eigen::Vector3f& b,
             const Eigen::Vector3f& c) {
  const int base = int(m.positions.size());
  const Eigen::Vector3f n = (b - a).cross(c - a).normalized();
  for (const auto& p : {a, b, c}) {
    m.positions.push_back(p);
    m.normals.push_back(n);
  }
  m.triangles.emplace_back(base, base + 1, base + 2);
}
}  // namespace

// The plane faces -z, i.e. toward a camera at the origin looking along +z when the plane
// sits at positive z with identity rotation.
TriangleMesh make_plane(double sx, double sy) {
  TriangleMesh m;
  const float x = float(sx / 2), y = float(sy / 2);
  add_quad(m, {-x, -y, 0}, {-x, y, 0}, {x, y, 0}, {x, -y, 0});
  return m;
}

TriangleMesh make_box(const Eigen::Vector3d& s) {
  TriangleMesh m;
  const float x = float(s.x() / 2), y = float(s.y() / 2), z = float(s.z() / 2);
  // Outward normals (counter-clockwise seen from outside).
  add_quad(m, {-x, -y, -z}, {-x, y, -z}, {x, y, -z}, {x, -y, -z});  // -z
  add_quad(m, {-x, -y, z}, {x, -y, z}, {x, y, z}, {-x, y, z});      // +z
  add_quad(m, {-x, -y, -z}, {-x, -y, z}, {-x, y, z}, {-x, y, -z});  // -x
  add_quad(m, {x, -y, -z}, {x, y, -z}, {x, y, z}, {x, -y, z});      // +x
  add_quad(m, {-x, -y, -z}, {x, -y, -z}, {x, -y, z}, {-x, -y, z});  // -y
  add_quad(m, {-x, y, -z}, {-x, y, z}, {x, y, z}, {x, y, -z});      // +y
  return m;
}

TriangleMesh make_sphere(double r, int seg) {
  TriangleMesh m;
  const int rings = seg / 2;
  for (int i = 0; i <= rings; ++i) {
    const double th = M_PI * i / rings;
    for (int j = 0; j <= seg; ++j) {
      const double ph = 2 * M_PI * j / seg;
      const Eigen::Vector3f n(float(std::sin(th) * std::cos(ph)), float(std::sin(th) * std::sin(ph)),
                              float(std::cos(th)));
      m.positions.push_back(n * float(r));
      m.normals.push_back(n);
    }
  }
  const int row = seg + 1;
  for (int i = 0; i < rings; ++i)
    for (int j = 0; j < seg; ++j) {
      const int a = i * row + j, b = a + 1, c = a + row, d = c + 1;
      if (i > 0) m.triangles.emplace_back(a, c, b);
      if (i < rings - 1) m.triangles.emplace_back(b, c, d);
    }
  return m;
}

TriangleMesh make_ring(double ro, double ri, double h, int seg) {
  TriangleMesh m;
  const int base = 0;
  (void)base;
  for (int j = 0; j < seg; ++j) {
    const double a0 = 2 * M_PI * j / seg, a1 = 2 * M_PI * (j + 1) / seg;
    const Eigen::Vector3f d0(float(std::cos(a0)), float(std::sin(a0)), 0);
    const Eigen::Vector3f d1(float(std::cos(a1)), float(std::sin(a1)), 0);
    const Eigen::Vector3f z(0, 0, float(h));
    // Outer wall, smooth normals pointing out.
    {
      const int b = int(m.positions.size());
      m.positions.insert(m.positions.end(), {d0 * float(ro), d1 * float(ro), d1 * float(ro) + z, d0 * float(ro) + z});
      m.normals.insert(m.normals.end(), {d0, d1, d1, d0});
      m.triangles.emplace_back(b, b + 1, b + 2);
      m.triangles.emplace_back(b, b + 2, b + 3);
    }
    // Inner wall, normals pointing to the axis.
    {
      const int b = int(m.positions.size());
      m.positions.insert(m.positions.end(), {d0 * float(ri), d0 * float(ri) + z, d1 * float(ri) + z, d1 * float(ri)});
      m.normals.insert(m.normals.end(), {-d0, -d0, -d1, -d1});
      m.triangles.emplace_back(b, b + 1, b + 2);
      m.triangles.emplace_back(b, b + 2, b + 3);
    }
    // End caps (flat): z = 0 faces -z, z = h faces +z.
    add_quad(m, d0 * float(ri), d1 * float(ri), d1 * float(ro), d0 * float(ro));
    add_quad(m, d0 * float(ri) + z, d0 * float(ro) + z, d1 * float(ro) + z, d1 * float(ri) + z);
  }
  return m;
}

TriangleMesh make_pyramid(double b, double h) {
  TriangleMesh m;
  const float s = float(b / 2);
  const Eigen::Vector3f apex(0, 0, -float(h));
  const Eigen::Vector3f c[4] = {{-s, -s, 0}, {s, -s, 0}, {s, s, 0}, {-s, s, 0}};
  for (int i = 0; i < 4; ++i) add_tri(m, c[i], c[(i + 1) % 4], apex);
  add_quad(m, c[0], c[3], c[2], c[1]);  // base faces +z (away from the camera)
  return m;
}

}  // namespace sltwin::mesh
