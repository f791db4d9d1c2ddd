"""Run configuration: the TOML file given to ``python -m trajax.run``, parsed into frozen, typed specs.

Every table is checked here, before anything is computed or written: a bad value is a ``ConfigError`` whose
one-line message names the key (``trajectory.tf: must be > 0, got 0.0``), and an unknown key names the nearest
valid one (``route.rpy_degs: unknown key; did you mean rpy_deg?``).

Tables: [robot], [route], [trajectory], [objective], and per kind [ga], [polish] (energy, time) or [sweep]
(sweep). The modes receive a ``RunConfig`` of specs: ``RouteSpec``, ``TrajectorySpec`` (the profile's shape
parameter named for what it is: ``index_m`` for the octic, ``cruise_ratio`` for the trapezoid, none for the
quintic and cubic), one objective spec per kind (``EvaluateSpec``, ``EnergySpec``, ``TimeSpec``,
``ExhaustiveSpec``, ``SweepSpec``), ``GASpec`` and ``PolishSpec``.

Units: lengths m, angles of ``rpy_deg`` degrees, times s; index_m dimensionless in [35/24, 35/16].
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from pathlib import Path
from typing import Any, NamedTuple, Union

import numpy as np

from trajax.app.cycle_config import parse_cycle_objective, parse_moves
from trajax.app.errors import ConfigError, config_key
from trajax.app.toml_table import DEFAULT_RPY_DEG, SAMPLES_MAX, TF_MAX, TF_MIN, Table
from trajax.app.toml_table import branch as _branch
from trajax.app.toml_table import radii as _radii
from trajax.app.toml_table import rpy_points as _rpy_points
from trajax.app.toml_table import vector_list as _vector_list
from trajax.cycle import CYCLE_ELITES, line_from, pose_of
from trajax.optimisers.ga import GAConfig, validate_ga_config
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN, PROFILES
from trajax.robot import Robot
from trajax.parsers import load_robot_with_warnings
from trajax.route import Branch, Route, make_route, rpy_to_matrix
from trajax.sweep import SweepGrid
from trajax.waypoints import make_waypoint_route

DEFAULT_CONFIG = """\
# trajax default run: thesis route 1 evaluated at index_m = 1.8, tf = 1 s.
[robot]
model = "thesis"

[route]
start = [0.4, 0.0, 0.5]
end = [0.15, 0.0, 0.5]
rpy_deg = [180.0, 0.0, 0.0]

[trajectory]
profile = "octic"
samples = 1001
index_m = 1.8
tf = 1.0

[objective]
kind = "evaluate"
"""

TOP_TABLES = ("robot", "route", "moves", "trajectory", "objective", "ga", "sweep", "polish", "output",
              "optimal")
KINDS = ("evaluate", "energy", "time", "exhaustive", "sweep")
# The optional tables each kind reads; any other one present is an error (written once for every kind).
KIND_TABLES = {"evaluate": (), "energy": ("ga", "polish", "optimal"), "time": ("ga", "polish", "optimal"),
               "exhaustive": (),
               "sweep": ("sweep",)}
# The [objective] keys of each kind besides ``kind``.
KIND_KEYS = {"evaluate": (), "energy": ("method", "certify", "energy", "best_timing"),
             "time": ("method", "tf_lo", "tol_tf", "tol_r", "max_steps", "tf_max_cap", "generations", "certify",
                      "best_timing"),
             "exhaustive": ("target", "step", "chunk"), "sweep": ()}
# Kinds that search the octic profile's index_m (the one profile with a searchable shape).
OCTIC_KINDS = ("energy", "time", "exhaustive", "sweep")
# The name of each profile's shape parameter in [trajectory] (None: the profile has none).
SHAPE_NAMES = {"octic": "index_m", "trapezoid": "cruise_ratio", "quintic": None, "cubic": None, "optimal": None}
# The free-form optimal timing of trajax.timing: the best time scaling of the path, found by a cone program.
OPTIMAL = "optimal"
OPTIMAL_KINDS = ("energy", "time")
# [optimal] intervals: the grid in s of the cone program (its size grows linearly; 10^5 intervals take minutes)
MAX_INTERVALS = 100_000
DEFAULT_CRUISE_RATIO = 1.5


# --------------------------------------------------------------------------- specs
class RouteSpec(NamedTuple):
    """[route]: the move. kind "line": a straight Cartesian line of the tool point, with a fixed tool
    orientation or one interpolated to ``rpy_deg_end``; kind "joint": a straight line in joint space; kind
    "waypoints": a Cartesian polyline through ``points`` with blended corners (``trajax.waypoints``); kind
    "joint_waypoints": the natural cubic spline through the joint configurations ``q_deg``. A Cartesian
    route's start (end) may be given as joint angles, ``start_q_deg`` (``end_q_deg``): the pose is their
    forward kinematics, and the joint path starts in that configuration."""

    start: tuple | None  # (3,) m, world frame (line, waypoints: the first point)
    end: tuple | None  # (3,) m (line, waypoints: the last point)
    rpy_deg: tuple | None  # (3,) deg, R = Rz(yaw) Ry(pitch) Rx(roll); default (180, 0, 0): tool pointing down
    branch: Branch  # closed-form IK branch at the start (line, PUMA-class robots)
    route: Route | None  # the library's route (line, waypoints)
    kind: str = "line"
    rpy_deg_end: tuple | None = None  # (3,) deg: the orientation at the end (line)
    q_seed_deg: tuple | None = None  # (n,) deg: the numerical IK's seed at the start (line, no closed form)
    q_start_deg: tuple | None = None  # (n,) deg (joint)
    q_end_deg: tuple | None = None  # (n,) deg (joint)
    start_q_deg: tuple | None = None  # (n,) deg: the start as joint angles (line, waypoints)
    end_q_deg: tuple | None = None  # (n,) deg: the end as joint angles (line, waypoints)
    points: tuple | None = None  # (W, 3) m, every point of the path, those given as joint angles included
    #                              (``to_json`` writes the config's, without them)
    blend_radius: tuple | None = None  # (W - 2,) m (waypoints)
    rpy_points: tuple | None = None  # (W', 3) deg, the orientation of each point given in ``points``
    q_deg: tuple | None = None  # (K, n) deg (joint_waypoints)

    def to_json(self) -> dict:
        if self.kind == "joint":
            return {"kind": "joint", "q_start_deg": list(self.q_start_deg), "q_end_deg": list(self.q_end_deg)}
        if self.kind == "joint_waypoints":
            return {"kind": self.kind, "q_deg": [list(q) for q in self.q_deg]}
        if self.kind == "waypoints":
            given = self.points[(self.start_q_deg is not None):len(self.points) - (self.end_q_deg is not None)]
            out = {"kind": self.kind, "points": [list(p) for p in given],
                   "blend_radius": list(self.blend_radius), "branch": dict(self.branch._asdict()),
                   "length_m": float(self.route.length)}
            if self.rpy_points is not None:
                out["rpy_deg"] = [list(r) for r in self.rpy_points]
        else:
            out = {"kind": "line", "start": list(self.start), "end": list(self.end),
                   "branch": dict(self.branch._asdict()),
                   "length_m": float(np.linalg.norm(np.subtract(self.end, self.start)))}
            for key, given in (("start", self.start_q_deg), ("end", self.end_q_deg)):
                if given is not None:  # the pose of the joint angles: the config gives those
                    out.pop(key)
            if self.rpy_deg is not None:
                out["rpy_deg"] = list(self.rpy_deg)
            if self.rpy_deg_end is not None:
                out["rpy_deg_end"] = list(self.rpy_deg_end)
        for key in ("q_seed_deg", "start_q_deg", "end_q_deg"):
            if getattr(self, key) is not None:
                out[key] = list(getattr(self, key))
        return out


class TrajectorySpec(NamedTuple):
    """[trajectory]: the time profile and how it is sampled and evaluated."""

    profile: str  # "octic", "quintic", "cubic", "trapezoid"
    samples: int  # N >= 3, uniform in t / tf
    shape: float | None  # the profile's shape parameter (see shape_name); None: not given (or none exists)
    tf: float | None  # s; None when not given (the kind decides whether that is allowed)
    precision: str  # "float64" or "float32"
    evaluator: str  # "default", "direct" or "path" (as written)
    cycle_time: float | None = None  # s, [[moves]] with kind = "energy": the cycle's motion time

    @property
    def shape_name(self) -> str | None:
        """``index_m`` (octic), ``cruise_ratio`` (trapezoid) or None (quintic, cubic)."""
        return SHAPE_NAMES[self.profile]

    @property
    def shape_value(self) -> float:
        """The number the library's profile takes (0.0 for profiles without a shape parameter)."""
        return 0.0 if self.shape is None else float(self.shape)

    def to_json(self) -> dict:
        out = {"profile": self.profile, "samples": self.samples, "tf": self.tf, "precision": self.precision,
               "evaluator": self.evaluator}
        if self.shape_name is not None and self.shape is not None:
            out[self.shape_name] = self.shape
        if self.cycle_time is not None:
            out["cycle_time"] = self.cycle_time
        return out


class EvaluateSpec(NamedTuple):
    """kind = "evaluate": one trajectory at [trajectory]'s shape and tf (no other [objective] keys)."""

    def to_json(self) -> dict:
        return {"kind": "evaluate"}


class EnergySpec(NamedTuple):
    """kind = "energy": minimum energy at [trajectory] tf."""

    method: str  # "ga" or "exact" ("optimal": profile = "optimal")
    certify: bool
    energy: str = "thesis"  # what is minimised: "thesis" (eq. 5.2) or "electrical" (E_elec, trajax.drives)
    best_timing: bool = True  # an octic answer also reports the best timing of its path (trajax.timing)

    def to_json(self) -> dict:
        return {"kind": "energy", **self._asdict()}


class TimeSpec(NamedTuple):
    """kind = "time": minimum travel time by GA + successive bisection (or exact)."""

    method: str  # "ga-bisection" or "exact"
    tf_hi: float  # s, initial upper bound ([trajectory] tf, default 1 s)
    tf_lo: float  # s, initial lower bound
    tol_tf: float  # s
    tol_r: float
    max_steps: int
    tf_max_cap: float  # s
    generations: int  # GA generations per bisection step
    certify: bool
    best_timing: bool = True  # an octic answer also reports the least time of its path (trajax.timing)

    def to_json(self) -> dict:
        return {"kind": "time", **self._asdict()}


class OptimalTimeSpec(NamedTuple):
    """kind = "time" with profile = "optimal": the least time of the path, one cone program (no bracket)."""

    method: str = "optimal"
    certify: bool = False
    best_timing: bool = False

    def to_json(self) -> dict:
        return {"kind": "time", "method": self.method}


class ExhaustiveSpec(NamedTuple):
    """kind = "exhaustive": every index_m from 35/24 to 35/16 with ``step`` at [trajectory] tf."""

    target: str  # "energy" or "ratio"
    step: float
    chunk: int | None  # trajectories per compiled call (None: ``trajax.exact.default_chunk()``)

    def to_json(self) -> dict:
        return {"kind": "exhaustive", **self._asdict()}


class Axis(NamedTuple):
    """One sweep axis as written in the config: n points from start to stop (inclusive)."""

    start: float
    stop: float
    n: int  # number of points (>= 1)
    step: float | None  # the config's step, None when given by num

    def values(self) -> np.ndarray:
        """[n] float64. num: linspace(start, stop, n); step: start + step * arange(n) (stop kept if on it)."""
        if self.step is None:
            return np.linspace(self.start, self.stop, self.n)
        return self.start + self.step * np.arange(self.n)

    def to_json(self) -> dict:
        return {"start": self.start, "stop": self.stop, **({"num": self.n} if self.step is None else
                                                            {"step": self.step})}


class SweepSpec(NamedTuple):
    """kind = "sweep": the validated [sweep] table."""

    grid: SweepGrid  # the index_m [M] and tf [T] s axes
    chunk: int  # the config's chunk (trajectories per compiled call) before the memory cap
    part_timeout_s: float  # distributed: how long process 0 waits for the other parts after its own
    axes: tuple = ()  # (index_m Axis, tf Axis) as written

    @property
    def n_points(self) -> int:
        return self.grid.n_points

    def to_json(self) -> dict:
        out = {"kind": "sweep", "chunk": self.chunk, "part_timeout_s": self.part_timeout_s}
        if self.axes:
            out.update({"index_m": self.axes[0].to_json(), "tf": self.axes[1].to_json()})
        return out


class GASpec(NamedTuple):
    """[ga]: the binary GA's settings (thesis 3.1.1, 5.3) and its seed."""

    config: GAConfig
    seed: int

    def to_json(self, kind: str) -> dict:
        d = {k: (float(v) if isinstance(v, float) else v) for k, v in self.config._asdict().items()}
        if kind == "time":  # the per-step generations are objective.generations, not a [ga] key
            d.pop("max_generations")
        return {**d, "seed": self.seed}


class PolishSpec(NamedTuple):
    """[polish]: gradient polishing of the GA's index_m (0 steps: off)."""

    steps: int

    def to_json(self) -> dict:
        return self._asdict()


ObjectiveSpec = Union[EvaluateSpec, EnergySpec, TimeSpec, ExhaustiveSpec, SweepSpec]


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """A validated run: every table as a typed spec."""

    name: str
    source: str  # the config text
    base_dir: Path
    robot_model: str  # as written in [robot] model
    robot: Robot
    route: RouteSpec
    trajectory: TrajectorySpec
    kind: str
    objective: ObjectiveSpec
    ga: GASpec | None = None  # energy, time
    polish: PolishSpec | None = None  # energy, time
    robot_warnings: tuple = ()  # one line each (placeholder inertias, unlimited joints, ...)
    moves: tuple | None = None  # [[moves]]: the cycle's MoveSpecs (trajax.app.cycle_config); route is None
    cycle: Any = None  # [[moves]]: the CycleSpec
    optimal: OptimalSpec | None = None  # energy, time: [optimal] (the best timing's cone program)
    output: "OutputSpec" = None  # [output]; None: the defaults (OutputSpec())

    def __post_init__(self):
        if self.output is None:
            object.__setattr__(self, "output", OutputSpec())

    def resolved(self) -> dict:
        """Every setting of this run, defaults filled in (written to result.json so that a run can be redone)."""
        out = {"robot": {"model": self.robot_model}, "trajectory": self.trajectory.to_json(),
               "objective": self.objective.to_json()}
        if self.moves is not None:
            out["moves"] = [m.to_json() for m in self.moves]
            if self.cycle is not None:  # profile = "optimal" has no octic search settings
                out["cycle"] = self.cycle.to_json()
        else:
            out["route"] = self.route.to_json()
            out["route"].pop("length_m", None)
        if self.ga is not None:
            out["ga"] = self.ga.to_json(self.kind)
        if self.polish is not None:
            out["polish"] = self.polish.to_json()
        out["output"] = self.output.to_json()
        if self.optimal is not None:
            out["optimal"] = self.optimal.to_json()
        return out


OUTPUT_FORMATS = ("csv", "ros2_yaml", "json")  # trajectory.csv, trajectory_ros2.yaml, trajectory.json


class OutputSpec(NamedTuple):
    """[output]: how the answer's trajectory is written (``trajax.app.exports``)."""

    rate_hz: float | None = None  # Hz: rows every 1 / rate_hz s (the last one at the end); None: the samples
    formats: tuple = ("csv",)  # a subset of OUTPUT_FORMATS

    def to_json(self) -> dict:
        return {"rate_hz": self.rate_hz, "formats": list(self.formats)}


MAX_OUTPUT_RATE_HZ = 100_000.0


def _output(data, kind: str) -> OutputSpec:
    if data is not None and kind == "sweep":
        raise ConfigError("output: this table is not used by kind = \"sweep\" (a sweep writes no trajectory)")
    t = Table(data, "output")
    rate = t.number("rate_hz", None, gt=0.0, le=MAX_OUTPUT_RATE_HZ, allow_none=True)
    formats = t.raw("formats", ["csv"])
    if (not isinstance(formats, list) or not formats or not all(isinstance(f, str) for f in formats)
            or len(set(formats)) != len(formats)):
        raise ConfigError(f"output.formats: expected a non-empty list of distinct names of "
                          f"{', '.join(repr(f) for f in OUTPUT_FORMATS)}, got {formats!r}")
    for f in formats:
        if f not in OUTPUT_FORMATS:
            near = difflib.get_close_matches(f, OUTPUT_FORMATS, n=1, cutoff=0.6)
            raise ConfigError(f"output.formats: unknown format {f!r} (expected {', '.join(OUTPUT_FORMATS)})"
                              + (f"; did you mean {near[0]!r}?" if near else ""))
    t.finish()
    return OutputSpec(rate, tuple(formats))


# --------------------------------------------------------------------------- parsers
ROUTE_KINDS = ("line", "joint", "waypoints", "joint_waypoints")


def _pose_deg(robot: Robot, q_deg):
    """(position [3] m, rpy-free rotation [3, 3]) of the tool at joint angles q_deg [n] (deg)."""
    return pose_of(robot, np.radians(q_deg))


def _waypoint_route(t: Table, robot: Robot, start_q, end_q) -> tuple:
    """[route] kind = "waypoints": (points [W, 3], radii, rotations [W, 3, 3], rpy per point, WaypointRoute).
    ``points`` lists every point but those given as joint angles (``start_q_deg`` / ``end_q_deg``)."""
    given = (start_q is not None) + (end_q is not None)
    pts = _vector_list(t, "points", 3, 3 - given)
    start = None if start_q is None else _pose_deg(robot, start_q)
    rpy = _rpy_points(t, len(pts), DEFAULT_RPY_DEG if start is None else None)
    # without rpy_deg the tool keeps the start's orientation (tool down when the start is a point)
    rots = [rpy_to_matrix(r) for r in rpy] if rpy is not None else [start[1]] * len(pts)
    pts_all = list(pts)
    if start is not None:
        pts_all.insert(0, start[0])
        rots.insert(0, start[1])
    if end_q is not None:
        pos, rot = _pose_deg(robot, end_q)
        pts_all.append(pos)
        rots.append(rot)
    radii = _radii(t, len(pts_all) - 2)
    rots = np.array(rots)
    same = all(np.max(np.abs(r - rots[0])) < 1e-15 for r in rots)
    with config_key("route"):
        route = make_waypoint_route(np.array(pts_all), np.array(radii), rots[0] if same else rots)
    return np.array(pts_all), radii, rpy, route


def _route(data, n_joints: int, robot: Robot | None = None) -> RouteSpec:
    t = Table(data, "route")
    kind = t.string("kind", "line", ROUTE_KINDS)
    if kind == "joint":
        q0 = t.vector("q_start_deg", n_joints)
        q1 = t.vector("q_end_deg", n_joints)
        t.finish()
        if np.max(np.abs(q1 - q0)) < 1e-9:
            raise ConfigError("route.q_end_deg: must differ from route.q_start_deg (a joint move of length 0)")
        return RouteSpec(None, None, None, Branch(), None, kind="joint", q_start_deg=tuple(q0.tolist()),
                         q_end_deg=tuple(q1.tolist()))
    if kind == "joint_waypoints":
        q = _vector_list(t, "q_deg", n_joints, 3)
        t.finish()
        return RouteSpec(None, None, None, Branch(), None, kind=kind, q_deg=tuple(map(tuple, q.tolist())))
    start_q = t.vector("start_q_deg", n_joints) if t.has("start_q_deg") else None
    end_q = t.vector("end_q_deg", n_joints) if t.has("end_q_deg") else None
    seed = t.vector("q_seed_deg", n_joints) if t.has("q_seed_deg") else None
    if start_q is not None and seed is not None:
        raise ConfigError("route.q_seed_deg: not used with route.start_q_deg (the path starts in that configuration)")
    branch_given = t.has("branch")
    branch = _branch(t.raw("branch", {}))
    if start_q is not None and branch_given:
        raise ConfigError("route.branch: not used with route.start_q_deg (the configuration is the branch)")
    tail = dict(q_seed_deg=None if seed is None else tuple(seed.tolist()),
                start_q_deg=None if start_q is None else tuple(start_q.tolist()),
                end_q_deg=None if end_q is None else tuple(end_q.tolist()))
    if kind == "waypoints":
        pts, radii, rpy, route = _waypoint_route(t, robot, start_q, end_q)
        t.finish()
        return RouteSpec(tuple(pts[0].tolist()), tuple(pts[-1].tolist()), None if rpy is None else rpy[0], branch,
                         route, kind=kind,
                         points=tuple(map(tuple, pts.tolist())), blend_radius=radii, rpy_points=rpy, **tail)
    for key, joint_key in (("start", "start_q_deg"), ("rpy_deg", "start_q_deg"), ("end", "end_q_deg"),
                           ("rpy_deg_end", "end_q_deg")):
        if t.has(joint_key) and t.has(key):
            raise ConfigError(f"route.{key}: not used with route.{joint_key} (its forward kinematics gives the pose)")
    if start_q is not None:
        start, rot = _pose_deg(robot, start_q)
        rpy = None
    else:
        start, rot = t.vector("start", 3), None
        rpy = t.vector("rpy_deg", 3, list(DEFAULT_RPY_DEG))
    if end_q is not None:
        end, rot_end = _pose_deg(robot, end_q)
        rpy_end = None
    else:
        end, rot_end = t.vector("end", 3), None
        rpy_end = t.vector("rpy_deg_end", 3, None) if t.has("rpy_deg_end") else None
    t.finish()
    with config_key("route"):
        if start_q is None and end_q is None:
            route = make_route(start, end, rpy, rpy_end)
        else:
            rot = rpy_to_matrix(rpy) if rot is None else rot
            rot_end = (rpy_to_matrix(rpy_end) if rpy_end is not None else None) if rot_end is None else rot_end
            route = line_from(start, rot, end, rot_end)
    return RouteSpec(tuple(np.asarray(start).tolist()), tuple(np.asarray(end).tolist()),
                     None if rpy is None else tuple(rpy.tolist()), branch, route, kind="line",
                     rpy_deg_end=None if rpy_end is None else tuple(rpy_end.tolist()), **tail)


def _limits(value: Any) -> dict | None:
    """[robot.limits]: {joint name: {tau_max = N m, qd_max = rad/s}} overriding a URDF's <limit>."""
    if value is None:
        return None
    t = Table(value, "robot.limits")
    out = {}
    for name in list(t.data):
        joint = Table(t.raw(name), f"robot.limits.{name}")
        entry = {}
        for key in ("tau_max", "qd_max"):
            if joint.has(key):
                entry[key] = joint.number(key, gt=0.0)
        joint.finish()
        out[name] = entry
    t.finish()
    return out


def _trajectory(data, kind: str, cycle: bool = False) -> TrajectorySpec:
    t = Table(data, "trajectory")
    cycle_time = t.number("cycle_time", None, allow_none=True, ge=TF_MIN, le=TF_MAX)
    if cycle_time is not None and not (cycle and kind == "energy"):
        raise ConfigError(f"trajectory.cycle_time: not used by kind = \"{kind}\"" +
                          (" (only kind = \"energy\" over [[moves]] takes a cycle time)" if cycle else
                           " (a [route] is one move; give [[moves]] for a cycle)"))
    if cycle:
        for key, why in (("tf", "each [[moves]] table gives its own tf" if kind == "evaluate" else
                          "use trajectory.cycle_time" if kind == "energy" else "the search chooses each move's tf"),
                         ("index_m", "each [[moves]] table gives its own index_m" if kind == "evaluate" else
                          "the search chooses each move's index_m")):
            t.reject(key, f"not used by a cycle of [[moves]] ({why})")
        if kind == "energy" and cycle_time is None:
            raise ConfigError("trajectory.cycle_time: missing (required for kind = \"energy\" over [[moves]]: "
                              "the cycle's motion time, dwells excluded)")
    profile = t.string("profile", "octic", PROFILES + (OPTIMAL,))
    samples = t.number("samples", 1001, integer=True, ge=3, le=SAMPLES_MAX)
    precision = t.string("precision", "float64", ("float64", "float32"))
    evaluator = t.string("evaluator", "default", ("default", "direct", "path"))
    tf = t.number("tf", None, allow_none=True, ge=TF_MIN, le=TF_MAX)
    shape_name = SHAPE_NAMES[profile]
    for other in ("index_m", "cruise_ratio"):
        if other != shape_name:
            t.reject(other, f"not used by profile = \"{profile}\"" +
                     (f" (its shape parameter is {shape_name})" if shape_name else " (it has no shape parameter)"))
    shape = None
    if profile == "octic":
        shape = t.number("index_m", None, allow_none=True)
        if shape is not None and not (INDEX_M_MIN - 1e-12 <= shape <= INDEX_M_MAX + 1e-12):
            raise ConfigError(f"trajectory.index_m: must lie in [35/24, 35/16] = "
                              f"[{INDEX_M_MIN:.6f}, {INDEX_M_MAX:.6f}], got {shape}")
    elif profile == "trapezoid":
        shape = t.number("cruise_ratio", DEFAULT_CRUISE_RATIO, gt=1.0, le=2.0)
    t.finish(("index_m", "cruise_ratio") if shape_name is None else ())
    if profile == OPTIMAL:
        t.finish()
        return _optimal_trajectory(t, kind, cycle, samples, tf, precision, evaluator, cycle_time)
    # Which of shape and tf each kind needs, and which it chooses itself (written once for every kind).
    if kind in OCTIC_KINDS and profile != "octic":
        raise ConfigError(f"trajectory.profile: kind = \"{kind}\" searches the octic profile's index_m, "
                          f"got {profile!r}")
    if kind in OCTIC_KINDS and shape is not None:
        where = "the grid is [sweep] index_m" if kind == "sweep" else "the search chooses it"
        raise ConfigError(f"trajectory.index_m: not used by kind = \"{kind}\" ({where})")
    if cycle:
        if profile != "octic":
            raise ConfigError(f"trajectory.profile: a cycle of [[moves]] uses the octic profile, got {profile!r}")
        return TrajectorySpec(profile, samples, None, None, precision, evaluator, cycle_time)
    if kind == "evaluate" and profile == "octic" and shape is None:
        raise ConfigError("trajectory.index_m: missing (required for kind = \"evaluate\")")
    if kind in ("evaluate", "energy", "exhaustive") and tf is None:
        raise ConfigError(f"trajectory.tf: missing (required for kind = \"{kind}\": the travel time)")
    if kind == "sweep" and tf is not None:
        raise ConfigError("trajectory.tf: not used by kind = \"sweep\" (the grid is [sweep] tf)")
    return TrajectorySpec(profile, samples, shape, tf, precision, evaluator)


def _optimal_trajectory(t: Table, kind: str, cycle: bool, samples, tf, precision, evaluator,
                        cycle_time=None) -> TrajectorySpec:
    """profile = "optimal": the best time scaling of the path (trajax.timing) for kind = "energy" (at tf; a
    cycle: at its motion time) or "time"; no shape parameter, and the direct evaluator checks the answer at
    ``samples`` times."""
    if kind not in OPTIMAL_KINDS:
        raise ConfigError(f"trajectory.profile: \"optimal\" is the best timing of the path for kind = \"energy\" "
                          f"or \"time\", not kind = \"{kind}\"")
    if cycle:  # tf was refused with the cycle's reason; the motion time is cycle_time
        if evaluator != "default" or precision != "float64":
            raise ConfigError("trajectory.evaluator: not used by profile = \"optimal\"" if evaluator != "default"
                              else "trajectory.precision: a cycle runs in float64")
        return TrajectorySpec(OPTIMAL, samples, None, None, precision, evaluator, cycle_time)
    if evaluator != "default":
        raise ConfigError("trajectory.evaluator: not used by profile = \"optimal\" (its answer is a cone "
                          "program's, checked by the direct evaluator)")
    if precision != "float64":
        raise ConfigError("trajectory.precision: profile = \"optimal\" runs in float64 (the cone program is "
                          "solved on the CPU in double precision)")
    if kind == "energy" and tf is None:
        raise ConfigError("trajectory.tf: missing (required for kind = \"energy\": the motion ends by tf)")
    if kind == "time" and tf is not None:
        raise ConfigError("trajectory.tf: not used by kind = \"time\" with profile = \"optimal\" (the least "
                          "time is solved for, without a bracket)")
    return TrajectorySpec(OPTIMAL, samples, None, tf, precision, evaluator)


class OptimalSpec(NamedTuple):
    """[optimal]: the cone program of the best timing (profile = "optimal", and the comparison every octic
    energy or time answer reports)."""

    intervals: int  # K grid intervals in the path parameter
    path_jerk_max: float | None  # bound on |d s_ddot / ds| (1/s^2); None: no smoothness bound
    scp_iterations: int  # sequential convex programming's cap (viscous friction only)
    joint_jerk_max: tuple | None = None  # limits on |d^3 q_i / dt^3| [n] rad/s^3; None: none

    def to_json(self) -> dict:
        return self._asdict()


def _optimal(data, robot, *, cycle: bool = False, energy: str = "thesis") -> OptimalSpec:
    t = Table(data, "optimal")
    intervals = t.number("intervals", 1000, integer=True, ge=2, le=MAX_INTERVALS)
    jerk = t.number("path_jerk_max", None, allow_none=True, gt=0.0)
    scp = t.number("scp_iterations", 30, integer=True, ge=1, le=1000)
    joint_jerk = None
    if t.has("joint_jerk_max"):
        n = robot.n_joints
        value = t.raw("joint_jerk_max")
        if isinstance(value, (int, float)) and not isinstance(value, bool):  # one limit for every joint
            joint_jerk = np.full(n, t.number("joint_jerk_max", gt=0.0, le=1e12), float)
        else:
            joint_jerk = t.vector("joint_jerk_max", n)
        if not np.all(joint_jerk > 0.0):
            raise ConfigError(f"optimal.joint_jerk_max: every limit must be > 0 rad/s^3, got {value!r}")
        viscous = robot.viscous is not None and bool(np.any(np.asarray(robot.viscous) != 0.0))
        for refused, why in (
                (jerk is not None, "not with optimal.path_jerk_max (the joint-jerk timing has a continuous path "
                                   "acceleration of its own)"),
                (cycle, "a work cycle's moves are timed without joint-jerk limits"),
                (energy == "electrical", "the joint-jerk timing minimises time or the thesis energy, not the "
                                         "electrical energy"),
                (viscous, "the joint-jerk timing does not model viscous friction in the drives")):
            if refused:
                t.reject("joint_jerk_max", why)
        joint_jerk = tuple(float(v) for v in joint_jerk)
        if intervals < 3:
            raise ConfigError(f"optimal.intervals: joint-jerk limits need 3 or more intervals, got {intervals}")
    t.finish()
    return OptimalSpec(intervals, jerk, scp, joint_jerk)


def _time(t: Table, tf: float | None) -> TimeSpec:
    method = t.string("method", "ga-bisection", ("ga-bisection", "exact"))
    tf_hi = tf if tf is not None else 1.0
    where_hi = f"tf_hi = trajectory.tf = {tf_hi:g} s" if tf is not None else f"tf_hi = {tf_hi:g} s (the default)"
    if t.has("tf_lo"):
        tf_lo = t.number("tf_lo", ge=TF_MIN, le=TF_MAX)
        if tf_lo >= tf_hi:
            raise ConfigError(f"objective.tf_lo: must be < {where_hi}, got {tf_lo}")
    else:
        tf_lo = t.number("tf_lo", 0.2)
        if tf_lo >= tf_hi:
            raise ConfigError(f"objective.tf_lo: the default tf_lo = {tf_lo:g} s is not below {where_hi}; "
                              f"set objective.tf_lo to a lower bound below {tf_hi:g} s (e.g. {tf_hi / 2:g})")
    tol_tf = t.number("tol_tf", 1e-3, gt=0.0)
    tol_r = t.number("tol_r", 1e-3, gt=0.0)
    max_steps = t.number("max_steps", 40, integer=True, ge=1)
    tf_max_cap = t.number("tf_max_cap", 60.0, ge=TF_MIN, le=TF_MAX)
    if tf_max_cap < tf_hi:
        raise ConfigError(f"objective.tf_max_cap: must be >= {where_hi}, got {tf_max_cap}")
    generations = t.number("generations", 20, integer=True, ge=1)
    certify = t.boolean("certify", False)
    best = t.boolean("best_timing", True)
    return TimeSpec(method, tf_hi, tf_lo, tol_tf, tol_r, max_steps, tf_max_cap, generations, certify, best)


def _objective(t: Table, kind: str, traj: TrajectorySpec) -> ObjectiveSpec:
    if traj.profile == OPTIMAL:
        return _optimal_objective(t, kind)
    if kind == "energy":
        spec = EnergySpec(t.string("method", "ga", ("ga", "exact")), t.boolean("certify", False),
                          t.string("energy", "thesis", ("thesis", "electrical")), t.boolean("best_timing", True))
    elif kind == "time":
        spec = _time(t, traj.tf)
    elif kind == "exhaustive":
        spec = ExhaustiveSpec(t.string("target", "energy", ("energy", "ratio")),
                              t.number("step", 1e-6, gt=0.0, le=INDEX_M_MAX - INDEX_M_MIN),
                              t.number("chunk", None, integer=True, ge=1, allow_none=True))
    else:
        spec = EvaluateSpec()
    for key in t.data:
        if key not in t.used and key != "kind":
            users = [k for k, keys in KIND_KEYS.items() if key in keys]
            if users:
                raise ConfigError(f"objective.{key}: not used by kind = \"{kind}\" (a key of kind = "
                                  f"{' / '.join(repr(u) for u in users)})")
    t.finish([k for keys in KIND_KEYS.values() for k in keys])
    return spec


def _optimal_objective(t: Table, kind: str) -> ObjectiveSpec:
    """[objective] of profile = "optimal": the energy model for kind = "energy"; the octic searches' keys are
    refused (the cone program is not a search)."""
    for key in KIND_KEYS[kind]:
        if key != "energy":
            t.reject(key, "not used by profile = \"optimal\" (a key of the octic search)")
    if kind == "energy":
        spec = EnergySpec("optimal", False, t.string("energy", "thesis", ("thesis", "electrical")), False)
    else:
        spec = OptimalTimeSpec()
    t.finish([k for keys in KIND_KEYS.values() for k in keys])
    return spec


def _ga(data, kind: str, generations: int | None, *, elitism_default: int = 0) -> GASpec:
    """[ga] -> GASpec. Types are checked here, ranges by the library's ``validate_ga_config`` (one check).
    elitism_default: 0 (the thesis's GA) for one move; a cycle's GA keeps ``CYCLE_ELITES`` by default."""
    t = Table(data, "ga")
    population = t.number("population", 100, integer=True)
    bits = t.number("bits", 20, integer=True)
    mutation_bits = t.number("mutation_bits", int(round(0.0025 * population * bits)), integer=True)
    tol = t.number("tol", 1e-6)
    if kind == "time":
        t.reject("max_generations", "not used by kind = \"time\" (the GA's generations per bisection step are "
                                    "objective.generations)")
        max_generations = generations
    else:
        max_generations = t.number("max_generations", 200, integer=True)
    seed = t.number("seed", 0, integer=True, ge=0)
    elitism = t.number("elitism", elitism_default, integer=True)
    converge_count = t.number("converge_count", min(96, population), integer=True)
    t.finish(("max_generations",))
    cfg = GAConfig(population=population, bits=bits, mutation_bits=mutation_bits, tol=tol,
                   max_generations=max_generations, elitism=elitism, converge_count=converge_count,
                   lo=INDEX_M_MIN, hi=INDEX_M_MAX)
    try:
        validate_ga_config(cfg)
    except ValueError as exc:  # the library's words name the field: "ga.bits: must be in 2..30, got 31"
        msg = str(exc)
        raise ConfigError(msg if msg.startswith("ga") else f"ga: {msg}") from None
    return GASpec(cfg, seed)


def _polish(data) -> PolishSpec:
    t = Table(data, "polish")
    steps = t.number("steps", 50, integer=True, ge=0)
    t.finish()
    return PolishSpec(steps)


DEFAULT_SWEEP_CHUNK = 65536
MAX_SWEEP_POINTS = 10**9  # a bigger grid needs --force
INDEX_M_SLACK = 1e-12


def _axis(table: Table, name: str) -> Axis:
    """Parse {start, stop, num | step}; errors name sweep.<name>.<key>."""
    t = table.table(name)
    if not t.data:
        raise ConfigError(f"sweep.{name}: missing (required: {{ start = ..., stop = ..., num = ... }})")
    start = t.number("start")
    stop = t.number("stop")
    has_num, has_step = t.has("num"), t.has("step")
    if has_num == has_step:
        raise ConfigError(f"sweep.{name}: give exactly one of num or step")
    if stop < start:
        raise ConfigError(f"sweep.{name}.stop: must be >= start (inverted range {start} > {stop})")
    if has_num:
        num = t.number("num", integer=True)
        if num < 1:
            raise ConfigError(f"sweep.{name}.num: must be >= 1, got {num}")
        if num > 1 and stop == start:
            raise ConfigError(f"sweep.{name}: empty range (start == stop = {start}) with num = {num}; "
                              "use num = 1 for a single value")
        step = None
    else:
        step = t.number("step", gt=0.0)
        if stop == start:
            raise ConfigError(f"sweep.{name}: empty range (start == stop = {start}); use num = 1 for a single "
                              "value")
        span = (stop - start) / step
        if span > 1e15:
            raise ConfigError(f"sweep.{name}.step: {step} gives more than 10^15 points")
        num = int(math.floor(span * (1.0 + 1e-12))) + 1  # stop counts when it is on the step grid
    t.finish()
    return Axis(start, stop, num, step)


def parse_sweep(table_data, force: bool = False) -> SweepSpec:
    """Validate the raw [sweep] table. Raises ConfigError naming the key."""
    if table_data is None:
        raise ConfigError("sweep: missing table (required for kind = \"sweep\")")
    table = Table(table_data, "sweep")
    m_axis = _axis(table, "index_m")
    t_axis = _axis(table, "tf")
    chunk = table.number("chunk", DEFAULT_SWEEP_CHUNK, integer=True)
    if chunk < 1:
        raise ConfigError(f"sweep.chunk: must be >= 1, got {chunk}")
    part_timeout = table.number("part_timeout_s", 3600.0, gt=0.0)
    table.finish()
    for key, v in (("start", m_axis.start), ("stop", m_axis.stop)):
        if not INDEX_M_MIN - INDEX_M_SLACK <= v <= INDEX_M_MAX + INDEX_M_SLACK:
            raise ConfigError(f"sweep.index_m.{key}: must lie in [35/24, 35/16] = [{INDEX_M_MIN:.12f}, "
                              f"{INDEX_M_MAX:.12f}], got {v}")
    for key, v in (("start", t_axis.start), ("stop", t_axis.stop)):
        if not TF_MIN <= v <= TF_MAX:
            raise ConfigError(f"sweep.tf.{key}: must lie in [{TF_MIN:g}, {TF_MAX:g}] s, got {v}")
    n_points = m_axis.n * t_axis.n
    if n_points > MAX_SWEEP_POINTS and not force:
        raise ConfigError(f"sweep: the grid has {m_axis.n} x {t_axis.n} = {n_points:.3g} points, over 10^9; "
                          "check sweep.index_m / sweep.tf or pass --force")
    index_m = np.clip(m_axis.values(), INDEX_M_MIN, INDEX_M_MAX)  # the slack never leaves the valid range
    return SweepSpec(SweepGrid(index_m, t_axis.values()), chunk, part_timeout, (m_axis, t_axis))


def parse_config(text: str, name: str = "default", base_dir: Path | None = None, *,
                 force: bool = False, path: str | Path | None = None) -> RunConfig:
    """Parse and validate a run config (TOML text); ``force``: allow sweeps over 10^9 points; ``path``: the
    file it was read from (named by a syntax error)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        where = f"{str(path)!r} is " if path is not None else ""
        raise ConfigError(f"config: {where}not valid TOML: {exc}") from None
    for key in data:
        if key not in TOP_TABLES:
            near = difflib.get_close_matches(key, TOP_TABLES, n=1, cutoff=0.6)
            raise ConfigError(f"{key}: unknown table (expected {', '.join(TOP_TABLES)})"
                              + (f"; did you mean [{near[0]}]?" if near else ""))
    base_dir = base_dir or Path.cwd()
    objective = Table(data.get("objective"), "objective")
    kind = objective.string("kind", "evaluate", KINDS)
    for table in ("ga", "sweep", "polish", "optimal"):
        if data.get(table) is not None and table not in KIND_TABLES[kind]:
            raise ConfigError(f"{table}: this table is not used by kind = \"{kind}\"")

    robot_t = Table(data.get("robot"), "robot")
    robot_model = robot_t.string("model", "thesis")
    urdf = robot_model.lower().endswith(".urdf")
    urdf_options = {}
    for key in ("base_link", "tip_link"):
        if robot_t.has(key):
            if not urdf:
                robot_t.reject(key, "only a URDF robot has links to choose")
            urdf_options[key] = robot_t.string(key)
    if robot_t.has("limits"):
        if not urdf:
            robot_t.reject("limits", "only a URDF robot takes limits here (a robot TOML gives them per joint)")
        urdf_options["limits"] = _limits(robot_t.raw("limits"))
    robot_t.finish()
    # the library's field names the [robot] key (tip_link, limits, ...); a robot file's own faults name model
    with config_key("robot", default="model"):
        try:
            robot, warnings = load_robot_with_warnings(robot_model, relative_to=base_dir, **urdf_options)
        except UnicodeDecodeError as exc:
            raise ConfigError(f"robot.model: {robot_model!r} is not UTF-8 text ({exc.reason} at byte "
                              f"{exc.start})") from None
    if data.get("moves") is not None:
        return _cycle_config(data, objective, kind, text, name, base_dir, robot_model, robot, warnings)
    route = _route(data.get("route"), robot.n_joints, robot)
    traj = _trajectory(data.get("trajectory"), kind)
    spec = _objective(objective, kind, traj)
    if kind == "sweep":
        spec = parse_sweep(data.get("sweep"), force=force)
    ga = polish = optimal = None
    if kind in OPTIMAL_KINDS:
        optimal = _optimal(data.get("optimal"), robot, energy=getattr(spec, "energy", "thesis"))
    if traj.profile == OPTIMAL:
        for table in ("ga", "polish"):
            if data.get(table) is not None:
                raise ConfigError(f"{table}: this table is not used by profile = \"optimal\" (no GA: a cone program)")
    elif kind in ("energy", "time"):
        ga = _ga(data.get("ga"), kind, spec.generations if kind == "time" else None)
        polish = _polish(data.get("polish"))
    return RunConfig(name=name, source=text, base_dir=base_dir, robot_model=robot_model, robot=robot,
                     route=route, trajectory=traj, kind=kind, objective=spec, ga=ga, polish=polish,
                     robot_warnings=tuple(warnings), output=_output(data.get("output"), kind),
                     optimal=optimal)


def _cycle_config(data, objective: Table, kind: str, text, name, base_dir, robot_model, robot, warnings):
    """A config with [[moves]] (``trajax.app.cycle_config``) instead of [route]."""
    if data.get("route") is not None:
        raise ConfigError("route: give either [route] (one move) or [[moves]] (a cycle), not both")
    moves = parse_moves(data["moves"], robot.n_joints, kind)
    traj = _trajectory(data.get("trajectory"), kind, cycle=True)
    if traj.profile == OPTIMAL:
        for key in ("method", "t_steps", "index_m_num", "best_timing"):
            objective.reject(key, "not used by profile = \"optimal\" (a key of the octic cycle's search)")
        for table in ("ga", "polish"):
            if data.get(table) is not None:
                raise ConfigError(f"{table}: this table is not used by profile = \"optimal\" (no GA: a cone program)")
        objective.finish()
        return RunConfig(name=name, source=text, base_dir=base_dir, robot_model=robot_model, robot=robot,
                         route=None, trajectory=traj, kind=kind,
                         objective=OptimalTimeSpec() if kind == "time" else EnergySpec("optimal", False, "thesis", False),
                         robot_warnings=tuple(warnings), moves=moves, cycle=None,
                         output=_output(data.get("output"), kind),
                         optimal=_optimal(data.get("optimal"), robot, cycle=True))
    cyc = parse_cycle_objective(objective, data.get("sweep"), kind)
    spec = _time(objective, None) if kind == "time" else cyc
    # the best timing of the cycle's moves beside the octic answer ([optimal]; best_timing = false: none)
    best = spec.best_timing if kind == "time" else objective.boolean("best_timing", True) if kind == "energy" else False
    optimal = _optimal(data.get("optimal"), robot, cycle=True) if kind in OPTIMAL_KINDS else None
    objective.finish(("method", "t_steps", "index_m_num"))
    ga = polish = None
    if kind in ("energy", "time"):
        ga = _ga(data.get("ga"), kind, spec.generations if kind == "time" else None, elitism_default=CYCLE_ELITES)
        polish = _polish(data.get("polish"))
    return RunConfig(name=name, source=text, base_dir=base_dir, robot_model=robot_model, robot=robot, route=None,
                     trajectory=traj, kind=kind, objective=spec, ga=ga, polish=polish,
                     robot_warnings=tuple(warnings), moves=moves, cycle=cyc,
                     output=_output(data.get("output"), kind), optimal=optimal if best else None)


def load_config(path: str | Path | None, *, force: bool = False) -> RunConfig:
    """Read a config file (or the embedded default when ``path`` is None)."""
    if path is None:
        return parse_config(DEFAULT_CONFIG, "default", Path.cwd())
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"config: {str(path)!r} is a folder, not a config file")
    if not path.is_file():
        raise ConfigError(f"config: no such file {str(path)!r}")
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ConfigError(f"config: {str(path)!r} cannot be read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"config: {str(path)!r} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return parse_config(text, path.stem, path.resolve().parent, force=force, path=path)
