"""The exception hierarchy of mic-pin: every error the library raises derives from :class:`MicPinError`.

Exceptions carry data (the offending value, the valid choices, the simulation time, ...) as attributes so that
callers can react programmatically; their message names what was wrong and what would be valid.

Tree::

    MicPinError
    ├── InvalidInputError (also ValueError)
    │   ├── ShapeError                 wrong array size or shape
    │   ├── NonFiniteError             NaN / inf in an input
    │   ├── TimeStampError             a measurement time repeated, backward or implausibly far ahead
    │   ├── NotPositiveError           a scalar that must be > 0 is not
    │   ├── NotPositiveDefiniteError   a matrix that must be symmetric positive definite is not
    │   ├── InitialConfigurationError  IK closes not every grasp (every failing arm with its residual)
    │   ├── ArmTaskError               an arm has fewer joints than the task rows its grasp needs
    │   ├── SceneCheckError            a task's scene cannot be right (object in a wall, ...): lists the issues
    │   └── TaskFileError              a task or sweep file (TOML) is invalid: names the file and the key
    ├── UnknownNameError (also KeyError)
    │   ├── UnknownRobotError          robot name not in the registry
    │   └── UnknownFrameError          frame / joint name not in a model
    ├── RobotLoadError                 a URDF / mesh / package could not be loaded (wraps the backend error)
    │   └── EndEffectorFrameError      a URDF loaded by path without ee_frame (names the candidates)
    ├── SingularityError               a representation singularity (Euler-angle S(delta), rank-deficient grasp)
    │   └── RankDeficientGraspError
    ├── SolverError                    a QP backend is missing or failed
    ├── ControllerError                a controller would output non-finite torques
    └── SimulationError                a run stopped; carries the time, the last good state and the partial record
        ├── DivergenceError            the state became non-finite or blew up
        ├── ConstraintViolationError   a grasp constraint could not be held
        └── ControllerFailureError     the controller raised or returned an invalid output (cause: __cause__)

Warnings: :class:`MicPinWarning` (also UserWarning) and its :class:`GainWarning` (gains that break (32) or MIC's
rigid-image ratios), :class:`RunWarning` (a run's events, :mod:`mic_pin.core.events`) and :class:`SceneWarning` (a
scene that will run but is probably not what was meant).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

__all__ = [
    "ArmTaskError",
    "ConstraintViolationError",
    "ControllerError",
    "ControllerFailureError",
    "DivergenceError",
    "EndEffectorFrameError",
    "GainWarning",
    "InitialConfigurationError",
    "InvalidInputError",
    "MicPinError",
    "MicPinWarning",
    "NonFiniteError",
    "NotPositiveDefiniteError",
    "NotPositiveError",
    "RankDeficientGraspError",
    "RobotLoadError",
    "RunWarning",
    "SceneCheckError",
    "SceneWarning",
    "ShapeError",
    "SimulationError",
    "SingularityError",
    "SolverError",
    "TaskFileError",
    "TimeStampError",
    "UnknownFrameError",
    "UnknownNameError",
    "UnknownRobotError",
]


class MicPinError(Exception):
    """Root of every exception raised by mic-pin."""


class InvalidInputError(MicPinError, ValueError):
    """An argument has an invalid value.

    Attributes:
        name: Name of the offending argument.
        value: The offending value (as given).
    """

    def __init__(self, message: str, *, name: str = "", value: Any = None) -> None:
        super().__init__(message)
        self.name = name
        self.value = value


class ShapeError(InvalidInputError):
    """An array has the wrong shape.

    Attributes:
        expected: The expected shape.
        actual: The shape received.
    """

    def __init__(self, name: str, expected: tuple[int, ...], actual: tuple[int, ...]) -> None:
        super().__init__(f"{name} must have shape {expected}, got {actual}", name=name, value=actual)
        self.expected = expected
        self.actual = actual


class NonFiniteError(InvalidInputError):
    """An array contains NaN or infinite entries."""

    def __init__(self, name: str, value: Any = None) -> None:
        super().__init__(f"{name} contains non-finite entries (NaN or inf): {value!r}", name=name, value=value)


class TimeStampError(InvalidInputError):
    """A measurement's time stamp breaks the clock rule (finite, strictly increasing, bounded step).

    Attributes:
        t: The rejected time stamp (as given).
        last_time: The last accepted time stamp [s], or None before the first accepted tick.
    """

    def __init__(self, message: str, t: Any, last_time: float | None) -> None:
        super().__init__(f"{message} (last accepted time: {last_time!r})", name="t", value=t)
        self.t = t
        self.last_time = last_time


class NotPositiveError(InvalidInputError):
    """A scalar that must be strictly positive is not."""

    def __init__(self, name: str, value: Any) -> None:
        super().__init__(f"{name} must be > 0, got {value!r}", name=name, value=value)


class NotPositiveDefiniteError(InvalidInputError):
    """A matrix that must be symmetric positive definite is not.

    Attributes:
        eigenvalues: The eigenvalues of its symmetric part (when computed).
    """

    def __init__(self, name: str, value: Any, eigenvalues: Any = None, reason: str = "") -> None:
        detail = f" ({reason})" if reason else ""
        eig = f"; eigenvalues {eigenvalues!r}" if eigenvalues is not None else ""
        super().__init__(f"{name} must be symmetric positive definite{detail}{eig}", name=name, value=value)
        self.eigenvalues = eigenvalues


class UnknownNameError(MicPinError, KeyError):
    """A name is not among the valid ones.

    Attributes:
        name: The unknown name.
        valid: The valid names (sorted).
        kind: What kind of thing was looked up ("robot", "frame", ...).
    """

    def __init__(self, kind: str, name: str, valid: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        shown = ", ".join(self.valid[:40]) + (" ..." if len(self.valid) > 40 else "")
        self.message = f"unknown {kind} {name!r}; valid: {shown}"
        super().__init__(self.message)

    def __str__(self) -> str:  # KeyError would quote the message otherwise
        return self.message


class UnknownRobotError(UnknownNameError):
    """Robot name not in the registry."""

    def __init__(self, name: str, valid: Iterable[str]) -> None:
        super().__init__("robot", name, valid)


class UnknownFrameError(UnknownNameError):
    """Frame or joint name not in a model."""

    def __init__(self, name: str, valid: Iterable[str], kind: str = "frame") -> None:
        super().__init__(kind, name, valid)


class RobotLoadError(MicPinError):
    """A robot description could not be loaded (wraps the backend's error as ``__cause__``)."""


class EndEffectorFrameError(RobotLoadError):
    """A URDF was loaded by path without naming its end-effector frame (its last frame is often a finger tip).

    Attributes:
        urdf: The URDF file.
        candidates: The frames on the model's leaf joints (the likely end effectors).
    """

    def __init__(self, urdf: Any, candidates: Iterable[str]) -> None:
        self.urdf = urdf
        self.candidates = list(candidates)
        super().__init__(
            f"{urdf}: say which frame is the end effector, load_robot(path, ee_frame=...); candidates: "
            f"{', '.join(self.candidates) or '(none)'}"
        )


class InitialConfigurationError(InvalidInputError):
    """Inverse kinematics found no configuration that closes some grasps (out of reach, or blocked by limits).

    Every failing arm is reported, not just the first.

    Attributes:
        failures: Per failing arm index, its residual task error norm [m, rad] (the best over all attempts).
        arm: The first failing arm's index.
        residual: Its residual.
        details: Per failing arm a one-line explanation (reach, attempts, joints at limits).
    """

    def __init__(self, message: str, arm: int, residual: float, failures: Any = None, details: Any = None) -> None:
        super().__init__(message, name=f"arm{arm}", value=residual)
        self.arm = arm
        self.residual = residual
        self.failures: dict[int, float] = dict(failures) if failures is not None else {arm: residual}
        self.details: dict[int, str] = dict(details) if details is not None else {}


class ArmTaskError(InvalidInputError):
    """An arm cannot control the task rows its grasp needs (fewer joints than rows).

    Attributes:
        arm: The arm's index.
        robot: The robot's name.
        joints: Its number of joints (nv).
        rows: The task rows its grasp needs.
    """

    def __init__(self, message: str, *, arm: int, robot: str, joints: int, rows: int) -> None:
        super().__init__(message, name=f"arm{arm}", value=joints)
        self.arm = arm
        self.robot = robot
        self.joints = joints
        self.rows = rows


class SingularityError(MicPinError):
    """A representation singularity was hit.

    Attributes:
        value: The offending quantity (e.g. the Euler angles, or the singular values).
    """

    def __init__(self, message: str, value: Any = None) -> None:
        super().__init__(message)
        self.value = value


class RankDeficientGraspError(SingularityError):
    """The grasp matrix G does not have full row rank: some object directions cannot be controlled.

    Attributes:
        rank: The numerical rank of G.
        rows: The number of task rows of G.
        uncontrollable: Basis (columns) of the object-wrench directions that no grasp wrench can produce.
    """

    def __init__(self, rank: int, rows: int, uncontrollable: Any, singular_values: Any = None) -> None:
        super().__init__(
            f"grasp matrix has rank {rank} < {rows} task rows: the object cannot be pushed along "
            f"{rows - rank} direction(s) {uncontrollable!r} (singular values {singular_values!r})",
            value=singular_values,
        )
        self.rank = rank
        self.rows = rows
        self.uncontrollable = uncontrollable


class SolverError(MicPinError):
    """A QP backend is not installed or failed.

    Attributes:
        solver: The solver asked for.
        available: The installed qpsolvers backends.
    """

    def __init__(self, message: str, solver: str = "", available: Iterable[str] = ()) -> None:
        super().__init__(message)
        self.solver = solver
        self.available = sorted(available)


class ControllerError(MicPinError):
    """A controller would produce non-finite or otherwise invalid output.

    Attributes:
        value: The offending output.
    """

    def __init__(self, message: str, value: Any = None) -> None:
        super().__init__(message)
        self.value = value


class SimulationError(MicPinError):
    """A simulation run stopped early.

    Attributes:
        time: Simulation time [s] at which the run stopped.
        last_state: The last finite state (a copy), or None.
        result: The partial record up to that moment (saveable), or None.
    """

    def __init__(self, message: str, time: float, last_state: Any = None, result: Any = None) -> None:
        super().__init__(f"{message} (at t = {time:.6g} s)")
        self.time = time
        self.last_state = last_state
        self.result = result


class DivergenceError(SimulationError):
    """The simulated state became non-finite or exceeded its bounds."""


class ConstraintViolationError(SimulationError):
    """A grasp constraint could not be held within tolerance."""


class ControllerFailureError(SimulationError):
    """The controller raised, or returned an output the plant cannot apply, during a run.

    The controller's own exception (or the plant's check of its output: ShapeError, InvalidInputError,
    ControllerError for non-finite torques) is the ``__cause__``; ``result`` holds every tick before the failed one.
    """


class SceneCheckError(InvalidInputError):
    """A task's scene fails a check of severity "error" (see :mod:`mic_pin.scenarios.checks`).

    Attributes:
        issues: Every failed check of severity "error" (:class:`mic_pin.scenarios.checks.SceneIssue`).
    """

    def __init__(self, message: str, *, issues: Iterable[Any] = ()) -> None:
        self.issues = list(issues)
        first = self.issues[0] if self.issues else None
        super().__init__(message, name=getattr(first, "check", ""), value=getattr(first, "value", None))


class TaskFileError(InvalidInputError):
    """A task or sweep description file is invalid.

    Attributes:
        path: The file.
        key: The dotted key of the offending entry (``""`` for the whole file).
        valid: What would be valid (a sentence or the valid names).
    """

    def __init__(self, path: Any, key: str, message: str, *, valid: str = "", value: Any = None) -> None:
        where = f"{path}: {key}" if key else f"{path}"
        hint = f" (valid: {valid})" if valid else ""
        super().__init__(f"{where}: {message}{hint}", name=key, value=value)
        self.path = path
        self.key = key
        self.valid = valid


class MicPinWarning(UserWarning):
    """Root of the warnings mic-pin issues."""


class GainWarning(MicPinWarning):
    """Impedance gains that break the paper's condition (32) or MIC's rigid-image ratios."""


class RunWarning(MicPinWarning):
    """Something happened during a run that a user would want to know (saturation, QP fallback, joint limit...).

    The run still completes; the events are in :attr:`mic_pin.sim.SimResult.events` (see :mod:`mic_pin.core.events`).
    """


class SceneWarning(MicPinWarning):
    """A scene or task that will run but is probably not what was meant (checked at construction)."""
