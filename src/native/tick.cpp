#include "tick.hpp"

#include <Eigen/Eigenvalues>


namespace etsc {

namespace {
Eigen::Matrix3d rotation_at(const double *p) {
  return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(p);
}
Eigen::Vector3d vector_at(const double *p) { return Eigen::Map<const Eigen::Vector3d>(p); }
// log3(R_d R^T): the rotation vector taking R to R_d, world axes [rad].
Eigen::Vector3d orientation_error(const Eigen::Matrix3d &R_d, const Eigen::Matrix3d &R) {
  const Eigen::Matrix3d E = R_d * R.transpose();
  return pinocchio::log3(E);
}
}  // namespace

Controller::Controller(RobotModel robot, ControllerConfig cfg)
    : robot_(std::move(robot)), cfg_(std::move(cfg)), data_(robot_.model), qp_(cfg_.qp) {
  reset();
}

void Controller::reset() {
  e_N_int.setZero(robot_.r());
  prev_xdot_N_d.setZero(robot_.r());
  has_prev = false;
  qp_.reset();
}

void Controller::set_gains(const Vec &K_P, const Vec &K_D, double kd_null, double ki_null) {
  cfg_.K_P = K_P;
  cfg_.K_D = K_D;
  cfg_.kd_null = kd_null;
  cfg_.ki_null = ki_null;
}

void Controller::task_errors(const double *ref) {
  // Reference layout (REF_SIZE = 78): com, com_vel, com_acc (3 each), base_rotation (9),
  // base_ang_vel, base_ang_acc (3 each), foot_positions, foot_velocities,
  // foot_accelerations (2 x 3 each), foot_rotations (2 x 9), hand_positions,
  // hand_velocities, hand_accelerations (2 x 3 each).
  const double *com = ref, *com_vel = ref + 3, *com_acc = ref + 6, *base_R = ref + 9;
  const double *base_w = ref + 18, *base_a = ref + 21, *foot_p = ref + 24, *foot_v = ref + 30;
  const double *foot_a = ref + 36, *foot_R = ref + 42, *hand_p = ref + 60, *hand_v = ref + 66;
  const double *hand_a = ref + 72;
  Vec &e = out_.e;
  e.resize(N_TASK_ROWS);
  e.segment<3>(0) = vector_at(com) - s_.p_G;
  e.segment<3>(3) = orientation_error(rotation_at(base_R), s_.R_B);
  for (int k = 0; k < 2; ++k) {
    e.segment<3>(6 + 6 * k) = vector_at(foot_p + 3 * k) - s_.foot_poses[k].translation();
    e.segment<3>(9 + 6 * k) =
        orientation_error(rotation_at(foot_R + 9 * k), s_.foot_poses[k].rotation());
    e.segment<3>(18 + 3 * k) = vector_at(hand_p + 3 * k) - s_.hand_positions[k];
  }
  Vec &xd_d = xd_d_;
  xd_d.setZero(N_TASK_ROWS);
  Vec &xdd_d = out_.xdd_d;
  xdd_d.setZero(N_TASK_ROWS);
  xd_d.segment<3>(0) = vector_at(com_vel);
  xd_d.segment<3>(3) = vector_at(base_w);
  xdd_d.segment<3>(0) = vector_at(com_acc);
  xdd_d.segment<3>(3) = vector_at(base_a);
  for (int k = 0; k < 2; ++k) {
    xd_d.segment<3>(6 + 6 * k) = vector_at(foot_v + 3 * k);
    xdd_d.segment<3>(6 + 6 * k) = vector_at(foot_a + 3 * k);
    xd_d.segment<3>(18 + 3 * k) = vector_at(hand_v + 3 * k);
    xdd_d.segment<3>(18 + 3 * k) = vector_at(hand_a + 3 * k);
  }
  out_.e_dot = xd_d - sp_.xdot_E.head(N_TASK_ROWS);
}

void Controller::compute(const Vec &q, const Vec &v, const double *ref, int mode,
                         const double *residual) {
  const int nv = robot_.nv(), n = robot_.n(), r = robot_.r(), m = M_TASK;
  const Weighting weighting = cfg_.weighting();
  compute_state(robot_, data_, q, v, weighting == Weighting::idc, s_);
  extended_space(robot_, s_, weighting, sp_);
  task_errors(ref);

  // Null space: (26) desired velocity, (17) integral, ẍ_N,d by a backward difference.
  Vec &grad_U = grad_U_;
  grad_U = cfg_.eta.cwiseProduct(cfg_.q_d - s_.q.tail(n));
  if (weighting == Weighting::idc) {  // (26) with J_N M^-1 = Λ_NN^-1 V^T
    out_.xdot_N_d.resize(r);
    out_.xdot_N_d.noalias() = sp_.V_hat.transpose() * grad_U;
    sp_.Lambda_llt.solveInPlace(out_.xdot_N_d);
  } else {  // KDC: (26) as written, J_N M^-1 (0, ∇U)
    M_llt_.compute(s_.M_xi);
    if (M_llt_.info() != Eigen::Success) throw LinAlgError("M_xi is not positive definite");
    force_.setZero(nv);
    force_.tail(n) = grad_U;
    M_llt_.solveInPlace(force_);
    out_.xdot_N_d.resize(r);
    out_.xdot_N_d.noalias() = sp_.J_N * force_;
  }
  const auto xdot_N = sp_.xdot_E.tail(r);
  out_.e_N_dot = out_.xdot_N_d - xdot_N;
  const double lim = cfg_.null_integral_limit;
  e_N_int = (e_N_int + out_.e_N_dot * cfg_.control_dt).cwiseMin(lim).cwiseMax(-lim);
  Vec &xdd_N_d = xdd_N_d_;
  xdd_N_d.setZero(r);
  if (has_prev) xdd_N_d = (out_.xdot_N_d - prev_xdot_N_d) / cfg_.control_dt;
  prev_xdot_N_d = out_.xdot_N_d;
  has_prev = true;

  Vec &xdd_E_ref = out_.xdd_E_ref;
  xdd_E_ref.resize(nv);
  xdd_E_ref.head(N_TASK_ROWS) = out_.xdd_d + cfg_.K_D.cwiseProduct(out_.e_dot) +
                                cfg_.K_P.cwiseProduct(out_.e);
  xdd_E_ref.tail(r) = xdd_N_d + cfg_.kd_null * out_.e_N_dot + cfg_.ki_null * e_N_int;
  if (residual != nullptr) xdd_E_ref += Eigen::Map<const Vec>(residual, nv);

  const bool osc = cfg_.kind == Kind::osc || cfg_.kind == Kind::osc_full;
  Eigen::Matrix<double, 6, 1> b;
  Vec &h = h_, &y = y_;
  const auto Q_T_t = s_.J_xi.leftCols(6);
  const auto J_hat_T = s_.J_xi.rightCols(n);
  if (osc) {
    // Y = T^#T (M T^# (ẍ^ref - Ṫ ξ) + C ξ) (4), T^# = [[E, 0], [-Ĵ_T^# Q_T^T, Ĵ_T^#]] (3),
    // applied by blocks: T^# a = (a_G, Ĵ_T^# (a_T - Q_T^T a_G)),
    // T^#T f = (f_G - Q_T (Ĵ_T^#T f_q), Ĵ_T^#T f_q).
    Vec &a = a_, &Ta = Ta_, &f = f_;
    a = xdd_E_ref.head(N_TASK_ROWS) - sp_.T_E_dot_xi.head(N_TASK_ROWS);
    Ta.resize(nv);
    Ta.head(6) = a.head(6);
    tmp_m_ = a.tail(m);
    tmp_m_.noalias() -= Q_T_t * a.head(6);
    Ta.tail(n).noalias() = sp_.J_sharp * tmp_m_;
    f.noalias() = s_.M_xi * Ta;
    f += s_.C_xi;
    y.resize(N_TASK_ROWS);
    y.tail(m).noalias() = sp_.J_sharp.transpose() * f.tail(n);
    y.head(6) = f.head(6);
    y.head(6).noalias() -= Q_T_t.transpose() * y.tail(m);
    if (cfg_.kind == Kind::osc) {
      // (20): leave (Γ_GN; Γ_TN) ẋ_N uncompensated, as (24) does. With u = (0, V̂ ẋ_N) and
      // R = T_E^-1[:, :6+m]: (Γ_GN; Γ_TN) ẋ_N = R^T (C_ξ u - M R (0, J̇_ξ u)), C_ξ the
      // Coriolis matrix of (1) in ξ (the state's H, Ṁ_ξ = H + H^T).
      Vec &u = u_, &task_rate = task_rate_, &w = w_;
      u.setZero(nv);
      u.tail(n).noalias() = sp_.V_hat * xdot_N;
      task_rate.setZero(N_TASK_ROWS);
      task_rate.tail(m).noalias() = s_.J_xi_dot * u;
      const auto R_t = sp_.T_E_inv.leftCols(N_TASK_ROWS);
      Rtr_.noalias() = R_t * task_rate;
      w.noalias() = s_.H * u;
      w.noalias() -= s_.M_xi * Rtr_;
      y.noalias() -= R_t.transpose() * w;
    }
    b = y.head(6) + Q_T_t.transpose() * y.tail(m) + s_.g_xi.head(6);
  } else {
    // (29), then h = M ξ̇^ref + C ξ: base rows the QP demand, joint rows the torque (28).
    // T_E^-1 = [[E, 0], [T_E^-1[6:, :6], T_E^-1[6:, 6:]]].
    Vec &a = a_, &xi_dot_ref = xi_dot_ref_;
    a = xdd_E_ref - sp_.T_E_dot_xi;
    xi_dot_ref.resize(nv);
    xi_dot_ref.head(6) = a.head(6);
    xi_dot_ref.tail(n).noalias() = sp_.T_E_inv.bottomRows(n) * a;
    h.noalias() = s_.M_xi * xi_dot_ref;
    h += s_.C_xi;
    b = h.head(6) + s_.g_xi.head(6);
  }

  // Contact forces λ̃^opt in the m task rows (zero for feet not in contact) from (15).
  Vec &lam = out_.lambda_tilde;
  lam.setZero(m);
  if (mode == 0) {
    out_.delta_G = b;
    out_.qp_status = "no_contact";
    out_.qp_solved = true;
    qr_.iterations = 0;
  } else {
    const int row0 = mode == 2 ? 6 : 0, rows = mode == 3 ? 12 : 6;
    Mat &Q_c = Q_c_, &p = p_;
    Q_c = Q_T_t.middleRows(row0, rows).transpose();
    p.resize(rows / 6 * 4, 3);
    int j = 0;
    for (int k = 0; k < 2; ++k) {
      if (!(mode & (1 << k))) continue;
      p.middleRows(4 * j, 4) =
          s_.contact_world[k].rowwise() - s_.foot_poses[k].translation().transpose();
      ++j;
    }
    qp_.solve(b, Q_c, p, mode, qr_);
    lam.segment(row0, rows) = qr_.lambda;
    out_.delta_G = qr_.delta_G;
    out_.qp_status = qr_.status;
    out_.qp_solved = qr_.solved;
  }

  Vec &tau = out_.tau_unclipped;
  tau.resize(n);
  if (osc) {
    // τ = Ĵ_T^T (y_T - λ̃) + P_N^T τ_q (20)-(22), P_N = E - Ĵ_T^# Ĵ_T, so
    // P_N^T τ_q = τ_q - Ĵ_T^T (Ĵ_T^#T τ_q).
    const double kappa = cfg_.kappa;
    Vec &tau_q = tau_q_;
    tau_q = kappa * cfg_.eta.cwiseProduct(cfg_.q_d - s_.q.tail(n));
    tau_q.noalias() -= kappa * (s_.M_xi.bottomRightCorner(n, n) * s_.v.tail(n));
    tmp_m_ = y.tail(m) - lam;
    tmp_m_.noalias() -= sp_.J_sharp.transpose() * tau_q;
    tau = tau_q;
    tau.noalias() += J_hat_T.transpose() * tmp_m_;
  } else {  // (28): τ = [M ξ̇^ref + C ξ]_joints - Ĵ_T^T λ̃
    tau = h.tail(n);
    tau.noalias() -= J_hat_T.transpose() * lam;
  }
  out_.tau = tau;
  const double over = (tau.cwiseAbs() - cfg_.tau_limits).maxCoeff();
  if (over > torque_over_limit_peak) torque_over_limit_peak = over;
  if (cfg_.clip_torque) {
    out_.tau = tau.cwiseMax(-cfg_.tau_limits).cwiseMin(cfg_.tau_limits);
    if ((out_.tau.array() != tau.array()).any()) ++torque_saturations;
  }
  // ė_N in the IDC null coordinates, whatever this controller's J_N.
  if (weighting == Weighting::idc) {
    out_.e_N_dot_idc = out_.e_N_dot;
  } else {
    Vec &w = w_;
    w = grad_U;
    w.noalias() -= s_.M_xi.bottomRows(n) * s_.xi;
    out_.e_N_dot_idc.resize(r);
    out_.e_N_dot_idc.noalias() = sp_.V_hat.transpose() * w;
    sp_.Lambda_llt.solveInPlace(out_.e_N_dot_idc);
  }
  out_.e_N_int = e_N_int;
  out_.nvej.resize(n);
  out_.nvej.noalias() = sp_.V_hat * out_.e_N_dot;
}

double Controller::task_jacobian_sigma_min() const {
  const int n = robot_.n();
  if (s_.J_xi.rows() == 0 || s_.J_xi.cols() < n) return 0.0;
  // σ_min² = λ_min(Ĵ_T Ĵ_T^T) (18 x 18, symmetric): an order faster than an SVD of Ĵ_T, and
  // exact enough at cond(Ĵ_T) ~ 1e2 (relative error ~ 1e-16 cond² of λ_max).
  const Mat JJt = s_.J_xi.rightCols(n) * s_.J_xi.rightCols(n).transpose();
  Eigen::SelfAdjointEigenSolver<Mat> eig(JJt, Eigen::EigenvaluesOnly);
  return std::sqrt(std::max(eig.eigenvalues()[0], 0.0));
}

}  // namespace etsc
