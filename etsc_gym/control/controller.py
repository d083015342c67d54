"""The whole-body balance controllers KDC, IDC (Sec. 3.1) and OSC (Sec. 3.2).

A :class:`WholeBodyController` holds what persists between ticks: the null-space integrator
∫ė_N dt (17), the previous ẋ_N,d (for ẍ_N,d by a backward difference), the contact-force QP
workspace (15) and a scratch pinocchio Data. Each tick, :meth:`WholeBodyController.compute` maps
the measured robot state (pinocchio q, v), the planner's reference and the contact mode to
joint torques:

- KDC, IDC: ξ̇^ref = T_E^-1 (ẍ_E^ref - Ṫ_E ξ) (29), λ̃^opt from the QP, τ by (28). The two differ
  only in the weights: KDC W_T = E_n, W_N = E_{n+6}; IDC W_T = M_22, W_N = M.
- OSC: τ = Ĵ_T^T (Λ̃_T ẍ^ref + Γ̃_T ẋ - λ̃^opt) + P_N^T τ_q (20)-(22), with the IDC weighting
  for Ĵ_T^# and P_N. The null-space quantities (ẋ_N, ė_N) are still computed with the IDC J_N
  so that its null motion can be reported like the others'.

A residual δẍ_E added to ẍ_E^ref (the RL action of the environments) enters before (29) or (20).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from etsc_gym.control import laws
from etsc_gym.control.config import ControllerConfig, Gains
from etsc_gym.control.contact_qp import ContactQP
from etsc_gym.control.planner import Reference
from etsc_gym.control.tasks import N_TASK_ROWS, task_errors
from etsc_gym.dynamics import extended as ext
from etsc_gym.dynamics.state import FOOT_ROWS, M_TASK, DynamicsState, compute_state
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


class WholeBodyController:
    """KDC, IDC or OSC with its integrator and QP workspace (Sec. 3)."""

    def __init__(self, robot: Robot, config: ControllerConfig | None = None) -> None:
        self.robot = robot
        self.config = config if config is not None else ControllerConfig()
        self.gains: Gains = self.config.gains
        self._data = robot.model.createData()
        self._fd_data = robot.model.createData()
        self._eta = np.asarray(self.config.eta, dtype=float)
        self._q_d = np.asarray(self.config.q_d, dtype=float)
        self.qp = ContactQP(self.config.qp)
        self.torque_saturations = 0
        self.reset()

    @property
    def kind(self) -> str:
        """The controller: kdc, idc or osc."""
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
        robot, cfg, gains = self.robot, self.config, self.gains
        s = compute_state(robot, self._data, q, v)
        space = ext.extended_space(robot, s, cfg.weighting, self._fd_data)
        xdot_E = space.xdot_E
        err = task_errors(s, ref, xdot_E[:N_TASK_ROWS])

        # Null space: (26) desired velocity, (17) integral, ẍ_N,d by a backward difference.
        grad_U = laws.potential_gradient(s.q[7:], self._q_d, self._eta)
        xdot_N_d = laws.desired_null_velocity(space.J_N, s.M_xi, grad_U)
        xdot_N = xdot_E[N_TASK_ROWS:]
        e_N_dot = xdot_N_d - xdot_N
        lim = cfg.null_integral_limit
        self.e_N_int = np.clip(self.e_N_int + e_N_dot * cfg.control_dt, -lim, lim)
        if self._prev_xdot_N_d is None:
            xdd_N_d = np.zeros_like(xdot_N_d)
        else:
            xdd_N_d = (xdot_N_d - self._prev_xdot_N_d) / cfg.control_dt
        self._prev_xdot_N_d = xdot_N_d

        xdd_E_ref = np.concatenate(
            [
                laws.reference_acceleration(err.xdd_d, err.e, err.e_dot, gains.K_P(), gains.K_D()),
                laws.null_reference_acceleration(
                    xdd_N_d, e_N_dot, self.e_N_int, gains.kd_null, gains.ki_null
                ),
            ]
        )
        if xdd_residual is not None:
            xdd_E_ref = xdd_E_ref + xdd_residual

        if cfg.kind == "osc":
            T_sharp = ext.T_sharp(s.Q_T_t, space.J_hat_T_sharp)
            y = laws.osc_task_forces(
                T_sharp, space.T_E_dot_xi[:N_TASK_ROWS], s.M_xi, s.C_xi, xdd_E_ref[:N_TASK_ROWS]
            )
            b = laws.osc_base_wrench_demand(y, s.Q_T_t, s.g_xi)
        else:
            xi_dot_ref = laws.xi_dot_reference(space, xdd_E_ref)
            b = laws.base_wrench_demand(s.M_xi, s.C_xi, s.g_xi, xi_dot_ref)

        lambda_tilde, delta_G, status, solved = self._contact_forces(s, b, contact_feet)

        if cfg.kind == "osc":
            P_N = ext.null_projector(space.J_hat_T_sharp, s.J_hat_T)
            tau_q = laws.osc_null_torque(
                s.q[7:], s.v[6:], self._q_d, self._eta, cfg.kappa_value, s.M22
            )
            tau = laws.torque_osc(s.J_hat_T, y[6:], lambda_tilde, P_N, tau_q)
        else:
            tau = laws.torque_computed(s.M_xi, s.C_xi, s.J_hat_T, xi_dot_ref, lambda_tilde)

        tau_out = tau
        if cfg.clip_torque:
            limits = robot.torque_limits
            tau_out = np.clip(tau, -limits, limits)
            if np.any(tau_out != tau):
                self.torque_saturations += 1
        return ControlOutput(
            tau=tau_out,
            tau_unclipped=tau,
            xdd_E_ref=xdd_E_ref,
            e=err.e,
            e_dot=err.e_dot,
            xdot_N=xdot_N,
            xdot_N_d=xdot_N_d,
            e_N_dot=e_N_dot,
            e_N_int=self.e_N_int.copy(),
            null_velocity_error_joint=space.V_hat @ e_N_dot,
            e_N_dot_idc=self._idc_null_error(s, space, grad_U, e_N_dot),
            lambda_tilde=lambda_tilde,
            delta_G=delta_G,
            contact_feet=contact_feet,
            qp_status=status,
            qp_solved=solved,
            state=s,
            space=space,
        )

    def _idc_null_error(
        self, s: DynamicsState, space: ext.ExtendedSpace, grad_U: np.ndarray, e_N_dot: np.ndarray
    ) -> np.ndarray:
        """ė_N in the IDC null coordinates (J_N with W_N = M), whatever this controller's J_N.

        KDC's x_N differ from IDC's and OSC's (Sec. 2.2); comparing controllers needs one space.
        """
        if space.kind == "idc":
            return e_N_dot
        J_N = ext.null_jacobian(space.V_hat, s.M_xi)
        return np.asarray(laws.desired_null_velocity(J_N, s.M_xi, grad_U) - J_N @ s.xi)

    def _contact_forces(
        self, s: DynamicsState, b: np.ndarray, feet: tuple[int, ...]
    ) -> tuple[np.ndarray, np.ndarray, str, bool]:
        """λ̃^opt in the m task rows (zero for feet not in contact) from the QP (15)."""
        lambda_tilde = np.zeros(M_TASK)
        if not feet:
            return lambda_tilde, b.copy(), "no_contact", True
        Q_T = s.Q_T_t.T
        Q_c = np.hstack([Q_T[:, FOOT_ROWS[k]] for k in feet])
        offsets = [s.contact_points_world[k] - s.foot_poses[k].translation for k in feet]
        result = self.qp.solve(b, Q_c, offsets, feet)
        for i, k in enumerate(feet):
            lambda_tilde[FOOT_ROWS[k]] = result.wrenches[i]
        return lambda_tilde, result.delta_G, result.status, result.solved
