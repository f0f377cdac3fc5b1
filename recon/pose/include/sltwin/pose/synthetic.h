// Synthetic scans of a known mesh, for tests and benchmarks of pose refinement: what a camera
// at the scene origin sees of the mesh placed at scene_from_model, with Gaussian point noise.
#pragma once
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "sltwin/core/transform.h"
#include "sltwin/mesh/mesh.h"

namespace sltwin::pose {

// The faces turned toward the origin (back-face culling, no occlusion test), sampled
// area-weighted at spacing_m independently of any model sampling (seeded by `seed`), moved to
// the scene frame, plus isotropic Gaussian noise of noise_m per axis. Deterministic.
std::vector<Eigen::Vector3d> synthetic_scan(const mesh::TriangleMesh& m, const Pose& scene_from_model,
                                            double spacing_m, double noise_m, std::uint64_t seed);

}  // namespace sltwin::pose
