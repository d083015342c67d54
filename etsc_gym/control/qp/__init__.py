"""The contact-force QP (15): distribute the required base wrench over the feet.

Modules:

- :mod:`~etsc_gym.control.qp.config`: :class:`ContactQPConfig`, the validated settings.
- :mod:`~etsc_gym.control.qp.formulation`: the formulation (15): the foot wrench map G, the
  friction pyramid, and :class:`~etsc_gym.control.qp.formulation.QPProblem`, the scaled P, q,
  A and bounds of one contact mode, refilled every tick.
- :mod:`~etsc_gym.control.qp.backend`: the one interface to a solver
  (:class:`~etsc_gym.control.qp.backend.Backend`: ``solve(problem) -> Solution(x, status,
  solved, iterations)`` and ``reset()``), one instance per contact mode, warm started.
- :mod:`~etsc_gym.control.qp.daqp_backend` (the default) and
  :mod:`~etsc_gym.control.qp.osqp_backend`: the two solvers behind it.
- :mod:`~etsc_gym.control.qp.solver`: :class:`ContactQP` (per mode: problem, backend, last
  good forces; projection onto the constraints, fallback, counters) and
  :class:`ContactQPResult`.

Backends, and why there is no hand-written active-set refinement any more
--------------------------------------------------------------------------
daqp, a dense dual active-set solver, is exact to round-off and is the default (for the QP
and for the controllers). OSQP (ADMM) used to be the default and was made exact by a
hand-written primal-dual/primal active-set refinement of its solution, certified by the KKT
conditions (≈ 250 lines). daqp does exactly that, as a maintained library, so the refinement
was removed; OSQP stays as a cross-check by an independent algorithm, accurate to its
tolerances only. Measured on the QP data of the study's 10 s march of each controller (driven
by the default daqp; 15000 solves, every backend warm started along the same sequence;
max differences to daqp; solve time = ``ContactQP.solve_stacked``, median / p90, one core of
a loaded 2-core machine):

==============================  ===========  ==========  ===========  ==============  ========
variant                         max |Δλ̃| N   max |Δδ_G|  max ΔJ / J   median/p90 µs   failures
==============================  ===========  ==========  ===========  ==============  ========
daqp (default)                  0            0           0            41 / 48         0
OSQP + refinement (removed)     1.0e-5       1.7e-9      1.5e-12      129 / 247       0
OSQP, eps 1e-7 (kept)           5.2          1.5e-3      6.0e-4       89 / 315        0
OSQP, eps 1e-9                  44           34          133          96 / 1520       33
OSQP, eps 1e-10, 20000 iter     39           12          24           108 / 3705      1
OSQP, its own polishing         5.1          1.1e-3      6.0e-4       91 / 176        0
==============================  ===========  ==========  ===========  ==============  ========

(ΔJ / J: the objective of (15) above daqp's optimum, relative.) Tighter OSQP tolerances hit
the iteration limit (33 fallbacks and 203 "solved inaccurate" at 1e-9). OSQP's own polishing
finds no active set on most ticks (the inaccuracy is in the unconstrained, weakly weighted
directions, the split of b between the feet), and it printed "Polishing not needed" on stdout
11615 times. The study, the benchmarks and the environments use daqp, whose results are
unchanged bitwise by the split (torques of the 10 s march of KDC, IDC and OSC compared with
``np.array_equal`` before and after).
"""

from etsc_gym.control.qp.config import ContactQPConfig
from etsc_gym.control.qp.solver import ContactQP, ContactQPResult

__all__ = ["ContactQP", "ContactQPConfig", "ContactQPResult"]
