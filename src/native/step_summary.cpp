#include "step_summary.hpp"

#include <algorithm>
#include <cmath>

namespace etsc {

double null_task_inertia_norm(const Mat &T_E_inv, const Mat &M_xi, int r) {
  const long nv = T_E_inv.cols();
  return ((T_E_inv.rightCols(r).transpose() * M_xi) * T_E_inv.leftCols(nv - r)).norm();
}

void summarize_step(const double *rows, int ticks, const unsigned char *planned,
                    const double *feet, const double *tau_max, int n, const Controller &ctl,
                    bool has_output, const double *wrenches, double *summary) {
  double com = 0, null = 0, com_sq = 0, null_sq = 0, slip_sum = 0, slip = 0, slip_speed = 0;
  double torque = 0, tau_sq = 0;
  const RunLayout L = run_layout(n, ctl.robot().r());
  const int COM = L.com_error, NULL_RATE = L.null_rate, TAU = L.tau, MEASURED = L.measured,
            CONTACT = L.in_contact, SOLES = L.sole_positions, SOLE_V = L.sole_velocities,
            PUSHED = L.push_active, PUSH = L.push_force, r = L.r;
  const double *push_force = nullptr;
  bool measured = false;  // a row is measured: `wrenches` are of the run
  for (int i = 0; i < ticks; ++i) {
    const double *row = rows + static_cast<long>(L.width) * i;
    const double *c = row + COM;
    const double e_G = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
    double e_N = 0.0;
    for (int k = 0; k < r; ++k) e_N += row[NULL_RATE + k] * row[NULL_RATE + k];
    com += std::exp(-e_G / (COM_ERROR_SCALE * COM_ERROR_SCALE));
    null += std::min(e_N / (NULL_ERROR_SCALE * NULL_ERROR_SCALE), PENALTY_CAP);
    com_sq += e_G;
    null_sq += e_N;
    double tn = 0.0, t2 = 0.0;
    for (int k = 0; k < n; ++k) {
      const double t = row[TAU + k], u = t / tau_max[k];
      tn += u * u;
      t2 += t * t;
    }
    torque += tn;
    tau_sq += t2;
    if (row[PUSHED] > 0.5) push_force = row + PUSH;
    if (row[MEASURED] < 0.5) continue;
    measured = true;
    for (int k = 0; k < 2; ++k) {
      if (row[CONTACT + k] < 0.5) continue;
      const double v = std::hypot(row[SOLE_V + 3 * k], row[SOLE_V + 3 * k + 1]);
      const double s = v / SLIP_SPEED_SCALE;
      slip_sum += std::min(s * s, PENALTY_CAP);
      slip_speed = std::max(slip_speed, v);
      if (planned[2 * i + k] != 0) {
        const double *ref = feet + 6 * i + 3 * k;
        const double gap =
            std::hypot(row[SOLES + 3 * k] - ref[0], row[SOLES + 3 * k + 1] - ref[1]);
        slip = std::max(slip, gap);
      }
    }
  }
  double *w = summary;
  *w++ = ticks;
  *w++ = com;
  *w++ = slip_sum;
  *w++ = null;
  *w++ = torque / n;
  *w++ = com_sq;
  *w++ = null_sq;
  *w++ = tau_sq / n;
  *w++ = slip;
  *w++ = slip_speed;
  *w++ = push_force != nullptr ? 1.0 : 0.0;
  for (int k = 0; k < 3; ++k) *w++ = push_force != nullptr ? push_force[k] : 0.0;
  *w++ = has_output ? 1.0 : 0.0;
  double dG = 0.0, dC = 0.0, LN = 0.0, sigma = 0.0;
  if (has_output) {
    const Output &o = ctl.output();
    dG = o.delta_G.norm();
    if (measured) {
      double s2 = 0.0;
      for (int k = 0; k < 2; ++k) {
        for (int i = 0; i < 3; ++i) {
          const double d = o.lambda_tilde[6 * k + i] - wrenches[6 * k + i];
          s2 += d * d;
        }
      }
      dC = std::sqrt(s2);
    }
    LN = null_task_inertia_norm(ctl.space().T_E_inv, ctl.state().M_xi, ctl.robot().r());
    sigma = ctl.task_jacobian_sigma_min();
  }
  *w++ = dG;
  *w++ = dC;
  *w++ = LN;
  *w = sigma;
}

}  // namespace etsc
