// One control tick of KDC, IDC, OSC (paper (20)) and osc_full in one call: the C++ twin of
// WholeBodyController.compute in etsc_gym/control/controller.py, with its integrator ∫ė_N dt,
// the previous ẋ_N,d and the contact-QP workspace.
#pragma once

#include "extended.hpp"
#include "qp.hpp"

namespace etsc {

enum class Kind { kdc, idc, osc, osc_full };

// Layout of the flat reference vector (planner.Reference), row-major rotations.
constexpr int REF_SIZE = 78;

struct ControllerConfig {
  Kind kind = Kind::idc;
  Vec eta, q_d;  // (n)
  double kappa = 20.0;
  double control_dt = 0.002;
  double null_integral_limit = 0.5;
  bool clip_torque = true;
  Vec tau_limits;  // (n)
  Vec K_P, K_D;    // (24)
  double kd_null = 20.0, ki_null = 100.0;
  QPConfig qp;
  Weighting weighting() const { return kind == Kind::kdc ? Weighting::kdc : Weighting::idc; }
};

struct Output {
  Vec tau, tau_unclipped, xdd_E_ref, e, e_dot, xdot_N_d, e_N_dot, e_N_int, nvej, e_N_dot_idc;
  Vec lambda_tilde, delta_G, xdd_d;
  std::string qp_status;
  bool qp_solved = true;
};

class Controller {
 public:
  Controller(RobotModel robot, ControllerConfig cfg);
  void reset();
  // mode: 0 no contact, 1 left, 2 right, 3 both; residual may be null.
  void compute(const Vec &q, const Vec &v, const double *ref, int mode, const double *residual);
  void set_gains(const Vec &K_P, const Vec &K_D, double kd_null, double ki_null);

  const RobotModel &robot() const { return robot_; }
  const ControllerConfig &config() const { return cfg_; }
  const State &state() const { return s_; }
  const Space &space() const { return sp_; }
  const Output &output() const { return out_; }
  ContactQP &qp() { return qp_; }
  const QPResult &qp_result() const { return qr_; }

  Vec e_N_int;
  Vec prev_xdot_N_d;
  bool has_prev = false;
  long torque_saturations = 0;
  // max over the ticks since it was last set to 0 of max_i (|τ_i| - τ_max,i) before clipping,
  // 0 when no joint exceeded its limit [N m]
  double torque_over_limit_peak = 0.0;
  // σ_min(Ĵ_T) of the last tick's state: the distance of the task Jacobian's joint block
  // (M_TASK x n) from rank loss (a singular posture); 0 before the first tick
  double task_jacobian_sigma_min() const;

 private:
  void task_errors(const double *ref);
  RobotModel robot_;
  ControllerConfig cfg_;
  pinocchio::Data data_;
  State s_;
  Space sp_;
  ContactQP qp_;
  QPResult qr_;
  Output out_;
  Eigen::LLT<Mat> M_llt_;
  // scratch of compute()
  Vec xd_d_, grad_U_, force_, xdd_N_d_, h_, y_, a_, Ta_, f_, tmp_m_, u_, task_rate_, w_, Rtr_,
      xi_dot_ref_, tau_q_;
  Mat Q_c_, p_;
};

}  // namespace etsc
