"""The whole-body balance controllers KDC, IDC (Sec. 3.1), OSC and OSC-full (Sec. 3.2).

A :class:`WholeBodyController` holds what persists between ticks: the null-space integrator
∫ė_N dt (17), the previous ẋ_N,d (for ẍ_N,d by a backward difference), the contact-force QP
workspace (15) and a scratch pinocchio Data. Each tick, :meth:`WholeBodyController.compute` maps
the measured robot state (pinocchio q, v), the planner's reference and the contact mode to
joint torques:

- KDC, IDC: ξ̇^ref = T_E^-1 (ẍ_E^ref - Ṫ_E ξ) (29), λ̃^opt from the QP, τ by (28). The two differ
  only in the weights: KDC W_T = E_n, W_N = E_{n+6}; IDC W_T = M_22, W_N = M.
- OSC (kind ``osc``): τ = Ĵ_T^T (Λ̃_T ẍ^ref + Γ̃_T ẋ - λ̃^opt) + P_N^T τ_q (20)-(22), with the
  IDC weighting for Ĵ_T^# and P_N, and Γ̃_T ẋ the task columns of Γ_E times ẋ = (ẋ_G, ẋ_T)
  only: the task forces are the full-ξ form T^#T (M T^# (ẍ^ref - Ṫ ξ) + C ξ) minus
  (Γ_GN; Γ_TN) ẋ_N (:func:`laws.osc_null_coupling_forces`, with the exact Coriolis matrix C_ξ of
  :func:`coriolis_matrix_xi`, one more pinocchio pass per tick), so the coupling -Γ̃_N^T ẋ_N
  stays in the closed loop as (24) says. The QP demand is Λ̄ ẍ^ref + Γ̄ ẋ + m̄ḡ from the same
  forces.
- OSC-full (kind ``osc_full``): the same with the full-ξ forces (Γ_TN ẋ_N compensated).
- For both OSC kinds the null-space quantities (ẋ_N, ė_N) are computed with the IDC J_N so that
  their null motion can be reported like the others'.

A residual δẍ_E added to ẍ_E^ref (the RL action of the environments) enters before (29) or (20).

The tick uses the control laws of :mod:`etsc_gym.control.laws` where they are cheap, and
algebraically equal but cheaper forms where a law would solve a full system: (26) through
J_N M^-1 = Λ_NN^-1 V^T for the IDC weights, (28) and the QP demand of (15) from one product
M ξ̇^ref + C ξ. ``tests/test_speed_regression.py`` checks the torques against the laws composed
literally. An optional :class:`TickTimer` (``controller.timer``) records how long each stage
takes; it is None by default and then costs nothing measurable.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from time import perf_counter_ns

import numpy as np
from scipy.linalg.lapack import dposv

from etsc_gym.control import laws
from etsc_gym.control.config import OSC_KINDS, ControllerConfig, Gains
from etsc_gym.control.qp import ContactQP
from etsc_gym.control.reference import Reference
from etsc_gym.control.tasks import N_TASK_ROWS, task_errors
from etsc_gym.dynamics import extended as ext
from etsc_gym.dynamics.coupling import coriolis_matrix_xi
from etsc_gym.dynamics.state import (
    FOOT_ROWS,
    M_TASK,
    DynamicsState,
    compute_state,
)
from etsc_gym.frozen import fast_frozen
from etsc_gym.model.robot import Robot


@dataclass(frozen=True)
class ControlOutput:
    """Everything one tick of a controller computed; the simulation logs it.

    Units: τ [N m]; e, ė [m, rad, m/s, rad/s]; x_N coordinates are unitless (Sec. 4.2);
    forces [N, N m].
    """

    tau: np.ndarray
    tau_unclipped: np.ndarray
    xdd_E_ref: np.ndarray
    e: np.ndarray
    e_dot: np.ndarray
    xdot_N: np.ndarray
    xdot_N_d: np.ndarray
    e_N_dot: np.ndarray
    e_N_int: np.ndarray
    null_velocity_error_joint: np.ndarray
    e_N_dot_idc: np.ndarray
    lambda_tilde: np.ndarray
    delta_G: np.ndarray
    contact_feet: tuple[int, ...]
    qp_status: str
    qp_solved: bool
    state: DynamicsState
    space: ext.ExtendedSpace


#: Stages of one tick reported by :class:`TickTimer`.
TICK_STAGES: tuple[str, ...] = ("pinocchio", "extended", "qp", "torque")


class TickTimer:
    """Durations of the stages of :meth:`WholeBodyController.compute`, one entry per tick [ns].

    Stages: ``pinocchio`` (:func:`compute_state`: pinocchio's terms in ξ-coordinates),
    ``extended`` (:func:`extended_space`: the maps of Sec. 2.2), ``qp`` (the contact QP (15)),
    ``torque`` (the rest of the controller: task errors, the references (14), (17), (26), (29),
    the torque (28) or (20), clipping and the output). ``total`` is the whole tick.
    """

    def __init__(self) -> None:
        self.samples: dict[str, list[int]] = {name: [] for name in (*TICK_STAGES, "total")}

    def record(self, t0: int, t1: int, t2: int, t3: int, t4: int, t5: int) -> None:
        """Append one tick from its six clock readings [ns].

        The readings: start, after the state, after the extended space, before the QP, after
        the QP, end.
        """
        samples = self.samples
        samples["pinocchio"].append(t1 - t0)
        samples["extended"].append(t2 - t1)
        samples["qp"].append(t4 - t3)
        samples["torque"].append((t3 - t2) + (t5 - t4))
        samples["total"].append(t5 - t0)

    def clear(self) -> None:
        """Forget all samples."""
        for values in self.samples.values():
            values.clear()

    def __len__(self) -> int:
        return len(self.samples["total"])


def _no_clock() -> int:
    return 0


class WholeBodyController:
    """KDC, IDC, OSC or OSC-full with its integrator and QP workspace (Sec. 3)."""

    def __init__(self, robot: Robot, config: ControllerConfig | None = None) -> None:
        self.robot = robot
        self.config = config if config is not None else ControllerConfig()
        self.gains: Gains = self.config.gains
        self._data = robot.model.createData()
        self._fd_data = robot.model.createData()
        if len(self.config.eta) != robot.n:
            raise ValueError(
                f"ControllerConfig.eta and q_d have {len(self.config.eta)} entries, but the robot "
                f"{robot.name!r} has n = {robot.n} joints; make the configuration with "
                f"etsc_gym.control.config.robot_controller_config(robot, ...)"
            )
        self._eta = np.asarray(self.config.eta, dtype=float)
        self._q_d = np.asarray(self.config.q_d, dtype=float)
        self._gain_diagonals: tuple[Gains, np.ndarray, np.ndarray] | None = None
        self._tau_limits = np.asarray(robot.torque_limits, dtype=float)
        self._neg_tau_limits = -self._tau_limits
        self._zero6 = np.zeros(6)
        self.qp = ContactQP(self.config.qp)
        self.torque_saturations = 0
        #: max over the ticks since it was last set to 0 of max_i (|τ_i| - τ_max,i) before
        #: clipping, 0 when no joint exceeded its limit [N m] (the environments reset it).
        self.torque_over_limit_peak = 0.0
        #: Active-set iterations of the last tick's QP solve (0 without contact).
        self.qp_iterations = 0
        self._qp_contact = False  # whether the last tick solved the QP (a foot in contact)
        self._J_hat_T: np.ndarray | None = None  # Ĵ_T of the last tick's state
        #: Optional stage timer (see :class:`TickTimer`); None: no timing.
        self.timer: TickTimer | None = None
        self.reset()

    def __getstate__(self) -> dict[str, object]:
        """Without the scratch pinocchio Data (3 MB each pickled; every tick recomputes them)."""
        state = self.__dict__.copy()
        state["_data"] = state["_fd_data"] = None
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._data = self.robot.model.createData()
        self._fd_data = self.robot.model.createData()

    @property
    def kind(self) -> str:
        """The controller kind, one of :data:`etsc_gym.control.config.CONTROLLERS`."""
        return self.config.kind

    def reset(self) -> None:
        """Forget the integrator, ẍ_N,d history and QP warm starts (not the failure counters)."""
        r = self.robot.n - M_TASK
        self.e_N_int = np.zeros(r)
        self._prev_xdot_N_d: np.ndarray | None = None
        self.qp.reset()

    def set_gains(self, gains: Gains) -> None:
        """Use other gains from the next tick on (the environments' gains action)."""
        self.gains = gains

    def qp_kkt_residual(self) -> float:
        """The KKT residual of the last tick's contact QP (15) at its returned forces.

        :meth:`ContactQP.kkt_residual` (the natural residual in the QP's scaled units, force /
        force_scale): about 0 at an exact solution, large for a fallback's forces; 0 when the
        last tick had no contact (no QP) or before the first tick.
        """
        return self.qp.kkt_residual() if self._qp_contact else 0.0

    def task_jacobian_sigma_min(self) -> float:
        """σ_min(Ĵ_T) at the last tick's state: the distance from a singular posture.

        Ĵ_T (M_TASK x n, the task Jacobian's joint block of (2)) loses rank at a singular
        posture (straight knees); 0 before the first tick.
        """
        if self._J_hat_T is None:
            return 0.0
        return float(np.linalg.svd(self._J_hat_T, compute_uv=False)[-1])

    def _gain_vectors(self) -> tuple[np.ndarray, np.ndarray]:
        """Diagonals of K_P and K_D of the current gains (cached until the gains change)."""
        cached = self._gain_diagonals
        if cached is None or cached[0] is not self.gains:
            cached = (self.gains, self.gains.K_P(), self.gains.K_D())
            self._gain_diagonals = cached
        return cached[1], cached[2]

    def compute(
        self,
        q: np.ndarray,
        v: np.ndarray,
        ref: Reference,
        contact_feet: tuple[int, ...],
        xdd_residual: np.ndarray | None = None,
    ) -> ControlOutput:
        """One control tick: joint torques for the measured state (pinocchio q, v).

        Args:
            q: measured pinocchio configuration (base pose from the estimator).
            v: measured pinocchio velocity.
            ref: the planner's reference at this tick.
            contact_feet: feet whose forces the QP distributes, (0,) left, (1,) right, (0, 1).
            xdd_residual: optional residual δẍ_E (n + 6) added to ẍ_E^ref.
        """
        timer = self.timer
        clock: Callable[[], int] = perf_counter_ns if timer is not None else _no_clock
        t0 = clock()
        robot, cfg, gains = self.robot, self.config, self.gains
        dot = np.dot
        weighting = cfg.weighting
        s = compute_state(robot, self._data, q, v, inertia_rate=weighting == "idc")
        t1 = clock()
        space = ext.extended_space(robot, s, weighting, self._fd_data)
        t2 = clock()
        xdot_E = space.xdot_E
        err = task_errors(s, ref, xdot_E[:N_TASK_ROWS])

        # Null space: (26) desired velocity, (17) integral, ẍ_N,d by a backward difference.
        grad_U = laws.potential_gradient(s.q[7:], self._q_d, self._eta)
        V_hat = space.V_hat
        Lambda_NN = space.Lambda_NN
        if weighting == "idc":  # (26) with J_N M^-1 = Λ_NN^-1 V^T
            xdot_N_d = _spd_solve(Lambda_NN, dot(grad_U, V_hat))
        else:  # KDC: (26) as written, J_N M^-1 (0, ∇U)
            force = np.concatenate((self._zero6, grad_U))
            xdot_N_d = dot(space.J_N, _spd_solve(s.M_xi, force))
        xdot_N = xdot_E[N_TASK_ROWS:]
        e_N_dot = xdot_N_d - xdot_N
        e_N_int = self.e_N_int + e_N_dot * cfg.control_dt  # clipped to ±limit (anti-windup)
        lim = cfg.null_integral_limit
        np.minimum(e_N_int, lim, out=e_N_int)
        np.maximum(e_N_int, -lim, out=e_N_int)
        self.e_N_int = e_N_int
        prev = self._prev_xdot_N_d
        xdd_N_d = np.zeros_like(xdot_N_d) if prev is None else (xdot_N_d - prev) / cfg.control_dt
        self._prev_xdot_N_d = xdot_N_d

        K_P, K_D = self._gain_vectors()
        xdd_E_ref = np.concatenate(
            (
                laws.reference_acceleration(err.xdd_d, err.e, err.e_dot, K_P, K_D),
                laws.null_reference_acceleration(
                    xdd_N_d, e_N_dot, e_N_int, gains.kd_null, gains.ki_null
                ),
            )
        )
        if xdd_residual is not None:
            xdd_E_ref = xdd_E_ref + xdd_residual

        is_osc = cfg.kind in OSC_KINDS
        if is_osc:
            T_sharp = ext.T_sharp(s.Q_T_t, space.J_hat_T_sharp)
            y = laws.osc_task_forces_full(
                T_sharp, space.T_E_dot_xi[:N_TASK_ROWS], s.M_xi, s.C_xi, xdd_E_ref[:N_TASK_ROWS]
            )
            if cfg.kind == "osc":  # (20): leave (Γ_GN; Γ_TN) ẋ_N uncompensated, as (24) does
                assert s.J_xi_dot is not None
                coupling = laws.osc_null_coupling_forces(
                    space.T_E_inv,
                    s.M_xi,
                    coriolis_matrix_xi(robot, self._fd_data, s),
                    s.J_xi_dot,
                    V_hat,
                    xdot_N,
                )
                y = laws.osc_task_forces(y, coupling)
            b = laws.osc_base_wrench_demand(y, s.Q_T_t, s.g_xi)
        else:
            # (29), then h = M ξ̇^ref + C ξ: its base rows give the QP demand
            # b = h[:6] + m̄ḡ (laws.base_wrench_demand), its joint rows the torque (28).
            xi_dot_ref = dot(space.T_E_inv, xdd_E_ref - space.T_E_dot_xi)
            h = dot(s.M_xi, xi_dot_ref)
            h += s.C_xi
            b = h[:6] + s.g_xi[:6]
        t3 = clock()

        lambda_tilde, delta_G, status, solved = self._contact_forces(s, b, contact_feet)
        t4 = clock()

        if is_osc:
            P_N = ext.null_projector(space.J_hat_T_sharp, s.J_hat_T)
            tau_q = laws.osc_null_torque(
                s.q[7:], s.v[6:], self._q_d, self._eta, cfg.kappa_value, s.M22
            )
            tau = laws.torque_osc(s.J_hat_T, y[6:], lambda_tilde, P_N, tau_q)
        else:  # (28): τ = [M ξ̇^ref + C ξ]_joints - Ĵ_T^T λ̃ (laws.torque_computed)
            tau = h[6:] - dot(lambda_tilde, s.J_xi[:, 6:])

        tau_out = tau
        over = float(np.max(np.abs(tau) - self._tau_limits))
        if over > self.torque_over_limit_peak:
            self.torque_over_limit_peak = over
        self._J_hat_T = s.J_hat_T
        if cfg.clip_torque:
            tau_out = np.maximum(tau, self._neg_tau_limits)
            np.minimum(tau_out, self._tau_limits, out=tau_out)
            if (tau_out != tau).any():
                self.torque_saturations += 1
        # ė_N in the IDC null coordinates, whatever this controller's J_N (KDC's x_N differ
        # from IDC's and OSC's, Sec. 2.2; comparing controllers needs one space):
        # J_N^IDC (M^-1 (0, ∇U) - ξ) = Λ_NN^-1 V̂^T (∇U - [M_xi ξ]_joints).
        if space.kind == "idc":
            e_N_dot_idc = e_N_dot
        else:
            e_N_dot_idc = _spd_solve(Lambda_NN, dot(grad_U - dot(s.M_xi[6:], s.xi), V_hat))
        out = fast_frozen(
            ControlOutput,
            {
                "tau": tau_out,
                "tau_unclipped": tau,
                "xdd_E_ref": xdd_E_ref,
                "e": err.e,
                "e_dot": err.e_dot,
                "xdot_N": xdot_N,
                "xdot_N_d": xdot_N_d,
                "e_N_dot": e_N_dot,
                "e_N_int": e_N_int.copy(),
                "null_velocity_error_joint": dot(V_hat, e_N_dot),
                "e_N_dot_idc": e_N_dot_idc,
                "lambda_tilde": lambda_tilde,
                "delta_G": delta_G,
                "contact_feet": contact_feet,
                "qp_status": status,
                "qp_solved": solved,
                "state": s,
                "space": space,
            },
        )
        if timer is not None:
            timer.record(t0, t1, t2, t3, t4, clock())
        return out

    def _contact_forces(
        self, s: DynamicsState, b: np.ndarray, feet: tuple[int, ...]
    ) -> tuple[np.ndarray, np.ndarray, str, bool]:
        """λ̃^opt in the m task rows (zero for feet not in contact) from the QP (15)."""
        lambda_tilde = np.zeros(M_TASK)
        self._qp_contact = bool(feet)
        if not feet:
            self.qp_iterations = 0
            return lambda_tilde, b.copy(), "no_contact", True
        Q_T_t = s.J_xi[:, :6]
        corners, poses = s.contact_points_world, s.foot_poses
        if len(feet) == 1:
            k = feet[0]
            rows = FOOT_ROWS[k]
            Q_c = Q_T_t[rows].T
            p = corners[k] - poses[k].translation
        else:
            rows = slice(0, 12)  # both feet: rows 0:12 of x_T, left then right
            Q_c = Q_T_t[rows].T
            p = np.concatenate(
                (corners[0] - poses[0].translation, corners[1] - poses[1].translation)
            )
        result = self.qp.solve_stacked(b, Q_c, p, feet)
        self.qp_iterations = result.iterations
        lambda_tilde[rows] = result.lambda_tilde
        return lambda_tilde, result.delta_G, result.status, result.solved


def _spd_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A^-1 b for a symmetric positive definite A (LAPACK Cholesky, no general LU)."""
    _, x, info = dposv(A, b)
    if info != 0:
        raise np.linalg.LinAlgError(f"matrix is not positive definite (dposv info {info})")
    return np.asarray(x)
