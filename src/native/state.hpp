// The per-tick dynamics state in the paper's ξ = (ṗ_G, ω_B, q̇): the C++ twin of
// etsc_gym/dynamics/state.py compute_state (the same quantities to round-off; one pinocchio
// pass instead of three: M, J_G, J̇_G and p_G come from what the Coriolis pass leaves in Data,
// and the products with X^-1 use its block structure).
#pragma once

#include <pinocchio/spatial.hpp>

#include "model.hpp"

namespace etsc {

struct State {
  Vec q, v, xi;
  Eigen::Matrix3d R_B;
  Eigen::Vector3d p_G;
  Mat M, X, X_inv, M_xi, M_xi_dot;  // M_xi_dot only with inertia_rate
  Vec C_xi, g_xi, task_drift;
  Mat J_xi, J_xi_dot;               // (18, nv)
  std::array<pinocchio::SE3, 2> foot_poses;
  std::array<Eigen::Vector3d, 2> hand_positions;
  std::array<Corners, 2> contact_world;  // sole corners in world axes [m]
  bool has_M_xi_dot = false;
  // scratch
  Mat H;  // the Coriolis matrix of (1) in ξ, X^-T (C X^-1 - M X^-1 Ẋ X^-1) (with Ṁ_xi)
  Mat C, J_stack, X_dot_top, Y, J6;
  Mat MXi, H0, XdXi, A_t;  // M X^-1, C X^-1 - M X^-1 Ẋ X^-1, Ẋ X^-1 (rows 0:6), X^-1[:3]^T
  Vec Cv;
  std::vector<Eigen::Vector3d> p_sub;  // linear momentum of each joint's subtree [kg m/s]
  void resize(int nv);
};

// compute_state of state.py for pinocchio (q, v); `data` is scratch.
void compute_state(const RobotModel &robot, pinocchio::Data &data, const Vec &q, const Vec &v,
                   bool inertia_rate, State &s);

}  // namespace etsc
