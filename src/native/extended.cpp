#include "extended.hpp"

#include <stdexcept>

namespace etsc {

namespace {
// Upper Cholesky factor R (R^T R = A) and its inverse; false if A is not positive definite.
bool upper_cholesky_inverse(const Mat &A, Mat &R_inv) {
  Eigen::LLT<Mat> llt(A);
  if (llt.info() != Eigen::Success) return false;
  const Mat R = llt.matrixU();
  R_inv = Mat::Identity(A.rows(), A.cols());
  R.triangularView<Eigen::Upper>().solveInPlace(R_inv);
  R_inv.triangularView<Eigen::StrictlyLower>().setZero();
  return true;
}
}  // namespace

void extended_space(const RobotModel &robot, const State &s, Weighting kind, Space &sp) {
  const int nv = robot.nv(), n = robot.n(), m = M_TASK, r = robot.r();
  const auto &p = robot.posture;
  sp.kind = kind;
  const auto J = s.J_xi.rightCols(n);

  // Ĵ_T^+ = Q R^-T through the Cholesky factor of Ĵ_T Ĵ_T^T = R^T R.
  const Mat JJt = J * J.transpose();
  if (!upper_cholesky_inverse(JJt, sp.R_inv)) {
    throw LinAlgError("Ĵ_T Ĵ_T^T is singular (Cholesky failed)");
  }
  sp.Q.noalias() = J.transpose() * sp.R_inv;
  sp.K.noalias() = sp.Q * sp.R_inv.transpose();
  // V̂ = Y R_Y^-1 with Y = E_p - Q Q_p^T and R_Y the Cholesky factor of Y_p.
  sp.Y.resize(n, r);
  Mat Qp(r, m);
  for (int j = 0; j < r; ++j) Qp.row(j) = sp.Q.row(p[j]);
  sp.Y.noalias() = -sp.Q * Qp.transpose();
  for (int j = 0; j < r; ++j) sp.Y(p[j], j) += 1.0;
  Mat Yp(r, r);
  for (int j = 0; j < r; ++j) Yp.row(j) = sp.Y.row(p[j]);
  if (!upper_cholesky_inverse(Yp, sp.R_Y_inv)) {
    throw LinAlgError("the projected posture columns are dependent (Cholesky failed)");
  }
  sp.V_hat.noalias() = sp.Y * sp.R_Y_inv;
  // V̂^T [M_21, M_22] as (M_xi[:, 6:] V̂)^T, Λ_NN = V̂^T M_22 V̂.
  sp.VtN.noalias() = (s.M_xi.rightCols(n) * sp.V_hat).transpose();
  sp.Lambda_NN.noalias() = sp.VtN.rightCols(n) * sp.V_hat;
  sp.Lambda_llt.compute(sp.Lambda_NN);
  if (sp.Lambda_llt.info() != Eigen::Success) {
    throw LinAlgError("V̂^T M_22 V̂ is not positive definite");
  }

  sp.J_N.resize(r, nv);
  if (kind == Weighting::kdc) {
    sp.J_N.leftCols(6).setZero();
    sp.J_N.rightCols(n) = sp.V_hat.transpose();
    sp.J_sharp = sp.K;
  } else {
    sp.J_N = sp.Lambda_llt.solve(sp.VtN);
    const Mat JNK = sp.J_N.rightCols(n) * sp.K;
    sp.J_sharp = sp.K;
    sp.J_sharp.noalias() -= sp.V_hat * JNK;
  }

  // (7) and (8) by blocks; T_E^-1 [6:, :6] = -Ĵ_T^# Q_T^T - V̂ Q_N^T.
  sp.T_E.resize(nv, nv);
  sp.T_E.topRows(6).setIdentity();
  sp.T_E.middleRows(6, m) = s.J_xi;
  sp.T_E.bottomRows(r) = sp.J_N;
  sp.T_E_inv.resize(nv, nv);
  sp.T_E_inv.topRows(6).setIdentity();
  Mat base = sp.J_sharp * s.J_xi.leftCols(6);
  base.noalias() += sp.V_hat * sp.J_N.leftCols(6);
  sp.T_E_inv.bottomLeftCorner(n, 6) = -base;
  sp.T_E_inv.block(6, 6, n, m) = sp.J_sharp;
  sp.T_E_inv.block(6, 6 + m, n, r) = sp.V_hat;
  sp.xdot_E.noalias() = sp.T_E * s.xi;

  // Null rows of Ṫ_E ξ: d/dt V̂ = -Ĵ_T^+ d(Ĵ_T) V̂ + V̂ (U - U^T),
  // U = strict_upper(R_Y^-T [Ĵ_T^+ d(Ĵ_T) V̂]_p).
  const Mat JdV = s.J_xi_dot.rightCols(n) * sp.V_hat;
  sp.KJV.noalias() = sp.K * JdV;
  Mat KJVp(r, r);
  for (int j = 0; j < r; ++j) KJVp.row(j) = sp.KJV.row(p[j]);
  sp.U.noalias() = sp.R_Y_inv.transpose() * KJVp;
  sp.U.triangularView<Eigen::Lower>().setZero();
  const Mat skew = sp.U - sp.U.transpose();
  sp.V_hat_dot.noalias() = sp.V_hat * skew;
  sp.V_hat_dot -= sp.KJV;
  sp.T_E_dot_xi.resize(nv);
  sp.T_E_dot_xi.head(6).setZero();
  sp.T_E_dot_xi.segment(6, m) = s.task_drift;
  if (kind == Weighting::kdc) {
    sp.T_E_dot_xi.tail(r).noalias() = sp.V_hat_dot.transpose() * s.xi.tail(n);
  } else {
    if (!s.has_M_xi_dot) throw std::logic_error("the IDC null rate needs Ṁ_xi");
    const Vec xdot_N = sp.xdot_E.tail(r);
    Vec xi_t = s.xi;
    xi_t.tail(n).noalias() -= sp.V_hat * xdot_N;
    const Vec Mxt = s.M_xi.bottomRows(n) * xi_t;
    const Vec Mdxt = s.M_xi_dot.bottomRows(n) * xi_t;
    const Vec Vdx = sp.V_hat_dot * xdot_N;
    Vec rhs = sp.V_hat_dot.transpose() * Mxt;
    rhs.noalias() += sp.V_hat.transpose() * Mdxt;
    rhs.noalias() -= sp.VtN.rightCols(n) * Vdx;
    sp.T_E_dot_xi.tail(r) = sp.Lambda_llt.solve(rhs);
  }
}

}  // namespace etsc
