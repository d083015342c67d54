"""The compiled control tick: :class:`NativeController`, the C++ twin of WholeBodyController.

``etsc_gym._native`` (built by ``pip install`` from ``src/native/``, see docs/native.md)
computes a whole tick of KDC, IDC or OSC in one call: the state in ξ (pinocchio from C++), the
extended maps, the task errors and references, the contact QP (15) (an exact active-set
solver) and the torque. :class:`NativeController` has the interface of
:class:`~etsc_gym.control.controller.WholeBodyController` (``compute``, ``reset``,
``set_gains``, ``e_N_int``, ``qp.failures``, ``torque_saturations``) and returns the same
:class:`~etsc_gym.control.controller.ControlOutput`; the Python controller stays the readable
reference, and ``tests/test_native.py`` holds the two together at every tick of recorded
marches.

Selection: :func:`make_controller` with ``backend="python"`` or ``"native"``; None reads the
environment variable ``ETSC_GYM_BACKEND`` and otherwise uses :data:`DEFAULT_BACKEND`. If the
module is missing or does not match the installed pin and mujoco, :func:`native_module`
raises an ImportError that says why and how to rebuild; the Python backend always works.

Pickling: a :class:`NativeController` pickles its configuration, its gains and the core's
exported state, and unpickling builds a new core and imports that state, so a copy ticks on
bitwise like the original (docs/native.md, "Pickling"; ProxQP's own warm start is not saved).
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import warnings
from collections import Counter
from time import perf_counter_ns
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin

from etsc_gym.control.config import ControllerConfig, Gains
from etsc_gym.control.controller import ControlOutput, TickTimer, WholeBodyController
from etsc_gym.control.reference import Reference, flat_reference
from etsc_gym.dynamics.extended import ExtendedSpace
from etsc_gym.dynamics.state import M_TASK, DynamicsState
from etsc_gym.frozen import fast_frozen
from etsc_gym.model.robot import FOOT_FRAMES, HAND_FRAMES, Robot

#: The valid ``backend`` values.
BACKENDS: tuple[str, ...] = ("python", "native")
#: The environment variable that selects the backend when none is given.
BACKEND_ENV = "ETSC_GYM_BACKEND"
#: The backend used when neither the argument nor the environment variable names one: the
#: compiled one, which is proven against the Python reference at every tick
#: (tests/test_native*.py). If the module is not available, the default falls back to Python
#: with one warning; a backend asked for by name ("native") raises instead.
DEFAULT_BACKEND = "native"
#: How to rebuild the module (the error messages say it).
REBUILD_HINT = (
    "rebuild it from the repository root with `pip install -e . --no-build-isolation` "
    "(needs the build requirements of pyproject.toml in the environment) or `pip install .`; "
    "backend='python' works without it"
)
#: QP solvers of the native contact QP: the exact active-set method warm started from the
#: previous tick's working set ("active_set", cold starts from the unconstrained minimiser),
#: or the same with cold starts seeded by proxsuite's dense ProxQP ("proxqp").
NATIVE_QP_SOLVERS: tuple[str, ...] = ("active_set", "proxqp")

_MODES: dict[tuple[int, ...], int] = {(): 0, (0,): 1, (1,): 2, (0, 1): 3}
#: The contact feet of each native contact mode (0 none, 1 left, 2 right, 3 both).
MODE_FEET: tuple[tuple[int, ...], ...] = ((), (0,), (1,), (0, 1))
_module: ModuleType | None = None


def native_module() -> ModuleType:
    """``etsc_gym._native``, checked against the installed pin and mujoco.

    Raises:
        ImportError: the module is not built, fails to load, or was built against other pin or
            mujoco versions; the message says which and how to rebuild.
    """
    global _module
    if _module is not None:
        return _module
    try:
        mod = importlib.import_module("etsc_gym._native")
    except ImportError as exc:
        raise ImportError(
            f"the compiled control tick etsc_gym._native is not available ({exc}); {REBUILD_HINT}"
        ) from exc
    import mujoco

    built = (mod.PINOCCHIO_VERSION, mod.mujoco_library_version())
    running = (pin.__version__, mujoco.__version__)
    if built != running:
        raise ImportError(
            f"etsc_gym._native was built against pin {built[0]} and mujoco {built[1]}, but pin "
            f"{running[0]} and mujoco {running[1]} are installed; {REBUILD_HINT}"
        )
    _module = mod
    return mod


def native_available() -> tuple[bool, str]:
    """(True, "") if the native backend can be used, else (False, why)."""
    try:
        native_module()
    except ImportError as exc:
        return False, str(exc)
    return True, ""


def resolve_backend(backend: str | None = None) -> str:
    """The backend to use: `backend`, else ``$ETSC_GYM_BACKEND``, else :data:`DEFAULT_BACKEND`.

    The default (neither given) is "native" when ``etsc_gym._native`` can be used and
    "python" otherwise, with a :class:`RuntimeWarning` saying why (once per process).

    Raises:
        ValueError: `backend` or the environment variable is not one of :data:`BACKENDS`.
    """
    source = "backend"
    if backend is None:
        backend = os.environ.get(BACKEND_ENV)
        source = BACKEND_ENV
        if not backend:
            return _default_backend()
    if backend not in BACKENDS:
        raise ValueError(f"{source} must be one of {BACKENDS}, got {backend!r}")
    return backend


_default_resolved: str | None = None


def _default_backend() -> str:
    global _default_resolved
    if _default_resolved is None:
        _default_resolved = DEFAULT_BACKEND
        if DEFAULT_BACKEND == "native":
            ok, why = native_available()
            if not ok:
                warnings.warn(
                    f"etsc-gym falls back to backend='python' (about 5x slower): {why}",
                    RuntimeWarning,
                    stacklevel=3,
                )
                _default_resolved = "python"
    return _default_resolved


#: Why a robot other than the paper's runs on the Python backend: a compiled module built
#: before it took described robots (the warning says it).
NATIVE_PAPER_ONLY = (
    "this build of the compiled tick etsc_gym._native takes the paper robot only "
    "(assets/humanoid.xml); robot {name!r} (nv = {nv}, r = {r}) runs the Python controllers; "
    "rebuild the module for the compiled tick of described robots"
)
_warned_robots: set[str] = set()


def native_takes(robot: Robot) -> tuple[bool, str]:
    """(True, "") if the compiled tick can run `robot`, else (False, why).

    The paper robot needs the module only; a described robot a module that takes described
    robots (``etsc_gym._native.DESCRIBED_ROBOTS``: the model passed from Python, its joint
    order and row layout).
    """
    ok, why = native_available()
    if not ok or robot.is_paper:
        return ok, why
    if not getattr(native_module(), "DESCRIBED_ROBOTS", False):  # pragma: no cover - old build
        return False, NATIVE_PAPER_ONLY.format(name=robot.name, nv=robot.nv, r=robot.r)
    return True, ""


def resolve_robot_backend(robot: Robot, backend: str | None = None) -> str:
    """:func:`resolve_backend` for `robot`.

    Every robot runs on the compiled tick, the paper robot's and a described one's alike. Only
    a module built before it took described robots sends a described robot to "python" (the
    default and ``$ETSC_GYM_BACKEND``, with one :class:`RuntimeWarning` per robot name and
    process) or refuses it (``backend="native"`` by name).

    Raises:
        ValueError: ``backend="native"`` asked for by name and the module does not take the
            described robot.
    """
    resolved = resolve_backend(backend)
    if robot.is_paper or resolved == "python" or not native_available()[0]:
        return resolved  # a missing module: NativeController's ImportError, as for the paper's
    ok, why = native_takes(robot)
    if ok:
        return resolved
    if backend == "native":
        raise ValueError(f"backend='native' is not available: {why}; use backend='python'")
    if robot.name not in _warned_robots:
        _warned_robots.add(robot.name)
        warnings.warn(f"etsc-gym uses backend='python': {why}", RuntimeWarning, stacklevel=2)
    return "python"


def make_controller(
    robot: Robot, config: ControllerConfig | None = None, backend: str | None = None
) -> Controller:
    """A controller of `config` on the chosen backend (see :func:`resolve_robot_backend`)."""
    if resolve_robot_backend(robot, backend) == "native":
        return NativeController(robot, config)
    return WholeBodyController(robot, config)


class NativeQPCounters:
    """The native contact QP's lifetime counters, named as :class:`ContactQP`'s."""

    def __init__(self, core: Any) -> None:
        self._core = core

    @property
    def solves(self) -> int:
        """Number of QP solves (ticks with at least one foot in contact)."""
        return int(self._core.qp_solves)

    @property
    def failures(self) -> int:
        """Number of solves that ended in the fallback."""
        return int(self._core.qp_failures)

    @property
    def inject_failures(self) -> int:
        """Fault injection: the next k solves use the fallback (status "fallback:injected")."""
        return int(self._core.qp_inject_failures)

    @inject_failures.setter
    def inject_failures(self, k: int) -> None:
        self._core.qp_inject_failures = int(k)

    @property
    def failure_reasons(self) -> Counter[str]:
        """Fallbacks per reason."""
        return Counter(dict(self._core.qp_failure_reasons))


def _layout(
    fields: tuple[tuple[str, tuple[int, ...]], ...],
) -> tuple[int, list[tuple[str, slice, tuple[int, ...]]]]:
    out, off = [], 0
    for name, shape in fields:
        size = int(np.prod(shape))
        out.append((name, slice(off, off + size), shape))
        off += size
    return off, out


def _model_source(robot: Robot) -> dict[str, Any]:
    """The core's model arguments: the paper robot's MJCF, else the described robot's model.

    The paper robot's core reads ``assets/humanoid.xml`` as :func:`load_robot` does (every
    existing result). A described robot's core gets the Python side's pinocchio model itself
    as pinocchio's text archive (``saveToString``: the same model bit for bit, with the sole
    and hand frames the description created, the armature, the limits), and the task frames
    by name, so one source builds the model (docs/native.md, "Described robots").
    """
    if robot.is_paper:
        return {"mjcf": str(robot.mjcf), "foot_frames": FOOT_FRAMES, "hand_frames": HAND_FRAMES}
    frames = robot.model.frames
    return {
        "mjcf": None,
        "model": robot.model.saveToString(),
        "foot_frames": tuple(str(frames[i].name) for i in robot.foot_frames),
        "hand_frames": tuple(str(frames[i].name) for i in robot.hand_frames),
    }


class NativeController:
    """KDC, IDC, OSC or osc_full computed by ``etsc_gym._native`` (Sec. 3).

    The interface of :class:`~etsc_gym.control.controller.WholeBodyController`, for the paper
    robot and any described one. The C++ core rebuilds the paper robot's pinocchio model from
    ``robot.mjcf`` (``pinocchio::mjcf::buildModel``, as :func:`~etsc_gym.model.robot.load_robot`
    does) and reads a described robot's from the Python model's text archive
    (:func:`_model_source`), holds the integrator ∫ė_N dt, the previous
    ẋ_N,d and the QP working sets. ``timer`` is accepted for compatibility, but only the whole
    tick is timed (stage "total").

    Raises:
        ImportError: the module is not available (see :func:`native_module`).
        ValueError: the C++ model disagrees with `robot` (sizes, task frames, mass).
    """

    backend = "native"

    def __init__(
        self,
        robot: Robot,
        config: ControllerConfig | None = None,
        qp_solver: str = "active_set",
    ) -> None:
        mod = native_module()
        ok, why = native_takes(robot)
        if not ok:  # pragma: no cover - a module built before it took described robots
            raise ValueError(why)
        if qp_solver not in NATIVE_QP_SOLVERS:
            raise ValueError(f"qp_solver must be one of {NATIVE_QP_SOLVERS}, got {qp_solver!r}")
        self.robot = robot
        self.config = config if config is not None else ControllerConfig()
        cfg, qp = self.config, self.config.qp
        self.gains: Gains = cfg.gains
        self.qp_solver = qp_solver
        self._core = mod.Controller(
            **_model_source(robot),
            corners=np.ascontiguousarray(robot.contact_points, dtype=float),
            posture=list(robot.posture_joint_indices()),
            kind=cfg.kind,
            eta=np.asarray(cfg.eta, dtype=float),
            q_d=np.asarray(cfg.q_d, dtype=float),
            kappa=float(cfg.kappa_value),
            control_dt=float(cfg.control_dt),
            null_integral_limit=float(cfg.null_integral_limit),
            clip_torque=bool(cfg.clip_torque),
            tau_limits=np.ascontiguousarray(robot.torque_limits, dtype=float),
            K_P=cfg.gains.K_P(),
            K_D=cfg.gains.K_D(),
            kd_null=float(cfg.gains.kd_null),
            ki_null=float(cfg.gains.ki_null),
            qp_mu=float(qp.mu),
            qp_W_G=qp.W_G_diag,
            qp_W_C=qp.W_C_diag,
            qp_regularization=float(qp.regularization),
            qp_f_max=qp.f_max,
            qp_force_scale=float(qp.force_scale),
            qp_eps_abs=float(qp.eps_abs),
            qp_max_iter=int(qp.max_iter),
            qp_solver=qp_solver,
            qp_on_failure=qp.on_failure,
        )
        core = self._core
        same = (
            core.nq == robot.nq
            and core.nv == robot.nv
            and tuple(core.foot_frames) == tuple(robot.foot_frames)
            and tuple(core.hand_frames) == tuple(robot.hand_frames)
            and core.total_mass == robot.total_mass
        )
        if not same:
            raise ValueError(
                f"the C++ model of {robot.name} ({robot.mjcf}) differs from the Python one (nq, "
                f"nv, task frames or mass); {REBUILD_HINT}"
            )
        self.qp = NativeQPCounters(core)
        #: Optional tick timer; the native tick records the stage "total" only.
        self.timer: TickTimer | None = None
        nv, nq, n = robot.nv, robot.nq, robot.n
        r, T = n - M_TASK, 24
        small_size, self._small = _layout(
            (
                ("tau", (n,)),
                ("tau_unclipped", (n,)),
                ("xdd_E_ref", (nv,)),
                ("e", (T,)),
                ("e_dot", (T,)),
                ("xdot_N_d", (r,)),
                ("e_N_dot", (r,)),
                ("e_N_int", (r,)),
                ("null_velocity_error_joint", (n,)),
                ("e_N_dot_idc", (r,)),
                ("lambda_tilde", (M_TASK,)),
                ("delta_G", (6,)),
                ("q", (nq,)),
                ("v", (nv,)),
                ("xi", (nv,)),
                ("p_G", (3,)),
                ("task_drift", (M_TASK,)),
                ("T_E_dot_xi", (nv,)),
                ("xdot_E", (nv,)),
                ("foot_R", (2, 3, 3)),
                ("foot_t", (2, 3)),
                ("hands", (2, 3)),
                ("contact_world", (2, 4, 3)),
                ("R_B", (3, 3)),
            )
        )
        big_size, self._big = _layout(
            (
                ("M", (nv, nv)),
                ("X", (nv, nv)),
                ("X_inv", (nv, nv)),
                ("M_xi", (nv, nv)),
                ("C_xi", (nv,)),
                ("J_xi", (M_TASK, nv)),
                ("J_xi_dot", (M_TASK, nv)),
                ("M_xi_dot", (nv, nv)),
                ("J_hat_T_sharp", (n, M_TASK)),
                ("V_hat", (n, r)),
                ("J_N", (r, nv)),
                ("T_E", (nv, nv)),
                ("T_E_inv", (nv, nv)),
                ("Lambda_NN", (r, r)),
            )
        )
        if (small_size, big_size) != (core.small_size, core.big_size):
            raise ImportError(f"etsc_gym._native has another output layout; {REBUILD_HINT}")
        g_xi = np.zeros(nv)
        g_xi[:3] = -robot.total_mass * robot.model.gravity.linear
        g_xi.flags.writeable = False
        self._g_xi = g_xi
        self._weighting = cfg.weighting
        self._spec = _FieldSpec(self._small, self._big, cfg.weighting, n, nv)

    # ------------------------------------------------------------------ pickle, deepcopy
    def __getstate__(self) -> dict[str, Any]:
        """The configuration, the gains in use and the C++ core's exported state.

        The core (``etsc_gym._native.Controller``) cannot be pickled itself: :meth:`__setstate__`
        builds a new one from ``robot``, ``config`` and ``qp_solver``, sets the gains and
        imports the state (∫ė_N dt, the previous ẋ_N,d, the saturation and QP counters and the
        QP's warm starts per contact mode), so the copy's ticks are bitwise the original's.
        With ``qp_solver="proxqp"`` ProxQP's own iterate is not saved: the copy's first ProxQP
        solve of each contact mode starts cold (its polished solution is the same optimum up
        to round-off, not bitwise).
        """
        return {
            "robot": self.robot,
            "config": self.config,
            "qp_solver": self.qp_solver,
            "gains": self.gains,
            "timer": self.timer,
            "core": self._core.export_state(),
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Rebuild the core (ImportError if the module is not available) and import its state."""
        NativeController.__init__(self, state["robot"], state["config"], state["qp_solver"])
        self.set_gains(state["gains"])
        self.timer = state["timer"]
        self._core.import_state(**state["core"])

    @property
    def kind(self) -> str:
        """The controller: kdc, idc, osc or osc_full."""
        return self.config.kind

    @property
    def torque_saturations(self) -> int:
        """Ticks on which τ was clipped to the motor limits."""
        return int(self._core.torque_saturations)

    @property
    def torque_over_limit_peak(self) -> float:
        """max over the ticks since it was last set to 0 of max_i (|τ_i| - τ_max,i) [N m]."""
        return float(self._core.torque_over_limit_peak)

    @torque_over_limit_peak.setter
    def torque_over_limit_peak(self, value: float) -> None:
        self._core.torque_over_limit_peak = float(value)

    @property
    def qp_iterations(self) -> int:
        """Active-set iterations of the last tick's QP solve (0 without contact)."""
        return int(self._core.qp_iterations)

    def qp_kkt_residual(self) -> float:
        """The KKT residual of the last tick's contact QP (the C++ tick's; see the Python twin)."""
        return float(self._core.qp_kkt_residual())

    def task_jacobian_sigma_min(self) -> float:
        """σ_min(Ĵ_T) at the last tick's state, computed in C++ (0 before the first tick)."""
        return float(self._core.task_jacobian_sigma_min())

    @property
    def e_N_int(self) -> np.ndarray:
        """The null-space integrator ∫ė_N dt (a copy)."""
        return np.array(self._core.get_integrator()[0])

    def integrator_state(self) -> tuple[np.ndarray, np.ndarray | None]:
        """(∫ė_N dt, the previous ẋ_N,d or None): what the tick carries to the next one."""
        e_int, prev = self._core.get_integrator()
        return np.array(e_int), None if prev is None else np.array(prev)

    def set_integrator_state(self, e_N_int: np.ndarray, prev_xdot_N_d: np.ndarray | None) -> None:
        """Set ∫ė_N dt and the previous ẋ_N,d (None: none yet), e.g. from a Python controller."""
        prev = None if prev_xdot_N_d is None else np.ascontiguousarray(prev_xdot_N_d, float)
        self._core.set_integrator(np.ascontiguousarray(e_N_int, dtype=float), prev)

    def reset(self) -> None:
        """Forget the integrator, ẍ_N,d history and QP warm starts (not the failure counters)."""
        self._core.reset()

    def set_gains(self, gains: Gains) -> None:
        """Use other gains from the next tick on (the environments' gains action)."""
        self.gains = gains
        self._core.set_gains(gains.K_P(), gains.K_D(), float(gains.kd_null), float(gains.ki_null))

    @property
    def weighting(self) -> str:
        """The W_T, W_N weighting of this controller (``ControllerConfig.weighting``)."""
        return self._weighting

    def compute(
        self,
        q: np.ndarray,
        v: np.ndarray,
        ref: Reference,
        contact_feet: tuple[int, ...],
        xdd_residual: np.ndarray | None = None,
    ) -> ControlOutput:
        """One control tick, as :meth:`WholeBodyController.compute`.

        Raises:
            ValueError: an invalid `contact_feet` or wrong shapes.
            FloatingPointError: a non-finite q, v, reference or residual (the simulation's
                "diverged" path, as the Python tick's non-finite torques).
            np.linalg.LinAlgError: Ĵ_T loses rank or another factorization fails.
        """
        timer = self.timer
        t0 = perf_counter_ns() if timer is not None else 0
        mode = _MODES.get(contact_feet)
        if mode is None:
            raise ValueError(
                f"contact_feet must be one of {tuple(_MODES)} (0 = left, 1 = right), "
                f"got {contact_feet!r}"
            )
        res = None if xdd_residual is None else np.ascontiguousarray(xdd_residual, dtype=float)
        core = self._core
        small = np.empty(core.small_size)
        big = np.empty(core.big_size)
        status, solved, has_M_dot = core.compute(
            np.ascontiguousarray(q, dtype=float),
            np.ascontiguousarray(v, dtype=float),
            flat_reference(ref),
            mode,
            res,
            small,
            big,
        )
        out = self._wrap(small, big, status, solved, has_M_dot, contact_feet)
        if timer is not None:
            t1 = perf_counter_ns()
            timer.samples["total"].append(t1 - t0)
        return out

    def last_tick_output(self, contact_feet: tuple[int, ...]) -> ControlOutput:
        """The output of the core's last tick (e.g. one run by ``_native.run_ticks``).

        Raises:
            ValueError: no tick was computed yet.
        """
        core = self._core
        small = np.empty(core.small_size)
        big = np.empty(core.big_size)
        status, solved, has_M_dot = core.outputs(small, big)
        return self._wrap(small, big, status, solved, has_M_dot, contact_feet)

    def _wrap(
        self,
        small: np.ndarray,
        big: np.ndarray,
        status: str,
        solved: bool,
        has_M_dot: bool,
        contact_feet: tuple[int, ...],
    ) -> ControlOutput:
        src = _Source(small, big, self._spec, has_M_dot)
        state = fast_frozen(
            _LazyState,
            {
                "_src": src,
                "total_mass": self.robot.total_mass,
                "g_xi": self._g_xi,
                "J_xi_dot": src.field("J_xi_dot"),
                "M_xi_dot": src.field("M_xi_dot") if has_M_dot else None,
            },
        )
        space = fast_frozen(_LazySpace, {"_src": src, "kind": self._weighting})
        out = fast_frozen(
            _LazyOutput,
            {
                "_src": src,
                "contact_feet": contact_feet,
                "qp_status": status,
                "qp_solved": solved,
                "state": state,
                "space": space,
            },
        )
        return out


# ---- the outputs: views of the tick's two buffers, each made on first access -------------------
class _FieldSpec(dict[str, Any]):
    """Field name -> (buffer, slice, shape) or a function of the :class:`_Source`.

    Pickles as the arguments it is made from (its functions are closures), so the outputs of a
    tick pickle and deep-copy with the controller that made them.
    """

    def __init__(
        self,
        small: list[tuple[str, slice, tuple[int, ...]]],
        big: list[tuple[str, slice, tuple[int, ...]]],
        weighting: str,
        n: int,
        nv: int,
    ) -> None:
        super().__init__()
        self._args = (small, big, weighting, n, nv)
        self.update({name: (0, sl, shape) for name, sl, shape in small})
        self.update({name: (1, sl, shape) for name, sl, shape in big})
        idc = weighting == "idc"
        eye_n, eye_nv = np.eye(n), np.eye(nv)
        for arr in (eye_n, eye_nv):
            arr.flags.writeable = False

        def foot_poses(src: _Source) -> tuple[pin.SE3, pin.SE3]:
            R, t = src.field("foot_R"), src.field("foot_t")
            return pin.SE3(R[0], t[0]), pin.SE3(R[1], t[1])

        def pair(name: str) -> Any:
            def get(src: _Source) -> tuple[np.ndarray, np.ndarray]:
                x = src.field(name)
                return x[0], x[1]

            return get

        self["foot_poses"] = foot_poses
        self["hand_positions"] = pair("hands")
        self["contact_points_world"] = pair("contact_world")
        self["xdot_N"] = lambda src: src.field("xdot_E")[24:]
        self["W_T"] = (lambda src: src.field("M_xi")[6:, 6:]) if idc else (lambda _src: eye_n)
        self["W_N"] = (lambda src: src.field("M_xi")) if idc else (lambda _src: eye_nv)

    def __reduce__(self) -> tuple[Any, ...]:
        return (_FieldSpec, self._args)


class _Source:
    """One tick's output buffers and how to view them."""

    __slots__ = ("big", "has_M_dot", "small", "spec")

    def __init__(
        self, small: np.ndarray, big: np.ndarray, spec: _FieldSpec, has_M_dot: bool
    ) -> None:
        self.small, self.big, self.spec, self.has_M_dot = small, big, spec, has_M_dot

    def field(self, name: str) -> Any:
        entry = self.spec.get(name)
        if entry is None:
            raise AttributeError(name)
        if callable(entry):
            return entry(self)
        which, sl, shape = entry
        return (self.big if which else self.small)[sl].reshape(shape)


def _lazy_field(obj: object, name: str, names: frozenset[str]) -> Any:
    """The field `name` of a lazy output (made from its source and cached), else AttributeError."""
    d = obj.__dict__
    src = d.get("_src")
    if src is None or name not in names:
        raise AttributeError(f"{type(obj).__name__!r} object has no attribute {name!r}")
    value = src.field(name)
    d[name] = value
    return value


class _LazyState(DynamicsState):
    """A :class:`DynamicsState` whose arrays are views of the native output, made when read."""

    _names: frozenset[str] = frozenset()

    def __getattr__(self, name: str) -> Any:
        return _lazy_field(self, name, self._names)


class _LazySpace(ExtendedSpace):
    """An :class:`ExtendedSpace` whose arrays are views of the native output, made when read."""

    _names: frozenset[str] = frozenset()

    def __getattr__(self, name: str) -> Any:
        return _lazy_field(self, name, self._names)


class _LazyOutput(ControlOutput):
    """A :class:`ControlOutput` whose arrays are views of the native output, made when read."""

    _names: frozenset[str] = frozenset()

    def __getattr__(self, name: str) -> Any:
        return _lazy_field(self, name, self._names)


for _cls in (_LazyState, _LazySpace, _LazyOutput):
    _cls._names = frozenset(f.name for f in dataclasses.fields(_cls))

#: A controller of either backend (the same interface).
Controller = WholeBodyController | NativeController
