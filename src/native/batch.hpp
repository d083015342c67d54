// One compiled call per vector step: N environment steps of ETSCMarch-v0 on a pool of
// std::thread workers, without the GIL. For each env the twin of ETSCMarchEnv._step in
// etsc_gym/envs/march/env.py for the configurations the batch takes (BatchEnvConfig): the action
// clipped and mapped (residual, gains, select), the ticks and the step summary (run_ticks,
// summarize_step), the termination, the reward (rewards.get_reward), the info values
// (diagnostics, step_health) and the observation (spaces.observation_vector), in the same
// floating-point operations in the same order, so the results are bitwise the Python glue's.
// Resets and the plan tables stay in Python: the batch says which envs need them.
#pragma once

#include <array>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "runner.hpp"
#include "step_summary.hpp"

namespace etsc {

constexpr int N_GAINS = 10;  // the fields of etsc_gym.control.config.Gains, in order

// The float info values of one env step, in this order (the env's info keys).
enum InfoFloat {
  F_REWARD_COM,
  F_REWARD_SLIP,
  F_REWARD_NULL,
  F_REWARD_TORQUE,
  F_REWARD_HEALTHY,
  F_REWARD_FALL,
  F_DELTA_G,
  F_DELTA_C,
  F_LAMBDA_N,
  F_TIME,
  F_KKT,
  F_SIGMA_MIN,
  F_SATURATION_FRAC,
  F_OVER_LIMIT_MAX,
  F_FOOT_SLIP,
  F_FOOT_SLIP_SPEED,
  F_COM_RMS,
  F_NULL_RMS,
  F_TORQUE_RMS,
  N_INFO_FLOAT
};
enum InfoInt { I_QP_FAILURES, I_QP_ITERATIONS, I_TICKS, N_INFO_INT };
enum InfoBool { B_FELL, B_DIVERGED, B_QP_FAILED, B_PUSH_ACTIVE, N_INFO_BOOL };

// What does not change during an episode (set by BatchStepper::attach).
struct BatchEnvConfig {
  int action_mode = 0;  // 0 residual, 1 gains, 2 select
  int action_dim = 0;
  std::vector<Controller *> controllers;  // select: kdc, idc, osc; else the one controller
  const Stepper *stepper = nullptr;
  std::vector<double> residual_scales;  // (nv)
  std::array<double, N_GAINS> nominal{};
  double gain_range = 4.0;
  std::array<int, 24> kp_gain{}, kd_gain{};  // the gain field of each K_P, K_D row
  int kd_null_gain = 8, ki_null_gain = 9;
  std::vector<double> tau_max;  // (n)
  int ticks_per_step = 10;
  long n_steps = 300;
  long time_limit = 0;  // > 0: Gymnasium's TimeLimit of that many steps (truncates, even a
                        // terminating step, as the wrapper does)
  bool terminate_on_qp_failure = false;
  double w_com = 1, w_slip = 1, w_null = 1, w_torque = 1, w_healthy = 5, w_fall = 0;
  bool saturated = true;
  int push_body = -1;
  // observation: (dim), the divisors of the first scaled_stop entries, the bounds, the qpos /
  // qvel index of each joint (pinocchio order) and the pelvis body
  int obs_dim = 0, scaled_stop = 0, gait_at = 0, planned_at = 0, measured_at = 0;
  std::vector<double> divisors, low, high;
  std::vector<int> joint_qpos, joint_qvel;
  int pelvis = 0;
};

// The episode's state the batch carries from step to step (set by set_episode / set_plan).
struct BatchEnvState {
  TickPlan plan;
  const double *feet = nullptr;        // (rows, 2, 3)
  const double *gait_phase = nullptr;  // (rows)
  long tick0 = 0, tick = 0, steps = 0;
  bool fell = false, diverged = false;
  int active = 0;
  std::vector<long> failures0;                        // qp.failures of each controller at reset
  std::vector<std::array<double, N_GAINS>> gains;     // each controller's gains in use
  bool has_errors = false;                            // the observation's e, ė, ė_N (else 0)
  std::vector<double> errors;                         // (48 + r)
  bool has_measured = false;
  std::array<bool, 2> in_contact{};
  std::array<double, 12> wrenches{};
  bool has_output = false;  // a tick of the episode completed: its controller and mode below
  int output_controller = 0, last_mode = 0;
  // scratch
  std::vector<double> rows, summary, residual, action;
};

// What one env step reports besides the arrays.
struct BatchEnvReport {
  std::string qp_status;  // of the last tick's output ("none" without one)
  bool plan_needed = false;      // the plan table does not cover the next step
  bool python_norms = false;     // ‖δ_G‖, ‖δ_C‖, ‖Λ̃_N‖ need the Python diagnostics (no contact
                                 // measured in the step, rare: a first tick that diverged)
  std::string error;             // non-empty: the step failed (the env ended as diverged)
};

// The batch's output arrays (row-major; the info arrays are (K, N): one row per key).
struct BatchOutputs {
  float *obs = nullptr;          // (N, obs_dim)
  double *rewards = nullptr;     // (N)
  bool *terminated = nullptr;    // (N)
  bool *truncated = nullptr;     // (N)
  double *info_f = nullptr;      // (N_INFO_FLOAT, N)
  long *info_i = nullptr;        // (N_INFO_INT, N)
  bool *info_b = nullptr;        // (N_INFO_BOOL, N)
  double *push_force = nullptr;  // (N, 3)
  double *gains = nullptr;       // (N, N_GAINS)
  int *controller = nullptr;     // (N) index into the env's controllers
  const double *noise = nullptr; // (N, obs_dim) observation noise drawn by Python, or null
};

// std::thread workers that run fn(i) for i in 0..n-1 in contiguous chunks, the calling thread
// the last chunk; joined on destruction. fn must not throw.
class EnvThreads {
 public:
  EnvThreads(int num_envs, int num_threads);
  ~EnvThreads();
  EnvThreads(const EnvThreads &) = delete;
  EnvThreads &operator=(const EnvThreads &) = delete;
  void run(const std::function<void(int)> &fn);
  int num_threads() const { return static_cast<int>(chunks_.size()); }

 private:
  void work(int chunk);
  std::vector<std::pair<int, int>> chunks_;
  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable start_, done_;
  const std::function<void(int)> *job_ = nullptr;
  long generation_ = 0;
  int pending_ = 0;
  bool stop_ = false;
};

// The env steps of one vector step: step_env for each env not skipped.
class BatchStepper {
 public:
  BatchStepper(int num_envs, int num_threads);
  int num_envs() const { return static_cast<int>(configs_.size()); }
  int num_threads() const { return threads_.num_threads(); }
  BatchEnvConfig &config(int i) { return configs_[i]; }
  BatchEnvState &state(int i) { return states_[i]; }
  const BatchEnvReport &report(int i) const { return reports_[i]; }
  bool attached(int i) const { return !configs_[i].controllers.empty(); }
  // actions (N, A) finite; skip (N): envs not stepped (their outputs untouched).
  void step(const double *actions, int action_dim, const bool *skip, const BatchOutputs &out);
  long failures = 0;  // env steps that failed with an exception (reported, the env ended)

 private:
  void step_env(int i, const double *action, const BatchOutputs &out);
  std::vector<BatchEnvConfig> configs_;
  std::vector<BatchEnvState> states_;
  std::vector<BatchEnvReport> reports_;
  EnvThreads threads_;
};

}  // namespace etsc
