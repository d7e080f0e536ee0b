"""The manipulated rigid object (payload): mass, inertia and shape.

The object's body frame sits at its centre of mass G; ``inertia`` is I_G expressed in that body frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mic_pin.exceptions import InvalidInputError
from mic_pin.validation import as_positive, as_spd, as_vector

__all__ = ["Box", "Cylinder", "Payload", "Shape"]


@dataclass(frozen=True)
class Box:
    """A box centred on the object's CoM frame.

    Attributes:
        size: Edge lengths (x, y, z) [m].
    """

    size: np.ndarray

    def __post_init__(self) -> None:
        s = as_vector(self.size, 3, "Box.size")
        if np.any(s <= 0):
            raise InvalidInputError(f"Box.size must be > 0 in every axis, got {s}", name="size", value=s)
        object.__setattr__(self, "size", s)

    def corners(self) -> np.ndarray:
        """The 8 corners in the object frame [m], shape (8, 3)."""
        h = 0.5 * self.size
        return np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])


@dataclass(frozen=True)
class Cylinder:
    """A cylinder along the object's z axis, centred on its CoM frame.

    Attributes:
        radius: [m].
        length: [m].
    """

    radius: float
    length: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", as_positive(self.radius, "Cylinder.radius"))
        object.__setattr__(self, "length", as_positive(self.length, "Cylinder.length"))


Shape = Box | Cylinder


@dataclass(frozen=True)
class Payload:
    """A rigid object.

    Attributes:
        mass: [kg], > 0.
        inertia: Rotational inertia I_G about the CoM in the body frame [kg m^2], symmetric positive definite
            (a scalar or 3-vector is read as a diagonal).
        shape: Geometry for contacts and drawing (a :class:`Box` or :class:`Cylinder`), or None.
        name: Name used in scenes and viewers.

    Raises:
        NotPositiveError: ``mass`` is not > 0.
        NotPositiveDefiniteError: ``inertia`` is not symmetric positive definite.
    """

    mass: float
    inertia: np.ndarray
    shape: Shape | None = None
    name: str = "object"

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", as_positive(self.mass, "Payload.mass"))
        object.__setattr__(self, "inertia", as_spd(self.inertia, 3, "Payload.inertia"))

    @classmethod
    def box(cls, mass: float, size: np.ndarray | list[float] | tuple[float, ...], name: str = "object") -> Payload:
        """A homogeneous box of the given mass [kg] and edge lengths [m]."""
        s = as_vector(size, 3, "size")
        m = as_positive(mass, "mass")
        inertia = m / 12.0 * np.diag([s[1] ** 2 + s[2] ** 2, s[0] ** 2 + s[2] ** 2, s[0] ** 2 + s[1] ** 2])
        return cls(mass=m, inertia=inertia, shape=Box(s), name=name)
