"""Per-tick storage of a run, preallocated, turned into the named series of a :class:`mic_pin.sim.SimResult`."""

from __future__ import annotations

import numpy as np

from mic_pin.exceptions import ShapeError
from mic_pin.sim.forces import Interaction
from mic_pin.sim.model import PlantModel
from mic_pin.sim.rotations import quaternions_xyzw

__all__ = ["Recorder"]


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
        self.q = np.zeros((n, nq))
        self.v = np.zeros((n, nv))
        self.cmd = np.zeros((n, self.ntau))
        self.tau = np.zeros((n, self.ntau))
        self.wrist = np.zeros((n, na, 6))
        self.wrist_true = np.zeros((n, na, 6))
        self.pos = np.zeros((n, 3))
        self.rot = np.zeros((n, 9))  # row-major
        self.twist = np.zeros((n, 6))
        self.contact = np.zeros((n, 6))
        self.n_points = int(n_points)
        self.points = np.zeros((n, self.n_points, 3))
        self.energy = np.zeros(n)
        self.residual = np.zeros(n)
        self.record_energy = bool(record_energy)
        self.ctrl: dict[str, np.ndarray] = {}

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
        self.q[k] = q
        self.v[k] = v
        self.cmd[k] = cmd
        self.tau[k] = applied
        for i, w in wrist_true.items():
            self.wrist_true[k, i] = w
            self.wrist[k, i] = wrist_meas[i]
        self.pos[k] = frc.p
        self.rot[k] = frc.R
        self.twist[k] = frc.twist
        if frc.points.shape[0]:
            self.contact[k] = frc.contact
            self.points[k] = frc.points
        self.energy[k] = energy
        self.residual[k] = residual

    def diagnostics(self, k: int, diagnostics: dict[str, np.ndarray]) -> None:
        """Store the controller's diagnostics of tick ``k`` (the series ``ctrl/<name>``).

        Raises:
            ShapeError: a controller diagnostic changed shape during the run.
        """
        for name, val in diagnostics.items():
            arr = np.asarray(val, dtype=float)
            buf = self.ctrl.get(name)
            if buf is None:
                buf = self.ctrl[name] = np.full((self.n, *arr.shape), np.nan)
            if buf.shape[1:] != arr.shape:
                raise ShapeError(f"diagnostics[{name!r}]", tuple(buf.shape[1:]), tuple(arr.shape))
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
        out["object_position"] = self.pos[:n].copy()
        out["object_quaternion"] = quaternions_xyzw(self.rot[:n].reshape(-1, 3, 3))
        out["object_twist"] = self.twist[:n].copy()
        out["contact_force"] = self.contact[:n].copy()
        for p in range(self.n_points):
            out[f"contact_force_point{p}"] = self.points[:n, p].copy()
        if self.record_energy:
            out["energy"] = self.energy[:n].copy()
        out["constraint_residual"] = self.residual[:n].copy()
        for name, buf in self.ctrl.items():
            out[f"ctrl/{name}"] = buf[:n].copy()
        return out
