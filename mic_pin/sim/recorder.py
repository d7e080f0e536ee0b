"""Per-tick storage of a run, preallocated, turned into the named series of a :class:`mic_pin.sim.SimResult`."""

from __future__ import annotations

import math
import operator

import numpy as np

from mic_pin.exceptions import ControllerError, ShapeError
from mic_pin.sim.forces import Interaction
from mic_pin.sim.model import PlantModel
from mic_pin.sim.rotations import quaternions_xyzw

__all__ = ["Recorder"]

_F64 = np.dtype(float)
_concatenate = np.concatenate
_shape = operator.attrgetter("shape")


class Recorder:
    """Preallocated per-tick storage (stacked over the arms; split into per-arm series at the end).

    Args:
        n: Number of ticks.
        plant: The combined model (sizes, arm slices).
        n_points: Number of contact points K.
        record_energy: Keep the series ``energy``.
    """

    def __init__(self, n: int, plant: PlantModel, n_points: int, record_energy: bool) -> None:
        self.n = n
        self.arms = plant.arms
        nq, nv, na = plant.model.nq, plant.model.nv, len(plant.arms)
        self.ntau = sum(a.nv for a in plant.arms)
        self.t = np.zeros(n)
        # q, v, the commanded and applied torques, the object twist and the contact wrench side by side, one row
        # per tick (one concatenation per tick); the attributes are views of their columns
        self._cols = np.cumsum([0, nq, nv, self.ntau, self.ntau, 6, 6]).tolist()
        self._state = np.zeros((n, self._cols[-1]))
        self.q, self.v, self.cmd, self.tau, self.twist, self.contact = (
            self._state[:, a:b] for a, b in zip(self._cols[:-1], self._cols[1:])
        )
        self.wrist = np.zeros((n, na, 6))
        self.wrist_true = np.zeros((n, na, 6))
        self.pose = np.zeros((n, 12))  # the object rotation (row-major), then its CoM position: one write per tick
        self.n_points = int(n_points)
        self.points = np.zeros((n, self.n_points, 3))
        self.energy = np.zeros(n)
        self.residual = np.zeros(n)
        self.record_energy = bool(record_energy)
        self.ctrl: dict[str, np.ndarray] = {}  # diagnostics first seen after the first tick's
        # the first tick's diagnostics side by side in one block, one row per tick: name -> (start, stop, shape)
        self._layout: dict[str, tuple[int, int, tuple[int, ...]]] | None = None
        self._block = np.zeros((n, 0))
        self._names: tuple[str, ...] = ()
        # the layout's shapes when every diagnostic is a vector (the one-call path of diagnostics), else None
        self._shapes: list[tuple[int, ...]] | None = None

    def record(
        self,
        k: int,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        cmd: np.ndarray,
        applied: np.ndarray,
        frc: Interaction,
        wrist_true: dict[int, np.ndarray],
        wrist_meas: list[np.ndarray],
        energy: float,
        residual: float,
    ) -> None:
        """Store tick ``k``: time [s], state, commanded and applied torques [N m], forces (see :meth:`diagnostics`)."""
        self.t[k] = t
        # q, v, cmd, applied, the twist and the contact wrench (zero when nothing touches) in one call
        _concatenate((q, v, cmd, applied, frc.twist, frc.contact), out=self._state[k])
        for i, w in wrist_true.items():
            self.wrist_true[k, i] = w
            self.wrist[k, i] = wrist_meas[i]
        self.pose[k] = frc.R + frc.p
        if frc.points.shape[0]:
            self.points[k] = frc.points
        if self.record_energy:
            self.energy[k] = energy
        self.residual[k] = residual

    def diagnostics(self, k: int, diagnostics: dict[str, np.ndarray]) -> None:
        """Store the controller's diagnostics of tick ``k`` (the series ``ctrl/<name>``; NaN at ticks without one).

        Raises:
            ShapeError: a controller diagnostic changed shape during the run.
            ControllerError: a diagnostic is not finite (names it).
        """
        items = diagnostics.items()
        layout = self._layout
        if layout is None:
            layout = self._layout = self._make_layout(diagnostics)
            self._names = tuple(layout)
            shapes = [shape for _, _, shape in layout.values()]
            self._shapes = shapes if all(len(s) == 1 for s in shapes) else None
        if tuple(diagnostics) != self._names:
            self._diagnostics_by_name(k, diagnostics)
            return
        row = self._block[k]
        if not self._one_call(row, diagnostics):
            for (name, val), (i0, i1, shape) in zip(items, layout.values()):
                arr = val if (type(val) is np.ndarray and val.dtype == _F64) else np.asarray(val, dtype=float)
                if arr.shape != shape:
                    raise ShapeError(f"diagnostics[{name!r}]", shape, tuple(arr.shape))
                row[i0:i1] = arr.ravel()
        if not math.isfinite(row.dot(row)):  # NaN or inf somewhere (or finite values whose squares overflow)
            for name, val in diagnostics.items():
                _check_finite(name, np.asarray(val, dtype=float))

    def _one_call(self, row: np.ndarray, diagnostics: dict[str, np.ndarray]) -> bool:
        """Write the diagnostics into ``row`` in one concatenation when they are float64 vectors of the layout's shapes.

        Returns False (``row`` possibly half written) for anything else: the per-name loop then converts or refuses.
        """
        shapes = self._shapes
        if shapes is None:
            return False
        vals = [*diagnostics.values()]
        try:
            if list(map(_shape, vals)) != shapes:  # (map: no comprehension frame)
                return False
            _concatenate(vals, out=row, casting="no")  # "no": float64 only (no conversion)
        except (AttributeError, TypeError, ValueError):  # not arrays, another dtype, 0-d arrays
            return False
        return True

    def _make_layout(self, diagnostics: dict[str, np.ndarray]) -> dict[str, tuple[int, int, tuple[int, ...]]]:
        """The block layout of the first tick's diagnostics (the block allocated, NaN)."""
        layout: dict[str, tuple[int, int, tuple[int, ...]]] = {}
        i = 0
        for name, val in diagnostics.items():
            arr = np.asarray(val, dtype=float)
            layout[name] = (i, i + arr.size, tuple(arr.shape))
            i += arr.size
        self._block = np.full((self.n, i), np.nan)
        return layout

    def _diagnostics_by_name(self, k: int, diagnostics: dict[str, np.ndarray]) -> None:
        """:meth:`diagnostics` for a tick whose names differ from the first tick's."""
        assert self._layout is not None
        for name, val in diagnostics.items():
            arr = np.asarray(val, dtype=float)
            place = self._layout.get(name)
            if place is not None:
                if arr.shape != place[2]:
                    raise ShapeError(f"diagnostics[{name!r}]", place[2], tuple(arr.shape))
                _check_finite(name, arr)
                self._block[k, place[0] : place[1]] = arr.reshape(-1)
                continue
            buf = self.ctrl.get(name)
            if buf is not None and buf.shape[1:] != arr.shape:
                raise ShapeError(f"diagnostics[{name!r}]", tuple(buf.shape[1:]), tuple(arr.shape))
            _check_finite(name, arr)
            if buf is None:
                buf = self.ctrl[name] = np.full((self.n, *arr.shape), np.nan)
            buf[k] = arr

    def series(self, n: int) -> dict[str, np.ndarray]:
        """The first ``n`` ticks of every series (copies), named as in docs/ARCHITECTURE.md."""
        out: dict[str, np.ndarray] = {"t": self.t[:n].copy()}
        for i, a in enumerate(self.arms):  # the arms' joints come first in v (and in the torques), in arm order
            out[f"q{i}"] = self.q[:n, a.q_index].copy()
            out[f"v{i}"] = self.v[:n, a.v_index].copy()
            out[f"tau_cmd{i}"] = self.cmd[:n, a.v_index].copy()
            out[f"tau{i}"] = self.tau[:n, a.v_index].copy()
            out[f"wrist_wrench{i}"] = self.wrist[:n, i].copy()
            out[f"wrist_wrench_true{i}"] = self.wrist_true[:n, i].copy()
        out["object_position"] = self.pose[:n, 9:].copy()
        out["object_quaternion"] = quaternions_xyzw(self.pose[:n, :9].reshape(-1, 3, 3))
        out["object_twist"] = self.twist[:n].copy()
        out["contact_force"] = self.contact[:n].copy()
        for p in range(self.n_points):
            out[f"contact_force_point{p}"] = self.points[:n, p].copy()
        if self.record_energy:
            out["energy"] = self.energy[:n].copy()
        out["constraint_residual"] = self.residual[:n].copy()
        for name, (i0, i1, shape) in (self._layout or {}).items():
            out[f"ctrl/{name}"] = self._block[:n, i0:i1].reshape(n, *shape).copy()
        for name, buf in self.ctrl.items():
            out[f"ctrl/{name}"] = buf[:n].copy()
        return out


def _check_finite(name: str, arr: np.ndarray) -> None:
    """Raise ControllerError if the diagnostic ``name`` holds a NaN or an infinity."""
    if not np.all(np.isfinite(arr)):
        raise ControllerError(f"the controller's diagnostic {name!r} is not finite: {arr}", value=arr)
