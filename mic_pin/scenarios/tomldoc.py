"""TOML documents of task and sweep files: reading, dotted-key overrides, typed access that names the key.

:func:`read_toml` reads a file (a missing or broken one is a :class:`mic_pin.exceptions.TaskFileError`);
:func:`apply_overrides` sets dotted keys (``"payload.mass"``, ``"robots.1.base.position.2"``) on a copy;
:class:`TableReader` reads one table's entries with their types and ranges checked, every error naming the file,
the dotted key and what would be valid; :func:`rotation` and :func:`pose` read the rotation and pose entries
(``{axis, angle}``, ``{axes = {x, y, z}}`` or ``{rpy}``; ``{position, rotation}``).
"""

from __future__ import annotations

import copy
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from mic_pin.exceptions import TaskFileError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["TableReader", "apply_overrides", "pose", "read_toml", "rotation"]


def read_toml(path: str | Path) -> dict[str, Any]:
    """The TOML document at ``path``.

    Raises:
        TaskFileError: the file is missing or not valid TOML.
    """
    p = Path(path)
    if not p.is_file():
        raise TaskFileError(p, "", "no such file", valid="a path to a .toml file")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise TaskFileError(p, "", f"not valid TOML: {e}") from e


def apply_overrides(doc: Mapping[str, Any], overrides: Mapping[str, Any], source: Any = "<task>") -> dict[str, Any]:
    """A deep copy of ``doc`` with each dotted key of ``overrides`` set (``"payload.mass"``, ``"gains.k_p.0"``).

    A numeric part indexes an array (``robots.1.base.position.2``); the last part may be a new key of a table.

    Raises:
        TaskFileError: a key whose parent does not exist or an index out of range.
    """
    out = copy.deepcopy(dict(doc))
    for key, value in overrides.items():
        parts = key.split(".")
        node: Any = out
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = ".".join(parts[: depth + 1])
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise TaskFileError(source, where, "index out of range", valid=f"0..{len(node) - 1}")
                if last:
                    node[int(part)] = copy.deepcopy(value)
                else:
                    node = node[int(part)]
            elif isinstance(node, dict):
                if last:
                    node[part] = copy.deepcopy(value)
                elif part not in node:
                    raise TaskFileError(source, where, "no such table", valid=", ".join(sorted(node)) or "none")
                else:
                    node = node[part]
            else:
                raise TaskFileError(source, where, f"cannot index a {type(node).__name__}")
    return out


# ----------------------------------------------------------------------------------------------------------------
# Typed access with errors that name the key
# ----------------------------------------------------------------------------------------------------------------


class TableReader:
    """Reads the entries of one table, raising :class:`TaskFileError` with the dotted key.

    Args:
        source: The file (named in errors).
        table: The table.
        prefix: Its dotted key (``""`` for the document).
        allowed: Its valid keys (any other is an error that lists them).
    """

    def __init__(self, source: Any, table: Mapping[str, Any], prefix: str, allowed: tuple[str, ...]) -> None:
        self.source, self.table, self.prefix = source, table, prefix
        if not isinstance(table, Mapping):
            raise TaskFileError(source, prefix, f"must be a table, got {type(table).__name__}")
        unknown = sorted(set(table) - set(allowed))
        if unknown:
            raise TaskFileError(source, self.key(unknown[0]), "unknown key", valid=", ".join(allowed))

    def key(self, name: str) -> str:
        """The dotted key of entry ``name`` of this table."""
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, message: str, valid: str = "") -> TaskFileError:
        """A :class:`TaskFileError` about entry ``name`` (to raise)."""
        return TaskFileError(self.source, self.key(name), message, valid=valid, value=self.table.get(name))

    def has(self, name: str) -> bool:
        """Whether the table has entry ``name``."""
        return name in self.table

    def number(
        self, name: str, default: float | None = None, *, positive: bool = False, minimum: float = -np.inf
    ) -> float:
        """Entry ``name`` as a finite float (``default`` when absent; missing and no default: an error)."""
        if name not in self.table:
            if default is None:
                raise self.error(name, "missing", valid="a number")
            return default
        v = self.table[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise self.error(name, f"must be a finite number, got {v!r}")
        if positive and not v > 0:
            raise self.error(name, f"must be > 0, got {v!r}")
        if v < minimum:
            raise self.error(name, f"must be >= {minimum:g}, got {v!r}")
        return float(v)

    def integer(self, name: str, default: int | None = None) -> int:
        """Entry ``name`` as an integer."""
        v = self.table.get(name, default)
        if v is None or isinstance(v, bool) or not isinstance(v, int):
            raise self.error(name, f"must be an integer, got {v!r}")
        return int(v)

    def text(self, name: str, default: str | None = None, choices: tuple[str, ...] = ()) -> str:
        """Entry ``name`` as a string, one of ``choices`` when given."""
        v = self.table.get(name, default)
        if not isinstance(v, str):
            raise self.error(name, "missing" if v is None else f"must be a string, got {v!r}", ", ".join(choices))
        if choices and v not in choices:
            raise self.error(name, f"{v!r} is not valid", valid=", ".join(choices))
        return v

    def flag(self, name: str, default: bool) -> bool:
        """Entry ``name`` as a boolean."""
        v = self.table.get(name, default)
        if not isinstance(v, bool):
            raise self.error(name, f"must be true or false, got {v!r}")
        return v

    def vector(self, name: str, size: int | None = None, default: Any = None) -> np.ndarray:
        """Entry ``name`` as a float vector (of ``size`` entries when given)."""
        v = self.table.get(name, default)
        if v is None:
            raise self.error(name, "missing", valid=f"a list of {size} numbers" if size else "a list of numbers")
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError):
            raise self.error(name, f"must be a list of numbers, got {v!r}") from None
        if a.ndim != 1 or (size is not None and a.shape[0] != size) or not np.all(np.isfinite(a)):
            raise self.error(name, f"must be {size or 'some'} finite numbers, got {v!r}")
        return a

    def sub(self, name: str, allowed: tuple[str, ...], required: bool = False) -> TableReader:
        """The sub-table ``name`` (empty when absent and not ``required``), with its ``allowed`` keys."""
        v = self.table.get(name)
        if v is None:
            if required:
                raise self.error(name, "missing table", valid=", ".join(allowed))
            v = {}
        return TableReader(self.source, v, self.key(name), allowed)

    def items(self, name: str, allowed: tuple[str, ...], required: bool = True) -> list[TableReader]:
        """The array of tables ``name``, each a reader with the ``allowed`` keys."""
        v = self.table.get(name, [] if not required else None)
        if not isinstance(v, list) or (required and not v):
            raise self.error(name, "must be a non-empty array of tables", valid=", ".join(allowed))
        return [TableReader(self.source, t, f"{self.key(name)}.{i}", allowed) for i, t in enumerate(v)]


def rotation(r: TableReader, name: str) -> np.ndarray:
    """The rotation entry ``name`` of ``r`` (identity when absent)."""
    if not r.has(name):
        return np.eye(3)
    s = r.sub(name, ("axis", "angle", "axes", "rpy"))
    if s.has("axes"):
        ax = s.sub("axes", ("x", "y", "z"), required=True)
        R = np.column_stack([ax.vector("x", 3), ax.vector("y", 3), ax.vector("z", 3)])
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise s.error("axes", "the axes must be orthonormal and right-handed")
        return R
    if s.has("rpy"):
        rpy = s.vector("rpy", 3)
        return np.asarray(pin.rpy.rpyToMatrix(rpy[0], rpy[1], rpy[2]))
    axis = s.text("axis", choices=("x", "y", "z"))
    return np.asarray(pin.utils.rotate(axis, s.number("angle")))


def pose(r: TableReader, name: str) -> pin.SE3:
    """The pose entry ``name`` of ``r`` (``{position, rotation}``; identity when absent)."""
    s = r.sub(name, ("position", "rotation"))
    return pin.SE3(rotation(s, "rotation"), s.vector("position", 3, default=[0.0, 0.0, 0.0]))
