#include "state.hpp"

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
  MXi.resize(nv, nv);
  H0.resize(nv, nv);
  XdXi.resize(6, nv);
  A_t.resize(nv, 3);
  Cv.resize(nv);
}

namespace {

// The top six rows of X^-1, of Ẋ and of Y = X^-1 Ẋ X^-1 all have the form T = [[P], [0, S, 0]]
// (P 3 x nv, S 3 x 3 in columns 3:6): the products below with such a T (or with
// X^-1 = T + [0, E_n] in its last n rows and columns) cost 3 columns of B per column instead of
// nv, and no temporaries.
enum class Op { set, add, sub };

template <Op op, typename Dst, typename Src>
inline void apply(Dst &&dst, const Src &src) {
  if constexpr (op == Op::set) {
    dst.noalias() = src;
  } else if constexpr (op == Op::add) {
    dst.noalias() += src;
  } else {
    dst.noalias() -= src;
  }
}

// out op= B[:, :6] T, and with `tail` also out[:, 6:] op= B[:, 6:] (then T + [0, E_n] = X^-1).
template <Op op, bool tail>
void times_top(const Eigen::Ref<const Mat> &B, const Eigen::Ref<const Mat> &P,
               const Eigen::Matrix3d &S, Eigen::Ref<Mat> out) {
  const Eigen::Index nv = P.cols();
  const auto b0 = B.col(0), b1 = B.col(1), b2 = B.col(2), b3 = B.col(3), b4 = B.col(4),
             b5 = B.col(5);
  for (Eigen::Index j = 0; j < 3; ++j) {
    apply<op>(out.col(j), b0 * P(0, j) + b1 * P(1, j) + b2 * P(2, j));
  }
  for (Eigen::Index j = 3; j < 6; ++j) {
    apply<op>(out.col(j), b0 * P(0, j) + b1 * P(1, j) + b2 * P(2, j) + b3 * S(0, j - 3) +
                              b4 * S(1, j - 3) + b5 * S(2, j - 3));
  }
  for (Eigen::Index j = 6; j < nv; ++j) {
    if constexpr (tail) {
      apply<op>(out.col(j), B.col(j) + (b0 * P(0, j) + b1 * P(1, j) + b2 * P(2, j)));
    } else {
      apply<op>(out.col(j), b0 * P(0, j) + b1 * P(1, j) + b2 * P(2, j));
    }
  }
}

// out = X^-T B = T^T B[:6] + [0; B[6:]] with T the top rows of X^-1, P_t = P^T (nv x 3).
void X_inv_t_times(const Eigen::Ref<const Mat> &B, const Mat &P_t, const Eigen::Matrix3d &S,
                   Eigen::Ref<Mat> out) {
  const Eigen::Index n = B.rows() - 6;
  const auto p0 = P_t.col(0), p1 = P_t.col(1), p2 = P_t.col(2);
  const Eigen::Matrix3d S_t = S.transpose();
  for (Eigen::Index c = 0; c < B.cols(); ++c) {
    const auto b = B.col(c);
    auto o = out.col(c);
    o.noalias() = p0 * b[0] + p1 * b[1] + p2 * b[2];
    o.segment<3>(3).noalias() += S_t * b.segment<3>(3);
    o.tail(n) += b.tail(n);
  }
}

// J_G = A_G[:3] / m̄ and J̇_G = Ȧ_G[:3] / m̄ (linear rows of the centroidal map and its rate,
// which do not depend on the point the map is expressed at) and p_G from what
// computeCoriolisMatrix leaves in `data`: the subtree composite inertias oYcrb[i] (world),
// the joint Jacobian J and its rate dJ = ov × J (world), A_G's linear rows in data.Ag, and the
// link momenta oh[i]. Column j of joint i: Ȧ_G = Ẏ_i J_j + Y_i dJ_j with Y_i the composite
// inertia of i's subtree, whose rate on a motion (ν, ω) has the linear part -p_i × ω, p_i the
// subtree's linear momentum. Same as computeCentroidalMapTimeVariation's linear rows, without
// its pass.
void centroidal_linear(const pinocchio::Model &model, const pinocchio::Data &data, double m,
                       std::vector<Eigen::Vector3d> &p_sub, Eigen::Ref<Mat> J_G,
                       Eigen::Ref<Mat> J_G_dot, Eigen::Vector3d &p_G) {
  const int nj = model.njoints;
  p_sub.assign(nj, Eigen::Vector3d::Zero());
  pinocchio::Inertia Y0 = pinocchio::Inertia::Zero();
  for (int i = nj - 1; i > 0; --i) {
    p_sub[i] += data.oh[i].linear();
    const int parent = static_cast<int>(model.parents[i]);
    if (parent > 0) {
      p_sub[parent] += p_sub[i];
    } else {
      Y0 += data.oYcrb[i];
    }
  }
  p_G = Y0.lever();
  const double inv_m = 1.0 / m;
  J_G = data.Ag.topRows(3) * inv_m;
  for (int i = 1; i < nj; ++i) {
    const auto &Y = data.oYcrb[i];
    const double mi = Y.mass();
    const Eigen::Vector3d &c = Y.lever();
    const Eigen::Vector3d &p = p_sub[i];
    const int j0 = model.joints[i].idx_v(), nvi = model.joints[i].nv();
    for (int j = j0; j < j0 + nvi; ++j) {
      const auto dJ = data.dJ.col(j);
      const Eigen::Vector3d w = data.J.col(j).tail<3>();
      const Eigen::Vector3d dw = dJ.tail<3>();
      J_G_dot.col(j) = (mi * (dJ.head<3>() - c.cross(dw)) - p.cross(w)) * inv_m;
    }
  }
}

// M from what computeCoriolisMatrix leaves in `data`: its backward pass fills data.Ag with
// the columns Y_i J_j of the world-convention CRBA (Y_i the composite inertia of joint i's
// subtree), so M's upper rows of joint i are J_i^T Ag over the subtree's columns, as
// pinocchio's crba with Convention::WORLD computes them (the same products), without its pass.
void crba_world(const pinocchio::Model &model, const pinocchio::Data &data, Mat &M) {
  M.setZero();
  for (int i = 1; i < model.njoints; ++i) {
    const int j0 = model.joints[i].idx_v(), nvi = model.joints[i].nv(),
              nsub = data.nvSubtree[i];
    M.block(j0, j0, nvi, nsub).noalias() =
        data.J.middleCols(j0, nvi).transpose() * data.Ag.middleCols(j0, nsub);
  }
  M.triangularView<Eigen::StrictlyLower>() = M.transpose();
  // The rotor inertias, as crba adds them (a described robot's armature; the paper robot has
  // none, and its M stays bit for bit what it was).
  if ((model.armature.array() != 0.0).any()) M.diagonal() += model.armature;
}

}  // namespace

void compute_state(const RobotModel &robot, pinocchio::Data &data, const Vec &q, const Vec &v,
                   bool inertia_rate, State &s) {
  const pinocchio::Model &model = robot.model;
  const int nv = model.nv, n = nv - 6;
  const double m = robot.total_mass;
  s.resize(nv);
  s.q = q;
  s.v = v;

  // ---- pinocchio: one pass, computeCoriolisMatrix: C, the joint placements, the joint
  // Jacobians J, J̇ (world), and what M (crba_world) and J_G, J̇_G, p_G (centroidal_linear)
  // follow from.
  pinocchio::computeCoriolisMatrix(model, data, s.q, s.v);
  s.C = data.C;
  crba_world(model, data, s.M);
  auto X_G = s.X.topRows(3);
  auto X_dot_G = s.X_dot_top.topRows(3);
  centroidal_linear(model, data, m, s.p_sub, X_G, X_dot_G, s.p_G);
  const auto LWA = pinocchio::LOCAL_WORLD_ALIGNED;
  s.J_stack.setZero();
  // The frame Jacobians (getFrameJacobianTimeVariation also sets data.oMf of its frame).
  for (int k = 0; k < 2; ++k) {
    pinocchio::getFrameJacobian(model, data, robot.feet[k], LWA, s.J_stack.middleRows<6>(6 * k));
    pinocchio::getFrameJacobianTimeVariation(model, data, robot.feet[k], LWA,
                                             s.J_stack.middleRows<6>(M_TASK + 6 * k));
    s.J6.setZero();
    pinocchio::getFrameJacobian(model, data, robot.hands[k], LWA, s.J6);
    s.J_stack.middleRows<3>(12 + 3 * k) = s.J6.topRows<3>();
    s.J6.setZero();
    pinocchio::getFrameJacobianTimeVariation(model, data, robot.hands[k], LWA, s.J6);
    s.J_stack.middleRows<3>(M_TASK + 12 + 3 * k) = s.J6.topRows<3>();
  }
  for (int k = 0; k < 2; ++k) {
    s.foot_poses[k] = data.oMf[robot.feet[k]];
    s.hand_positions[k] = data.oMf[robot.hands[k]].translation();
  }

  // ---- ξ-coordinates: X, X^-1 in closed form, Y = X^-1 Ẋ X^-1 (rows 0:6).
  s.R_B = Eigen::Quaterniond(q[6], q[3], q[4], q[5]).normalized().toRotationMatrix();
  const Eigen::Matrix3d Rt = s.R_B.transpose();
  s.X.bottomRows(nv - 3).setZero();
  s.X.bottomRightCorner(nv - 3, nv - 3).setIdentity();
  s.X.block<3, 3>(3, 3) = s.R_B;
  const auto J_G = s.X.topRows(3);
  s.X_inv.setIdentity();
  s.X_inv.topRows(3).noalias() = -Rt * J_G;
  s.X_inv.block<3, 3>(0, 3) = (s.X_inv.block<3, 3>(0, 3) * Rt).eval();
  s.X_inv.block<3, 3>(0, 0) = Rt;
  s.X_inv.block<3, 3>(3, 3) = Rt;
  s.xi.head<3>().noalias() = J_G * s.v;
  s.xi.segment<3>(3).noalias() = s.R_B * s.v.segment<3>(3);
  s.xi.tail(n) = s.v.tail(n);
  const auto P = s.X_inv.topRows(3);  // X^-1 = [[P], [0, R^T, 0], [0, 0, E_n]]
  s.A_t = P.transpose();
  const double w0 = v[3], w1 = v[4], w2 = v[5];
  Eigen::Matrix3d W;
  W << 0.0, -w2, w1, w2, 0.0, -w0, -w1, w0, 0.0;
  // Ẋ = [[J̇_G], [0, R W, 0], 0] (its top rows in X_dot_top).
  const Eigen::Matrix3d RW = s.R_B * W;
  s.X_dot_top.bottomRows(3).setZero();
  s.X_dot_top.block<3, 3>(3, 3) = RW;
  // Ẋ X^-1: rows 0:3 J̇_G X^-1, rows 3:6 [0, R W R^T, 0].
  times_top<Op::set, true>(s.X_dot_top.topRows(3), P, Rt, s.XdXi.topRows(3));
  s.XdXi.bottomRows(3).setZero();
  s.XdXi.block<3, 3>(3, 3).noalias() = RW * Rt;
  // Y = X^-1[:6, :6] (Ẋ X^-1)[:6]: rows 0:3 R^T (Ẋ X^-1)[:3] + P[:, 3:6] R W R^T (the latter
  // at columns 3:6), rows 3:6 [0, R^T R W R^T, 0].
  s.Y.topRows(3).noalias() = Rt * s.XdXi.topRows(3);
  s.Y.block<3, 3>(0, 3).noalias() += P.middleCols<3>(3) * s.XdXi.block<3, 3>(3, 3);
  s.Y.bottomRows(3).setZero();
  s.Y.block<3, 3>(3, 3).noalias() = Rt * s.XdXi.block<3, 3>(3, 3);
  const Eigen::Matrix3d Y_S = s.Y.block<3, 3>(3, 3);
  const auto Y_P = s.Y.topRows(3);
  const Eigen::Vector3d a_G_drift = s.X_dot_top.topRows(3) * s.v;

  // M_xi = X^-T (M X^-1).
  times_top<Op::set, true>(s.M, P, Rt, s.MXi);
  X_inv_t_times(s.MXi, s.A_t, Rt, s.M_xi);
  s.Cv.noalias() = s.C * s.v;
  s.C_xi.noalias() = s.A_t * s.Cv.head<3>();
  s.C_xi.segment<3>(3).noalias() += s.R_B * s.Cv.segment<3>(3);
  s.C_xi.tail(n) += s.Cv.tail(n);
  s.C_xi.head<3>() -= m * a_G_drift;
  times_top<Op::set, true>(s.J_stack.topRows(M_TASK), P, Rt, s.J_xi);
  times_top<Op::set, true>(s.J_stack.bottomRows(M_TASK), P, Rt, s.J_xi_dot);
  times_top<Op::sub, false>(s.J_stack.topRows(M_TASK), Y_P, Y_S, s.J_xi_dot);
  s.has_M_xi_dot = inertia_rate;
  if (inertia_rate) {
    times_top<Op::set, true>(s.C, P, Rt, s.H0);
    times_top<Op::sub, false>(s.M, Y_P, Y_S, s.H0);
    X_inv_t_times(s.H0, s.A_t, Rt, s.H);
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
