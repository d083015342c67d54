"""``etsc-gym bench``: how fast the controllers, the simulation and the environment run.

One run measures, on the study's nominal marching scenario (10 s, -0.5 m/s impacts):

- per controller (KDC, IDC, OSC): the control tick [µs], median and p90, split into pinocchio's
  terms (:func:`~etsc_gym.dynamics.state.compute_state`), the extended-space maps
  (:func:`~etsc_gym.dynamics.extended.extended_space`), the contact QP (15) and the rest of the
  controller ("torque": errors, references, torque law, output), from the controller's
  :class:`~etsc_gym.control.controller.TickTimer`; the MuJoCo stepping of the tick (its
  ``control_decimation`` calls of ``mj_step``); the whole simulation loop per tick and its
  real-time factor (:class:`~etsc_gym.sim.simulation.MarchSimulation`, ``log=False``);
- the contact QP backends in lockstep: daqp (the default) and OSQP (the cross-check) on the
  same QP data of the march, their largest difference in λ̃ and δ_G and their median solve
  times;
- ``ETSCMarch-v0`` (residual mode, default rate, zero action): env steps/s of one env (in a
  fresh process, which then reports its resident memory after 1000 steps) and of two envs in
  stable-baselines3's ``SubprocVecEnv``;
- references: raw ``mj_step`` of the same MJCF, and Gymnasium's ``Humanoid-v5`` (random
  actions);
- ``import etsc_gym`` in a fresh interpreter (min and median of a few) and whether it pulled in
  torch;
- with ``--ppo``: stable-baselines3 PPO training throughput (env steps/s, wall and CPU) on
  ``ETSCMarch-v0`` (native) and ``Humanoid-v5`` with the same settings, and their ratio.

Timings use ``time.perf_counter_ns``; tick figures are medians and 90th percentiles over every
tick of the march (5000 per controller; ``--quick``: a short version for tests). The machine is
named in the output. Nothing here changes what the controllers compute.

The package: :mod:`.timing` (helpers), :mod:`.control` (controller, native and QP sections),
:mod:`.environment` (env, references, import), :mod:`.floor` (the env step's floor),
:mod:`.ppo` (PPO training throughput), :mod:`.report` (the table and the targets),
:mod:`.command` (:func:`run_bench` and the ``bench`` sub-command).
"""

from __future__ import annotations

from etsc_gym.bench.command import add_bench_parser, run_bench
from etsc_gym.bench.report import format_report

__all__ = ["add_bench_parser", "format_report", "run_bench"]
