// The contact-force QP (15) in C++: the scaled formulation of etsc_gym/control/contact_qp.py
// (point forces at the sole corners, W_G, W_C, ε, linearized friction pyramid), solved exactly
// by an active-set method on the per-point constraints (primal-dual active set warm started
// from the previous tick's working set, then the primal active-set method, Nocedal & Wright
// Alg. 16.3), optionally seeded by proxsuite's dense ProxQP.
#pragma once

#include <array>
#include <map>
#include <memory>
#include <string>

#include <Eigen/Cholesky>

#include "model.hpp"

namespace etsc {

struct QPConfig {
  double mu = 0.7;
  Eigen::Matrix<double, 6, 1> W_G = Eigen::Matrix<double, 6, 1>::Ones();
  Eigen::Matrix<double, 6, 1> W_C = Eigen::Matrix<double, 6, 1>::Constant(1e-4);
  double regularization = 1e-8;
  double f_max = 0.0;  // <= 0: no bound
  double force_scale = 100.0;
  double eps_abs = 1e-7;  // primal feasibility tolerance (scaled units), as daqp's
  int max_iter = 4000;
  // Solve every tick with proxsuite's dense ProxQP (warm started) and polish its solution on
  // the identified working set (the active-set method); else the active set alone, warm
  // started from the previous tick's working set.
  bool proxqp = false;
  // The fallback's forces after a failed solve: zero (true), else the last successful forces
  // of the same contact mode, or the static distribution without one (false).
  bool zero_force_on_failure = false;
  bool has_f_max() const { return f_max > 0.0; }
};

struct QPResult {
  Vec lambda;   // (6k)
  Vec delta_G;  // (6)
  Mat forces;   // (4k, 3) [N]
  std::string status;
  bool solved = true;
  int iterations = 0;
};

// Working set of the per-point constraints: `on` (else f = 0), active friction sides
// sx, sy in {-1, 0, 1}, `top` (f_z = f_max).
struct WorkingSet {
  Eigen::ArrayXi on, sx, sy, top;
  void resize(int n_pts) {
    on.setZero(n_pts);
    sx.setZero(n_pts);
    sy.setZero(n_pts);
    top.setZero(n_pts);
  }
};

struct ProxState;  // proxsuite's solver of one mode (qp.cpp)

struct ModeWorkspace {
  int k = 0, n_pts = 0, n = 0;
  std::shared_ptr<ProxState> prox;
  Mat G, P, Mq;
  Vec q;
  WorkingSet last;
  bool has_last = false;
  Mat last_forces;
  bool has_last_forces = false;
  // scratch of one solve (preallocated by setup)
  Mat KG, KC, T, TP, H, forces;
  Vec c, rhs, g, x, f;
  WorkingSet w, nw;
  Eigen::LLT<Mat> llt;
  void setup(int k_feet);
};

// The KKT residual of (15) at the scaled point forces x (x = f / force_scale, 3 per point):
// the natural residual ‖x - Π_C(x - (P x + q))‖_∞, Π_C the Euclidean projection onto the
// per-point constraints C (|f_x|, |f_y| <= μ f_z, 0 <= f_z, f_z <= f_max / force_scale when
// f_max_scaled > 0). 0 exactly at the QP's minimiser (P positive definite), > 0 elsewhere;
// in the QP's scaled units (force / force_scale, a step of 1 along -∇). Non-finite data give
// +inf. The Python twin is etsc_gym.control.qp.formulation.kkt_residual.
double kkt_natural_residual(const Mat &P, const Vec &q, const Vec &x, double mu,
                            double f_max_scaled);

class ContactQP {
 public:
  explicit ContactQP(const QPConfig &cfg) : cfg_(cfg) {}
  // (15) for the base wrench b, Q_c (6, 6k) and the stacked sole offsets p (4k, 3); mode 1
  // left, 2 right, 3 both (k = 1, 1, 2). Never throws on numbers: failures use the fallback.
  void solve(const Eigen::Matrix<double, 6, 1> &b, const Mat &Q_c, const Mat &p, int mode,
             QPResult &out);
  void reset();
  // kkt_natural_residual of the last solve's QP data at `forces` [N] (QPResult::forces of that
  // solve, fallback forces included); 0 before any solve since the last reset or import.
  double kkt_residual(const Mat &forces) const;
  const QPConfig &config() const { return cfg_; }
  long solves = 0, failures = 0;
  long last_solve_ns = 0;  // duration of the last solve (building the data included)
  // Fault injection: the next `inject_failures` solves with a foot in contact fail (status
  // "fallback:injected"), for testing the failure policies end to end.
  long inject_failures = 0;
  std::map<std::string, long> failure_reasons;

  // ---- warm-start export/import (pickling; bindings.cpp) ---------------------------------
  // Per contact mode (left, right, both): whether the mode has been set up since the last
  // reset, the previous working set and the previous forces. ProxQP's iterate is not part of
  // it: import_warm_start resets it, so a ProxQP solve of a mode starts cold after an import.
  struct ModeWarmStart {
    bool ready = false;
    bool has_last = false;
    WorkingSet last;
    bool has_last_forces = false;
    Mat last_forces;  // (4k, 3) [N] when has_last_forces
  };
  std::array<ModeWarmStart, 3> export_warm_start() const;
  // Throws std::invalid_argument (nothing changed) on sizes or values that do not fit a mode.
  void import_warm_start(const std::array<ModeWarmStart, 3> &warm);
  // ---- end of warm-start export/import ---------------------------------------------------

 private:
  void solve_impl(const Eigen::Matrix<double, 6, 1> &b, const Mat &Q_c, const Mat &p, int mode,
                  QPResult &out);
  void build(ModeWorkspace &ws, const Eigen::Matrix<double, 6, 1> &b, const Mat &Q_c,
             const Mat &p) const;
  bool minimize(ModeWorkspace &ws, const WorkingSet &w, Vec &x) const;
  bool pdas(ModeWorkspace &ws, const WorkingSet &w0, double tol_p, double tol_d, Vec &x,
            int &rounds) const;
  bool primal(ModeWorkspace &ws, Mat xpts, WorkingSet w, double tol_d, Vec &x, int &iters) const;
  void working_set_of(const Mat &xpts, double tau, WorkingSet &w) const;
  void project(Mat &f, double f_max) const;
  bool cold_start(ModeWorkspace &ws, Vec &x0) const;
  bool proxqp_solve(ModeWorkspace &ws, Vec &x0) const;
  void result(const ModeWorkspace &ws, const Mat &forces, const Eigen::Matrix<double, 6, 1> &b,
              const Mat &Q_c, const std::string &status, bool solved, int iters,
              QPResult &out) const;
  void fallback(ModeWorkspace &ws, const std::string &reason,
                const Eigen::Matrix<double, 6, 1> &b, const Mat &Q_c, const Mat &p, int iters,
                QPResult &out);
  QPConfig cfg_;
  ModeWorkspace modes_[3];
  bool ready_[3] = {false, false, false};
  int last_mode_ = 0;  // contact mode of the last solve's QP data in modes_ (0: none)
};

}  // namespace etsc
