// The checked binding of the env step's ticks in one call (runner.hpp).
#include <cmath>
#include <optional>
#include <string>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include "checked.hpp"
#include "runner.hpp"
#include "step_summary.hpp"

namespace nb = nanobind;
using namespace nb::literals;

etsc::Controller &controller_of(nb::handle core);         // bindings.cpp
const etsc::Stepper &stepper_of(nb::handle stepper);      // sim_bindings.cpp
void bind_batch(nb::module_ &mod);                        // batch_bindings.cpp

namespace {

using namespace etsc::checked;

// The checked arguments of run_ticks (and run_step) as a TickPlan; `res` the residual or null.
etsc::TickPlan checked_plan(const etsc::Controller &ctl, const etsc::Stepper &st,
                            const Array1 &times, const Array2 &refs, const Flags2 &planned,
                            const Array2 &push, const Flags1 &push_on, int push_body, long row0,
                            int n, const std::optional<Array1> &residual, const Out2 &out,
                            const double *&res) {
  const etsc::RobotModel &robot = ctl.robot();
  ETSC_NEED(st.m->nu == robot.n() && st.m->nv == robot.nv() && st.m->nq == robot.model.nq,
            "the controller's robot (nq " + std::to_string(robot.model.nq) + ", nv " +
                std::to_string(robot.nv()) + ", n " + std::to_string(robot.n()) +
                ") is not the stepper's MjModel (nq " + std::to_string(st.m->nq) + ", nv " +
                std::to_string(st.m->nv) + ", nu " + std::to_string(st.m->nu) + ")");
  const int width = etsc::run_layout(robot.n(), robot.r()).width;
  const size_t rows = times.shape(0);
  ETSC_NEED(refs.shape(0) == rows && refs.shape(1) == static_cast<size_t>(etsc::REF_SIZE),
            "refs must have shape " + shape(rows, etsc::REF_SIZE) + ", got " +
                shape(refs.shape(0), refs.shape(1)));
  ETSC_NEED(planned.shape(0) == rows && planned.shape(1) == 2,
            "planned must have shape " + shape(rows, 2));
  ETSC_NEED(push.shape(0) == rows && push.shape(1) == 3, "push must have shape " + shape(rows, 3));
  ETSC_NEED(push_on.shape(0) == rows, "push_on must have shape (" + std::to_string(rows) + ",)");
  ETSC_NEED(n >= 0, "n must be >= 0, got " + std::to_string(n));
  ETSC_NEED(row0 >= 0 && row0 + n < static_cast<long>(rows),
            "the plan has rows 0.." + std::to_string(rows - 1) + "; ticks from row " +
                std::to_string(row0) + " need rows up to " + std::to_string(row0 + n));
  ETSC_NEED(push_body >= -1 && push_body < st.m->nbody,
            "push_body must be -1 (no pushes) or a body id < " + std::to_string(st.m->nbody));
  ETSC_NEED(out.shape(0) >= static_cast<size_t>(n) && out.shape(1) == static_cast<size_t>(width),
            "out must have shape (>= " + std::to_string(n) + ", " + std::to_string(width) +
                ") (run_columns(" + std::to_string(robot.n()) + ", " + std::to_string(robot.r()) +
                ")), got " + shape(out.shape(0), out.shape(1)));
  // Finiteness of the plan rows used (the reference; the pushes).
  const size_t used = static_cast<size_t>(n) + 1;
  ETSC_NEED(all_finite(refs.data() + etsc::REF_SIZE * row0, used * etsc::REF_SIZE),
                 "refs must be finite");
  ETSC_NEED(all_finite(push.data() + 3 * row0, used * 3), "push must be finite");
  res = nullptr;
  if (residual) {
    ETSC_NEED(residual->shape(0) == static_cast<size_t>(robot.nv()),
              "xdd_residual must have shape (" + std::to_string(robot.nv()) + ",)");
    res = residual->data();  // a non-finite residual ends the run as diverged
  }
  etsc::TickPlan plan;
  plan.times = times.data();
  plan.refs = refs.data();
  plan.planned = planned.data();
  plan.push = push.data();
  plan.push_on = push_on.data();
  plan.rows = static_cast<long>(rows);
  return plan;
}

nb::tuple run_result(const etsc::RunResult &r) {
  nb::list wrenches;
  for (double x : r.wrenches) wrenches.append(x);
  return nb::make_tuple(r.ticks, r.fell, r.diverged, r.has_output, r.last_mode, r.stop,
                        nb::make_tuple(r.in_contact[0], r.in_contact[1]), wrenches);
}

nb::tuple run_ticks(nb::handle core, nb::handle stepper, const Array1 &times, const Array2 &refs,
                    const Flags2 &planned, const Array2 &push, const Flags1 &push_on,
                    int push_body, long row0, int n, std::optional<Array1> residual, Out2 out) {
  etsc::Controller &ctl = controller_of(core);
  const etsc::Stepper &st = stepper_of(stepper);
  const double *res = nullptr;
  const etsc::TickPlan plan = checked_plan(ctl, st, times, refs, planned, push, push_on,
                                           push_body, row0, n, residual, out, res);
  etsc::RunResult r;
  {
    nb::gil_scoped_release release;
    r = etsc::run_ticks(ctl, st, plan, push_body, row0, n, res, out.data());
  }
  return run_result(r);
}

// run_ticks, then the step summary of its rows (step_summary.hpp), all without the GIL.
nb::tuple run_step(nb::handle core, nb::handle stepper, const Array1 &times, const Array2 &refs,
                   const Flags2 &planned, const Array3 &feet, const Array2 &push,
                   const Flags1 &push_on, int push_body, long row0, int n,
                   std::optional<Array1> residual, const Array1 &tau_max, Out2 out, Out1 summary) {
  etsc::Controller &ctl = controller_of(core);
  const etsc::Stepper &st = stepper_of(stepper);
  const double *res = nullptr;
  const etsc::TickPlan plan = checked_plan(ctl, st, times, refs, planned, push, push_on,
                                           push_body, row0, n, residual, out, res);
  const size_t rows = times.shape(0);
  ETSC_NEED(feet.shape(0) == rows && feet.shape(1) == 2 && feet.shape(2) == 3,
            "feet must have shape (" + std::to_string(rows) + ", 2, 3)");
  const int n_joints = ctl.robot().n();
  ETSC_NEED(tau_max.shape(0) == static_cast<size_t>(n_joints),
            "tau_max must have shape (" + std::to_string(n_joints) + ",)");
  for (int i = 0; i < n_joints; ++i) {
    ETSC_NEED(std::isfinite(tau_max.data()[i]) && tau_max.data()[i] > 0.0,
              "tau_max must be finite and > 0");
  }
  ETSC_NEED(summary.shape(0) == static_cast<size_t>(etsc::SUMMARY_WIDTH),
            "summary must have shape (" + std::to_string(etsc::SUMMARY_WIDTH) + ",), got (" +
                std::to_string(summary.shape(0)) + ",)");
  etsc::RunResult r;
  {
    nb::gil_scoped_release release;
    r = etsc::run_ticks(ctl, st, plan, push_body, row0, n, res, out.data());
    etsc::summarize_step(out.data(), r.ticks, planned.data() + 2 * row0,
                         feet.data() + 6 * row0, tau_max.data(), n_joints, ctl,
                         r.has_output && r.ticks > 0, r.wrenches.data(),
                         summary.data());
  }
  return run_result(r);
}

}  // namespace

void bind_runner(nb::module_ &mod) {
  bind_batch(mod);
  nb::list layout;
  for (const etsc::RunColumn &c : etsc::RUN_COLUMNS) layout.append(nb::make_tuple(c.name, c.width));
  mod.attr("RUN_COLUMNS") = layout;
  mod.attr("RUN_WIDTH") = etsc::RUN_WIDTH;
  mod.def(
      "run_columns",
      [](int n, int r) {
        ETSC_NEED(n > 18 && r == n - 18,
                  "run_columns needs n > 18 joints and r = n - 18 null rows, got n = " +
                      std::to_string(n) + ", r = " + std::to_string(r));
        nb::list cols;
        for (const etsc::RunColumn &c : etsc::run_layout(n, r).columns) {
          cols.append(nb::make_tuple(c.name, c.width));
        }
        return cols;
      },
      "n"_a, "r"_a,
      "The run_ticks row of a robot with n joints and r null rows: RUN_COLUMNS with null_rate "
      "r and tau n wide (the paper robot's, n = 22 and r = 4, is RUN_COLUMNS).");
  mod.def("run_ticks", &run_ticks, "controller"_a, "stepper"_a, "times"_a, "refs"_a,
          "planned"_a, "push"_a, "push_on"_a, "push_body"_a, "row0"_a, "n"_a,
          "xdd_residual"_a.none(), "out"_a.noconvert(),
          "Up to n control ticks from plan row row0 (the twin of n MarchSimulation.control_step "
          "calls); writes a RUN_COLUMNS row per completed tick into out and returns (ticks, "
          "fell, diverged, has_output, last_mode, stop, in_contact after, wrenches after).");
  nb::list summary_layout;
  for (const etsc::RunColumn &c : etsc::SUMMARY_COLUMNS) {
    summary_layout.append(nb::make_tuple(c.name, c.width));
  }
  mod.attr("SUMMARY_COLUMNS") = summary_layout;
  mod.attr("SUMMARY_WIDTH") = etsc::SUMMARY_WIDTH;
  mod.def("run_step", &run_step, "controller"_a, "stepper"_a, "times"_a, "refs"_a, "planned"_a,
          "feet"_a, "push"_a, "push_on"_a, "push_body"_a, "row0"_a, "n"_a,
          "xdd_residual"_a.none(), "tau_max"_a, "out"_a.noconvert(), "summary"_a.noconvert(),
          "run_ticks, then the step summary of its rows (sums of the reward quantities, foot "
          "slip, pushes, the last tick's norms of delta_G, delta_C and Lambda_N) into summary "
          "(SUMMARY_COLUMNS), without the GIL; returns what run_ticks returns.");
}
