#include "state.hpp"

#include <pinocchio/algorithm/centroidal.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/rnea.hpp>

namespace etsc {

void State::resize(int nv) {
  if (q.size() == nv + 1) return;
  q.resize(nv + 1);
  v.resize(nv);
  xi.resize(nv);
  M.resize(nv, nv);
  X.resize(nv, nv);
  X_inv.resize(nv, nv);
  M_xi.resize(nv, nv);
  M_xi_dot.resize(nv, nv);
  C_xi.resize(nv);
  g_xi.setZero(nv);
  task_drift.resize(M_TASK);
  J_xi.resize(M_TASK, nv);
  J_xi_dot.resize(M_TASK, nv);
  C.resize(nv, nv);
  J_stack.resize(2 * M_TASK, nv);
  X_dot_top.resize(6, nv);
  Y.resize(6, nv);
  H.resize(nv, nv);
  J6.resize(6, nv);
}

void compute_state(const RobotModel &robot, pinocchio::Data &data, const Vec &q, const Vec &v,
                   bool inertia_rate, State &s) {
  const pinocchio::Model &model = robot.model;
  const int nv = model.nv;
  const double m = robot.total_mass;
  s.resize(nv);
  s.q = q;
  s.v = v;

  // ---- pinocchio: M, C, J, J̇, A_G, Ȧ_G, frame placements (the order of state.py).
  pinocchio::crba(model, data, s.q);
  s.M = data.M.triangularView<Eigen::Upper>();
  s.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose();
  pinocchio::computeCoriolisMatrix(model, data, s.q, s.v);
  s.C = data.C;
  pinocchio::computeCentroidalMapTimeVariation(model, data, s.q, s.v);
  pinocchio::updateFramePlacements(model, data);
  s.p_G = data.com[0];
  const auto LWA = pinocchio::LOCAL_WORLD_ALIGNED;
  for (int k = 0; k < 2; ++k) {
    s.J6.setZero();
    pinocchio::getFrameJacobian(model, data, robot.feet[k], LWA, s.J6);
    s.J_stack.middleRows(6 * k, 6) = s.J6;
    s.J6.setZero();
    pinocchio::getFrameJacobian(model, data, robot.hands[k], LWA, s.J6);
    s.J_stack.middleRows(12 + 3 * k, 3) = s.J6.topRows(3);
    s.J6.setZero();
    pinocchio::getFrameJacobianTimeVariation(model, data, robot.feet[k], LWA, s.J6);
    s.J_stack.middleRows(M_TASK + 6 * k, 6) = s.J6;
    s.J6.setZero();
    pinocchio::getFrameJacobianTimeVariation(model, data, robot.hands[k], LWA, s.J6);
    s.J_stack.middleRows(M_TASK + 12 + 3 * k, 3) = s.J6.topRows(3);
  }
  for (int k = 0; k < 2; ++k) {
    s.foot_poses[k] = data.oMf[robot.feet[k]];
    s.hand_positions[k] = data.oMf[robot.hands[k]].translation();
  }

  // ---- ξ-coordinates: X, X^-1 in closed form, Y = X^-1 Ẋ X^-1 (rows 0:6).
  s.R_B = Eigen::Quaterniond(q[6], q[3], q[4], q[5]).normalized().toRotationMatrix();
  const Eigen::Matrix3d Rt = s.R_B.transpose();
  s.X.setIdentity();
  s.X.topRows(3) = data.Ag.topRows(3) * (1.0 / m);  // J_G
  s.X.block<3, 3>(3, 3) = s.R_B;
  const auto J_G = s.X.topRows(3);
  s.X_inv.setIdentity();
  const Eigen::Matrix<double, 3, Eigen::Dynamic> RtJ = Rt * J_G;
  s.X_inv.block(0, 6, 3, nv - 6) = -RtJ.rightCols(nv - 6);
  s.X_inv.block<3, 3>(0, 3) = -(RtJ.middleCols<3>(3) * Rt);
  s.X_inv.block<3, 3>(0, 0) = Rt;
  s.X_inv.block<3, 3>(3, 3) = Rt;
  s.xi.noalias() = s.X * s.v;
  // X^-1 = [[A], [0, E_n]] with A its top 6 rows, so B X^-1 = B[:, :6] A + [0, B[:, 6:]] and
  // X^-T B = A^T B[:6] + [0; B[6:]]: the products below cost 6 columns instead of nv.
  const int n = nv - 6;
  const auto A = s.X_inv.topRows(6);
  auto times_X_inv = [&](const auto &B, Mat &out) {
    out.noalias() = B.leftCols(6) * A;
    out.rightCols(n) += B.rightCols(n);
  };
  auto X_inv_t_times = [&](const auto &B, Mat &out) {
    out.noalias() = A.transpose() * B.topRows(6);
    out.bottomRows(n) += B.bottomRows(n);
  };
  const double w0 = v[3], w1 = v[4], w2 = v[5];
  Eigen::Matrix3d W;
  W << 0.0, -w2, w1, w2, 0.0, -w0, -w1, w0, 0.0;
  s.X_dot_top.setZero();
  s.X_dot_top.topRows(3) = data.dAg.topRows(3) * (1.0 / m);  // J̇_G
  s.X_dot_top.block<3, 3>(3, 3) = s.R_B * W;
  Mat XdXi;
  times_X_inv(s.X_dot_top, XdXi);
  s.Y.noalias() = s.X_inv.topLeftCorner(6, 6) * XdXi;
  const Eigen::Vector3d a_G_drift = s.X_dot_top.topRows(3) * s.v;

  Mat MXi;
  times_X_inv(s.M, MXi);
  X_inv_t_times(MXi, s.M_xi);
  const Vec Cv = s.C * s.v;
  s.C_xi.noalias() = A.transpose() * Cv.head(6);
  s.C_xi.tail(n) += Cv.tail(n);
  s.C_xi.head<3>() -= m * a_G_drift;
  times_X_inv(s.J_stack.topRows(M_TASK), s.J_xi);
  times_X_inv(s.J_stack.bottomRows(M_TASK), s.J_xi_dot);
  s.J_xi_dot.noalias() -= s.J_stack.topLeftCorner(M_TASK, 6) * s.Y;
  s.has_M_xi_dot = inertia_rate;
  if (inertia_rate) {
    Mat H0;
    times_X_inv(s.C, H0);
    H0.noalias() -= s.M.leftCols(6) * s.Y;
    X_inv_t_times(H0, s.H);
    s.M_xi_dot = s.H + s.H.transpose();
  }
  s.g_xi.setZero();
  s.g_xi.head<3>() = -m * model.gravity.linear();
  s.task_drift.noalias() = s.J_xi_dot * s.xi;
  for (int k = 0; k < 2; ++k) {
    const Eigen::Matrix3d &R = s.foot_poses[k].rotation();
    s.contact_world[k] = robot.corners * R.transpose();
    s.contact_world[k].rowwise() += s.foot_poses[k].translation().transpose();
  }
}

}  // namespace etsc
