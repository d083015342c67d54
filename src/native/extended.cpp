#include "extended.hpp"

#include <stdexcept>

namespace etsc {

void extended_space(const RobotModel &robot, const State &s, Weighting kind, Space &sp) {
  const int nv = robot.nv(), n = robot.n(), m = M_TASK, r = robot.r();
  const auto &p = robot.posture;
  sp.kind = kind;
  const auto J = s.J_xi.rightCols(n);

  // Ĵ_T^+ = Q R^-T through the Cholesky factor of Ĵ_T Ĵ_T^T = R^T R = L L^T, by triangular
  // solves (no inverse): Q^T = L^-1 Ĵ_T, Ĵ_T^+ = K = (L^-T Q^T)^T.
  sp.JJt.setZero(m, m);
  sp.JJt.selfadjointView<Eigen::Lower>().rankUpdate(J);
  sp.JJt_llt.compute(sp.JJt);
  if (sp.JJt_llt.info() != Eigen::Success) {
    throw LinAlgError("Ĵ_T Ĵ_T^T is singular (Cholesky failed)");
  }
  sp.QT = J;
  sp.JJt_llt.matrixL().solveInPlace(sp.QT);
  sp.Q = sp.QT.transpose();
  sp.KT = sp.QT;
  sp.JJt_llt.matrixU().solveInPlace(sp.KT);
  sp.K = sp.KT.transpose();
  // V̂ = Y R_Y^-1 with Y = E_p - Q Q_p^T and R_Y the Cholesky factor of Y_p.
  sp.QTp.resize(m, r);
  for (int j = 0; j < r; ++j) sp.QTp.col(j) = sp.QT.col(p[j]);
  sp.Y.resize(n, r);
  sp.Y.noalias() = -sp.Q * sp.QTp;
  for (int j = 0; j < r; ++j) sp.Y(p[j], j) += 1.0;
  sp.Yp.resize(r, r);
  for (int j = 0; j < r; ++j) sp.Yp.row(j) = sp.Y.row(p[j]);
  sp.Yp_llt.compute(sp.Yp);
  if (sp.Yp_llt.info() != Eigen::Success) {
    throw LinAlgError("the projected posture columns are dependent (Cholesky failed)");
  }
  sp.R_Y_inv.setIdentity(r, r);
  sp.Yp_llt.matrixU().solveInPlace(sp.R_Y_inv);
  sp.V_hat.resize(n, r);
  sp.V_hat.noalias() = sp.Y * sp.R_Y_inv.triangularView<Eigen::Upper>();
  // V̂^T [M_21, M_22] as (M_xi[:, 6:] V̂)^T, Λ_NN = V̂^T M_22 V̂.
  sp.VtN.resize(r, nv);
  sp.VtN.transpose().noalias() = s.M_xi.rightCols(n) * sp.V_hat;
  sp.Lambda_NN.resize(r, r);
  sp.Lambda_NN.noalias() = sp.VtN.rightCols(n) * sp.V_hat;
  sp.Lambda_llt.compute(sp.Lambda_NN);
  if (sp.Lambda_llt.info() != Eigen::Success) {
    throw LinAlgError("V̂^T M_22 V̂ is not positive definite");
  }

  sp.J_N.resize(r, nv);
  sp.J_sharp.resize(n, m);
  if (kind == Weighting::kdc) {
    sp.J_N.leftCols(6).setZero();
    sp.J_N.rightCols(n) = sp.V_hat.transpose();
    sp.J_sharp = sp.K;
  } else {
    sp.J_N = sp.VtN;
    sp.Lambda_llt.solveInPlace(sp.J_N);
    sp.JNK.resize(r, m);
    sp.JNK.noalias() = sp.J_N.rightCols(n) * sp.K;
    sp.J_sharp = sp.K;
    sp.J_sharp.noalias() -= sp.V_hat * sp.JNK;
  }

  // (7) and (8) by blocks; T_E^-1 [6:, :6] = -Ĵ_T^# Q_T^T - V̂ Q_N^T.
  sp.T_E.resize(nv, nv);
  sp.T_E.topRows(6).setIdentity();
  sp.T_E.middleRows(6, m) = s.J_xi;
  sp.T_E.bottomRows(r) = sp.J_N;
  sp.T_E_inv.resize(nv, nv);
  sp.T_E_inv.topRows(6).setIdentity();
  auto base = sp.T_E_inv.bottomLeftCorner(n, 6);
  base.noalias() = -sp.J_sharp * s.J_xi.leftCols(6);
  base.noalias() -= sp.V_hat * sp.J_N.leftCols(6);
  sp.T_E_inv.block(6, 6, n, m) = sp.J_sharp;
  sp.T_E_inv.block(6, 6 + m, n, r) = sp.V_hat;
  sp.xdot_E.resize(nv);
  sp.xdot_E.head(6) = s.xi.head(6);
  sp.xdot_E.segment(6, m).noalias() = s.J_xi * s.xi;
  sp.xdot_E.tail(r).noalias() = sp.J_N * s.xi;

  // Null rows of Ṫ_E ξ: d/dt V̂ = -Ĵ_T^+ d(Ĵ_T) V̂ + V̂ (U - U^T),
  // U = strict_upper(R_Y^-T [Ĵ_T^+ d(Ĵ_T) V̂]_p).
  sp.JdV.resize(m, r);
  sp.JdV.noalias() = s.J_xi_dot.rightCols(n) * sp.V_hat;
  sp.KJV.resize(n, r);
  sp.KJV.noalias() = sp.K * sp.JdV;
  sp.KJVp.resize(r, r);
  for (int j = 0; j < r; ++j) sp.KJVp.row(j) = sp.KJV.row(p[j]);
  sp.U.resize(r, r);
  sp.U.noalias() = sp.R_Y_inv.transpose() * sp.KJVp;
  sp.U.triangularView<Eigen::Lower>().setZero();
  sp.skew = sp.U - sp.U.transpose();
  sp.V_hat_dot.resize(n, r);
  sp.V_hat_dot.noalias() = sp.V_hat * sp.skew;
  sp.V_hat_dot -= sp.KJV;
  sp.T_E_dot_xi.resize(nv);
  sp.T_E_dot_xi.head(6).setZero();
  sp.T_E_dot_xi.segment(6, m) = s.task_drift;
  if (kind == Weighting::kdc) {
    sp.T_E_dot_xi.tail(r).noalias() = sp.V_hat_dot.transpose() * s.xi.tail(n);
  } else {
    if (!s.has_M_xi_dot) throw std::logic_error("the IDC null rate needs Ṁ_xi");
    sp.xdot_N = sp.xdot_E.tail(r);
    sp.xi_t = s.xi;
    sp.xi_t.tail(n).noalias() -= sp.V_hat * sp.xdot_N;
    sp.Mxt.noalias() = s.M_xi.bottomRows(n) * sp.xi_t;
    sp.Mdxt.noalias() = s.M_xi_dot.bottomRows(n) * sp.xi_t;
    sp.Vdx.noalias() = sp.V_hat_dot * sp.xdot_N;
    auto rhs = sp.T_E_dot_xi.tail(r);
    rhs.noalias() = sp.V_hat_dot.transpose() * sp.Mxt;
    rhs.noalias() += sp.V_hat.transpose() * sp.Mdxt;
    rhs.noalias() -= sp.VtN.rightCols(n) * sp.Vdx;
    sp.Lambda_llt.solveInPlace(rhs);
  }
}

}  // namespace etsc
