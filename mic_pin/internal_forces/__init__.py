"""Internal forces of a multi-arm grasp: frictional contact models and the internal-force QP.

The QP chooses the end-effector wrenches ``F_e = G# w + (1 - G# G) F_int`` that deliver the object wrench ``w``
exactly while every contact stays inside its friction cone (inscribed pyramid), within its normal-force bounds
and, optionally, within its arm's joint-torque limits. See :mod:`mic_pin.internal_forces.problem` for the maths and
:mod:`mic_pin.internal_forces.contacts` for the contact models.

Modules, one concept each:

- ``contacts``: point and soft-finger contacts, their linearised cones, friction margins;
- ``torque_limits``: :class:`TorqueLimit`, the optional joint-torque rows;
- ``settings``: backend settings and acceptance tolerances;
- ``layout``: the fixed row structure of the QP (internal); ``min_norm``: the Q-weighted minimum-norm solution;
- ``problem``: :func:`build_internal_force_problem` -> :class:`InternalForceProblem` (a ``qpsolvers.Problem``);
- ``assembled``: one instance of the QP, its acceptance checks and its fallback (internal);
- ``result``: :class:`InternalForceResult`, the typed result;
- ``stateless``: :func:`solve_internal_forces`, any qpsolvers backend, from scratch;
- ``active_set``, ``osqp_workspace``, ``persistent``: :class:`InternalForceQP`, the warm-started per-tick path;
- ``solver``, ``mic_solver``: the controllers' internal-force seam and :class:`FrictionQPSolver` on it.

Typical use at a control tick::

    qp = InternalForceQP(
        [SoftFingerContact(n1, mu=0.5, gamma=0.02, f_min=5.0), SoftFingerContact(n2, mu=0.5, gamma=0.02, f_min=5.0)]
    )
    res = qp.solve(w, G, rotation=R_object)  # persistent, warm-started OSQP
    F_e = res.wrenches  # per arm; res.found / res.fallback / res.reason
"""

from mic_pin.internal_forces.contacts import (
    Contact,
    FrictionMargins,
    PointContact,
    SoftFingerContact,
    contact_columns,
    friction_margins,
    squeeze_reference,
)
from mic_pin.internal_forces.mic_solver import FrictionQPSolver, FrictionQPStats, QPDiagnostics
from mic_pin.internal_forces.persistent import InternalForceQP
from mic_pin.internal_forces.problem import InternalForceProblem, build_internal_force_problem
from mic_pin.internal_forces.result import InternalForceResult
from mic_pin.internal_forces.settings import DEFAULT_SETTINGS, PERSISTENT_SETTINGS
from mic_pin.internal_forces.solver import InternalForceRequest, InternalForceSolver, MinimumNormSolver
from mic_pin.internal_forces.stateless import solve_internal_forces
from mic_pin.internal_forces.torque_limits import TorqueLimit

__all__ = [
    "DEFAULT_SETTINGS",
    "PERSISTENT_SETTINGS",
    "Contact",
    "FrictionMargins",
    "FrictionQPSolver",
    "FrictionQPStats",
    "InternalForceProblem",
    "InternalForceQP",
    "InternalForceRequest",
    "InternalForceResult",
    "InternalForceSolver",
    "MinimumNormSolver",
    "PointContact",
    "QPDiagnostics",
    "SoftFingerContact",
    "TorqueLimit",
    "build_internal_force_problem",
    "contact_columns",
    "friction_margins",
    "solve_internal_forces",
    "squeeze_reference",
]
