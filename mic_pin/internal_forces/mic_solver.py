"""The internal-force QP as MIC's ``internal_force_solver``: friction-aware EE wrenches inside the MIC law.

MIC's object level (20) asks for EE wrenches :math:`F_e` with :math:`G F_e = w`; the paper's choice is the
minimum-norm :math:`G^\\# w + (1 - G^\\# G) F_{int}` (:class:`mic_pin.internal_forces.solver.MinimumNormSolver`).
:class:`FrictionQPSolver` implements the same :class:`mic_pin.internal_forces.solver.InternalForceSolver` protocol
with the QP of :mod:`mic_pin.internal_forces.problem` instead:

.. math::

    \\min_{F_e} \\tfrac12 \\|F_e - F_{ref}\\|_Q^2 \\quad \\text{s.t.} \\quad G F_e = w,\\;
    \\text{friction pyramids, normal-force bounds, (optionally) } |J_i^T F_{e,i} + C_i| \\le \\tau_{max,i},

with the reference :math:`F_{ref}` = a squeeze along each contact normal (:func:`squeeze_reference`) plus the
controller's own ``F_int`` (when it has one), so that with no active constraint the QP returns MIC's formula
:math:`G^\\# w + (1 - G^\\# G) F_{ref}` (Q-weighted) and otherwise the closest wrenches that keep every contact
from slipping.

Frames. The QP's unknowns are the wrenches each EE applies ON the object, world-aligned at its grasp point (one
block per grasp: 6 for a :class:`SoftFingerContact` on a ``"rigid"`` grasp, 3 for a :class:`PointContact` on a
``"pivot"`` grasp); the contact normals are given in the OBJECT (CoM) frame, pointing into the object. The grasp
matrix in these coordinates is built from the lever arms at each tick,

.. math::

    G = \\begin{bmatrix} \\cdots & \\begin{bmatrix} 1 & 0 \\\\ [r_i]_\\times & 1 \\end{bmatrix} & \\cdots
        \\end{bmatrix} \\quad \\text{(soft finger)}, \\qquad
    \\begin{bmatrix} 1 \\\\ [r_i]_\\times \\end{bmatrix} \\quad \\text{(point contact)},

(angular rows premultiplied by :math:`S^T` in Euler coordinates) and the solution is handed back to MIC as
stacked grasp components (:meth:`mic_pin.core.grasp_matrix.GraspMatrix.to_components`).

Never NaN: when the QP has no certified solution, the result is the QP's documented fallback (the best feasible
point known when the budget ran out, else the Q-weighted min-norm plus the projected reference), flagged in
:attr:`FrictionQPSolver.last`, counted in :attr:`FrictionQPSolver.stats` and reported as a ``qp_fallback``
:class:`~mic_pin.core.events.RunEvent` (:meth:`FrictionQPSolver.pop_events`, which MIC and OIC put in
``ControlOutput.events``). A non-finite fallback (impossible unless the inputs are) is replaced by MIC's own
minimum-norm solution, flagged the same way.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mic_pin.core.events import RunEvent
from mic_pin.exceptions import InvalidInputError, ShapeError
from mic_pin.internal_forces.certify import QPVerdict
from mic_pin.internal_forces.contacts import (
    Contact,
    check_contacts,
    contact_columns,
    contact_normals,
    wrench_size,
)
from mic_pin.internal_forces.persistent import InternalForceQP
from mic_pin.internal_forces.result import InternalForceResult
from mic_pin.internal_forces.solver import InternalForceRequest
from mic_pin.internal_forces.stateless import solve_internal_forces
from mic_pin.internal_forces.torque_limits import TorqueLimit
from mic_pin.validation import as_vector

if TYPE_CHECKING:
    from mic_pin.core.control import Controller, ControlOutput, Measurement

__all__ = ["FrictionQPSolver", "FrictionQPStats", "QPDiagnostics"]

PERSISTENT = "persistent"


@dataclass
class FrictionQPStats:
    """Counters of a :class:`FrictionQPSolver` since construction (or :meth:`FrictionQPSolver.reset_stats`).

    Attributes:
        calls: Ticks solved.
        found: Ticks where the QP solution was accepted (every constraint met).
        fallback: Ticks that used the fallback (infeasible QP or backend failure).
        reasons: Distinct fallback reasons seen, with their counts.
        solve_times: Wall time of every call of the adapter [s] (QP plus the frame conversions).
    """

    calls: int = 0
    found: int = 0
    fallback: int = 0
    reasons: dict[str, int] = field(default_factory=dict)
    solve_times: list[float] = field(default_factory=list)

    @property
    def median_solve_time(self) -> float:
        """Median of :attr:`solve_times` [s] (NaN before the first call)."""
        return float(np.median(self.solve_times)) if self.solve_times else math.nan


class FrictionQPSolver:
    """MIC's internal-force hook solved by the friction-cone QP (see the module docstring).

    Args:
        contacts: One contact per grasp, in the grasps' (arm index) order; normals in the object frame, pointing
            into the object. A :class:`SoftFingerContact` needs a grasp that transmits torque (``"rigid"``), a
            spatial :class:`PointContact` a force-only grasp (``"pivot"``).
        squeeze: Preferred normal force per contact [N] (scalar or one per contact): the QP's reference internal
            force :func:`squeeze_reference`. 0 (default) keeps only the controller's ``F_int``.
        solver: ``"persistent"`` (default: one warm-started OSQP workspace, :class:`InternalForceQP`) or the name
            of any installed qpsolvers backend (``"osqp"``, ``"daqp"``, ``"quadprog"``, ``"proxqp"``,
            ``"clarabel"``), solved from scratch every tick by :func:`solve_internal_forces`.
        weight: QP cost weight Q, (k, k) symmetric positive definite on the stacked world-aligned wrenches
            (identity by default).
        torque_limits: None, or per arm the joint-torque limit tau_max [N m] (scalar or (nv,)), one entry per
            arm (None for no limit on that arm), or one scalar for all arms. The constraint is
            :math:`|J_i^T F_{e,i} + C_i(q, v)| \\le \\tau_{max,i}` with the arm's EE Jacobian (LOCAL_WORLD_ALIGNED,
            at the EE origin, which rigid and pivot grasps hold on the grasp point) and its bias torque
            :math:`C_i` (gravity and Coriolis: what the arm needs at zero task acceleration; the impedance's
            :math:`J^T \\Lambda \\ddot x` part is not included).
        settings: Backend settings (see :data:`mic_pin.internal_forces.settings.DEFAULT_SETTINGS` and
            :data:`mic_pin.internal_forces.settings.PERSISTENT_SETTINGS`).
        keep_history: Keep every tick's result in :attr:`history` (memory grows with the run).
        exact_first: When the persistent path's previous active set does not hold: ``"auto"`` (the default) one
            cheap correction for a small change, else DAQP, before OSQP; True: DAQP at once; False: up to 4
            corrections, then OSQP (see :class:`InternalForceQP`).

    Attributes:
        last: The :class:`InternalForceResult` of the last tick (None before the first).
        stats: :class:`FrictionQPStats`.
        history: Every result when ``keep_history`` (else empty).

    Raises:
        InvalidInputError: no contacts, non-contacts, an unknown solver, bad squeeze or torque limits.

    Example:
        >>> contacts = [
        ...     SoftFingerContact([0, 1, 0], mu=0.6, gamma=0.02, f_min=5.0),
        ...     SoftFingerContact([0, -1, 0], mu=0.6, gamma=0.02, f_min=5.0),
        ... ]
        >>> ctl = MIC(
        ...     arms, payload, grasps, trajectory, gains, internal_force_solver=FrictionQPSolver(contacts, squeeze=30.0)
        ... )
    """

    def __init__(
        self,
        contacts: Sequence[Contact],
        *,
        squeeze: Any = 0.0,
        solver: str = PERSISTENT,
        weight: Any = None,
        torque_limits: Any = None,
        settings: dict[str, Any] | None = None,
        keep_history: bool = False,
        exact_first: bool | str = "auto",
    ) -> None:
        self.contacts = check_contacts(contacts)
        if self.contacts[0].planar:
            raise InvalidInputError(
                "FrictionQPSolver supports spatial contacts only (3-D normals, full object task)",
                name="contacts",
                value=self.contacts,
            )
        nc = len(self.contacts)
        sq = np.asarray(squeeze, dtype=float)
        if sq.ndim == 0:
            sq = np.full(nc, float(sq))
        self.squeeze = as_vector(sq, nc, "squeeze")
        if np.any(self.squeeze < 0.0):
            raise InvalidInputError(
                f"squeeze must be >= 0 [N] (contacts only push), got {self.squeeze}", name="squeeze", value=self.squeeze
            )
        import qpsolvers

        if not isinstance(solver, str) or (solver != PERSISTENT and solver not in qpsolvers.available_solvers):
            raise InvalidInputError(
                f"unknown solver {solver!r}; valid: {PERSISTENT!r} or an installed qpsolvers "
                f"backend {sorted(qpsolvers.available_solvers)}",
                name="solver",
                value=solver,
            )
        self.solver = solver
        self._tau_max = self._check_torque_limits(torque_limits, nc)
        self.weight = weight
        self.settings = settings
        self.keep_history = bool(keep_history)
        if not (isinstance(exact_first, bool) or exact_first == "auto"):
            raise InvalidInputError(
                f"exact_first must be True, False or 'auto', got {exact_first!r}", name="exact_first", value=exact_first
            )
        self.exact_first: bool | str = exact_first
        self._cols = contact_columns(self.contacts)
        self._n = wrench_size(self.contacts)
        self._soft = np.array([c.dim == 6 for c in self.contacts])
        self._qp: InternalForceQP | None = None
        self._qp_dofs: tuple[int, ...] | None = None
        self._G = np.zeros((6, self._n))
        rows, cols, src, sign = [], [], [], []
        for i, s in enumerate(self._cols):
            self._G[:3, s.start : s.start + 3] = np.eye(3)
            if s.stop - s.start == 6:
                self._G[3:, s.start + 3 : s.stop] = np.eye(3)
            # [r]x entries: (row, col, component of r, sign)
            for r_, c_, k_, g_ in (
                (0, 1, 2, -1.0),
                (0, 2, 1, 1.0),
                (1, 0, 2, 1.0),
                (1, 2, 0, -1.0),
                (2, 0, 1, -1.0),
                (2, 1, 0, 1.0),
            ):
                rows.append(3 + r_)
                cols.append(s.start + c_)
                src.append(3 * i + k_)
                sign.append(g_)
        self._skew_rows, self._skew_cols = np.array(rows), np.array(cols)
        self._skew_src, self._skew_sign = np.array(src), np.array(sign)
        # stacked-wrench index of every contact's force (and, soft fingers, torque) coordinates in the (n, 6) world
        # array of grasp wrenches
        self._world_index = np.concatenate([6 * i + np.arange(s.stop - s.start) for i, s in enumerate(self._cols)])
        self._force_index = np.concatenate([np.arange(s.start, s.start + 3) for s in self._cols])
        self._normals = contact_normals(self.contacts)
        self._squeezing = bool(np.any(self.squeeze > 0.0))
        self._checked: int | None = None
        self.last: InternalForceResult | None = None
        self.stats = FrictionQPStats()
        self.history: list[InternalForceResult] = []
        self._events: list[RunEvent] = []

    @staticmethod
    def _check_torque_limits(value: Any, nc: int) -> list[np.ndarray | float | None] | None:
        if value is None:
            return None
        if np.ndim(value) == 0:
            entries: list[Any] = [value] * nc
        else:
            entries = list(value)
        if len(entries) != nc:
            raise ShapeError("torque_limits (one entry or None per arm)", (nc,), (len(entries),))
        out: list[np.ndarray | float | None] = []
        for i, e in enumerate(entries):
            if e is None:
                out.append(None)
                continue
            arr = np.atleast_1d(np.asarray(e, dtype=float))
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
                raise InvalidInputError(
                    f"torque_limits[{i}] must be > 0 and finite [N m], got {e!r}", name="torque_limits", value=e
                )
            out.append(float(arr[0]) if np.ndim(e) == 0 else arr)
        return out

    # ------------------------------------------------------------------------------------------------------------
    def snapshot(self) -> tuple[Any, ...]:
        """The solver's state before a tick (warm start, active sets, counters, pending events), for :meth:`restore`.

        MIC takes one before every tick and restores it when the tick raises, so that the next valid tick equals
        that of a twin that never saw the rejected one.
        """
        st = self.stats
        return (
            self._qp,
            None if self._qp is None else self._qp.snapshot(),
            self.last,
            len(self.history),
            (st.calls, st.found, st.fallback, dict(st.reasons), len(st.solve_times)),
            len(self._events),
        )

    def restore(self, state: tuple[Any, ...]) -> None:
        """Back to a :meth:`snapshot`."""
        qp, qp_state, self.last, n_hist, (calls, found, fallback, reasons, n_times), n_events = state
        self._qp = qp
        if qp is not None:
            qp.restore(qp_state)
        del self.history[n_hist:]
        st = self.stats
        st.calls, st.found, st.fallback, st.reasons = calls, found, fallback, reasons
        del st.solve_times[n_times:]
        del self._events[n_events:]

    def pop_events(self) -> tuple[RunEvent, ...]:
        """The run-time events of the ticks since the last call (a ``qp_fallback`` per tick without a solution)."""
        if not self._events:
            return ()
        out = tuple(self._events)
        self._events.clear()
        return out

    def reset_stats(self) -> None:
        """Zero the counters and drop the history (the warm-started workspace is kept)."""
        self.stats = FrictionQPStats()
        self.history = []
        self.last = None
        self._events.clear()

    def reset(self) -> None:
        """Drop the persistent workspace (the next tick sets OSQP up afresh) and the counters."""
        if self._qp is not None:
            self._qp.reset()
        self.reset_stats()

    def grasp_matrix(self, levers: np.ndarray, S: np.ndarray | None = None) -> np.ndarray:
        """G on the stacked world-aligned contact wrenches, (6, k): rows (f, n_G) at the CoM.

        The angular rows are premultiplied by S^T in Euler coordinates.

        Args:
            levers: (n, 3) lever arms r_i from the CoM to each grasp point, world frame [m].
            S: Euler-rate Jacobian, or None in angular coordinates.
        """
        G = self._G.copy()
        r = np.asarray(levers, dtype=float).reshape(-1)
        G[self._skew_rows, self._skew_cols] = self._skew_sign * r[self._skew_src]
        if S is not None:
            G[3:] = S.T @ G[3:]
        return G

    def _check_grasps(self, request: InternalForceRequest) -> None:
        gm = request.grasp
        if gm.rows != 6:
            raise InvalidInputError(
                f"FrictionQPSolver needs the full object task (6 rows), got {gm.rows} rows", name="task", value=gm.rows
            )
        sizes = [s.stop - s.start for s in gm.slices]
        if len(sizes) != len(self.contacts):
            raise InvalidInputError(
                f"FrictionQPSolver has {len(self.contacts)} contacts for {len(sizes)} grasps",
                name="contacts",
                value=len(self.contacts),
            )
        for i, (c, k) in enumerate(zip(self.contacts, sizes)):
            if c.dim != k:
                kind = "rigid" if c.dim == 6 else "pivot"
                raise InvalidInputError(
                    f"contact {i} ({type(c).__name__}) has {c.dim} wrench coordinates but grasp {i} transmits {k} "
                    f"components; use a {kind!r} grasp",
                    name="contacts",
                    value=c,
                )
        self._checked = id(gm.slices)

    def _torque_limits(self, request: InternalForceRequest) -> list[TorqueLimit | None] | None:
        if self._tau_max is None:
            return None
        out: list[TorqueLimit | None] = []
        for arm, tmax in zip(request.arms, self._tau_max):
            if tmax is None:
                out.append(None)
                continue
            if arm.J.shape[0] != 6:
                raise InvalidInputError(
                    "torque_limits need arms with the 'full' task (6-row Jacobian)",
                    name="torque_limits",
                    value=arm.task,
                )
            out.append(TorqueLimit(jacobian_T=arm.J.T, offset=arm.C, tau_max=tmax))
        return out

    def solve(self, request: InternalForceRequest) -> np.ndarray:
        """F_e (stacked grasp components, grasp frames) with G F_e = request.wrench; never NaN.

        Raises:
            InvalidInputError: contacts that do not match the grasps, a task other than ``"full"``.
        """
        t0 = time.perf_counter()
        gm = request.grasp
        if self._checked != id(gm.slices):
            self._check_grasps(request)
        R = gm.R
        G = self.grasp_matrix(gm.levers, gm.S)
        w = np.asarray(request.wrench, dtype=float)
        ref: np.ndarray | None = None
        if self._squeezing:  # squeeze_reference(contacts, squeeze, R), without its per-call validation
            ref = np.zeros(self._n)
            ref[self._force_index] = (self.squeeze[:, None] * (self._normals @ R.T)).reshape(-1)
        if request.f_int is not None:
            extra = gm.from_components(np.asarray(request.f_int, dtype=float)).reshape(-1)[self._world_index]
            ref = extra if ref is None else ref + extra
        tls = self._torque_limits(request)
        if self.solver == PERSISTENT:
            if self._qp is None:
                dofs = tuple(0 if t is None else t.nv for t in tls) if tls is not None else None
                self._qp = InternalForceQP(
                    self.contacts,
                    rows=6,
                    weight=self.weight,
                    torque_dofs=dofs,
                    settings=self.settings,
                    exact_first=self.exact_first,
                )
            res = self._qp.solve(w, G, rotation=R, F_int=ref, torque_limits=tls)
        else:
            res = solve_internal_forces(
                None,
                self.solver,
                w=w,
                G=G,
                contacts=self.contacts,
                rotation=R,
                F_int=ref,
                torque_limits=tls,
                weight=self.weight,
                settings=self.settings,
            )
        x = res.F_e
        world = np.zeros(6 * len(self.contacts))
        world[self._world_index] = x
        f_e = gm.to_components(world.reshape(-1, 6))
        st = self.stats
        if not math.isfinite(float(f_e.sum())):  # never NaN: MIC's own minimum-norm wrenches
            f_e = gm.solve(w) if request.f_int is None else gm.solve(w) + gm.project(request.f_int)
            res = _flag_fallback(res, "non-finite QP output; MIC minimum-norm used")
        st.calls += 1
        if res.found:
            st.found += 1
        if res.fallback:
            st.fallback += 1
            st.reasons[res.reason] = st.reasons.get(res.reason, 0) + 1
            self._events.append(
                RunEvent(
                    time=float(getattr(request.measurement, "t", math.nan)),
                    kind="qp_fallback",
                    message=f"internal-force QP {res.verdict.value}: {res.reason}",
                    value=float(res.constraint_violation),
                )
            )
        self.last = res
        if self.keep_history:
            self.history.append(res)
        st.solve_times.append(time.perf_counter() - t0)
        return f_e

    def diagnostics(self) -> dict[str, np.ndarray]:
        """The last tick's QP outcome as arrays (for ``ctrl/qp_*`` series); empty before the first tick.

        The keys: ``qp_found``, ``qp_fallback`` (0 / 1), ``qp_margin`` (planned tangential margins per contact [N]),
        ``qp_normal_force`` (planned normal forces [N]), ``qp_solve_time`` [s].
        """
        res = self.last
        if res is None:
            return {}
        m = res.friction_margins
        return {
            "qp_found": np.array([float(res.found)]),
            "qp_fallback": np.array([float(res.fallback)]),
            "qp_margin": np.asarray(m.tangential, dtype=float).copy(),
            "qp_normal_force": np.asarray(m.normal_force, dtype=float).copy(),
            "qp_solve_time": np.array([self.stats.solve_times[-1] if self.stats.solve_times else 0.0]),
        }


def _flag_fallback(res: InternalForceResult, reason: str) -> InternalForceResult:
    from dataclasses import replace

    return replace(res, found=False, fallback=True, reason=reason, verdict=QPVerdict.BUDGET_EXHAUSTED)


class QPDiagnostics:
    """A controller wrapper that adds its :class:`FrictionQPSolver`'s per-tick outcome to the diagnostics.

    The simulator then records ``ctrl/qp_found``, ``ctrl/qp_fallback``, ``ctrl/qp_margin``,
    ``ctrl/qp_normal_force`` and ``ctrl/qp_solve_time`` (see :meth:`FrictionQPSolver.diagnostics`).

    Args:
        controller: Any controller (``reset()``, ``compute(measurement)``), e.g. a MIC built with ``solver``.
        solver: The solver whose outcome to record.
    """

    def __init__(self, controller: Controller, solver: FrictionQPSolver) -> None:
        self.controller = controller
        self.solver = solver
        self.name = getattr(controller, "name", type(controller).__name__)

    def reset(self) -> None:
        """Reset the controller and the solver's counters."""
        self.controller.reset()
        self.solver.reset_stats()

    def compute(self, measurement: Measurement) -> ControlOutput:
        """The controller's output with the QP diagnostics added."""
        out = self.controller.compute(measurement)
        out.diagnostics.update(self.solver.diagnostics())
        return out
