// The summary of one environment step's ticks (the C++ twin of summarize_ticks in
// etsc_gym/envs/march/rewards.py) and the diagnostics the env reports of the step's last tick
// (ETSCMarchEnv._diagnostics: ‖δ_G‖, ‖δ_C‖, ‖Λ̃_N‖_F of (10)), computed from the RUN_COLUMNS rows
// and the controller's last tick, so that Python gets back only what it reports.
#pragma once

#include <array>

#include "runner.hpp"

namespace etsc {

// The summary vector, in order: (name, width). The Python side reads the layout from the module.
constexpr std::array<RunColumn, 17> SUMMARY_COLUMNS{{
    {"ticks", 1},            // ticks summarized
    {"com", 1},              // Σ exp(-(‖e_G‖ / 0.01 m)²)
    {"slip", 1},             // Σ Σ_k min((‖v_xy,k‖ / 0.05 m/s)², 100), feet in contact
    {"null", 1},             // Σ min(‖ė_N / 0.1 1/s‖², 100)
    {"torque", 1},           // Σ mean_i (τ_i / τ_max,i)²
    {"com_sq", 1},           // Σ ‖e_G‖² [m²]
    {"null_sq", 1},          // Σ ‖ė_N‖² [1/s²]
    {"tau_sq", 1},           // Σ mean_i τ_i² [N² m²]
    {"foot_slip", 1},        // max horizontal sole-to-reference distance, planned and in contact [m]
    {"foot_slip_speed", 1},  // max horizontal sole speed in contact [m/s]
    {"push_active", 1},      // 1: a push acted during one of the ticks
    {"push_force", 3},       // the force of the last pushed tick [N] (zeros if none)
    {"has_output", 1},       // 1: the norms below are of the last tick's output
    {"delta_G_norm", 1},     // ‖δ_G‖ of the last tick
    {"delta_C_norm", 1},     // ‖planned - measured foot forces‖ [N] (wrenches after the run)
    {"Lambda_N_norm", 1},    // ‖Λ̃_N‖_F = ‖(T_E^-1)_N^T M_ξ (T_E^-1)_T‖_F, (10)
    {"task_jacobian_sigma_min", 1},  // σ_min(Ĵ_T) at the last tick's state
}};
constexpr int summary_width() {
  int w = 0;
  for (const RunColumn &c : SUMMARY_COLUMNS) w += c.width;
  return w;
}
constexpr int SUMMARY_WIDTH = summary_width();

// Reward scales of rewards.py (COM_ERROR_SCALE, SLIP_SPEED_SCALE, NULL_ERROR_SCALE, PENALTY_CAP).
constexpr double COM_ERROR_SCALE = 0.01, SLIP_SPEED_SCALE = 0.05, NULL_ERROR_SCALE = 0.1,
                 PENALTY_CAP = 100.0;

// Writes the SUMMARY_COLUMNS of `ticks` rows (run_layout(n, r of ctl's robot) each) into
// `summary`: planned (ticks, 2) the planned contacts, feet (ticks, 2, 3) the foot references
// [m], tau_max (n) the motor limits [N m]. The norms are those of ctl's last tick when has_output (else 0); δ_C uses the
// contact wrenches (12) measured after the run's last measured tick (0 if no row is measured).
void summarize_step(const double *rows, int ticks, const unsigned char *planned,
                    const double *feet, const double *tau_max, int n, const Controller &ctl,
                    bool has_output, const double *wrenches, double *summary);

// ‖Λ̃_N‖_F of (10): the Frobenius norm of the null rows x task columns of Λ_E (9),
// (T_E^-1)_N^T M_ξ (T_E^-1)_T, with (T_E^-1)_N the last r columns of T_E^-1.
double null_task_inertia_norm(const Mat &T_E_inv, const Mat &M_xi, int r);

}  // namespace etsc
