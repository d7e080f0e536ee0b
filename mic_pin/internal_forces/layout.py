"""The fixed structure of the internal-force QP: its unknowns, its constraint rows and their frames.

The unknowns are the stacked contact wrenches, one 2-, 3- or 6-block per contact in the grasp matrix's column
order. The constraint rows are stacked as ``[G; C; T]``: the task rows of ``G x = w``, every contact's rows
(:meth:`~mic_pin.internal_forces.contacts.Contact.local_rows`, in the contacts' own frame) and the optional
joint-torque rows of each arm. :class:`QPLayout` holds that structure, fixed for a set of contacts;
:func:`to_world` and :func:`to_frame` map stacked wrenches between the world and the object frame (each 2- or
3-block rotated by ``R`` or ``R^T``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from mic_pin.exceptions import InvalidInputError, ShapeError
from mic_pin.internal_forces.contacts import Contact, FrictionMargins, check_contacts, contact_columns, wrench_size
from mic_pin.internal_forces.settings import BIG, check_magnitude
from mic_pin.internal_forces.torque_limits import TorqueLimit
from mic_pin.validation import as_matrix, as_spd, as_vector

__all__ = ["QPLayout", "check_w_G", "g_residual", "to_frame", "to_world"]


def to_world(y: np.ndarray, R: np.ndarray | None) -> np.ndarray:
    """Stacked object-frame wrenches ``y`` in the world: each block times ``R`` (``y`` when ``R`` is None)."""
    if R is None:
        return y
    return (y.reshape(-1, R.shape[0]) @ R.T).reshape(-1)


def to_frame(x: np.ndarray, R: np.ndarray | None) -> np.ndarray:
    """Stacked world wrenches ``x`` in the object frame: each block times ``R^T`` (``x`` when ``R`` is None)."""
    if R is None:
        return x
    return (x.reshape(-1, R.shape[0]) @ R).reshape(-1)


def g_residual(d: np.ndarray, rows: int) -> float:
    """Euclidean norm of the first ``rows`` entries of ``d`` (the residual of ``G x = w`` from ``|A x - b|``)."""
    dk = d[:rows]
    return math.sqrt(float(dk @ dk))


def check_w_G(w: Any, G: Any, rows: int | None, n: int) -> tuple[np.ndarray, np.ndarray]:
    """W and G as float arrays of matching shapes, finite (fast when they already are).

    Raises:
        ShapeError: wrong shapes. NonFiniteError: NaN / inf entries. InvalidInputError: an entry of magnitude
            >= :data:`~mic_pin.internal_forces.settings.MAX_INPUT`.
    """
    wv = np.asarray(w, dtype=float)
    Gm = np.asarray(G, dtype=float)
    if (
        wv.ndim == 1
        and (rows is None or wv.shape[0] == rows)
        and Gm.shape == (wv.shape[0], n)
        and np.isfinite(wv.sum() + Gm.sum())
    ):
        check_magnitude("w", wv)
        check_magnitude("G", Gm)
        return wv, Gm
    wv = as_vector(w, rows, "w")
    Gm = as_matrix(G, (wv.shape[0], n), "G")
    check_magnitude("w", wv)
    check_magnitude("G", Gm)
    return wv, Gm


class QPLayout:
    """Fixed structure of the problem: contacts, columns, constraint rows (local frame) and torque rows.

    Args:
        contacts: The contact models, in the grasp matrix's column order.
        rows: Task rows of G and w.
        weight: Cost weight Q (SPD (n, n), (n,) diagonal, scalar, or None for identity).
        torque_dofs: Joints of the arm holding each contact (0: no torque rows).

    Raises:
        InvalidInputError, ShapeError, NotPositiveDefiniteError: bad contacts, weight or torque_dofs.
    """

    def __init__(self, contacts: Sequence[Contact], rows: int, weight: Any, torque_dofs: Sequence[int]) -> None:
        self.contacts = check_contacts(contacts)
        self.planar = self.contacts[0].planar
        self.block = 2 if self.planar else 3
        self.cols = contact_columns(self.contacts)
        self.n = wrench_size(self.contacts)
        self.rows = int(rows)
        Q = as_spd(np.eye(self.n) if weight is None else weight, self.n, "weight")
        self.Q = Q
        self.Qinv = np.linalg.inv(Q)
        self._contact_rows()
        self._torque_structure(torque_dofs)
        # equality rows: G and the contact equalities (soft fingers' zero tangential torques)
        c_eq = np.flatnonzero(self.c_lo == self.c_hi) + self.rows
        self.eq_rows = np.concatenate([np.arange(self.rows), c_eq])
        self.mask = self._pattern()
        self._margin_structure()

    def _contact_rows(self) -> None:
        """Every contact's rows in its local frame, stacked: ``C_local``, ``c_lo``, ``c_hi`` and their slices."""
        blocks, lo, hi, self.contact_row_slices = [], [], [], []
        start = 0
        for c, s in zip(self.contacts, self.cols):
            C, l_, h_ = c.local_rows()
            full = np.zeros((C.shape[0], self.n))
            full[:, s] = C
            blocks.append(full)
            lo.append(l_)
            hi.append(h_)
            self.contact_row_slices.append(slice(start, start + C.shape[0]))
            start += C.shape[0]
        self.C_local = np.vstack(blocks)
        self.c_lo = np.maximum(np.concatenate(lo), -BIG)
        self.c_hi = np.minimum(np.concatenate(hi), BIG)
        self.m_c = self.C_local.shape[0]

    def _torque_structure(self, torque_dofs: Sequence[int]) -> None:
        """The torque rows of each arm, after the contact rows; ``m``, the number of rows."""
        self.torque_dofs = tuple(int(d) for d in torque_dofs)
        if len(self.torque_dofs) != len(self.contacts):
            raise ShapeError("torque_dofs (one per contact)", (len(self.contacts),), (len(self.torque_dofs),))
        self.torque_row_slices = []
        start = self.rows + self.m_c
        for d in self.torque_dofs:
            self.torque_row_slices.append(slice(start, start + d))
            start += d
        self.m = start
        self.has_torque = start > self.rows + self.m_c

    def _pattern(self) -> np.ndarray:
        """The fixed structural pattern of the stacked matrix [G; C; T] (a boolean mask)."""
        mask = np.zeros((self.m, self.n), dtype=bool)
        mask[: self.rows] = True
        for rs, cols in zip(self.contact_row_slices, self.cols):
            mask[self.rows + rs.start : self.rows + rs.stop, cols] = True
        for rs, cols in zip(self.torque_row_slices, self.cols):
            mask[rs, cols] = True
        return mask

    def _margin_structure(self) -> None:
        """Index arrays of :meth:`margins`."""
        self.mu = np.array([c.mu for c in self.contacts])
        self.soft = tuple(i for i, c in enumerate(self.contacts) if c.torsional)
        self.soft_arr = np.array(self.soft, dtype=int)
        self.gamma = np.array([getattr(self.contacts[i], "gamma", 0.0) for i in self.soft])
        # rows of A giving n^T f (each contact's row after its pyramid faces) and -gamma n^T f + n^T tau (soft)
        faces = [2 if c.planar else c.facets for c in self.contacts]
        self.normal_rows = np.array([self.rows + rs.start + k for rs, k in zip(self.contact_row_slices, faces)])
        self.torsion_rows = self.normal_rows[self.soft_arr] + 1
        sel = np.zeros((len(self.contacts) + len(self.soft), self.n))
        for i, s in enumerate(self.cols):
            sel[i, s.start : s.start + self.block] = 1.0
        for k, i in enumerate(self.soft):
            sel[len(self.contacts) + k, self.cols[i].start + 3 : self.cols[i].stop] = 1.0
        self.square_sum = sel
        self._empty = np.zeros(0)

    def contact_rows(self, R: np.ndarray | None) -> np.ndarray:
        """Contact rows in the world: each 2- or 3-column block of the local rows times R^T."""
        if R is None:
            return self.C_local
        b = self.block
        return (self.C_local.reshape(self.m_c, self.n // b, b) @ R.T).reshape(self.m_c, self.n)

    def margins(self, x: np.ndarray, ax: np.ndarray) -> FrictionMargins:
        """:func:`~mic_pin.internal_forces.contacts.friction_margins` of the stacked wrenches ``x`` from ``A x``.

        The normal and torsion rows of ``ax = A x`` give n^T f and n^T tau; ||f_t||^2 = ||f||^2 - f_n^2.
        """
        sq = self.square_sum @ (x * x)
        fn = ax[self.normal_rows]
        nc = fn.shape[0]
        tang = self.mu * fn - np.sqrt(np.maximum(sq[:nc] - fn * fn, 0.0))
        if self.soft:
            fs = fn[self.soft_arr]
            tn = ax[self.torsion_rows] + self.gamma * fs
            tors = self.gamma * fs - np.abs(tn)
            tilt = np.sqrt(np.maximum(sq[nc:] - tn * tn, 0.0))
        else:
            tors = tilt = self._empty
        return FrictionMargins(fn, tang, tors, tilt, self.soft)

    def margins_local(self, y: np.ndarray) -> FrictionMargins:
        """:meth:`margins` of wrenches ``y`` expressed in the object frame.

        Each block of ``y`` is R^T times the world block: the margins are frame invariant, and there the contact rows
        are the constant local ones.
        """
        ax = np.zeros(self.m)
        ax[self.rows : self.rows + self.m_c] = self.C_local @ y
        return self.margins(y, ax)

    def check_torque_limits(
        self, torque_limits: Sequence[TorqueLimit | None] | None, fixed: bool
    ) -> list[TorqueLimit | None]:
        """One validated :class:`TorqueLimit` or None per contact (``fixed``: joints as ``torque_dofs``).

        Raises:
            ShapeError: the wrong number of entries or of joints. InvalidInputError: an entry of the wrong type.
        """
        if torque_limits is None:
            return [None] * len(self.contacts)
        tls = list(torque_limits)
        if len(tls) != len(self.contacts):
            raise ShapeError("torque_limits (one entry or None per contact)", (len(self.contacts),), (len(tls),))
        for i, (tl, c) in enumerate(zip(tls, self.contacts)):
            if tl is None:
                continue
            if not isinstance(tl, TorqueLimit):
                raise InvalidInputError(
                    f"torque_limits[{i}] must be a TorqueLimit or None, got {type(tl).__name__}",
                    name="torque_limits",
                    value=tl,
                )
            tl.for_contact(c, i)
            if fixed and tl.nv != self.torque_dofs[i]:
                raise ShapeError(
                    f"torque_limits[{i}] joints (torque_dofs[{i}] given at construction)",
                    (self.torque_dofs[i],),
                    (tl.nv,),
                )
        return tls
