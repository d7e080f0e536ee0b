"""Sensor models: what the controller gets to see of the plant's true state, optionally with Gaussian noise.

Noise is white, zero-mean, drawn from ``numpy.random.default_rng(seed)`` (reproducible runs). Orientation noise
is a random rotation exp3(ξ), ξ ~ N(0, σ² I), applied on the world side of the true orientation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mic_pin.exceptions import InvalidInputError

__all__ = ["SensorNoise", "Sensors"]


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the sensor noises (all zero: perfect sensors).

    Attributes:
        q: Joint positions [rad].
        v: Joint velocities [rad/s].
        position: Object CoM position [m].
        orientation: Object orientation [rad] (rotation-vector noise).
        linear_velocity: Object CoM velocity [m/s].
        angular_velocity: Object angular velocity [rad/s].
        force: Wrist forces [N].
        torque: Wrist torques [N m].
        seed: Seed of the noise generator.
    """

    q: float = 0.0
    v: float = 0.0
    position: float = 0.0
    orientation: float = 0.0
    linear_velocity: float = 0.0
    angular_velocity: float = 0.0
    force: float = 0.0
    torque: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("q", "v", "position", "orientation", "linear_velocity", "angular_velocity", "force", "torque"):
            val = float(getattr(self, name))
            if not np.isfinite(val) or val < 0:
                raise InvalidInputError(f"SensorNoise.{name} must be finite and >= 0, got {val}", name=name, value=val)
            object.__setattr__(self, name, val)

    @property
    def active(self) -> bool:
        """Whether any noise is on."""
        return any(
            getattr(self, n) > 0
            for n in ("q", "v", "position", "orientation", "linear_velocity", "angular_velocity", "force", "torque")
        )

    def as_dict(self) -> dict[str, float]:
        """JSON-serialisable parameters."""
        return {
            n: float(getattr(self, n))
            for n in (
                "q",
                "v",
                "position",
                "orientation",
                "linear_velocity",
                "angular_velocity",
                "force",
                "torque",
                "seed",
            )
        }


class Sensors:
    """Applies :class:`SensorNoise` to true readings (a no-op without noise)."""

    def __init__(self, noise: SensorNoise | None = None) -> None:
        self.noise = noise or SensorNoise()
        self.rng = np.random.default_rng(self.noise.seed)

    def reset(self) -> None:
        """Restart the noise sequence from the seed."""
        self.rng = np.random.default_rng(self.noise.seed)

    def joints(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Noisy joint positions [rad] and velocities [rad/s] (copies)."""
        n = self.noise
        qm = q + n.q * self.rng.standard_normal(q.shape) if n.q > 0 else q.copy()
        vm = v + n.v * self.rng.standard_normal(v.shape) if n.v > 0 else v.copy()
        return qm, vm

    def object(self, pose: pin.SE3, twist: np.ndarray, planar: bool) -> tuple[pin.SE3, np.ndarray]:
        """Noisy object pose and twist (v_G, ω) [m/s, rad/s], world-aligned at the CoM.

        In planar scenes the noise stays in the plane (x, y, θ_z; v_x, v_y, ω_z).
        """
        n = self.noise
        pose = pose.copy()
        twist = twist.copy()
        lin_mask = np.array([1.0, 1.0, 0.0]) if planar else np.ones(3)
        ang_mask = np.array([0.0, 0.0, 1.0]) if planar else np.ones(3)
        if n.position > 0:
            pose.translation = pose.translation + n.position * lin_mask * self.rng.standard_normal(3)
        if n.orientation > 0:
            pose.rotation = pin.exp3(n.orientation * ang_mask * self.rng.standard_normal(3)) @ pose.rotation
        if n.linear_velocity > 0:
            twist[:3] += n.linear_velocity * lin_mask * self.rng.standard_normal(3)
        if n.angular_velocity > 0:
            twist[3:] += n.angular_velocity * ang_mask * self.rng.standard_normal(3)
        return pose, twist

    def wrench(self, w: np.ndarray) -> np.ndarray:
        """Noisy wrist wrench (f, n) [N, N m] (a copy)."""
        n = self.noise
        w = w.copy()
        if n.force > 0:
            w[:3] += n.force * self.rng.standard_normal(3)
        if n.torque > 0:
            w[3:] += n.torque * self.rng.standard_normal(3)
        return w
