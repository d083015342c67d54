// The ticks of one environment step in one call (stage 3): for each tick the twin of
// MarchSimulation.control_step in etsc_gym/sim/simulation.py (the reference and the pushes read
// from a precomputed plan, the contact mode, the control tick, the MuJoCo steps, the failure
// check, the contacts and soles after the tick), writing one row of physical quantities per
// tick (RUN_COLUMNS) that the Python side turns into rewards.
#pragma once

#include <array>
#include <string>

#include "sim.hpp"
#include "tick.hpp"

namespace etsc {

// The plan of the ticks ahead, row i at times[i] (row-major views, `rows` rows).
struct TickPlan {
  const double *times = nullptr;           // (rows) [s]
  const double *refs = nullptr;            // (rows, REF_SIZE)
  const unsigned char *planned = nullptr;  // (rows, 2) planned contact (left, right), 0/1
  const double *push = nullptr;            // (rows, 3) [N], world axes
  const unsigned char *push_on = nullptr;  // (rows) a push acts at times[i]
  long rows = 0;
};

// The per-tick row, in order: (name, width), of the paper robot (n = 22, r = 4); a robot with
// n joints and r null rows has the same columns with null_rate r and tau n wide (run_layout).
// The Python side reads the layout from the module (RUN_COLUMNS, run_columns(n, r)).
struct RunColumn {
  const char *name;
  int width;
};
constexpr std::array<RunColumn, 10> RUN_COLUMNS{{
    {"t", 1},                // start time of the tick [s]
    {"com_error", 3},        // e_G = x_G,d - x_G [m]
    {"null_rate", 4},        // ė_N [1/s]
    {"tau", 22},             // the applied torque [N m]
    {"measured", 1},         // 1: the tick did not diverge (the rows below are valid)
    {"in_contact", 2},       // feet touching after the tick (left, right), 0/1
    {"sole_positions", 6},   // (2, 3) sole origins after the tick [m]
    {"sole_velocities", 6},  // (2, 3) their linear velocities [m/s], world axes
    {"push_active", 1},      // 1: a push acted during the tick
    {"push_force", 3},       // its force [N] (zeros if none)
}};
constexpr int run_width() {
  int w = 0;
  for (const RunColumn &c : RUN_COLUMNS) w += c.width;
  return w;
}
constexpr int RUN_WIDTH = run_width();

// The row of a robot with n joints and r null rows: RUN_COLUMNS with null_rate r and tau n
// wide, and the offset of each column.
struct RunLayout {
  std::array<RunColumn, RUN_COLUMNS.size()> columns{};
  int width = 0;
  int t = 0, com_error = 0, null_rate = 0, tau = 0, measured = 0, in_contact = 0,
      sole_positions = 0, sole_velocities = 0, push_active = 0, push_force = 0;
  int n = 0, r = 0;
};
RunLayout run_layout(int n, int r);

struct RunResult {
  int ticks = 0;          // ticks completed (rows written)
  bool fell = false, diverged = false;
  bool has_output = false;  // the controller's output is the last completed tick's
  int last_mode = 0;        // contact mode of the last completed tick (0..3)
  std::string stop;         // why the run stopped early: "", "fell", "diverged",
                            // "time mismatch" (the plan's time is not the simulation's)
  std::array<bool, 2> in_contact{};  // after the last completed tick
  std::array<double, 12> wrenches{};  // ... and the contact wrenches about the sole origins
};

// Runs up to n ticks from plan row `row0` (rows row0 .. row0 + n must exist: the push after a
// tick is the next row's). push_body < 0: no pushes (xfrc_applied untouched). residual: the
// δẍ_E added at every tick, or null. Writes row j of `out` (n x RUN_WIDTH) per completed tick.
// Never throws on numbers: a failed tick (non-finite state, a failed factorization, non-finite
// torque) ends the run with diverged = true, as control_step's "diverged" path.
RunResult run_ticks(Controller &ctl, const Stepper &st, const TickPlan &plan, int push_body,
                    long row0, int n, const double *residual, double *out);

}  // namespace etsc
