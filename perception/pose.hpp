#pragma once
// Rigid transforms and the naming rule used throughout thorgrasp.
//
// T_a_b maps coordinates in frame b to frame a: p_a = T_a_b * p_b. Units are metres and radians.

#include <Eigen/Geometry>
#include <vector>

namespace thorgrasp::perception {

using Pose = Eigen::Isometry3d;  ///< a rigid transform T_a_b

/// Geodesic angle between two rotations (rad, in [0, pi]).
inline double rotation_angle_rad(const Eigen::Matrix3d& R_a, const Eigen::Matrix3d& R_b) {
  const Eigen::AngleAxisd aa(R_a.transpose() * R_b);
  return std::abs(aa.angle());
}

/// The 24 rotations that map a box's axes onto its axes: the signed permutation matrices with
/// determinant +1. R(perm[c], c) = +-1 maps box axis c onto axis perm[c]; the order is fixed
/// (permutations in lexicographic order, then the sign patterns), the identity first. T and T * R
/// describe boxes with the same faces. Header-only Eigen, so that grasp/ uses the same definition.
inline std::vector<Eigen::Matrix3d> box_rotations() {
  std::vector<Eigen::Matrix3d> out;
  const int permutations[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (const auto& perm : permutations) {
    for (int signs = 0; signs < 8; ++signs) {
      Eigen::Matrix3d R = Eigen::Matrix3d::Zero();
      for (int c = 0; c < 3; ++c) R(perm[c], c) = (signs >> c) & 1 ? -1.0 : 1.0;
      if (R.determinant() > 0.0) out.push_back(R);
    }
  }
  return out;
}

}  // namespace thorgrasp::perception
