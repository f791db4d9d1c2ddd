"""The ``[[moves]]`` array of a run config: a work cycle of rest-to-rest moves instead of one ``[route]``.

Each table is a move of any kind that [route] accepts (``kind = "line"``, ``"joint"``, ``"waypoints"`` or
``"joint_waypoints"``: a waypoint path is one move, it stops only at its ends) plus ``dwell_s``
(rest after the move, s, default 0) and, for ``kind = "evaluate"``, the move's own ``index_m`` and ``tf``.
Rules: the first move needs its start (``start`` for a line, ``q_start_deg`` for a joint move); a later
line's ``start`` (and ``rpy_deg``) default to the previous move's end pose, and its joint configuration is
continued from the previous move's end (IK branch or seed carried across); a later joint move starts at the
previous end's q (``q_start_deg`` may be given: it must be that q). Whether consecutive moves meet is
checked when the joint paths are built (``trajax.app.modes.cycle``); a gap or a jump names the move. A later
waypoint move's ``points`` (``q_deg``) list every point (configuration) after its start, the previous end.

Cycle settings besides the moves: ``[trajectory] cycle_time`` (s, the motion time, dwells excluded; required
by kind = "energy", used by no other kind); [objective] ``method`` ("ga" or "exact" for energy,
"ga-bisection" or "exact" for time), ``t_steps`` (the t grid of the exact method and the sweep, default 512)
and ``index_m_num`` (its index_m grid, default 257); [sweep] for a cycle: ``cycle_time_max`` (s, the largest
motion time of the E*(T) curve), optional ``t_steps`` and ``index_m_num``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from trajax.app.errors import ConfigError
from trajax.app.toml_table import DEFAULT_RPY_DEG, TF_MAX, TF_MIN, Table, _unknown
from trajax.app.toml_table import branch as _branch
from trajax.app.toml_table import radii as _radii
from trajax.app.toml_table import rpy_points as _rpy_points
from trajax.app.toml_table import vector_list as _vector_list
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN
from trajax.route import Branch

CYCLE_KINDS = ("evaluate", "time", "energy", "sweep")
MOVE_KEYS = ("kind", "start", "end", "rpy_deg", "rpy_deg_end", "q_seed_deg", "branch", "q_start_deg", "q_end_deg",
             "index_m", "tf", "dwell_s", "points", "blend_radius", "q_deg")  # every key a [[moves]] table may hold


class MoveSpec(NamedTuple):
    """One [[moves]] table (1-based ``number``)."""

    number: int
    kind: str  # "line" or "joint"
    start: tuple | None  # (3,) m; None: the previous move's end
    end: tuple | None  # (3,) m (line)
    rpy_deg: tuple | None  # (3,) deg; None: the previous end's orientation (first move: tool down)
    rpy_deg_end: tuple | None
    branch: Branch | None  # None: carried from the previous move (first move: (1, 1, 1))
    q_seed_deg: tuple | None  # first line move without closed-form IK
    q_start_deg: tuple | None  # joint move; None: the previous end's q
    q_end_deg: tuple | None
    dwell_s: float
    index_m: float | None  # kind = "evaluate"
    tf: float | None  # kind = "evaluate", s
    points: tuple | None = None  # (W', 3) m (waypoints): every point but a start given by the previous move
    blend_radius: tuple | None = None  # (m,) one per inner point of the whole path, or one for all (waypoints)
    rpy_points: tuple | None = None  # (W', 3) deg, one per point of ``points`` (waypoints; None: the start's)
    q_deg: tuple | None = None  # (K', n) deg (joint_waypoints): every configuration but the previous end

    @property
    def label(self) -> str:
        return f"moves[{self.number}]"

    def to_json(self) -> dict:
        out = {"kind": self.kind}
        for key in ("start", "end", "rpy_deg", "rpy_deg_end", "q_seed_deg", "q_start_deg", "q_end_deg"):
            v = getattr(self, key)
            if v is not None:
                out[key] = list(v)
        for key, name in (("points", "points"), ("rpy_points", "rpy_deg"), ("q_deg", "q_deg")):
            v = getattr(self, key)
            if v is not None:
                out[name] = [list(r) for r in v]
        if self.blend_radius is not None:
            out["blend_radius"] = list(self.blend_radius)
        if self.branch is not None:
            out["branch"] = dict(self.branch._asdict())
        out["dwell_s"] = self.dwell_s
        if self.index_m is not None:
            out["index_m"] = self.index_m
        if self.tf is not None:
            out["tf"] = self.tf
        return out


class CycleSpec(NamedTuple):
    """The cycle's settings beside the moves."""

    method: str  # energy: "ga" | "exact"; time: "ga-bisection" | "exact"; evaluate / sweep: "-"
    t_steps: int
    index_m_num: int
    cycle_time_max: float | None  # sweep, s

    def to_json(self) -> dict:
        return self._asdict()


def _seed_and_branch(t: Table, first: bool, n_joints: int):
    """A Cartesian move's ``q_seed_deg`` (the first move's only: later moves continue from the previous end
    configuration) and IK ``branch``: (seed tuple or None, Branch or None)."""
    seed = branch = None
    if t.has("q_seed_deg"):
        if not first:
            t.reject("q_seed_deg", "only the first move takes a seed (later moves continue from the previous end "
                                   "configuration)")
        seed = tuple(t.vector("q_seed_deg", n_joints).tolist())
    if t.has("branch"):
        branch = _branch(t.raw("branch"))
    return seed, branch


def parse_moves(data, n_joints: int, kind: str) -> tuple[MoveSpec, ...]:
    """Validate the [[moves]] array (a list of tables) of a config whose [objective] kind is ``kind``."""
    if kind not in CYCLE_KINDS:
        raise ConfigError(f"moves: kind = \"{kind}\" does not run cycles (use {', '.join(CYCLE_KINDS)})")
    if not isinstance(data, list) or not data or not all(isinstance(d, dict) for d in data):
        raise ConfigError("moves: expected an array of tables ([[moves]]), at least one")
    out = []
    for i, d in enumerate(data, start=1):
        name = f"moves[{i}]"
        for key in d:  # a misspelt key first: "ends" is a typo of end, not a missing end
            if key not in MOVE_KEYS:
                raise _unknown(name, key, MOVE_KEYS)
        t = Table(d, name)
        mkind = t.string("kind", "line", ("line", "joint", "waypoints", "joint_waypoints"))
        first = i == 1
        start = end = rpy = rpy_end = seed = q0 = q1 = None
        branch = None
        extra = {}
        if mkind == "joint_waypoints":  # a later move starts at the previous end: q_deg lists the rest
            extra["q_deg"] = tuple(map(tuple, _vector_list(t, "q_deg", n_joints, 3 if first else 2).tolist()))
        elif mkind == "waypoints":
            pts = _vector_list(t, "points", 3, 3 if first else 2)
            extra["points"] = tuple(map(tuple, pts.tolist()))
            extra["blend_radius"] = _radii(t, len(pts) - (1 if not first else 2))
            extra["rpy_points"] = _rpy_points(t, len(pts), DEFAULT_RPY_DEG if first else None)
            seed, branch = _seed_and_branch(t, first, n_joints)
        elif mkind == "joint":
            if first and not t.has("q_start_deg"):
                raise ConfigError(f"{name}.q_start_deg: missing (required on the first move; a later joint move "
                                  "starts where the previous one ends)")
            q0 = tuple(t.vector("q_start_deg", n_joints).tolist()) if t.has("q_start_deg") else None
            q1 = tuple(t.vector("q_end_deg", n_joints).tolist())
            if q0 is not None and np.max(np.abs(np.subtract(q1, q0))) < 1e-9:
                raise ConfigError(f"{name}.q_end_deg: must differ from q_start_deg (a joint move of length 0)")
        else:
            if first and not t.has("start"):
                raise ConfigError(f"{name}.start: missing (required on the first move; a later move starts where "
                                  "the previous one ends)")
            start = tuple(t.vector("start", 3).tolist()) if t.has("start") else None
            end = tuple(t.vector("end", 3).tolist())
            if t.has("rpy_deg") or first:
                rpy = tuple(t.vector("rpy_deg", 3, list(DEFAULT_RPY_DEG)).tolist())
            rpy_end = tuple(t.vector("rpy_deg_end", 3).tolist()) if t.has("rpy_deg_end") else None
            seed, branch = _seed_and_branch(t, first, n_joints)
        dwell = t.number("dwell_s", 0.0, ge=0.0)
        index_m = tf = None
        if kind == "evaluate":
            index_m = t.number("index_m")
            if not INDEX_M_MIN - 1e-12 <= index_m <= INDEX_M_MAX + 1e-12:
                raise ConfigError(f"{name}.index_m: must lie in [35/24, 35/16] = [{INDEX_M_MIN:.6f}, "
                                  f"{INDEX_M_MAX:.6f}], got {index_m}")
            tf = t.number("tf", ge=TF_MIN, le=TF_MAX)
        else:
            for key in ("index_m", "tf"):
                t.reject(key, f"not used by kind = \"{kind}\" (only kind = \"evaluate\" takes a move's own {key})")
        t.finish(MOVE_KEYS)
        out.append(MoveSpec(i, mkind, start, end, rpy, rpy_end, branch, seed, q0, q1, dwell, index_m, tf, **extra))
    return tuple(out)


def parse_cycle_objective(objective, sweep_data, kind: str) -> CycleSpec:
    """[objective] (and [sweep] for kind = "sweep") of a cycle."""
    method = "-"
    t_steps = objective.number("t_steps", 512, integer=True, ge=8)
    index_m_num = objective.number("index_m_num", 257, integer=True, ge=2)
    cycle_time_max = None
    if kind == "energy":
        method = objective.string("method", "ga", ("ga", "exact"))
    elif kind == "time":
        method = objective.string("method", "ga-bisection", ("ga-bisection", "exact"))
    elif kind == "sweep":
        if sweep_data is None:
            raise ConfigError("sweep: missing table (required for kind = \"sweep\": cycle_time_max = ...)")
        s = Table(sweep_data, "sweep")
        cycle_time_max = s.number("cycle_time_max", ge=TF_MIN, le=TF_MAX)
        t_steps = s.number("t_steps", t_steps, integer=True, ge=8)
        index_m_num = s.number("index_m_num", index_m_num, integer=True, ge=2)
        for key in ("index_m", "tf"):
            s.reject(key, "a cycle's sweep is over the cycle time (sweep.cycle_time_max), index_m and tf are "
                          "chosen per move")
        s.finish()
    return CycleSpec(method, t_steps, index_m_num, cycle_time_max)
