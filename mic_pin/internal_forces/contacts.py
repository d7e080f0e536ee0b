"""Frictional grasp contacts: hard-finger point contacts and soft-finger contacts with torsional friction.

A contact describes how one end-effector presses on the object. Its wrench (the wrench the EE applies ON the
object) is expressed world-aligned at the contact point, in the columns that the grasp matrix reserves for it
(the grasp's wrench basis :math:`B_i`):

=========================  =====  =============================================  ==========================
contact                     dim   wrench coordinates                              grasp kind in ``Grasp``
=========================  =====  =============================================  ==========================
:class:`PointContact` 3-D     3   force :math:`f` [N]                            ``"pivot"`` (B = [I; 0])
:class:`PointContact` 2-D     2   planar force :math:`(f_x, f_y)` [N]            planar ``"pivot"``
:class:`SoftFingerContact`    6   :math:`(f, \\tau)` [N, N m]                     ``"rigid"`` (B = I6)
=========================  =====  =============================================  ==========================

The contact normal :math:`n` points INTO the object, so the normal force is :math:`f_n = n^T f \\ge 0` when the
EE pushes. Normals (and the contact's tangent basis) are given in a frame of the caller's choice, usually the
object's CoM frame; the solver maps them to the world with the object's rotation ``R`` at solve time
(``rotation=None`` means they are already world-aligned).

True (Coulomb) friction cone of a point contact, and the soft finger's extra torsional condition (a decoupled
soft-finger model: the torque about the normal is bounded independently of the tangential force; a soft finger
transmits no torque about axes perpendicular to the normal):

.. math::

    \\|f - (n^T f) n\\| \\le \\mu\\, n^T f, \\qquad |n^T \\tau| \\le \\gamma\\, n^T f, \\qquad
    \\tau - (n^T \\tau) n = 0.

The QP uses a linearised pyramid of ``facets`` faces, INSCRIBED in the true cone: its face normals point along
:math:`d_j = \\cos\\theta_j t_1 + \\sin\\theta_j t_2`, :math:`\\theta_j = 2\\pi j / k`, and

.. math::

    d_j^T f \\le \\mu \\cos(\\pi / k)\\, n^T f - \\delta, \\qquad j = 0, \\dots, k - 1,

a regular k-gon whose vertices lie on the true cone (for :math:`\\delta = 0`). With a safety margin
:math:`\\delta \\ge 0` [N] the true-cone margin :math:`\\mu f_n - \\|f_t\\|` of any pyramid-feasible force is at least
:math:`\\delta / \\cos(\\pi/k) \\ge \\delta`. In the plane the cone is two rays and is represented exactly
(``facets`` is ignored).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from mic_pin.exceptions import InvalidInputError, NotPositiveError, ShapeError
from mic_pin.validation import as_real, as_vector

__all__ = [
    "Contact",
    "FrictionMargins",
    "PointContact",
    "SoftFingerContact",
    "contact_columns",
    "friction_margins",
    "squeeze_reference",
]

_INF = math.inf


def _unit(value: Any, name: str) -> np.ndarray:
    v = np.atleast_1d(as_real(value, name))
    if v.ndim != 1 or v.shape[0] not in (2, 3):
        raise ShapeError(name, (3,), tuple(v.shape))
    v = as_vector(v, v.shape[0], name)
    norm = float(np.linalg.norm(v))
    if norm < 1e-12:
        raise InvalidInputError(f"{name} must be a non-zero vector, got {v}", name=name, value=v)
    return v / norm


def _tangents(normal: np.ndarray, hint: np.ndarray | None, name: str) -> np.ndarray:
    """Rows t1, t2 (3-D) or t (2-D) completing the normal to a right-handed orthonormal frame."""
    if normal.shape[0] == 2:
        return np.array([[-normal[1], normal[0]]])
    if hint is None:
        axis = np.zeros(3)
        axis[int(np.argmin(np.abs(normal)))] = 1.0
        hint = axis
    else:
        hint = as_vector(hint, 3, name)
    t1 = hint - float(hint @ normal) * normal
    norm = float(np.linalg.norm(t1))
    if norm < 1e-9:
        raise InvalidInputError(f"{name} must not be parallel to the contact normal, got {hint}", name=name, value=hint)
    t1 = t1 / norm
    return np.vstack([t1, np.cross(normal, t1)])


@dataclass(frozen=True, eq=False, init=False)
class Contact:
    """Common part of the frictional contacts (use :class:`PointContact` or :class:`SoftFingerContact`).

    The constructor accepts any array-like ``normal`` / ``tangent`` (lists, tuples, arrays) and stores them as
    float arrays; the other arguments are validated and stored as ``float`` / ``int``.

    Attributes:
        normal: Contact normal pointing INTO the object, (3,) or (2,) for planar tasks; normalised on
            construction. Frame: the object frame (mapped with the rotation passed at solve time) or the world.
        mu: Coulomb friction coefficient, > 0.
        f_min: Minimum normal force [N], >= 0 (a squeeze the contact must always keep). Default 0.
        f_max: Maximum normal force [N], >= f_min (``inf`` for none, the default).
        facets: Number of faces k >= 3 of the inscribed friction pyramid (3-D only). Default 8.
        margin: Safety margin delta [N] >= 0 subtracted from every pyramid face (see the module docstring).
            Default 0.
        tangent: Optional hint for the first tangent direction t1 (3-D; projected onto the tangent plane), as given
            (a float array) or None. It fixes the pyramid's orientation about the normal; by default an axis least
            aligned with the normal.
        tangents: (2, 3) rows t1, t2 (3-D) or (1, 2) row t (2-D) completing the normal to a right-handed
            orthonormal frame (derived, not a constructor argument).
    """

    # Stored (normalised) values; the constructor below takes array-like input, so it is written by hand rather
    # than generated (a generated __init__ would type its parameters as the stored np.ndarray).
    normal: np.ndarray
    mu: float
    f_min: float
    f_max: float
    facets: int
    margin: float
    tangent: np.ndarray | None
    tangents: np.ndarray = field(init=False, repr=False)

    def __init__(
        self,
        normal: ArrayLike,
        mu: float,
        f_min: float = 0.0,
        f_max: float = _INF,
        facets: int = 8,
        margin: float = 0.0,
        tangent: ArrayLike | None = None,
    ) -> None:
        cls = type(self).__name__
        n = _unit(normal, f"{cls}.normal")
        object.__setattr__(self, "normal", n)
        object.__setattr__(self, "mu", _positive(mu, f"{cls}.mu"))
        f_min_ = _real(f_min, f"{cls}.f_min")
        f_max_ = _real(f_max, f"{cls}.f_max", allow_inf=True)
        if f_min_ < 0.0:
            raise InvalidInputError(
                f"{cls}.f_min must be >= 0 [N] (contacts only push), got {f_min_}", name="f_min", value=f_min_
            )
        if f_max_ < f_min_:
            raise InvalidInputError(
                f"{cls}.f_max must be >= f_min = {f_min_} [N], got {f_max_}", name="f_max", value=f_max_
            )
        object.__setattr__(self, "f_min", f_min_)
        object.__setattr__(self, "f_max", f_max_)
        margin_ = _real(margin, f"{cls}.margin")
        if margin_ < 0.0:
            raise InvalidInputError(f"{cls}.margin must be >= 0 [N], got {margin_}", name="margin", value=margin_)
        object.__setattr__(self, "margin", margin_)
        if isinstance(facets, bool) or not isinstance(facets, int | np.integer) or facets < 3:
            raise InvalidInputError(
                f"{cls}.facets must be an integer >= 3, got {facets!r}", name="facets", value=facets
            )
        object.__setattr__(self, "facets", int(facets))
        hint = None if tangent is None else as_real(tangent, f"{cls}.tangent")
        object.__setattr__(self, "tangent", hint)
        object.__setattr__(self, "tangents", _tangents(n, hint, f"{cls}.tangent"))

    @property
    def planar(self) -> bool:
        """Whether the contact lives in the plane (2-D normal)."""
        return self.normal.shape[0] == 2

    @property
    def dim(self) -> int:
        """Number of grasp-matrix columns (wrench coordinates) of this contact."""
        return 2 if self.planar else 3

    @property
    def mu_effective(self) -> float:
        """Friction coefficient of the inscribed pyramid, mu cos(pi / k) (mu itself in the plane)."""
        return self.mu if self.planar else self.mu * math.cos(math.pi / self.facets)

    @property
    def torsional(self) -> bool:
        """Whether the contact transmits a torque about its normal."""
        return False

    def local_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Linear constraints on the contact's wrench, in the contact's own (normal) frame.

        Returns:
            ``(C, lo, hi)``: rows ``lo <= C y <= hi`` on the contact wrench y (``dim`` coordinates, in the frame
            of :attr:`normal`), in this order: the pyramid faces (``<= -margin``), the normal-force bounds,
            then (soft finger) the torsion bounds and the two zero tangential torques (``lo == hi == 0``).
        """
        n, t = self.normal, self.tangents
        if self.planar:
            faces = np.vstack([t[0], -t[0]])
        else:
            theta = 2.0 * np.pi * np.arange(self.facets) / self.facets
            faces = np.cos(theta)[:, None] * t[0] + np.sin(theta)[:, None] * t[1]
        k = faces.shape[0]
        rows = np.zeros((k + 1, self.dim))
        rows[:k, : n.shape[0]] = faces - self.mu_effective * n
        rows[k, : n.shape[0]] = n
        lo = np.concatenate([np.full(k, -_INF), [self.f_min]])
        hi = np.concatenate([np.full(k, -self.margin), [self.f_max]])
        return rows, lo, hi


@dataclass(frozen=True, eq=False, init=False)
class PointContact(Contact):
    """Hard-finger frictional point contact: transmits a force only.

    Spatial (3-D normal): 3 wrench coordinates, the force [N] world-aligned at the contact point. Planar (2-D
    normal): 2 coordinates (f_x, f_y) [N]; the planar cone |t^T f| <= mu n^T f is represented exactly.

    Raises:
        InvalidInputError: zero or wrongly sized normal, mu <= 0, f_min < 0, f_max < f_min, margin < 0,
            facets < 3, a tangent hint parallel to the normal.

    Example:
        >>> c = PointContact(normal=[1.0, 0.0, 0.0], mu=0.5, f_min=1.0, f_max=100.0)
        >>> c.dim, round(c.mu_effective, 4)
        (3, 0.4619)
    """


@dataclass(frozen=True, eq=False, init=False)
class SoftFingerContact(Contact):
    """Soft-finger contact (palm / fingertip pad): force plus a torque about the normal, bounded by gamma f_n.

    Six wrench coordinates (f, tau) [N, N m] world-aligned at the contact point (the columns of a ``"rigid"``
    grasp); the torque components perpendicular to the normal are constrained to zero. Spatial only.

    Attributes:
        gamma: Torsional friction coefficient [m] (> 0): |n^T tau| <= gamma n^T f.

    Raises:
        InvalidInputError: as :class:`PointContact`, plus gamma <= 0 or a planar normal.
    """

    gamma: float

    def __init__(
        self,
        normal: ArrayLike,
        mu: float,
        f_min: float = 0.0,
        f_max: float = _INF,
        facets: int = 8,
        margin: float = 0.0,
        tangent: ArrayLike | None = None,
        gamma: float = 0.01,
    ) -> None:
        super().__init__(normal, mu, f_min=f_min, f_max=f_max, facets=facets, margin=margin, tangent=tangent)
        if self.planar:
            raise InvalidInputError(
                "SoftFingerContact is spatial only: normal must have shape (3,); use PointContact in the plane",
                name="normal",
                value=self.normal,
            )
        object.__setattr__(self, "gamma", _positive(gamma, "SoftFingerContact.gamma"))

    @property
    def dim(self) -> int:
        """Six wrench coordinates (f, tau)."""
        return 6

    @property
    def torsional(self) -> bool:
        """A soft finger transmits a torque about its normal."""
        return True

    def local_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`Contact.local_rows`, plus +-n^T tau <= gamma n^T f and t_1^T tau = t_2^T tau = 0."""
        rows, lo, hi = super().local_rows()
        n, t = self.normal, self.tangents
        extra = np.zeros((4, 6))
        extra[0, :3], extra[0, 3:] = -self.gamma * n, n
        extra[1, :3], extra[1, 3:] = -self.gamma * n, -n
        extra[2, 3:], extra[3, 3:] = t[0], t[1]
        return (
            np.vstack([rows, extra]),
            np.concatenate([lo, [-_INF, -_INF, 0.0, 0.0]]),
            np.concatenate([hi, [0.0, 0.0, 0.0, 0.0]]),
        )


def _positive(value: Any, name: str) -> float:
    x = _real(value, name)
    if x <= 0.0:
        raise NotPositiveError(name, value)
    return x


def _real(value: Any, name: str, allow_inf: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"{name} must be a real number, got {value!r}", name=name, value=value) from e
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise InvalidInputError(f"{name} must be finite, got {value!r}", name=name, value=value)
    return x


def check_contacts(contacts: Sequence[Contact]) -> tuple[Contact, ...]:
    """The contacts as a tuple; all spatial or all planar.

    Raises:
        InvalidInputError: empty, not contacts, or spatial and planar mixed.
    """
    cs = tuple(contacts)
    if not cs:
        raise InvalidInputError("contacts must hold at least one contact", name="contacts", value=cs)
    for i, c in enumerate(cs):
        if not isinstance(c, Contact):
            raise InvalidInputError(
                f"contacts[{i}] must be a PointContact or SoftFingerContact, got {type(c).__name__}",
                name="contacts",
                value=c,
            )
    if len({c.planar for c in cs}) > 1:
        raise InvalidInputError(
            "contacts must be all spatial (3-D normals) or all planar (2-D normals)", name="contacts", value=cs
        )
    return cs


def wrench_size(contacts: Sequence[Contact]) -> int:
    """Number of stacked wrench coordinates (grasp-matrix columns) of the contacts."""
    return sum(c.dim for c in contacts)


def contact_normals(contacts: Sequence[Contact]) -> np.ndarray:
    """The contacts' normals, one row per contact (in the frame they were given in)."""
    return np.array([c.normal for c in contacts])


def contact_columns(contacts: Sequence[Contact]) -> list[slice]:
    """The slice of the stacked wrench vector (grasp-matrix columns) owned by each contact, in order."""
    out, start = [], 0
    for c in contacts:
        out.append(slice(start, start + c.dim))
        start += c.dim
    return out


def rotation_matrix(rotation: Any, planar: bool) -> np.ndarray | None:
    """``rotation`` as a (3, 3) (spatial) or (2, 2) (planar) matrix; a planar angle [rad] is accepted.

    Raises:
        ShapeError: wrong shape. NonFiniteError: NaN / inf entries.
    """
    if rotation is None:
        return None
    size = 2 if planar else 3
    if (
        isinstance(rotation, np.ndarray)
        and rotation.shape == (size, size)
        and rotation.dtype == np.float64
        and np.isfinite(rotation.sum())
    ):
        return rotation
    arr = np.asarray(rotation, dtype=float)
    if planar and arr.ndim == 0:
        c, s = math.cos(float(arr)), math.sin(float(arr))
        return np.array([[c, -s], [s, c]])
    if arr.shape != (size, size):
        raise ShapeError("rotation", (size, size), tuple(arr.shape))
    if not np.all(np.isfinite(arr)):
        from mic_pin.exceptions import NonFiniteError

        raise NonFiniteError("rotation", arr)
    return arr


def world_normals(contacts: Sequence[Contact], rotation: Any = None) -> np.ndarray:
    """The contact normals in the world, one row per contact: ``R n_i`` (``n_i`` when ``rotation`` is None)."""
    cs = check_contacts(contacts)
    normals = contact_normals(cs)
    R = rotation_matrix(rotation, cs[0].planar)
    return normals if R is None else normals @ R.T


def _stack(wrenches: Any, contacts: Sequence[Contact]) -> np.ndarray:
    total = wrench_size(contacts)
    if isinstance(wrenches, np.ndarray) and wrenches.ndim == 1:
        return as_vector(wrenches, total, "wrenches")
    if isinstance(wrenches, np.ndarray) and wrenches.ndim == 2 and wrenches.shape[0] == len(contacts):
        wrenches = list(wrenches)  # one row per contact (all of the same dimension)
    if isinstance(wrenches, np.ndarray) or not isinstance(wrenches, Sequence):
        return as_vector(wrenches, total, "wrenches")
    if len(wrenches) != len(contacts):
        raise ShapeError("wrenches (one per contact)", (len(contacts),), (len(wrenches),))
    return np.concatenate([as_vector(w, c.dim, f"wrenches[{i}]") for i, (w, c) in enumerate(zip(wrenches, contacts))])


class FrictionMargins(NamedTuple):
    """How far each contact wrench lies inside its TRUE friction cone (positive = inside).

    Attributes:
        normal_force: f_n = n^T f per contact [N].
        tangential: mu f_n - ||f - f_n n|| per contact [N] (the true Coulomb cone, not the pyramid).
        torsional: gamma f_n - |n^T tau| per soft-finger contact [N m], in the order of ``torsional_index``.
        tangential_torque: ||tau - (n^T tau) n|| per soft-finger contact [N m]: torque a soft finger cannot
            transmit (0 for a valid soft-finger wrench).
        torsional_index: Indices (into the contacts) of the soft-finger contacts.
    """

    normal_force: np.ndarray
    tangential: np.ndarray
    torsional: np.ndarray
    tangential_torque: np.ndarray
    torsional_index: tuple[int, ...]

    def inside(self, tol: float = 0.0) -> np.ndarray:
        """Per contact: inside the true cone(s) within ``tol``.

        Inside: tangential and torsional margins >= -tol and the untransmittable torque <= tol.
        """
        ok = self.tangential >= -tol
        for k, i in enumerate(self.torsional_index):
            ok[i] = ok[i] and self.torsional[k] >= -tol and self.tangential_torque[k] <= tol
        return ok

    @property
    def min_tangential(self) -> float:
        """The smallest tangential margin over the contacts [N]."""
        return float(np.min(self.tangential))


def friction_margins(wrenches: Any, contacts: Sequence[Contact], rotation: Any = None) -> FrictionMargins:
    """Friction margins of any contact wrenches (QP solution, min-norm solution, measured wrenches, ...).

    Args:
        wrenches: Stacked (sum of dims,) vector, or one array per contact; world-aligned at each contact point
            [N, N m] (the wrench the EE applies on the object).
        contacts: The contact models (normals in the frame that ``rotation`` maps to the world).
        rotation: Object rotation (3, 3) (planar: (2, 2) or an angle [rad]); None when normals are world-aligned.

    Returns:
        The margins; see :class:`FrictionMargins`.

    Raises:
        ShapeError: wrenches of the wrong size. InvalidInputError: bad contacts.
    """
    cs = check_contacts(contacts)
    x = _stack(wrenches, cs)
    normals = world_normals(cs, rotation)
    return _margins(x, cs, normals, contact_columns(cs))


def _margins(x: np.ndarray, cs: Sequence[Contact], normals: np.ndarray, cols: Sequence[slice]) -> FrictionMargins:
    nd = normals.shape[1]
    forces = np.array([x[s][:nd] for s in cols])
    fn = np.einsum("ij,ij->i", forces, normals)
    ft = np.linalg.norm(forces - fn[:, None] * normals, axis=1)
    mu = np.array([c.mu for c in cs])
    soft = tuple(i for i, c in enumerate(cs) if c.torsional)
    tors = np.zeros(len(soft))
    tilt = np.zeros(len(soft))
    for k, i in enumerate(soft):
        tau = x[cols[i]][3:]
        tn = float(tau @ normals[i])
        tors[k] = cs[i].gamma * fn[i] - abs(tn)  # type: ignore[attr-defined]
        tilt[k] = float(np.linalg.norm(tau - tn * normals[i]))
    return FrictionMargins(fn, mu * fn - ft, tors, tilt, soft)


def squeeze_reference(contacts: Sequence[Contact], normal_force: Any, rotation: Any = None) -> np.ndarray:
    """Stacked EE wrenches pressing along each normal with the given force: a preferred squeeze for ``F_int``.

    Used as the QP's reference ``F_int``, it pulls the solution towards these normal forces (only the internal,
    null-space part matters: the QP returns G# w + (1 - G# G) F_int when no constraint is active).

    Args:
        contacts: The contacts.
        normal_force: One normal force per contact [N] (or a scalar for all).
        rotation: As in :func:`friction_margins`.

    Returns:
        (sum of dims,) stacked wrenches, world-aligned [N, N m].
    """
    cs = check_contacts(contacts)
    fn = np.broadcast_to(np.asarray(normal_force, dtype=float), (len(cs),))
    fn = as_vector(fn, len(cs), "normal_force")
    normals = world_normals(cs, rotation)
    out = np.zeros(wrench_size(cs))
    for s, n, f in zip(contact_columns(cs), normals, fn):
        out[s.start : s.start + n.shape[0]] = f * n
    return out
