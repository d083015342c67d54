#include "runner.hpp"

#include <cmath>
#include <string>

namespace etsc {

namespace {

// contact_mode of etsc_gym/control/planner.py: planned AND measured, else the planned set.
int contact_mode(const unsigned char *planned, const std::array<bool, 2> &measured) {
  const bool pl = planned[0] != 0, pr = planned[1] != 0;
  bool l = pl && measured[0], r = pr && measured[1];
  if (!l && !r) {
    l = pl;
    r = pr;
  }
  return (l ? 1 : 0) | (r ? 2 : 0);
}

void set_push(mjData *d, int body, const TickPlan &plan, long row) {
  double *x = d->xfrc_applied + 6 * body;
  for (int i = 0; i < 6; ++i) x[i] = 0.0;
  if (plan.push_on[row]) {
    for (int i = 0; i < 3; ++i) x[i] = plan.push[3 * row + i];
  }
}

}  // namespace

RunLayout run_layout(int n, int r) {
  RunLayout L;
  L.n = n;
  L.r = r;
  int off = 0;
  for (size_t i = 0; i < RUN_COLUMNS.size(); ++i) {
    RunColumn c = RUN_COLUMNS[i];
    const std::string name = c.name;
    if (name == "null_rate") c.width = r;
    if (name == "tau") c.width = n;
    int *at = name == "t"                 ? &L.t
              : name == "com_error"       ? &L.com_error
              : name == "null_rate"       ? &L.null_rate
              : name == "tau"             ? &L.tau
              : name == "measured"        ? &L.measured
              : name == "in_contact"      ? &L.in_contact
              : name == "sole_positions"  ? &L.sole_positions
              : name == "sole_velocities" ? &L.sole_velocities
              : name == "push_active"     ? &L.push_active
                                          : &L.push_force;
    *at = off;
    L.columns[i] = c;
    off += c.width;
  }
  L.width = off;
  return L;
}

RunResult run_ticks(Controller &ctl, const Stepper &st, const TickPlan &plan, int push_body,
                    long row0, int n, const double *residual, double *out) {
  RunResult res;
  const mjModel *m = st.m;
  mjData *d = st.d;
  const int nq = m->nq, nv = m->nv, n_tau = ctl.robot().n(), r = ctl.robot().r();
  const RunLayout L = run_layout(n_tau, r);
  Vec q(nq), v(nv);
  std::array<bool, 2> before{};
  double wrenches[12];
  bool measured = false;  // `before` holds the contacts of the current state (the last tick's)
  mjtNum vel[6];
  if (residual != nullptr) {
    for (int i = 0; i < nv; ++i) {
      if (!std::isfinite(residual[i])) {
        res.diverged = res.fell = true;
        res.stop = "diverged";
        return res;
      }
    }
  }
  for (int j = 0; j < n; ++j) {
    const long row = row0 + j;
    if (d->time != plan.times[row]) {
      res.stop = "time mismatch";
      return res;
    }
    st.pin_state(q.data(), v.data());
    const double *ref = plan.refs + static_cast<long>(REF_SIZE) * row;
    if (push_body >= 0) set_push(d, push_body, plan, row);
    if (!measured) st.measure(before, wrenches);
    const int mode = contact_mode(plan.planned + 2 * row, before);
    bool ok = q.allFinite() && v.allFinite();
    if (ok) {
      try {
        ctl.compute(q, v, ref, mode, residual);
      } catch (const std::exception &) {
        ok = false;
      }
    }
    ok = ok && ctl.output().tau.allFinite();
    if (!ok) {
      res.diverged = res.fell = true;
      res.has_output = false;
      res.stop = "diverged";
      return res;
    }
    bool fell = false, diverged = false;
    st.step(ctl.output().tau.data(), fell, diverged);
    res.fell = res.fell || fell || diverged;
    res.diverged = res.diverged || diverged;
    if (push_body >= 0) set_push(d, push_body, plan, row + 1);
    res.ticks = j + 1;
    res.has_output = true;
    res.last_mode = mode;
    // The row of the tick.
    const Output &o = ctl.output();
    double *w = out + static_cast<long>(L.width) * j;
    *w++ = plan.times[row];
    for (int i = 0; i < 3; ++i) *w++ = o.e[i];
    for (int i = 0; i < r; ++i) *w++ = o.e_N_dot[i];
    for (int i = 0; i < n_tau; ++i) *w++ = o.tau[i];
    if (!res.diverged) {
      st.measure(res.in_contact, res.wrenches.data());
      before = res.in_contact;  // the next tick's contacts: the same state, measured once
      measured = true;
      *w++ = 1.0;
      *w++ = res.in_contact[0] ? 1.0 : 0.0;
      *w++ = res.in_contact[1] ? 1.0 : 0.0;
      for (int k = 0; k < 2; ++k) {
        const mjtNum *p = d->site_xpos + 3 * st.sole_sites[k];
        for (int i = 0; i < 3; ++i) *w++ = p[i];
      }
      for (int k = 0; k < 2; ++k) {
        mj_objectVelocity(m, d, mjOBJ_SITE, st.sole_sites[k], vel, 0);
        for (int i = 0; i < 3; ++i) *w++ = vel[3 + i];
      }
    } else {
      for (int i = 0; i < 15; ++i) *w++ = 0.0;
    }
    const bool pushed = push_body >= 0 && plan.push_on[row];
    *w++ = pushed ? 1.0 : 0.0;
    for (int i = 0; i < 3; ++i) *w++ = pushed ? plan.push[3 * row + i] : 0.0;
    if (res.fell) {
      res.stop = res.diverged ? "diverged" : "fell";
      return res;
    }
  }
  return res;
}

}  // namespace etsc
