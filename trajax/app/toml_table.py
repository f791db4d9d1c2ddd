"""Typed, checked access to the tables of a TOML run config (``trajax.app.config`` and
``trajax.app.cycle_config`` both read their tables through it): a bad value is a ``ConfigError`` naming the
key, an unknown key names the nearest valid one.

Ranges: every integer is in [-INT_MAX, INT_MAX] (INT_MAX = 2^31 - 1) unless its key states a tighter range,
so that no size a config gives can overflow the 32-bit integers of a compiled program; ``trajectory.samples``
is in [3, SAMPLES_MAX = 10^7]; every time in seconds (``tf``, ``cycle_time``, ``tf_lo``, ``tf_max_cap``,
the sweep's ``tf`` axis, a move's ``tf``, ``cycle_time_max``) in [TF_MIN, TF_MAX] = [1e-3, 1e5] s. What the
sizes together need in memory is checked after parsing (``trajax.app.resources``).
"""

from __future__ import annotations

import difflib
import math
from typing import Any

import numpy as np

from trajax.app.errors import ConfigError
from trajax.route import Branch

_REQUIRED = object()
INT_MAX = 2**31 - 1  # the largest integer any key takes (a tighter ``le`` may apply); -INT_MAX the smallest
SAMPLES_MAX = 10**7  # trajectory.samples: time samples of one trajectory (10^7: ~16 GB for its answer alone)
TF_MIN, TF_MAX = 1e-3, 1e5  # s: every travel or cycle time a config gives (a shorter move is not physical,
# and its 1/tf^2 torques overflow float64 before tf = 1e-154; 1e5 s is a day)

DEFAULT_RPY_DEG = (180.0, 0.0, 0.0)  # the tool pointing straight down (z_tool = -z_world)


def _unknown(where: str, key: str, valid) -> ConfigError:
    near = difflib.get_close_matches(key, list(valid), n=1, cutoff=0.6)
    return ConfigError(f"{where}.{key}: unknown key" + (f"; did you mean {near[0]}?" if near else ""))


class Table:
    """Typed, checked access to one TOML table; ``finish()`` rejects the keys nobody asked for."""

    def __init__(self, data: Any, name: str):
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(f"{name}: expected a table, got {type(data).__name__}")
        self.data = data
        self.name = name
        self.used: set[str] = set()

    def has(self, key: str) -> bool:
        return key in self.data

    def _get(self, key: str, default: Any) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is _REQUIRED:
                typo = difflib.get_close_matches(key, [k for k in self.data if k not in self.used], n=1, cutoff=0.6)
                raise ConfigError(f"{self.name}.{key}: missing (required)" + (
                    f"; {self.name}.{typo[0]} is not a key: did you mean {key}?" if typo else ""))
            return default
        return self.data[key]

    def number(self, key: str, default: Any = _REQUIRED, *, gt=None, ge=None, lt=None, le=None,
               integer: bool = False, allow_none: bool = False):
        value = self._get(key, default)
        if value is None and allow_none:
            return None
        where = f"{self.name}.{key}"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if integer:
            if isinstance(value, float) and not value.is_integer():
                raise ConfigError(f"{where}: expected an integer, got {value!r}")
            value = int(value)
            if le is None and lt is None:
                le = INT_MAX
            if ge is None and gt is None:
                ge = -INT_MAX
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ConfigError(f"{where}: must be finite, got {value}")
        checks = [(b, ok, word) for b, ok, word in ((gt, lambda v, b: v > b, ">"), (ge, lambda v, b: v >= b, ">="),
                                                    (lt, lambda v, b: v < b, "<"), (le, lambda v, b: v <= b, "<="))
                  if b is not None]
        if any(not ok(value, b) for b, ok, _ in checks):  # the whole range, both ends when there are two
            raise ConfigError(f"{where}: must be {' and '.join(f'{word} {b}' for b, _, word in checks)}, got {value}")
        return value

    def string(self, key: str, default: Any = _REQUIRED, choices=None) -> str:
        value = self._get(key, default)
        where = f"{self.name}.{key}"
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        if choices is not None and value not in choices:
            raise ConfigError(f"{where}: expected one of {', '.join(repr(c) for c in choices)}, got {value!r}")
        return value

    def boolean(self, key: str, default: Any = _REQUIRED) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise ConfigError(f"{self.name}.{key}: expected true or false, got {value!r}")
        return value

    def vector(self, key: str, n: int, default: Any = _REQUIRED) -> np.ndarray:
        value = self._get(key, default)
        where = f"{self.name}.{key}"
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise ConfigError(f"{where}: expected a list of {n} numbers, got {value!r}")
        out = []
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ConfigError(f"{where}[{i}]: expected a finite number, got {v!r}")
            out.append(float(v))
        return np.array(out)

    def table(self, key: str) -> "Table":
        return Table(self._get(key, {}), f"{self.name}.{key}")

    def raw(self, key: str, default: Any = None) -> Any:
        return self._get(key, default)

    def reject(self, key: str, why: str) -> None:
        """``key`` is a valid key elsewhere but not here: say so and why."""
        if key in self.data:
            raise ConfigError(f"{self.name}.{key}: {why}")

    def finish(self, also_valid=()) -> None:
        """Refuse the keys nobody read; suggest the nearest valid key (read here, or ``also_valid``)."""
        for key in self.data:
            if key not in self.used:
                raise _unknown(self.name, key, [*self.used, *also_valid])


def branch(value: Any) -> Branch:
    t = Table(value, "route.branch")
    vals = {}
    for key in ("shoulder", "elbow", "wrist"):
        v = t.number(key, 1, integer=True)
        if v not in (1, -1):
            raise ConfigError(f"route.branch.{key}: must be 1 or -1, got {v}")
        vals[key] = v
    t.finish()
    return Branch(**vals)


def vector_list(t: Table, key: str, width: int, least: int) -> np.ndarray:
    """A list of ``least`` or more lists of ``width`` finite numbers: [K, width]."""
    value = t.raw(key, None)
    where = f"{t.name}.{key}"
    if value is None:
        raise ConfigError(f"{where}: missing (required)")
    if not isinstance(value, list) or len(value) < least or not all(isinstance(v, list) for v in value):
        raise ConfigError(f"{where}: expected a list of {least} or more lists of {width} numbers, got {value!r}")
    rows = []
    for i, row in enumerate(value):
        if len(row) != width or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                        and math.isfinite(float(v)) for v in row):
            raise ConfigError(f"{where}[{i}]: expected {width} finite numbers, got {row!r}")
        rows.append([float(v) for v in row])
    return np.array(rows)


def radii(t: Table, inner: int) -> tuple:
    """blend_radius: one number (every inner point) or one per inner point (m)."""
    value = t.raw("blend_radius", None)
    if value is None:
        raise ConfigError(f"{t.name}.blend_radius: missing (required: m, one value or one per inner point)")
    if isinstance(value, list):
        if len(value) != inner:
            raise ConfigError(f"{t.name}.blend_radius: expected one value or {inner} (one per inner point), got "
                              f"{len(value)}")
        return tuple(t.vector("blend_radius", inner).tolist())
    return (t.number("blend_radius"),) * inner


def rpy_points(t: Table, count: int, default) -> tuple | None:
    """rpy_deg of a waypoint path: one orientation [3] (every point) or one per point [count, 3] (deg); None
    when absent and ``default`` is None."""
    value = t.raw("rpy_deg", None)
    if value is None:
        return None if default is None else (tuple(default),) * count
    if isinstance(value, list) and value and all(isinstance(v, list) for v in value):
        if len(value) != count:
            raise ConfigError(f"{t.name}.rpy_deg: expected one orientation or {count} (one per point), got "
                              f"{len(value)}")
        return tuple(tuple(r) for r in vector_list(t, "rpy_deg", 3, count).tolist())
    return (tuple(t.vector("rpy_deg", 3).tolist()),) * count
