#include "batch.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
#include <stdexcept>

namespace etsc {

// ---- the threads ---------------------------------------------------------------------------

EnvThreads::EnvThreads(int num_envs, int num_threads) {
  const int n = std::max(1, num_envs);
  const int t = std::max(1, std::min(num_threads, n));
  for (int k = 0; k < t; ++k) chunks_.emplace_back(n * k / t, n * (k + 1) / t);
  for (int k = 0; k + 1 < t; ++k) workers_.emplace_back(&EnvThreads::work, this, k);
}

EnvThreads::~EnvThreads() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  start_.notify_all();
  for (std::thread &w : workers_) w.join();
}

void EnvThreads::work(int chunk) {
  long seen = 0;
  for (;;) {
    const std::function<void(int)> *job = nullptr;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      start_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      job = job_;
    }
    for (int i = chunks_[chunk].first; i < chunks_[chunk].second; ++i) (*job)(i);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (--pending_ == 0) done_.notify_one();
    }
  }
}

void EnvThreads::run(const std::function<void(int)> &fn) {
  if (!workers_.empty()) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      job_ = &fn;
      pending_ = static_cast<int>(workers_.size());
      ++generation_;
    }
    start_.notify_all();
  }
  const std::pair<int, int> mine = chunks_.back();
  for (int i = mine.first; i < mine.second; ++i) fn(i);
  if (!workers_.empty()) {
    std::unique_lock<std::mutex> lock(mutex_);
    done_.wait(lock, [&] { return pending_ == 0; });
    job_ = nullptr;
  }
}

// ---- the env steps -------------------------------------------------------------------------

BatchStepper::BatchStepper(int num_envs, int num_threads)
    : configs_(num_envs), states_(num_envs), reports_(num_envs), threads_(num_envs, num_threads) {}

void BatchStepper::step(const double *actions, int action_dim, const bool *skip,
                        const BatchOutputs &out) {
  const std::function<void(int)> fn = [&](int i) {
    if (skip[i]) return;
    BatchEnvReport &rep = reports_[i];
    try {
      step_env(i, actions + static_cast<long>(action_dim) * i, out);
    } catch (const std::exception &exc) {
      rep.error = exc.what();
    } catch (...) {
      rep.error = "unknown C++ exception";
    }
  };
  for (int i = 0; i < num_envs(); ++i) reports_[i] = BatchEnvReport{};
  threads_.run(fn);
  for (int i = 0; i < num_envs(); ++i) {
    if (!skip[i] && !reports_[i].error.empty()) {
      ++failures;
      // The env ends as a diverged simulation does (terminated, reward terms of a fall).
      BatchEnvState &S = states_[i];
      S.fell = S.diverged = true;
      out.terminated[i] = true;
      out.truncated[i] = false;
    }
  }
}

namespace {

double saturate_or_not(double x, bool saturated) { return saturated ? x / (1.0 + x) : x; }

double finite_or_zero(double x) { return std::isfinite(x) ? x : 0.0; }

double finite_or_inf(double x) { return std::isfinite(x) ? x : INFINITY; }

// select_controller of spaces.py: thirds of [-1, 1] (kdc, idc, osc).
int select_index(double a0) {
  if (a0 < -1.0 / 3.0) return 0;
  return a0 < 1.0 / 3.0 ? 1 : 2;
}

}  // namespace

void BatchStepper::step_env(int i, const double *action, const BatchOutputs &out) {
  const BatchEnvConfig &C = configs_[i];
  BatchEnvState &S = states_[i];
  BatchEnvReport &rep = reports_[i];
  const int N = num_envs();
  // check_action: the finite action (checked by the binding) clipped to [-1, 1].
  S.action.resize(C.action_dim);
  double *a = S.action.data();
  for (int k = 0; k < C.action_dim; ++k) a[k] = std::min(std::max(action[k], -1.0), 1.0);

  auto qp_failures = [&]() {
    long total = 0;
    for (size_t k = 0; k < C.controllers.size(); ++k) {
      total += C.controllers[k]->qp().failures - S.failures0[k];
    }
    return total;
  };
  const long failures0 = qp_failures();
  long saturations0 = 0;  // start_health
  for (Controller *c : C.controllers) {
    c->torque_over_limit_peak = 0.0;
    saturations0 += c->torque_saturations;
  }
  // _apply: the action in effect from the next tick on.
  const double *residual = nullptr;
  auto set_gains = [&](const double *x) {  // gains_from_action, then Controller.set_gains
    std::array<double, N_GAINS> &g = S.gains[S.active];
    for (int k = 0; k < N_GAINS; ++k) g[k] = C.nominal[k] * std::pow(C.gain_range, x[k]);
    Vec K_P(24), K_D(24);
    for (int k = 0; k < 24; ++k) {
      K_P[k] = g[C.kp_gain[k]];
      K_D[k] = g[C.kd_gain[k]];
    }
    C.controllers[S.active]->set_gains(K_P, K_D, g[C.kd_null_gain], g[C.ki_null_gain]);
  };
  if (C.action_mode == 0) {
    bool any = false;
    for (int k = 0; k < C.action_dim; ++k) any = any || a[k] != 0.0;
    if (any) {
      S.residual.resize(C.action_dim);
      for (int k = 0; k < C.action_dim; ++k) S.residual[k] = C.residual_scales[k] * a[k];
      residual = S.residual.data();
    }
  } else if (C.action_mode == 1) {
    set_gains(a);
  } else {
    const int kind = select_index(a[0]);
    if (kind != S.active) {  // ControllerSet.activate: the newly active controller is reset
      S.active = kind;
      C.controllers[kind]->reset();
    }
    set_gains(a + 1);
  }

  // The ticks and their summary (run_step's body).
  Controller &ctl = *C.controllers[S.active];
  const int n = C.ticks_per_step;
  const long row0 = S.tick - S.tick0;
  if (row0 < 0 || row0 + n >= S.plan.rows) {
    throw std::logic_error("the plan table does not cover the step (set_plan was not called)");
  }
  const int n_joints = ctl.robot().n(), r = ctl.robot().r();
  const RunLayout L = run_layout(n_joints, r);
  S.rows.resize(static_cast<size_t>(L.width) * n);
  S.summary.resize(SUMMARY_WIDTH);
  const RunResult res =
      run_ticks(ctl, *C.stepper, S.plan, C.push_body, row0, n, residual, S.rows.data());
  const bool has_output = res.has_output && res.ticks > 0;
  summarize_step(S.rows.data(), res.ticks, S.plan.planned + 2 * row0, S.feet + 6 * row0,
                 C.tau_max.data(), n_joints, ctl, has_output, res.wrenches.data(),
                 S.summary.data());
  if (res.stop == "time mismatch") {
    throw std::logic_error("MuJoCo's time left the plan table's (time mismatch)");
  }
  S.tick += res.ticks;
  S.fell = S.fell || res.fell;
  S.diverged = S.diverged || res.diverged;
  S.steps += 1;
  bool measured_any = false;
  for (int j = 0; j < res.ticks; ++j) {
    measured_any = measured_any || S.rows[static_cast<size_t>(L.width) * j + L.measured] != 0.0;
  }
  const Output &o = ctl.output();
  if (has_output) {
    S.has_output = true;
    S.output_controller = S.active;
    S.last_mode = res.last_mode;
    S.has_errors = true;
    double *e = S.errors.data();
    for (int k = 0; k < 24; ++k) *e++ = o.e[k];
    for (int k = 0; k < 24; ++k) *e++ = o.e_dot[k];
    for (int k = 0; k < r; ++k) *e++ = o.e_N_dot[k];
  }
  if (measured_any) {
    S.has_measured = true;
    S.in_contact = res.in_contact;
    S.wrenches = res.wrenches;
  }
  const long failures = qp_failures();
  const bool qp_failed = failures > failures0;
  const bool terminated = S.fell || S.diverged || (qp_failed && C.terminate_on_qp_failure);
  const bool truncated =
      (!terminated && S.steps >= C.n_steps) || (C.time_limit > 0 && S.steps >= C.time_limit);

  // get_reward, from the summary's sums.
  const double *x = S.summary.data();
  const int ticks = static_cast<int>(x[0]);
  const double nt = static_cast<double>(std::max(ticks, 1));
  double terms[6] = {
      C.w_com * (x[1] / nt),
      -C.w_slip * saturate_or_not(x[2] / nt, C.saturated),
      -C.w_null * saturate_or_not(x[3] / nt, C.saturated),
      -C.w_torque * saturate_or_not(x[4] / nt, C.saturated),
      terminated ? 0.0 : C.w_healthy,
      terminated ? -C.w_fall : 0.0,
  };
  const int n_terms = C.w_fall != 0.0 ? 6 : 5;
  double reward = 0.0;
  for (int k = 0; k < n_terms; ++k) {
    terms[k] = finite_or_zero(terms[k]);
    reward += terms[k];
  }
  auto F = [&](int key) -> double & { return out.info_f[static_cast<long>(key) * N + i]; };
  auto I = [&](int key) -> long & { return out.info_i[static_cast<long>(key) * N + i]; };
  auto B = [&](int key) -> bool & { return out.info_b[static_cast<long>(key) * N + i]; };
  for (int k = 0; k < 6; ++k) F(F_REWARD_COM + k) = k < n_terms ? terms[k] : 0.0;
  out.rewards[i] = reward;
  out.terminated[i] = terminated;
  out.truncated[i] = truncated;

  // diagnostics
  double dG = 0.0, dC = 0.0, LN = 0.0;
  rep.qp_status = "none";
  if (has_output) {
    dG = x[15];
    dC = x[16];
    LN = x[17];
    rep.qp_status = o.qp_status;
    rep.python_norms = !measured_any;
  }
  F(F_DELTA_G) = finite_or_inf(dG);
  F(F_DELTA_C) = finite_or_inf(dC);
  F(F_LAMBDA_N) = finite_or_inf(LN);
  I(I_QP_FAILURES) = failures;
  out.controller[i] = S.active;
  for (int k = 0; k < N_GAINS; ++k) out.gains[N_GAINS * i + k] = S.gains[S.active][k];
  B(B_FELL) = S.fell;
  B(B_DIVERGED) = S.diverged;
  const mjData *d = C.stepper->d;
  F(F_TIME) = d->time;
  // step_health
  long saturated = -saturations0;
  double peak = 0.0;
  for (size_t k = 0; k < C.controllers.size(); ++k) {
    const Controller *c = C.controllers[k];
    saturated += c->torque_saturations;
    peak = k == 0 ? c->torque_over_limit_peak : std::max(peak, c->torque_over_limit_peak);
  }
  B(B_QP_FAILED) = qp_failed;
  I(I_QP_ITERATIONS) = ctl.qp_result().iterations;
  F(F_KKT) = o.qp_status == "no_contact" ? 0.0 : ctl.qp().kkt_residual(ctl.qp_result().forces);
  F(F_SIGMA_MIN) = has_output ? x[18] : ctl.task_jacobian_sigma_min();
  F(F_SATURATION_FRAC) =
      ticks ? static_cast<double>(saturated) / static_cast<double>(ticks) : 0.0;
  F(F_OVER_LIMIT_MAX) = peak;
  // the step's own values
  F(F_FOOT_SLIP) = x[8];
  F(F_FOOT_SLIP_SPEED) = x[9];
  F(F_COM_RMS) = std::sqrt(x[5] / nt);
  F(F_NULL_RMS) = std::sqrt(x[6] / nt);
  F(F_TORQUE_RMS) = std::sqrt(x[7] / nt);
  I(I_TICKS) = ticks;
  const bool pushed = x[10] > 0.5;
  B(B_PUSH_ACTIVE) = pushed;
  for (int k = 0; k < 3; ++k) out.push_force[3 * i + k] = pushed ? x[11 + k] : 0.0;

  // observation_vector of the state now.
  std::vector<double> &ob = S.residual;  // scratch (the residual is no longer needed)
  ob.resize(C.obs_dim);
  double *w = ob.data();
  if (S.has_errors) {
    for (int k = 0; k < 48 + r; ++k) *w++ = S.errors[k];
  } else {
    for (int k = 0; k < 48 + r; ++k) *w++ = 0.0;
  }
  for (int k = 0; k < r; ++k) *w++ = C.controllers[S.active]->e_N_int[k];
  for (int k = 0; k < n_joints; ++k) *w++ = d->qpos[C.joint_qpos[k]];
  for (int k = 0; k < n_joints; ++k) *w++ = d->qvel[C.joint_qvel[k]];
  for (int k = 0; k < 3; ++k) *w++ = -d->xmat[9 * C.pelvis + 6 + k];
  for (int k = 0; k < 3; ++k) *w++ = d->qvel[3 + k];
  for (int k = 0; k < C.scaled_stop; ++k) ob[k] = ob[k] / C.divisors[k];
  const double t = d->time;
  const long row = S.tick - S.tick0;
  if (!std::isfinite(t)) {
    for (int k = 0; k < 4; ++k) ob[C.gait_at + k] = 0.0;
  } else if (row >= 0 && row < S.plan.rows && S.plan.times[row] == t) {
    const double phi = 2.0 * 3.141592653589793 * S.gait_phase[row];  // math.pi
    ob[C.gait_at] = std::sin(phi);
    ob[C.gait_at + 1] = std::cos(phi);
    ob[C.planned_at] = S.plan.planned[2 * row] != 0 ? 1.0 : 0.0;
    ob[C.planned_at + 1] = S.plan.planned[2 * row + 1] != 0 ? 1.0 : 0.0;
  } else {
    throw std::logic_error("the plan table does not hold the time after the step");
  }
  ob[C.measured_at] = S.has_measured && S.in_contact[0] ? 1.0 : 0.0;
  ob[C.measured_at + 1] = S.has_measured && S.in_contact[1] ? 1.0 : 0.0;
  float *obs = out.obs + static_cast<long>(C.obs_dim) * i;
  for (int k = 0; k < C.obs_dim; ++k) {
    double v = ob[k];
    if (std::isnan(v)) v = 0.0;
    if (std::isinf(v)) v = v > 0 ? 100.0 : -100.0;  // np.nan_to_num(posinf=100, neginf=-100)
    if (out.noise != nullptr) v += out.noise[static_cast<long>(C.obs_dim) * i + k];
    obs[k] = static_cast<float>(std::min(std::max(v, C.low[k]), C.high[k]));
  }
  rep.plan_needed = !(S.tick - S.tick0 + n < S.plan.rows);
}

}  // namespace etsc
