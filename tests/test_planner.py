"""Tests of the marching-in-place reference planner (paper Sec. 4.1, eq. (30))."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

from etsc_gym.control.march_config import InitialPoses, MarchConfig
from etsc_gym.control.planner import MarchPlanner
from etsc_gym.control.reference import FOOT_NAMES, Reference, contact_mode
from etsc_gym.control.swing import swing_polynomial

FOOT_HALF_WIDTH = 0.04  # [m] (foot width 0.08)
FOOT_HALF_LENGTH = 0.08  # [m] (foot length 0.16)
LONG_STANDING: dict[str, Any] = {"t_settle": 1.5, "t_final": 1.5, "duration": 8.0}


def make_initial() -> InitialPoses:
    R = np.eye(3)
    return InitialPoses(
        com=np.array([0.01, 0.0, 0.8]),
        base_rotation=R,
        foot_positions=(np.array([0.0, 0.05, 0.0]), np.array([0.0, -0.05, 0.0])),
        foot_rotations=(R, R),
        hand_positions=(np.array([0.25, 0.24, 0.82]), np.array([0.25, -0.24, 0.82])),
    )


@pytest.fixture(scope="module")
def initial() -> InitialPoses:
    return make_initial()


@pytest.fixture(scope="module")
def planner(initial: InitialPoses) -> MarchPlanner:
    return MarchPlanner(MarchConfig(), initial)


def time_grid(planner: MarchPlanner, dt: float = 1e-3, past: float = 0.5) -> np.ndarray:
    return np.arange(0.0, planner.duration + past, dt)


def segment_end_state(planner: MarchPlanner, k: int) -> tuple[float, float]:
    """(y, ẏ) at the end of segment k from its own (A, B) coefficients."""
    t0, t1, p0, p1, A, B = planner.segments[k]
    w, d = planner.omega, t1 - t0
    s = (p1 - p0) / d
    return (
        p1 + A * math.cosh(w * d) + B * math.sinh(w * d),
        s + w * (A * math.sinh(w * d) + B * math.cosh(w * d)),
    )


# ------------------------------------------------------------------ 1. LIPM (30)
def test_com_matches_numerical_integration_of_lipm(planner: MarchPlanner) -> None:
    """The analytic CoM solves ÿ = ω²(y - y_zmp): solve_ivp from the planner's state agrees."""
    solve_ivp = pytest.importorskip("scipy.integrate").solve_ivp
    w2 = planner.omega**2

    def rhs(t: float, x: np.ndarray) -> list[float]:
        return [x[1], w2 * (x[0] - planner.zmp_y(t))]

    # Each segment, and a window spanning several ZMP kinks. (A single forward integration
    # of the whole plan is ill-posed: errors grow like exp(ω T_end) ~ 1e9.)
    windows = [(s[0], s[1]) for s in planner.segments]
    windows.append((0.2, 2.6))
    for ta, tb in windows:
        y0, yd0, _ = planner.com_y(ta)
        t_eval = np.linspace(ta, tb - 1e-9, 25)
        sol = solve_ivp(
            rhs, (ta, tb - 1e-9), [y0, yd0], method="RK45", rtol=1e-11, atol=1e-13, t_eval=t_eval
        )
        assert sol.success
        y_ref = np.array([planner.com_y(t)[0] for t in t_eval])
        yd_ref = np.array([planner.com_y(t)[1] for t in t_eval])
        assert np.max(np.abs(sol.y[0] - y_ref)) < 1e-6
        assert np.max(np.abs(sol.y[1] - yd_ref)) < 1e-6


def test_com_acceleration_is_exactly_lipm(planner: MarchPlanner) -> None:
    """com_acc_y == ω² (com_y - zmp_y) exactly at random times, and x, z are at rest."""
    rng = np.random.default_rng(0)
    w2 = planner.omega * planner.omega
    for t in rng.uniform(0.0, planner.duration, 500):
        r = planner.reference(float(t))
        assert r.com_acc[1] == w2 * (r.com[1] - r.zmp[1])
        assert planner.com_y(float(t))[2] == r.com_acc[1]
        assert r.com[0] == 0.01 and r.com[2] == 0.8
        assert r.com_vel[0] == r.com_vel[2] == r.com_acc[0] == r.com_acc[2] == 0.0


def test_com_continuous_across_segments(planner: MarchPlanner) -> None:
    """y_G and ẏ_G are continuous at every segment boundary; the ZMP too."""
    segs = planner.segments
    for k in range(len(segs) - 1):
        y_end, yd_end = segment_end_state(planner, k)
        t0, _, p0, _, A, B = segs[k + 1]
        s = (segs[k + 1][3] - p0) / (segs[k + 1][1] - t0)
        assert segs[k][1] == t0 and segs[k][3] == p0
        assert y_end == pytest.approx(p0 + A, abs=1e-12)
        assert yd_end == pytest.approx(s + planner.omega * B, abs=1e-11)
        # and what the planner evaluates on either side of the boundary
        ya, yda, _ = planner.com_y(t0 - 1e-9)
        yb, ydb, _ = planner.com_y(t0)
        assert abs(ya - yb) < 1e-10 and abs(yda - ydb) < 1e-8


def test_segment_coefficients_solve_the_banded_system(planner: MarchPlanner) -> None:
    """(A_k, B_k) equal the solution of the dense continuity + boundary-condition system."""
    segs = planner.segments
    n, w = len(segs), planner.omega
    M, rhs = np.zeros((2 * n, 2 * n)), np.zeros(2 * n)
    M[0, 0] = 1.0  # y(0) = zmp(0)  <=>  A_0 = 0
    for k in range(n - 1):
        t0, t1, p0, p1, _, _ = segs[k]
        d, s0 = t1 - t0, (p1 - p0) / (t1 - t0)
        s1 = (segs[k + 1][3] - segs[k + 1][2]) / (segs[k + 1][1] - segs[k + 1][0])
        row = 1 + 2 * k
        M[row, 2 * k : 2 * k + 2] = [math.cosh(w * d), math.sinh(w * d)]
        M[row, 2 * k + 2] = -1.0
        M[row + 1, 2 * k : 2 * k + 2] = [w * math.sinh(w * d), w * math.cosh(w * d)]
        M[row + 1, 2 * k + 3] = -w
        rhs[row + 1] = s1 - s0
    d = segs[-1][1] - segs[-1][0]
    M[-1, -2:] = [math.cosh(w * d), math.sinh(w * d)]  # y(T_end) = zmp(T_end)
    AB = np.linalg.solve(M, rhs)
    ours = np.array([[s[4], s[5]] for s in segs]).ravel()
    assert np.max(np.abs(AB - ours)) < 1e-10
    # the A, B form evaluates to what the planner returns
    for k, (t0, t1, p0, p1, A, B) in enumerate(segs):
        for t in np.linspace(t0, t1, 7)[:-1]:
            tau = t - t0
            y = p0 + (p1 - p0) * tau / (t1 - t0) + A * math.cosh(w * tau) + B * math.sinh(w * tau)
            assert y == pytest.approx(planner.com_y(float(t))[0], abs=1e-12), k


# ------------------------------------------------------------------ 2. ZMP in the support area
def test_zmp_inside_support_area(planner: MarchPlanner, initial: InitialPoses) -> None:
    """The planned ZMP is inside the stance foot (single) or between the outer edges (double)."""
    feet = initial.foot_positions
    y_hi, y_lo = feet[0][1] + FOOT_HALF_WIDTH, feet[1][1] - FOOT_HALF_WIDTH
    for t in time_grid(planner):
        r = planner.reference(float(t))
        zx, zy = r.zmp
        assert zy == planner.zmp_y(float(t))
        if r.phase.startswith("single"):
            stance = feet[1] if r.phase == "single_left_swing" else feet[0]
            assert abs(zy - stance[1]) <= FOOT_HALF_WIDTH
            assert abs(zx - stance[0]) <= FOOT_HALF_LENGTH
            assert zy == pytest.approx(stance[1], abs=1e-15)  # zmp_fraction = 1: foot centre
        else:
            assert y_lo <= zy <= y_hi
            assert abs(zx - feet[0][0]) <= FOOT_HALF_LENGTH
        if r.phase in ("settle", "final"):
            assert zy == 0.0
        assert zx == 0.01


def test_zmp_fraction_scales_the_shift(initial: InitialPoses) -> None:
    """zmp_fraction = 0.6 puts the single-support ZMP at 60 % of the way to the foot centre."""
    p = MarchPlanner(MarchConfig(zmp_fraction=0.6), initial)
    t_lo = p.liftoff_times[0][0]
    assert p.zmp_y(t_lo + 0.05) == pytest.approx(-0.03, abs=1e-15)
    assert p.zmp_y(p.liftoff_times[1][0] + 0.05) == pytest.approx(0.03, abs=1e-15)
    flat = MarchPlanner(MarchConfig(zmp_fraction=0.0), initial)
    assert max(abs(flat.com_y(t)[0]) for t in np.linspace(0, flat.duration, 200)) == 0.0


# ------------------------------------------------------------------ 3. CoM bounds and rest
def test_com_between_feet_and_centred_at_ends(planner: MarchPlanner) -> None:
    """The CoM stays between the feet, starts and ends over the centre, and is held after."""
    ys = np.array([planner.com_y(float(t))[0] for t in time_grid(planner)])
    assert np.all(ys > -0.05) and np.all(ys < 0.05)
    assert 0.005 < np.max(np.abs(ys)) < 0.03  # it does sway (about ±11 mm, 20 mm first step)
    assert abs(planner.com_y(0.0)[0]) < 1e-15
    assert abs(planner.com_y(planner.duration - 1e-12)[0]) < 1e-12
    for t in (planner.duration, planner.duration + 3.0):
        assert planner.com_y(t) == (0.0, 0.0, 0.0)
        r = planner.reference(t)
        assert r.phase == "final" and r.planned_contact == (True, True) and r.gait_phase == 0.0


@pytest.mark.parametrize(
    ("kwargs", "v_start", "v_end"),
    [
        ({}, 0.0116, 0.0082),
        ({"t_settle": 1.0, "t_final": 1.0, "duration": 7.0}, 2.1e-3, 1.5e-3),
        (LONG_STANDING, 1e-3, 1e-3),
    ],
)
def test_com_velocity_at_plan_ends(
    initial: InitialPoses, kwargs: dict[str, Any], v_start: float, v_end: float
) -> None:
    """|ẏ_G| at t=0 and T_end is as documented (11.5/8.1 mm/s default; < 1 mm/s with 1.5 s)."""
    p = MarchPlanner(MarchConfig(**kwargs), initial)
    assert abs(p.com_y(0.0)[1]) < v_start
    assert abs(p.com_y(p.duration - 1e-12)[1]) < v_end
    # the residual decays like exp(-ω t_settle): velocity stays small through the settle phase
    ts = p.config.t_settle
    assert all(abs(p.com_y(t)[1]) <= abs(p.com_y(ts)[1]) for t in np.linspace(0, ts, 20))


def test_com_at_rest_with_long_standing(initial: InitialPoses) -> None:
    """With 1.5 s standing phases the CoM is at rest (|ẏ| < 1e-3 m/s) and centred at both ends."""
    p = MarchPlanner(MarchConfig(**LONG_STANDING), initial)
    for t in (0.0, 0.2, p.duration - 0.2, p.duration - 1e-12):
        y, yd, _ = p.com_y(t)
        assert abs(yd) < 1e-3 and abs(y) < 1e-3


# ------------------------------------------------------------------ 4. swing foot
def test_cubic_swing_profile(planner: MarchPlanner) -> None:
    """Cubic swing: z(0)=ż(0)=0, z(T_S)=0, ż(T_S)=-0.5 m/s, z >= 0, peak -4vT/27 = 7.407 mm."""
    T = planner.config.T_S
    assert planner.swing_coefficients == pytest.approx((5.0, -50.0, 0.0), abs=1e-12)
    assert planner.swing_profile(0.0)[:2] == (0.0, 0.0)
    z, zd, _ = planner.swing_profile(T)
    assert z == pytest.approx(0.0, abs=1e-15) and zd == pytest.approx(-0.5, abs=1e-13)
    taus = np.linspace(0.0, T, 3001)  # contains 2 T / 3
    zs = np.array([planner.swing_profile(float(s))[0] for s in taus])
    assert np.all(zs >= -1e-16)
    assert zs.max() == pytest.approx(0.2 / 27, abs=1e-9)
    assert taus[np.argmax(zs)] == pytest.approx(2 * T / 3, abs=1e-4)
    assert planner.swing_peak_height == pytest.approx(0.2 / 27, rel=1e-12)
    assert planner.config.cubic_peak_height == pytest.approx(0.0074074, abs=1e-7)


@pytest.mark.parametrize("h", [0.0052734375, 0.006, 0.02, 0.05])
def test_quartic_swing_reaches_lift_height(initial: InitialPoses, h: float) -> None:
    """With lift_height the quartic keeps the boundary conditions, z >= 0, and peaks at h."""
    p = MarchPlanner(MarchConfig(lift_height=h), initial)
    T = p.config.T_S
    assert p.swing_profile(0.0)[:2] == (0.0, 0.0)
    z, zd, _ = p.swing_profile(T)
    assert z == pytest.approx(0.0, abs=1e-14) and zd == pytest.approx(-0.5, abs=1e-12)
    zs = np.array([p.swing_profile(float(s))[0] for s in np.linspace(0.0, T, 4001)])
    assert np.all(zs >= -1e-15)
    assert zs.max() == pytest.approx(h, rel=1e-6)
    assert p.swing_peak_height == pytest.approx(h, rel=1e-12)


def test_swing_polynomial_rejects_too_low_lift() -> None:
    """A lift_height below -27 v T_S / 256 (z would go negative) is rejected."""
    with pytest.raises(ValueError, match="lift_height"):
        swing_polynomial(0.1, -0.5, 0.005)


def test_swing_foot_in_reference(planner: MarchPlanner, initial: InitialPoses) -> None:
    """Only the swing foot's z moves; lift-off/touchdown values; stance foot and hands fixed."""
    v = planner.config.touchdown_velocity
    for (t_lo, foot), (t_td, foot_td) in zip(
        planner.liftoff_times, planner.touchdown_times, strict=True
    ):
        j = FOOT_NAMES.index(foot)
        assert foot_td == foot
        r = planner.reference(t_lo)
        assert r.foot_positions[j][2] == 0.0 and r.foot_velocities[j][2] == 0.0
        r = planner.reference(t_td - 1e-9)
        assert r.foot_positions[j][2] == pytest.approx(0.0, abs=1e-9)
        assert r.foot_velocities[j][2] == pytest.approx(v, abs=1e-6)
        r = planner.reference(t_td)  # after touchdown: reference velocity 0 (the impact)
        assert r.foot_positions[j][2] == 0.0 and r.foot_velocities[j][2] == 0.0
    for t in time_grid(planner, dt=2e-3):
        r = planner.reference(float(t))
        for j in range(2):
            assert np.array_equal(r.foot_positions[j][:2], initial.foot_positions[j][:2])
            assert r.foot_positions[j][2] >= -1e-15
            assert np.array_equal(r.foot_rotations[j], initial.foot_rotations[j])
            assert np.array_equal(r.hand_positions[j], initial.hand_positions[j])
            assert not r.hand_velocities[j].any() and not r.hand_accelerations[j].any()
            if r.planned_contact[j]:  # stance foot: fixed
                assert np.array_equal(r.foot_positions[j], initial.foot_positions[j])
                assert not r.foot_velocities[j].any() and not r.foot_accelerations[j].any()
        assert np.array_equal(r.base_rotation, initial.base_rotation)
        assert not r.base_ang_vel.any() and not r.base_ang_acc.any()


# ------------------------------------------------------------------ 5. timeline
@pytest.mark.parametrize("first", ["left", "right"])
def test_timeline(initial: InitialPoses, first: str) -> None:
    """Swing feet alternate from first_swing; step count and touchdown times follow the config."""
    cfg = MarchConfig(first_swing=first)
    p = MarchPlanner(cfg, initial)
    n = math.floor((cfg.duration - cfg.t_settle - cfg.T_D - cfg.t_final) / (cfg.T_D + cfg.T_S))
    assert p.n_steps == n == 9 and len(p.touchdown_times) == n
    assert p.duration == cfg.duration
    first_j = FOOT_NAMES.index(first)
    for k, ((t_td, foot), (t_lo, foot_lo)) in enumerate(
        zip(p.touchdown_times, p.liftoff_times, strict=True)
    ):
        assert foot == foot_lo == FOOT_NAMES[(first_j + k) % 2]
        assert t_lo == pytest.approx(cfg.t_settle + k * (cfg.T_D + cfg.T_S) + cfg.T_D, abs=1e-12)
        assert t_td == pytest.approx(cfg.t_settle + (k + 1) * (cfg.T_D + cfg.T_S), abs=1e-12)
        mid = 0.5 * (t_lo + t_td)
        r = p.reference(mid)
        assert r.phase == f"single_{foot}_swing"
        assert r.planned_contact == tuple(j != FOOT_NAMES.index(foot) for j in range(2))
        assert p.reference(t_lo - 0.2).phase == "double"
        assert p.reference(t_lo - 0.2).planned_contact == (True, True)
    # number of distinct single-support phases seen on a fine grid
    phases = [p.reference(float(t)).phase for t in time_grid(p)]
    starts = sum(1 for a, b in itertools.pairwise(phases) if b.startswith("single") and a != b)
    assert starts == n
    assert phases[0] == "settle" and phases[-1] == "final"
    assert p.reference(cfg.t_settle - 1e-6).phase == "settle"
    assert p.reference(p.touchdown_times[-1][0] + 0.1).phase == "double"
    assert p.reference(p.touchdown_times[-1][0] + cfg.T_D + 0.01).phase == "final"


def test_gait_phase(planner: MarchPlanner) -> None:
    """gait_phase is in [0, 1), 0 while standing, and advances with the 2 (T_D + T_S) cycle."""
    cfg = planner.config
    for t in time_grid(planner):
        r = planner.reference(float(t))
        assert 0.0 <= r.gait_phase < 1.0
        if r.phase in ("settle", "final"):
            assert r.gait_phase == 0.0
        else:
            expected = ((t - cfg.t_settle) / cfg.cycle_period) % 1.0
            assert min(abs(r.gait_phase - expected), 1 - abs(r.gait_phase - expected)) < 1e-9
    assert planner.reference(cfg.t_settle + cfg.T_D + cfg.T_S).gait_phase == pytest.approx(0.5)


def test_n_steps_and_short_plans(initial: InitialPoses) -> None:
    """n_steps can be fixed (left-over time goes to final standing); 0 steps = pure standing."""
    p = MarchPlanner(MarchConfig(n_steps=2), initial)
    assert p.n_steps == 2 and p.duration == 6.0
    assert p.reference(5.0).phase == "final"
    q = MarchPlanner(MarchConfig(duration=1.4), initial)
    assert q.n_steps == 0 and q.touchdown_times == ()
    assert all(q.com_y(t) == (0.0, 0.0, 0.0) for t in np.linspace(0.0, 2.0, 50))
    r = MarchPlanner(MarchConfig(t_settle=0.0, t_final=0.0, duration=1.4), initial)
    assert r.n_steps == 2 and r.segments[0][0] == 0.0 and r.duration == pytest.approx(1.4)


# ------------------------------------------------------------------ 6. contact mode
@pytest.mark.parametrize(
    ("planned", "measured", "expected"),
    [
        ((True, True), (True, True), (True, True)),  # double support
        ((True, True), (True, False), (True, False)),  # right foot lands late
        ((False, True), (False, True), (False, True)),  # left swing
        ((False, True), (True, True), (False, True)),  # left lands early: not added
        ((False, True), (False, False), (False, True)),  # stance bounce: fall back to planned
        ((True, True), (False, False), (True, True)),  # both bounce: fall back to planned
        ((True, False), (False, True), (True, False)),  # nothing agrees: fall back to planned
        ((False, False), (True, True), (False, False)),  # empty plan stays empty
        ((False, False), (False, False), (False, False)),
    ],
)
def test_contact_mode(
    planned: tuple[bool, bool], measured: tuple[bool, bool], expected: tuple[bool, bool]
) -> None:
    """contact_mode = planned AND measured, falling back to planned when that is empty."""
    out = contact_mode(planned, measured)
    assert out == expected and all(type(b) is bool for b in out)


def test_contact_mode_accepts_numpy_bools_and_rejects_bad_shapes() -> None:
    """contact_mode takes numpy bools and rejects anything but a pair."""
    planned: Any = (np.True_, np.True_)
    assert contact_mode(planned, (np.False_, np.True_)) == (False, True)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="measured"):
        contact_mode((True, True), (True,))  # type: ignore[arg-type]


# ------------------------------------------------------------------ 7. validation
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("T_D", 0.0),
        ("T_D", -0.4),
        ("T_D", float("nan")),
        ("T_S", 0.0),
        ("T_S", "0.1"),
        ("t_settle", -0.1),
        ("t_final", -1.0),
        ("t_settle", float("inf")),
        ("duration", 1.0),
        ("duration", float("nan")),
        ("touchdown_velocity", 0.0),
        ("touchdown_velocity", 0.5),
        ("lift_height", 0.001),
        ("lift_height", -0.01),
        ("lift_height", float("nan")),
        ("first_swing", "both"),
        ("first_swing", 0),
        ("zmp_fraction", 1.1),
        ("zmp_fraction", -0.1),
        ("g", 0.0),
        ("g", True),
        ("n_steps", -1),
        ("n_steps", 10),
        ("n_steps", 2.0),
        ("n_steps", True),
    ],
)
def test_bad_config_raises(field: str, value: object) -> None:
    """Each bad MarchConfig value raises ValueError naming the field."""
    with pytest.raises(ValueError, match=field):
        MarchConfig(**{field: value})  # type: ignore[arg-type]


def test_bad_initial_poses_raise() -> None:
    """Bad InitialPoses (shape, non-rotation, feet swapped, CoM below ground) raise ValueError."""
    good = make_initial()
    base: dict[str, Any] = {
        "com": good.com,
        "base_rotation": good.base_rotation,
        "foot_positions": good.foot_positions,
        "foot_rotations": good.foot_rotations,
        "hand_positions": good.hand_positions,
    }
    bad = [
        ("com", np.zeros(2)),
        ("com", np.array([0.0, np.nan, 0.8])),
        ("base_rotation", 2 * np.eye(3)),
        ("base_rotation", np.diag([1.0, 1.0, -1.0])),
        ("foot_positions", (good.foot_positions[1], good.foot_positions[0])),
        ("foot_positions", (good.foot_positions[0],)),
        ("hand_positions", (np.zeros(3), np.zeros(4))),
        ("foot_rotations", (np.eye(3), np.ones((3, 3)))),
        ("com", np.array([0.0, 0.0, -0.1])),
    ]
    for field, value in bad:
        with pytest.raises(ValueError, match=field):
            InitialPoses(**{**base, field: value})


def test_initial_poses_are_copied_read_only(initial: InitialPoses, planner: MarchPlanner) -> None:
    """InitialPoses and Reference arrays are read-only, so sharing them is safe."""
    r = planner.reference(1.45)
    assert isinstance(r, Reference)
    for arr in (
        initial.com,
        initial.foot_positions[0],
        r.com,
        r.zmp,
        r.foot_positions[0],
        r.hand_velocities[1],
        r.base_rotation,
    ):
        assert not arr.flags.writeable
    src = np.array([0.01, 0.0, 0.8])
    poses = InitialPoses(
        com=src,
        base_rotation=np.eye(3),
        foot_positions=initial.foot_positions,
        foot_rotations=initial.foot_rotations,
        hand_positions=initial.hand_positions,
    )
    src[2] = 5.0
    assert poses.com[2] == 0.8


# ------------------------------------------------------------------ 8. derivative consistency
def test_velocities_match_finite_differences(planner: MarchPlanner) -> None:
    """Central differences of CoM and foot positions/velocities match the returned derivatives."""
    h = 1e-6
    kinks = [s[0] for s in planner.segments] + [planner.duration]
    rng = np.random.default_rng(1)
    checked = 0
    for t in rng.uniform(0.0, planner.duration, 600):
        t = float(t)
        if min(abs(t - tk) for tk in kinks) < 10 * h:
            continue  # touchdown / lift-off / ZMP kinks: derivatives jump there
        rm, r, rp = planner.reference(t - h), planner.reference(t), planner.reference(t + h)
        assert np.allclose((rp.com - rm.com) / (2 * h), r.com_vel, atol=1e-7)
        assert np.allclose((rp.com_vel - rm.com_vel) / (2 * h), r.com_acc, atol=1e-6)
        for j in range(2):
            fd_v = (rp.foot_positions[j] - rm.foot_positions[j]) / (2 * h)
            fd_a = (rp.foot_velocities[j] - rm.foot_velocities[j]) / (2 * h)
            assert np.allclose(fd_v, r.foot_velocities[j], atol=1e-6)
            assert np.allclose(fd_a, r.foot_accelerations[j], atol=1e-4)
        checked += 1
    assert checked > 500
    # and inside every swing, where the foot actually moves
    for t_lo, foot in planner.liftoff_times:
        j = FOOT_NAMES.index(foot)
        for tau in np.linspace(0.01, planner.config.T_S - 0.01, 9):
            t = t_lo + float(tau)
            rm, r, rp = planner.reference(t - h), planner.reference(t), planner.reference(t + h)
            fd_v = (rp.foot_positions[j][2] - rm.foot_positions[j][2]) / (2 * h)
            fd_a = (rp.foot_velocities[j][2] - rm.foot_velocities[j][2]) / (2 * h)
            assert fd_v == pytest.approx(r.foot_velocities[j][2], abs=1e-6)
            assert fd_a == pytest.approx(r.foot_accelerations[j][2], abs=1e-4)
