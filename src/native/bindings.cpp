// etsc_gym._native: the thin, checked nanobind binding of the compiled control tick.
// Every entry point checks shapes, dtypes, finiteness and values before touching the core;
// misuse raises a Python exception (TypeError, ValueError, FloatingPointError), a failed
// factorization numpy.linalg.LinAlgError, never a crash.
#include <cmath>
#include <string>

#include <mujoco/mujoco.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/map.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>
#include <pinocchio/algorithm/crba.hpp>

#include "tick.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using etsc::Mat;
using etsc::Vec;
using Array1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Array2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Out1 = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

[[noreturn]] void raise_floating(const std::string &msg) {
  PyErr_SetString(PyExc_FloatingPointError, msg.c_str());
  throw nb::python_error();
}

void check_size(const char *name, size_t got, size_t want) {
  if (got != want) {
    throw std::invalid_argument(std::string(name) + " must have shape (" + std::to_string(want) +
                                ",), got (" + std::to_string(got) + ",)");
  }
}

Vec vector_of(const char *name, const Array1 &a, size_t size, bool finite = true) {
  check_size(name, a.shape(0), size);
  Vec out = Eigen::Map<const Vec>(a.data(), static_cast<Eigen::Index>(size));
  if (finite && !out.allFinite()) {
    throw std::invalid_argument(std::string(name) + " must be finite");
  }
  return out;
}

double finite_number(const char *name, double x, bool positive) {
  if (!std::isfinite(x) || (positive && !(x > 0.0))) {
    throw std::invalid_argument(std::string(name) + (positive ? " must be a finite number > 0"
                                                              : " must be a finite number") +
                                ", got " + std::to_string(x));
  }
  return x;
}

etsc::Kind kind_of(const std::string &kind) {
  if (kind == "kdc") return etsc::Kind::kdc;
  if (kind == "idc") return etsc::Kind::idc;
  if (kind == "osc") return etsc::Kind::osc;
  if (kind == "osc_full") return etsc::Kind::osc_full;
  throw std::invalid_argument("kind must be one of ('kdc', 'idc', 'osc', 'osc_full'), got '" +
                              kind + "'");
}

// Writes `M` row-major into buf[off:off + size] and advances off.
template <typename Derived>
void put(double *buf, size_t &off, const Eigen::MatrixBase<Derived> &M) {
  Eigen::Map<RowMat>(buf + off, M.rows(), M.cols()) = M;
  off += static_cast<size_t>(M.size());
}

struct Native {
  etsc::Controller ctl;
  size_t small_size = 0, big_size = 0;

  explicit Native(etsc::Controller c) : ctl(std::move(c)) {
    const size_t nq = ctl.robot().model.nq, nv = ctl.robot().nv(), n = ctl.robot().n(),
                 r = ctl.robot().r(), m = etsc::M_TASK, T = etsc::N_TASK_ROWS;
    small_size = 2 * n + nv + 2 * T + 4 * r + n + m + 6 + nq + nv + nv + 3 + m + nv + nv + 18 +
                 6 + 6 + 24 + 9;
    big_size = 4 * nv * nv + nv + 2 * m * nv + nv * nv + n * m + n * r + r * nv + 2 * nv * nv +
               r * r;
  }

  nb::tuple compute(const Array1 &q, const Array1 &v, const Array1 &ref, int mode,
                    std::optional<Array1> residual, Out1 small, Out1 big) {
    const etsc::RobotModel &robot = ctl.robot();
    const size_t nq = robot.model.nq, nv = robot.nv();
    check_size("q", q.shape(0), nq);
    check_size("v", v.shape(0), nv);
    check_size("ref", ref.shape(0), etsc::REF_SIZE);
    check_size("small", small.shape(0), small_size);
    check_size("big", big.shape(0), big_size);
    if (mode < 0 || mode > 3) {
      throw std::invalid_argument("mode must be 0 (no contact), 1 (left), 2 (right) or 3 (both), "
                                  "got " + std::to_string(mode));
    }
    const Vec qv = Eigen::Map<const Vec>(q.data(), nq);
    const Vec vv = Eigen::Map<const Vec>(v.data(), nv);
    if (!qv.allFinite() || !vv.allFinite()) raise_floating("non-finite state (q, v)");
    if (!Eigen::Map<const Vec>(ref.data(), etsc::REF_SIZE).allFinite()) {
      raise_floating("non-finite reference");
    }
    const double *res = nullptr;
    if (residual) {
      check_size("xdd_residual", residual->shape(0), nv);
      if (!Eigen::Map<const Vec>(residual->data(), nv).allFinite()) {
        raise_floating("non-finite xdd_residual");
      }
      res = residual->data();
    }
    {
      nb::gil_scoped_release release;
      ctl.compute(qv, vv, ref.data(), mode, res);
    }
    return outputs(small, big);
  }

  // The last tick's outputs into the buffers: (qp_status, qp_solved, has_M_xi_dot).
  nb::tuple outputs(Out1 small, Out1 big) const {
    check_size("small", small.shape(0), small_size);
    check_size("big", big.shape(0), big_size);
    if (ctl.output().tau.size() == 0) throw std::invalid_argument("no tick was computed yet");
    const size_t nv = ctl.robot().nv();
    const etsc::Output &o = ctl.output();
    const etsc::State &s = ctl.state();
    const etsc::Space &sp = ctl.space();
    double *a = small.data();
    size_t off = 0;
    put(a, off, o.tau);
    put(a, off, o.tau_unclipped);
    put(a, off, o.xdd_E_ref);
    put(a, off, o.e);
    put(a, off, o.e_dot);
    put(a, off, o.xdot_N_d);
    put(a, off, o.e_N_dot);
    put(a, off, o.e_N_int);
    put(a, off, o.nvej);
    put(a, off, o.e_N_dot_idc);
    put(a, off, o.lambda_tilde);
    put(a, off, o.delta_G);
    put(a, off, s.q);
    put(a, off, s.v);
    put(a, off, s.xi);
    put(a, off, s.p_G);
    put(a, off, s.task_drift);
    put(a, off, sp.T_E_dot_xi);
    put(a, off, sp.xdot_E);
    for (int k = 0; k < 2; ++k) put(a, off, s.foot_poses[k].rotation());
    for (int k = 0; k < 2; ++k) put(a, off, s.foot_poses[k].translation());
    for (int k = 0; k < 2; ++k) put(a, off, s.hand_positions[k]);
    for (int k = 0; k < 2; ++k) put(a, off, s.contact_world[k]);
    put(a, off, s.R_B);
    double *B = big.data();
    off = 0;
    put(B, off, s.M);
    put(B, off, s.X);
    put(B, off, s.X_inv);
    put(B, off, s.M_xi);
    put(B, off, s.C_xi);
    put(B, off, s.J_xi);
    put(B, off, s.J_xi_dot);
    if (s.has_M_xi_dot) {
      put(B, off, s.M_xi_dot);
    } else {
      off += nv * nv;
    }
    put(B, off, sp.J_sharp);
    put(B, off, sp.V_hat);
    put(B, off, sp.J_N);
    put(B, off, sp.T_E);
    put(B, off, sp.T_E_inv);
    put(B, off, sp.Lambda_NN);
    return nb::make_tuple(o.qp_status, o.qp_solved, s.has_M_xi_dot);
  }
};

Native make_native(const std::optional<std::string> &mjcf,
                   const std::array<std::string, 2> &foot_frames,
                   const std::array<std::string, 2> &hand_frames, const Array2 &corners,
                   const std::vector<int> &posture, const std::string &kind, const Array1 &eta,
                   const Array1 &q_d, double kappa, double control_dt, double null_integral_limit,
                   bool clip_torque, const Array1 &tau_limits, const Array1 &K_P,
                   const Array1 &K_D, double kd_null, double ki_null, double qp_mu,
                   const Array1 &qp_W_G, const Array1 &qp_W_C, double qp_regularization,
                   std::optional<double> qp_f_max, double qp_force_scale, double qp_eps_abs,
                   int qp_max_iter, const std::string &qp_solver, const std::string &qp_on_failure,
                   const std::optional<std::string> &model) {
  if (corners.shape(0) != 4 || corners.shape(1) != 3) {
    throw std::invalid_argument("corners must have shape (4, 3)");
  }
  const etsc::Corners c = Eigen::Map<const etsc::Corners>(corners.data());
  if (!c.allFinite()) throw std::invalid_argument("corners must be finite");
  if (mjcf.has_value() == model.has_value()) {
    throw std::invalid_argument(
        "give exactly one of mjcf (the path of the paper robot's MJCF) and model (a described "
        "robot's pinocchio Model, model.saveToString())");
  }
  etsc::RobotModel robot;
  if (mjcf) {
    robot = etsc::make_robot(*mjcf, foot_frames, hand_frames, c, posture);
  } else {
    pinocchio::Model pm;
    etsc::build_model_from_text(*model, pm);
    robot = etsc::make_robot(std::move(pm), foot_frames, hand_frames, c, posture);
  }
  const size_t n = robot.n();
  etsc::ControllerConfig cfg;
  cfg.kind = kind_of(kind);
  cfg.eta = vector_of("eta", eta, n);
  if ((cfg.eta.array() < 0.0).any()) throw std::invalid_argument("eta must be >= 0");
  cfg.q_d = vector_of("q_d", q_d, n);
  cfg.kappa = finite_number("kappa", kappa, true);
  cfg.control_dt = finite_number("control_dt", control_dt, true);
  cfg.null_integral_limit = finite_number("null_integral_limit", null_integral_limit, true);
  cfg.clip_torque = clip_torque;
  cfg.tau_limits = vector_of("tau_limits", tau_limits, n);
  if (!(cfg.tau_limits.array() > 0.0).all()) throw std::invalid_argument("tau_limits must be > 0");
  cfg.K_P = vector_of("K_P", K_P, etsc::N_TASK_ROWS);
  cfg.K_D = vector_of("K_D", K_D, etsc::N_TASK_ROWS);
  cfg.kd_null = finite_number("kd_null", kd_null, true);
  cfg.ki_null = finite_number("ki_null", ki_null, true);
  cfg.qp.mu = finite_number("qp_mu", qp_mu, true);
  cfg.qp.W_G = vector_of("qp_W_G", qp_W_G, 6);
  cfg.qp.W_C = vector_of("qp_W_C", qp_W_C, 6);
  if ((cfg.qp.W_G.array() < 0).any() || (cfg.qp.W_C.array() < 0).any()) {
    throw std::invalid_argument("qp_W_G and qp_W_C must be >= 0");
  }
  cfg.qp.regularization = finite_number("qp_regularization", qp_regularization, true);
  cfg.qp.f_max = qp_f_max ? finite_number("qp_f_max", *qp_f_max, true) : 0.0;
  cfg.qp.force_scale = finite_number("qp_force_scale", qp_force_scale, true);
  cfg.qp.eps_abs = finite_number("qp_eps_abs", qp_eps_abs, true);
  if (qp_max_iter < 1) throw std::invalid_argument("qp_max_iter must be >= 1");
  cfg.qp.max_iter = qp_max_iter;
  if (qp_on_failure != "hold_last" && qp_on_failure != "zero_force") {
    throw std::invalid_argument("qp_on_failure must be 'hold_last' or 'zero_force', got '" +
                                qp_on_failure + "'");
  }
  cfg.qp.zero_force_on_failure = qp_on_failure == "zero_force";
  if (qp_solver != "active_set" && qp_solver != "proxqp") {
    throw std::invalid_argument("qp_solver must be 'active_set' or 'proxqp', got '" + qp_solver +
                                "'");
  }
  cfg.qp.proxqp = qp_solver == "proxqp";
  return Native(etsc::Controller(std::move(robot), std::move(cfg)));
}

nb::object optional_vector(bool has, const Vec &x) {
  if (!has) return nb::none();
  nb::list out;
  for (Eigen::Index i = 0; i < x.size(); ++i) out.append(x[i]);
  return out;
}

// ---- the core's state for pickling: export_state() / import_state(...) ----------------------
// One contact mode's QP warm start: (has_last, on, sx, sy, top, has_last_forces, last_forces
// row-major (4k x 3) or empty); None for a mode not set up since the last reset.
using ModeState = std::tuple<bool, std::vector<int>, std::vector<int>, std::vector<int>,
                             std::vector<int>, bool, std::vector<double>>;

std::vector<int> int_list(const Eigen::ArrayXi &a) { return {a.data(), a.data() + a.size()}; }

Eigen::ArrayXi int_array(const std::vector<int> &v) {
  return Eigen::Map<const Eigen::ArrayXi>(v.data(), static_cast<Eigen::Index>(v.size()));
}

nb::dict export_state(Native &s) {
  const etsc::Controller &c = s.ctl;
  const etsc::ContactQP &qp = s.ctl.qp();
  nb::list modes;
  for (const auto &w : qp.export_warm_start()) {
    if (!w.ready) {
      modes.append(nb::none());
      continue;
    }
    std::vector<double> forces;
    if (w.has_last_forces) {
      for (Eigen::Index i = 0; i < w.last_forces.rows(); ++i)
        for (Eigen::Index j = 0; j < 3; ++j) forces.push_back(w.last_forces(i, j));
    }
    modes.append(nb::cast(ModeState(w.has_last, int_list(w.last.on), int_list(w.last.sx),
                                    int_list(w.last.sy), int_list(w.last.top),
                                    w.has_last_forces, forces)));
  }
  nb::dict out;
  out["e_N_int"] = optional_vector(true, c.e_N_int);
  out["prev_xdot_N_d"] = optional_vector(c.has_prev, c.prev_xdot_N_d);
  out["torque_saturations"] = c.torque_saturations;
  out["qp_solves"] = qp.solves;
  out["qp_failures"] = qp.failures;
  out["qp_failure_reasons"] = qp.failure_reasons;
  out["qp_modes"] = modes;
  return out;
}

long count_of(const char *name, long x) {
  if (x < 0) throw std::invalid_argument(std::string(name) + " must be >= 0");
  return x;
}

Vec list_vector(const char *name, const std::vector<double> &x, size_t size) {
  check_size(name, x.size(), size);
  Vec out = Eigen::Map<const Vec>(x.data(), static_cast<Eigen::Index>(size));
  if (!out.allFinite()) throw std::invalid_argument(std::string(name) + " must be finite");
  return out;
}

void import_state(Native &s, const std::vector<double> &e_N_int,
                  const std::optional<std::vector<double>> &prev_xdot_N_d,
                  long torque_saturations, long qp_solves, long qp_failures,
                  const std::map<std::string, long> &qp_failure_reasons,
                  const std::vector<std::optional<ModeState>> &qp_modes) {
  // Everything is checked before anything changes.
  const size_t r = s.ctl.robot().r();
  const Vec e_int = list_vector("e_N_int", e_N_int, r);
  Vec prev;
  if (prev_xdot_N_d) prev = list_vector("prev_xdot_N_d", *prev_xdot_N_d, r);
  count_of("torque_saturations", torque_saturations);
  count_of("qp_solves", qp_solves);
  count_of("qp_failures", qp_failures);
  if (qp_failures > qp_solves) throw std::invalid_argument("qp_failures must be <= qp_solves");
  for (const auto &[reason, count] : qp_failure_reasons) {
    count_of(("qp_failure_reasons['" + reason + "']").c_str(), count);
  }
  if (qp_modes.size() != 3) {
    throw std::invalid_argument("qp_modes must hold 3 entries (left, right, both), got " +
                                std::to_string(qp_modes.size()));
  }
  std::array<etsc::ContactQP::ModeWarmStart, 3> warm;
  for (int i = 0; i < 3; ++i) {
    if (!qp_modes[i]) continue;
    const auto &[has_last, on, sx, sy, top, has_forces, forces] = *qp_modes[i];
    etsc::ContactQP::ModeWarmStart &w = warm[i];
    w.ready = true;
    w.has_last = has_last;
    w.last.on = int_array(on);
    w.last.sx = int_array(sx);
    w.last.sy = int_array(sy);
    w.last.top = int_array(top);
    w.has_last_forces = has_forces;
    if (has_forces) {
      if (forces.size() % 3 != 0) {
        throw std::invalid_argument("qp_modes[" + std::to_string(i) +
                                    "]: last_forces must hold 3 numbers per point");
      }
      const Eigen::Index rows = static_cast<Eigen::Index>(forces.size() / 3);
      w.last_forces = Eigen::Map<const RowMat>(forces.data(), rows, 3);
    }
  }
  s.ctl.qp().import_warm_start(warm);  // checks the working sets and forces first
  s.ctl.e_N_int = e_int;
  s.ctl.has_prev = prev_xdot_N_d.has_value();
  if (s.ctl.has_prev) s.ctl.prev_xdot_N_d = prev;
  s.ctl.torque_saturations = torque_saturations;
  etsc::ContactQP &qp = s.ctl.qp();
  qp.solves = qp_solves;
  qp.failures = qp_failures;
  qp.failure_reasons = qp_failure_reasons;
}
// ---- end of the core's state for pickling ------------------------------------------------------

}  // namespace

void bind_sim(nb::module_ &mod);     // sim_bindings.cpp
void bind_runner(nb::module_ &mod);  // runner_bindings.cpp

// The C++ controller of a Python etsc_gym._native.Controller (for runner_bindings.cpp).
etsc::Controller &controller_of(nb::handle core) {
  if (!nb::isinstance<Native>(core)) {
    throw nb::type_error("expected an etsc_gym._native.Controller");
  }
  return nb::cast<Native &>(core).ctl;
}

NB_MODULE(_native, mod) {
  mod.doc() = "The compiled control tick of etsc-gym (KDC, IDC, OSC, osc_full).";
  // Kept for the life of the process (never decref'd at interpreter shutdown).
  static nb::handle lin_alg_error =
      nb::object(nb::module_::import_("numpy.linalg").attr("LinAlgError")).release();
  nb::register_exception_translator(
      [](const std::exception_ptr &p, void *payload) {
        try {
          std::rethrow_exception(p);
        } catch (const etsc::LinAlgError &e) {
          PyErr_SetString(static_cast<nb::handle *>(payload)->ptr(), e.what());
        }
      },
      &lin_alg_error);
  mod.attr("REF_SIZE") = etsc::REF_SIZE;
  mod.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  // The Controller takes any described robot (model=...), the Stepper its joint order, and
  // run_ticks its row layout (run_columns): etsc_gym.control.native checks for this.
  mod.attr("DESCRIBED_ROBOTS") = true;
  mod.attr("MUJOCO_VERSION") = mjVERSION_HEADER;
  mod.def("mujoco_library_version", []() { return std::string(mj_versionString()); },
          "The version string of the libmujoco the module is linked to.");

  bind_sim(mod);
  bind_runner(mod);
  mod.def(
      "qp_kkt_residual",
      [](const Array2 &P, const Array1 &q, const Array1 &x, double mu,
         std::optional<double> f_max) {
        const size_t n = x.shape(0);
        if (P.shape(0) != n || P.shape(1) != n || q.shape(0) != n || n % 3 != 0) {
          throw std::invalid_argument(
              "qp_kkt_residual: x and q must have shape (n,), P (n, n), n a multiple of 3; got "
              "P (" + std::to_string(P.shape(0)) + ", " + std::to_string(P.shape(1)) +
              "), q (" + std::to_string(q.shape(0)) + ",), x (" + std::to_string(n) + ",)");
        }
        const auto N = static_cast<Eigen::Index>(n);
        const Mat Pm = Eigen::Map<const RowMat>(P.data(), N, N);
        const Vec qv = Eigen::Map<const Vec>(q.data(), N), xv = Eigen::Map<const Vec>(x.data(), N);
        const double m = finite_number("mu", mu, true);
        const double fm = f_max ? finite_number("f_max", *f_max, true) : 0.0;
        return etsc::kkt_natural_residual(Pm, qv, xv, m, fm);
      },
      "P"_a, "q"_a, "x"_a, "mu"_a, "f_max"_a.none(),
      "The natural KKT residual ||x - Proj_C(x - (P x + q))||_inf of the scaled contact QP "
      "(15) at x (3 per point), C the per-point friction pyramid (f_max: the scaled normal "
      "bound, or None); +inf for non-finite data.");

  nb::class_<Native>(mod, "Controller")
      .def(nb::new_(&make_native), "mjcf"_a.none(), "foot_frames"_a, "hand_frames"_a, "corners"_a,
           "posture"_a, "kind"_a, "eta"_a, "q_d"_a, "kappa"_a, "control_dt"_a,
           "null_integral_limit"_a, "clip_torque"_a, "tau_limits"_a, "K_P"_a, "K_D"_a,
           "kd_null"_a, "ki_null"_a, "qp_mu"_a, "qp_W_G"_a, "qp_W_C"_a, "qp_regularization"_a,
           "qp_f_max"_a.none(), "qp_force_scale"_a, "qp_eps_abs"_a, "qp_max_iter"_a,
           "qp_solver"_a, "qp_on_failure"_a = "hold_last", "model"_a.none() = nb::none(),
           "The tick of the robot of `mjcf` (the paper robot's MJCF path; None with `model`) "
           "or of `model` (a described robot's pinocchio Model as model.saveToString(): the "
           "Python side's model bit for bit, its created sole and hand frames included).")
      .def("compute", &Native::compute, "q"_a, "v"_a, "ref"_a, "mode"_a,
           "xdd_residual"_a.none(), "small"_a.noconvert(), "big"_a.noconvert(),
           "One tick; fills the output buffers, returns (qp_status, qp_solved, has_M_xi_dot).")
      .def("outputs", &Native::outputs, "small"_a.noconvert(), "big"_a.noconvert(),
           "The last tick's outputs into the buffers, as compute; (qp_status, qp_solved, "
           "has_M_xi_dot).")
      .def_prop_ro("small_size", [](const Native &s) { return s.small_size; })
      .def_prop_ro("big_size", [](const Native &s) { return s.big_size; })
      .def_prop_ro("nq", [](const Native &s) { return s.ctl.robot().model.nq; })
      .def_prop_ro("nv", [](const Native &s) { return s.ctl.robot().nv(); })
      .def_prop_ro("total_mass", [](const Native &s) { return s.ctl.robot().total_mass; })
      .def_prop_ro("foot_frames",
                   [](const Native &s) {
                     return std::array<size_t, 2>{s.ctl.robot().feet[0], s.ctl.robot().feet[1]};
                   })
      .def_prop_ro("hand_frames",
                   [](const Native &s) {
                     return std::array<size_t, 2>{s.ctl.robot().hands[0],
                                                  s.ctl.robot().hands[1]};
                   })
      .def("reset", [](Native &s) { s.ctl.reset(); },
           "Forget the integrator, the ẋ_N,d history and the QP warm starts.")
      .def(
          "set_gains",
          [](Native &s, const Array1 &K_P, const Array1 &K_D, double kd_null, double ki_null) {
            const Vec kp = vector_of("K_P", K_P, etsc::N_TASK_ROWS);
            const Vec kd = vector_of("K_D", K_D, etsc::N_TASK_ROWS);
            s.ctl.set_gains(kp, kd, finite_number("kd_null", kd_null, true),
                            finite_number("ki_null", ki_null, true));
          },
          "K_P"_a, "K_D"_a, "kd_null"_a, "ki_null"_a)
      .def(
          "get_integrator",
          [](const Native &s) {
            return nb::make_tuple(optional_vector(true, s.ctl.e_N_int),
                                  optional_vector(s.ctl.has_prev, s.ctl.prev_xdot_N_d));
          },
          "(∫ė_N dt, previous ẋ_N,d or None).")
      .def(
          "set_integrator",
          [](Native &s, const Array1 &e_N_int, std::optional<Array1> prev) {
            const size_t r = s.ctl.robot().r();
            s.ctl.e_N_int = vector_of("e_N_int", e_N_int, r);
            s.ctl.has_prev = prev.has_value();
            if (prev) s.ctl.prev_xdot_N_d = vector_of("prev_xdot_N_d", *prev, r);
          },
          "e_N_int"_a, "prev_xdot_N_d"_a.none())
      .def(
          "mass_matrix",
          [](Native &s, const Array1 &q) {
            const etsc::RobotModel &robot = s.ctl.robot();
            const Vec qv = vector_of("q", q, robot.model.nq);
            pinocchio::Data data(robot.model);
            pinocchio::crba(robot.model, data, qv);
            Mat M = data.M.triangularView<Eigen::Upper>();
            M.triangularView<Eigen::StrictlyLower>() = M.transpose();
            nb::list rows;
            for (Eigen::Index i = 0; i < M.rows(); ++i) {
              nb::list row;
              for (Eigen::Index j = 0; j < M.cols(); ++j) row.append(M(i, j));
              rows.append(row);
            }
            return rows;
          },
          "q"_a, "M(q) of the C++ model (CRBA), as nested lists.")
      .def(
          "qp_point_forces",
          [](const Native &s) {
            const Mat &f = s.ctl.qp_result().forces;
            nb::list rows;
            for (Eigen::Index i = 0; i < f.rows(); ++i) {
              rows.append(nb::make_tuple(f(i, 0), f(i, 1), f(i, 2)));
            }
            return rows;
          },
          "The point forces [N] of the last QP solve (rows: sole corners of the contact feet).")
      .def_prop_ro("qp_last_solve_ns", [](Native &s) { return s.ctl.qp().last_solve_ns; },
                   "Duration of the last QP solve [ns] (0 before the first).")
      .def_prop_ro("qp_solves", [](Native &s) { return s.ctl.qp().solves; })
      .def_prop_ro("qp_failures", [](Native &s) { return s.ctl.qp().failures; })
      .def_prop_ro("qp_failure_reasons", [](Native &s) { return s.ctl.qp().failure_reasons; })
      .def_prop_ro("torque_saturations", [](Native &s) { return s.ctl.torque_saturations; })
      .def_prop_rw(
          "qp_inject_failures", [](Native &s) { return s.ctl.qp().inject_failures; },
          [](Native &s, long k) {
            if (k < 0) throw std::invalid_argument("qp_inject_failures must be >= 0");
            s.ctl.qp().inject_failures = k;
          },
          "Fault injection: the next k QP solves with a foot in contact use the fallback "
          "(status 'fallback:injected').")
      .def_prop_ro("qp_iterations", [](Native &s) { return s.ctl.qp_result().iterations; },
                   "Active-set iterations of the last QP solve (0 without a solve).")
      .def_prop_rw(
          "torque_over_limit_peak", [](Native &s) { return s.ctl.torque_over_limit_peak; },
          [](Native &s, double x) {
            s.ctl.torque_over_limit_peak = finite_number("torque_over_limit_peak", x, false);
          },
          "max over the ticks since it was set of max_i (|τ_i| - τ_max,i) before clipping, "
          "floored at the value set (0: none over the limit) [N m].")
      .def(
          "qp_kkt_residual",
          [](Native &s) {
            if (s.ctl.output().qp_status == "no_contact") return 0.0;
            return s.ctl.qp().kkt_residual(s.ctl.qp_result().forces);
          },
          "KKT residual of the last tick's contact QP (15) at its returned forces (natural "
          "residual, scaled units: force / qp_force_scale); 0 without contact or before a solve.")
      .def("task_jacobian_sigma_min",
           [](const Native &s) { return s.ctl.task_jacobian_sigma_min(); },
           "σ_min of Ĵ_T (the task Jacobian's joint block) at the last tick's state; 0 before "
           "the first tick.")
      .def("export_state", &export_state,
           "What the tick carries to the next one, as plain Python values (for pickling): "
           "e_N_int, prev_xdot_N_d (or None), torque_saturations, qp_solves, qp_failures, "
           "qp_failure_reasons and qp_modes (per contact mode None or (has_last, on, sx, sy, "
           "top, has_last_forces, last_forces row-major)). Not the gains (set_gains) and not "
           "ProxQP's iterate.")
      .def("import_state", &import_state, "e_N_int"_a, "prev_xdot_N_d"_a.none(),
           "torque_saturations"_a, "qp_solves"_a, "qp_failures"_a, "qp_failure_reasons"_a,
           "qp_modes"_a,
           "Restore export_state()'s values (all checked first; nothing changes on an error). "
           "A ProxQP solve of each contact mode starts cold afterwards.");
}
