// The checked binding of the batched vector step (batch.hpp): etsc_gym._native.BatchStepper.
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "batch.hpp"
#include "checked.hpp"

namespace nb = nanobind;
using namespace nb::literals;

etsc::Controller &controller_of(nb::handle core);     // bindings.cpp
const etsc::Stepper &stepper_of(nb::handle stepper);  // sim_bindings.cpp

namespace {

using namespace etsc::checked;

std::vector<double> finite_vector(const char *name, const Array1 &a, size_t size) {
  ETSC_NEED(a.shape(0) == size,
            std::string(name) + " must have shape (" + str(size) + ",), got (" + str(a.shape(0)) +
                ",)");
  std::vector<double> out(a.data(), a.data() + size);
  ETSC_NEED(all_finite(out.data(), size), std::string(name) + " must be finite");
  return out;
}

std::vector<int> index_vector(const char *name, const Index1 &a, size_t size, long limit) {
  ETSC_NEED(a.shape(0) == size,
            std::string(name) + " must have shape (" + str(size) + ",), got (" + str(a.shape(0)) +
                ",)");
  std::vector<int> out(size);
  for (size_t k = 0; k < size; ++k) {
    ETSC_NEED(a.data()[k] >= 0 && a.data()[k] < limit,
              std::string(name) + " must hold indices in [0, " + std::to_string(limit) + ")");
    out[k] = static_cast<int>(a.data()[k]);
  }
  return out;
}

struct PyBatch {
  etsc::BatchStepper batch;
  // The Python objects whose C++ data the batch uses (kept alive): per env the controller
  // cores, the stepper and the plan arrays.
  std::vector<std::vector<nb::object>> keep_controllers;
  std::vector<nb::object> keep_stepper;
  struct PlanArrays {
    Array1 times;
    Array2 refs;
    Flags2 planned;
    Array3 feet;
    Array2 push;
    Flags1 push_on;
    Array1 gait_phase;
  };
  std::vector<PlanArrays> keep_plan;
  std::vector<bool> has_plan;

  PyBatch(int n, int threads)
      : batch(n, threads), keep_controllers(n), keep_stepper(n), keep_plan(n), has_plan(n, false) {}

  int env(int i) const {
    ETSC_NEED(i >= 0 && i < batch.num_envs(),
              "env index must be in [0, " + std::to_string(batch.num_envs()) + "), got " +
                  std::to_string(i));
    return i;
  }

  void attach(int i, nb::list cores, nb::handle stepper, int action_mode,
              const Array1 &residual_scales, const Array1 &nominal_gains, double gain_range,
              const Index1 &kp_gain, const Index1 &kd_gain, const Array1 &tau_max,
              int ticks_per_step, long n_steps, long time_limit, bool terminate_on_qp_failure,
              const Array1 &weights, bool saturated, int push_body, const Array1 &divisors,
              const Array1 &low, const Array1 &high, int gait_at, int planned_at,
              int measured_at, const Index1 &joint_qpos, const Index1 &joint_qvel, int pelvis) {
    env(i);
    ETSC_NEED(action_mode >= 0 && action_mode <= 2,
              "action_mode must be 0 (residual), 1 (gains) or 2 (select), got " +
                  std::to_string(action_mode));
    const size_t n_ctl = nb::len(cores);
    ETSC_NEED(action_mode == 2 ? n_ctl == 3 : n_ctl == 1,
              "cores must hold 3 controllers (kdc, idc, osc) in select mode, else 1, got " +
                  str(n_ctl));
    etsc::BatchEnvConfig C;
    std::vector<nb::object> keep;
    for (nb::handle core : cores) {
      C.controllers.push_back(&controller_of(core));
      keep.push_back(nb::borrow(core));
    }
    const etsc::Stepper &st = stepper_of(stepper);
    const etsc::RobotModel &robot = C.controllers[0]->robot();
    for (etsc::Controller *c : C.controllers) {
      ETSC_NEED(c->robot().nv() == robot.nv() && c->robot().n() == robot.n(),
                "the controllers must be of one robot");
    }
    ETSC_NEED(st.m->nu == robot.n() && st.m->nv == robot.nv() && st.m->nq == robot.model.nq,
              "the controllers' robot is not the stepper's MjModel");
    const int nv = robot.nv(), n = robot.n(), r = robot.r();
    C.stepper = &st;
    C.action_mode = action_mode;
    C.action_dim = action_mode == 0 ? nv : action_mode == 1 ? etsc::N_GAINS : etsc::N_GAINS + 1;
    C.residual_scales = finite_vector("residual_scales", residual_scales, nv);
    const std::vector<double> g = finite_vector("nominal_gains", nominal_gains, etsc::N_GAINS);
    std::copy(g.begin(), g.end(), C.nominal.begin());
    ETSC_NEED(std::isfinite(gain_range) && gain_range >= 1.0, "gain_range must be finite and >= 1");
    C.gain_range = gain_range;
    const std::vector<int> kp = index_vector("kp_gain", kp_gain, 24, etsc::N_GAINS);
    const std::vector<int> kd = index_vector("kd_gain", kd_gain, 24, etsc::N_GAINS);
    std::copy(kp.begin(), kp.end(), C.kp_gain.begin());
    std::copy(kd.begin(), kd.end(), C.kd_gain.begin());
    C.tau_max = finite_vector("tau_max", tau_max, n);
    for (double x : C.tau_max) ETSC_NEED(x > 0.0, "tau_max must be > 0");
    ETSC_NEED(ticks_per_step >= 1, "ticks_per_step must be >= 1");
    C.ticks_per_step = ticks_per_step;
    ETSC_NEED(n_steps >= 1, "n_steps must be >= 1");
    C.n_steps = n_steps;
    ETSC_NEED(time_limit >= 0, "time_limit must be >= 0 (0: none)");
    C.time_limit = time_limit;
    C.terminate_on_qp_failure = terminate_on_qp_failure;
    const std::vector<double> w = finite_vector("weights", weights, 6);
    C.w_com = w[0];
    C.w_slip = w[1];
    C.w_null = w[2];
    C.w_torque = w[3];
    C.w_healthy = w[4];
    C.w_fall = w[5];
    C.saturated = saturated;
    ETSC_NEED(push_body >= -1 && push_body < st.m->nbody,
              "push_body must be -1 (no pushes) or a body id < " + std::to_string(st.m->nbody));
    C.push_body = push_body;
    C.scaled_stop = 48 + 2 * r + 2 * n + 6;
    C.obs_dim = C.scaled_stop + 6;
    C.divisors = finite_vector("divisors", divisors, C.scaled_stop);
    for (double x : C.divisors) ETSC_NEED(x != 0.0, "divisors must not be 0");
    C.low = finite_vector("low", low, C.obs_dim);
    C.high = finite_vector("high", high, C.obs_dim);
    ETSC_NEED(gait_at == C.scaled_stop && planned_at == gait_at + 2 &&
                  measured_at == planned_at + 2,
              "the observation's gait_phase, planned_contact and measured_contact must follow the "
              "scaled fields (at " + std::to_string(C.scaled_stop) + ", +2, +4)");
    C.gait_at = gait_at;
    C.planned_at = planned_at;
    C.measured_at = measured_at;
    C.joint_qpos = index_vector("joint_qpos", joint_qpos, n, st.m->nq);
    C.joint_qvel = index_vector("joint_qvel", joint_qvel, n, st.m->nv);
    ETSC_NEED(pelvis >= 0 && pelvis < st.m->nbody, "pelvis must be a body id");
    C.pelvis = pelvis;
    batch.config(i) = std::move(C);
    keep_controllers[i] = std::move(keep);
    keep_stepper[i] = nb::borrow(stepper);
    etsc::BatchEnvState &S = batch.state(i);
    S.gains.resize(n_ctl);
    S.failures0.resize(n_ctl, 0);
    S.errors.assign(48 + r, 0.0);
    S.active = std::min(S.active, static_cast<int>(n_ctl) - 1);
  }

  void set_plan(int i, const Array1 &times, const Array2 &refs, const Flags2 &planned,
                const Array3 &feet, const Array2 &push, const Flags1 &push_on,
                const Array1 &gait_phase, long tick0) {
    env(i);
    ETSC_NEED(batch.attached(i), "env " + std::to_string(i) + " is not attached");
    const size_t rows = times.shape(0);
    ETSC_NEED(rows >= 2, "the plan needs at least 2 rows");
    ETSC_NEED(refs.shape(0) == rows && refs.shape(1) == static_cast<size_t>(etsc::REF_SIZE),
              "refs must have shape (" + str(rows) + ", " + std::to_string(etsc::REF_SIZE) + ")");
    ETSC_NEED(planned.shape(0) == rows && planned.shape(1) == 2,
              "planned must have shape (" + str(rows) + ", 2)");
    ETSC_NEED(feet.shape(0) == rows && feet.shape(1) == 2 && feet.shape(2) == 3,
              "feet must have shape (" + str(rows) + ", 2, 3)");
    ETSC_NEED(push.shape(0) == rows && push.shape(1) == 3,
              "push must have shape (" + str(rows) + ", 3)");
    ETSC_NEED(push_on.shape(0) == rows, "push_on must have shape (" + str(rows) + ",)");
    ETSC_NEED(gait_phase.shape(0) == rows, "gait_phase must have shape (" + str(rows) + ",)");
    ETSC_NEED(tick0 >= 0, "tick0 must be >= 0");
    ETSC_NEED(all_finite(refs.data(), rows * etsc::REF_SIZE), "refs must be finite");
    ETSC_NEED(all_finite(push.data(), rows * 3), "push must be finite");
    ETSC_NEED(all_finite(feet.data(), rows * 6), "feet must be finite");
    etsc::BatchEnvState &S = batch.state(i);
    S.plan.times = times.data();
    S.plan.refs = refs.data();
    S.plan.planned = planned.data();
    S.plan.push = push.data();
    S.plan.push_on = push_on.data();
    S.plan.rows = static_cast<long>(rows);
    S.feet = feet.data();
    S.gait_phase = gait_phase.data();
    S.tick0 = tick0;
    keep_plan[i] = PlanArrays{times, refs, planned, feet, push, push_on, gait_phase};
    has_plan[i] = true;
  }

  void set_episode(int i, long tick, long steps, bool fell, bool diverged, int active,
                   const Array2 &gains, const Index1 &failures0, std::optional<Array1> errors,
                   bool has_measured, bool left, bool right, const Array1 &wrenches) {
    env(i);
    ETSC_NEED(batch.attached(i), "env " + std::to_string(i) + " is not attached");
    const etsc::BatchEnvConfig &C = batch.config(i);
    const size_t n_ctl = C.controllers.size();
    const int r = C.controllers[0]->robot().r();
    ETSC_NEED(tick >= 0 && steps >= 0, "tick and steps must be >= 0");
    ETSC_NEED(active >= 0 && static_cast<size_t>(active) < n_ctl,
              "active must be in [0, " + str(n_ctl) + ")");
    ETSC_NEED(gains.shape(0) == n_ctl && gains.shape(1) == static_cast<size_t>(etsc::N_GAINS),
              "gains must have shape (" + str(n_ctl) + ", " + std::to_string(etsc::N_GAINS) + ")");
    ETSC_NEED(failures0.shape(0) == n_ctl, "failures0 must have shape (" + str(n_ctl) + ",)");
    const std::vector<double> w = finite_vector("wrenches", wrenches, 12);
    etsc::BatchEnvState &S = batch.state(i);
    S.tick = tick;
    S.steps = steps;
    S.fell = fell;
    S.diverged = diverged;
    S.active = active;
    for (size_t k = 0; k < n_ctl; ++k) {
      for (int j = 0; j < etsc::N_GAINS; ++j) S.gains[k][j] = gains.data()[etsc::N_GAINS * k + j];
      S.failures0[k] = static_cast<long>(failures0.data()[k]);
    }
    S.has_errors = errors.has_value();
    S.errors.assign(48 + r, 0.0);
    if (errors) {
      ETSC_NEED(errors->shape(0) == static_cast<size_t>(48 + r),
                "errors must have shape (" + std::to_string(48 + r) + ",)");
      std::copy(errors->data(), errors->data() + 48 + r, S.errors.begin());
    }
    S.has_measured = has_measured;
    S.in_contact = {left, right};
    std::copy(w.begin(), w.end(), S.wrenches.begin());
    S.has_output = false;
  }

  nb::tuple state(int i) {
    env(i);
    const etsc::BatchEnvState &S = batch.state(i);
    nb::list gains;
    for (const auto &g : S.gains) {
      nb::list row;
      for (double x : g) row.append(x);
      gains.append(row);
    }
    nb::list wrenches;
    for (double x : S.wrenches) wrenches.append(x);
    return nb::make_tuple(S.tick, S.steps, S.fell, S.diverged, S.active, S.has_output,
                          S.output_controller, S.last_mode, S.has_measured,
                          nb::make_tuple(S.in_contact[0], S.in_contact[1]), wrenches, gains);
  }

  nb::tuple step(const Array2 &actions, const Bools1 &skip, OutF2 obs, Out1 rewards,
                 OutB1 terminated, OutB1 truncated, Out2 info_f, OutI2 info_i, OutB2 info_b,
                 Out2 push_force, Out2 gains, OutC1 controller, std::optional<Array2> noise) {
    const size_t N = batch.num_envs();
    ETSC_NEED(skip.shape(0) == N, "skip must have shape (" + str(N) + ",)");
    int dim = -1, obs_dim = -1;
    for (size_t i = 0; i < N; ++i) {
      if (skip.data()[i]) continue;
      ETSC_NEED(batch.attached(i) && has_plan[i],
                "env " + str(i) + " has no configuration or plan (attach, set_plan)");
      const etsc::BatchEnvConfig &C = batch.config(i);
      ETSC_NEED(dim < 0 || (dim == C.action_dim && obs_dim == C.obs_dim),
                "the envs must have one action and observation size");
      dim = C.action_dim;
      obs_dim = C.obs_dim;
      const etsc::BatchEnvState &S = batch.state(i);
      if (S.fell || S.diverged) {
        throw std::runtime_error("env " + str(i) +
                                 " ended its episode (fall or divergence): reset it first");
      }
    }
    if (dim < 0) return nb::make_tuple(nb::list(), nb::list(), nb::list(), nb::list());
    ETSC_NEED(actions.shape(0) == N && actions.shape(1) == static_cast<size_t>(dim),
              "actions must have shape (" + str(N) + ", " + std::to_string(dim) + "), got (" +
                  str(actions.shape(0)) + ", " + str(actions.shape(1)) + ")");
    for (size_t i = 0; i < N; ++i) {
      if (skip.data()[i]) continue;
      std::string bad;
      for (int k = 0; k < dim; ++k) {
        if (!std::isfinite(actions.data()[i * dim + k])) bad += (bad.empty() ? "" : ", ") + str(k);
      }
      ETSC_NEED(bad.empty(), "the action of env " + str(i) +
                                 " has non-finite values (NaN or inf) at indices [" + bad +
                                 "]; expected " + std::to_string(dim) +
                                 " finite values in [-1, 1]");
    }
    ETSC_NEED(obs.shape(0) == N && obs.shape(1) == static_cast<size_t>(obs_dim),
              "obs must have shape (" + str(N) + ", " + std::to_string(obs_dim) + ")");
    ETSC_NEED(rewards.shape(0) == N && terminated.shape(0) == N && truncated.shape(0) == N &&
                  controller.shape(0) == N,
              "rewards, terminated, truncated and controller must have shape (" + str(N) + ",)");
    ETSC_NEED(info_f.shape(0) == etsc::N_INFO_FLOAT && info_f.shape(1) == N,
              "info_f must have shape (" + std::to_string(etsc::N_INFO_FLOAT) + ", " + str(N) +
                  ")");
    ETSC_NEED(info_i.shape(0) == etsc::N_INFO_INT && info_i.shape(1) == N,
              "info_i must have shape (" + std::to_string(etsc::N_INFO_INT) + ", " + str(N) + ")");
    ETSC_NEED(info_b.shape(0) == etsc::N_INFO_BOOL && info_b.shape(1) == N,
              "info_b must have shape (" + std::to_string(etsc::N_INFO_BOOL) + ", " + str(N) + ")");
    ETSC_NEED(push_force.shape(0) == N && push_force.shape(1) == 3,
              "push_force must have shape (" + str(N) + ", 3)");
    ETSC_NEED(gains.shape(0) == N && gains.shape(1) == static_cast<size_t>(etsc::N_GAINS),
              "gains must have shape (" + str(N) + ", " + std::to_string(etsc::N_GAINS) + ")");
    if (noise) {
      ETSC_NEED(noise->shape(0) == N && noise->shape(1) == static_cast<size_t>(obs_dim),
                "noise must have shape (" + str(N) + ", " + std::to_string(obs_dim) + ")");
      ETSC_NEED(all_finite(noise->data(), N * obs_dim), "noise must be finite");
    }
    static_assert(sizeof(long) == sizeof(int64_t), "info_i is int64");
    etsc::BatchOutputs out;
    out.obs = obs.data();
    out.rewards = rewards.data();
    out.terminated = terminated.data();
    out.truncated = truncated.data();
    out.info_f = info_f.data();
    out.info_i = reinterpret_cast<long *>(info_i.data());
    out.info_b = info_b.data();
    out.push_force = push_force.data();
    out.gains = gains.data();
    out.controller = controller.data();
    out.noise = noise ? noise->data() : nullptr;
    {
      nb::gil_scoped_release release;
      batch.step(actions.data(), dim, skip.data(), out);
    }
    nb::list status, plan_needed, python_norms, errors;
    for (size_t i = 0; i < N; ++i) {
      if (skip.data()[i]) {
        status.append(nb::none());
        continue;
      }
      const etsc::BatchEnvReport &rep = batch.report(i);
      status.append(nb::str(rep.qp_status.c_str()));
      if (rep.plan_needed) plan_needed.append(i);
      if (rep.python_norms) python_norms.append(i);
      if (!rep.error.empty()) errors.append(nb::make_tuple(i, rep.error));
    }
    return nb::make_tuple(status, plan_needed, python_norms, errors);
  }
};

}  // namespace

void bind_batch(nb::module_ &mod) {
  nb::list f, i, b;
  for (const char *k : {"reward_com", "reward_slip", "reward_null", "reward_torque",
                        "reward_healthy", "reward_fall", "delta_G_norm", "delta_C_norm",
                        "Lambda_N_norm", "time", "qp_kkt_residual", "task_jacobian_sigma_min",
                        "torque_saturation_frac", "torque_over_limit_max", "foot_slip",
                        "foot_slip_speed", "com_error_rms", "null_error_rms", "torque_rms"}) {
    f.append(k);
  }
  for (const char *k : {"qp_failures", "qp_iterations", "ticks"}) i.append(k);
  for (const char *k : {"fell", "diverged", "qp_failed", "push_active"}) b.append(k);
  mod.attr("BATCH_INFO_FLOAT") = f;
  mod.attr("BATCH_INFO_INT") = i;
  mod.attr("BATCH_INFO_BOOL") = b;
  nb::class_<PyBatch>(mod, "BatchStepper",
                      "N env steps of ETSCMarch-v0 in one call, the GIL released once, on "
                      "std::thread workers owned by the object (joined when it is freed).")
      .def(nb::init<int, int>(), "num_envs"_a, "num_threads"_a)
      .def_prop_ro("num_envs", [](const PyBatch &s) { return s.batch.num_envs(); })
      .def_prop_ro("num_threads", [](const PyBatch &s) { return s.batch.num_threads(); })
      .def_prop_ro("failures", [](const PyBatch &s) { return s.batch.failures; },
                   "Env steps that failed with a C++ exception (each reported, its env ended).")
      .def("attach", &PyBatch::attach, "i"_a, "cores"_a, "stepper"_a, "action_mode"_a,
           "residual_scales"_a, "nominal_gains"_a, "gain_range"_a, "kp_gain"_a, "kd_gain"_a,
           "tau_max"_a, "ticks_per_step"_a, "n_steps"_a, "time_limit"_a,
           "terminate_on_qp_failure"_a,
           "weights"_a, "saturated"_a, "push_body"_a, "divisors"_a, "low"_a, "high"_a,
           "gait_at"_a, "planned_at"_a, "measured_at"_a, "joint_qpos"_a, "joint_qvel"_a,
           "pelvis"_a, "Env i's configuration (what stays the same over its episodes).")
      .def("set_plan", &PyBatch::set_plan, "i"_a, "times"_a, "refs"_a, "planned"_a, "feet"_a,
           "push"_a, "push_on"_a, "gait_phase"_a, "tick0"_a,
           "Env i's table of the ticks ahead (etsc_gym.sim.tick_plan.TickPlan), row 0 at tick0.")
      .def("set_episode", &PyBatch::set_episode, "i"_a, "tick"_a, "steps"_a, "fell"_a,
           "diverged"_a, "active"_a, "gains"_a, "failures0"_a, "errors"_a.none(),
           "has_measured"_a, "left"_a, "right"_a, "wrenches"_a,
           "Env i's episode state (after a reset): its tick and step counts, the active "
           "controller, each controller's gains and QP failures at reset, the observation's "
           "errors (None: zeros) and the contacts measured last.")
      .def("state", &PyBatch::state, "i"_a,
           "Env i's state for the Python env: (tick, steps, fell, diverged, active, has_output, "
           "output_controller, last_mode, has_measured, in_contact, wrenches, gains).")
      .def("step", &PyBatch::step, "actions"_a, "skip"_a, "obs"_a.noconvert(),
           "rewards"_a.noconvert(), "terminated"_a.noconvert(), "truncated"_a.noconvert(),
           "info_f"_a.noconvert(), "info_i"_a.noconvert(), "info_b"_a.noconvert(),
           "push_force"_a.noconvert(), "gains"_a.noconvert(), "controller"_a.noconvert(),
           "noise"_a.none(),
           "Step every env not skipped with its row of actions (noise: None or the (N, obs_dim) "
           "observation noise added before the clip), writing the outputs in place; "
           "returns (qp_status per env, envs whose plan must be renewed, envs whose norms need "
           "the Python diagnostics, (env, error) of failed steps).");
}
