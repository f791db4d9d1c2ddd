"""Straight Cartesian route with a fixed or interpolated tool orientation (thesis section 2.3.1, eq. 2.28–2.32).

Route kinds: ``Route`` (this module: a line, with or without a turn) and ``trajax.waypoints.WaypointRoute`` (a
polyline with blended corners). ``point(route, s)`` and ``orientation(route, s)`` serve both (dispatched on
the route's type, static under ``jit``); every kind has ``start``, ``end``, ``rotation`` (at the start),
``rotation_end`` and ``length``.

Frames: ``start`` and ``end`` are tool-point positions in the world frame (m); the robot's base frame {0} sits
at ``robot.base_xyz`` in the world, unrotated. The tool orientation ``rotation`` is the rotation of frame {6}
relative to {0}, built from ``rpy_deg = [roll, pitch, yaw]`` as R = Rz(yaw) Ry(pitch) Rx(roll) (the URDF
convention). The path parameter s in [0, L] is arc length (m): p(s) = start + s (end - start) / L (eq. 2.28).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from trajax.errors import RouteError


def _cos_sin_deg(angle_deg: float) -> tuple[float, float]:
    """cos and sin of an angle in degrees, exact at multiples of 90 deg.

    sin(pi) = 1.2e-16 in floating point would tilt a tool that points straight down by 1e-16 rad, enough to
    turn the exact wrist singularity of an axis-aligned route (route 2) into a near miss with spurious
    joint-4 rates; the exact values keep the symmetric case symmetric.
    """
    q, r = divmod(float(angle_deg), 90.0)
    if r == 0.0:
        return [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][int(q) % 4]
    rad = math.radians(angle_deg)
    return math.cos(rad), math.sin(rad)


def rpy_to_matrix(rpy_deg) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) from [roll, pitch, yaw] in degrees. Returns [3, 3] float64."""
    (cr, sr), (cp, sp), (cy, sy) = (_cos_sin_deg(a) for a in rpy_deg)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]], float)
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]], float)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]], float)
    return rz @ ry @ rx


@dataclasses.dataclass(frozen=True)
class Route:
    """A straight segment of the tool point, with a fixed or an interpolated tool orientation.

    Leaves: start [3], end [3] (world, m); rotation [3, 3] (the tool frame in the world at the start);
    turn [3] rad, the rotation vector log(R_start^T R_end) in the start tool frame (zero when fixed).
    Static: ``motion``: "line" (fixed orientation: the thesis's routes) or "turn" (an interpolated
    orientation, with or without a moving tool point; one compiled program serves both).

    The path parameter s runs over [0, length] with sigma = s / length in [0, 1]: length = L = |end - start|
    (m, arc length) when the tool point moves, and 1 (dimensionless) for a pure reorientation. Position and
    orientation share sigma: p = start + sigma (end - start), R = R_start exp(sigma [turn]x), so along a
    line with a turn s is the tool point's arc length and the angle grows linearly with it.
    """

    start: jax.Array
    end: jax.Array
    rotation: jax.Array
    turn: jax.Array = None
    motion: str = "line"

    def __post_init__(self):
        if self.turn is None:
            object.__setattr__(self, "turn", jnp.zeros(3, jnp.result_type(self.start)))

    @property
    def length(self) -> jax.Array:
        """The path parameter's range: L = |end - start| (m; q_f of the profile), or 1 for a pure turn."""
        travel = jnp.linalg.norm(self.end - self.start)
        if self.motion == "turn":  # a pure reorientation (start = end) runs over [0, 1]
            return jnp.where(travel > 0, travel, jnp.ones_like(travel))
        return travel

    @property
    def rotation_end(self) -> jax.Array:
        return orientation(self, self.length)

    def astype(self, dtype) -> "Route":
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), self)


jax.tree_util.register_dataclass(Route, data_fields=["start", "end", "rotation", "turn"], meta_fields=["motion"])


def _skew(w):
    return jnp.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]], dtype=jnp.result_type(w))


def orientation(route: Route, s):
    """Tool orientation (world) at path parameter s: R_start exp((s / length) [turn]x). s scalar -> [3, 3].

    Rodrigues' formula about the fixed axis turn / |turn|; a "line" route returns ``rotation`` itself. Another
    route kind (``trajax.waypoints.WaypointRoute``) gives its own ``orientation(s)``: the dispatch is on the
    route's Python type, static under ``jit``."""
    if not isinstance(route, Route):
        return route.orientation(s)
    if route.motion == "line":
        return route.rotation
    angle = jnp.linalg.norm(route.turn)  # > 0 for a turning route (make_route guarantees it)
    k = _skew(route.turn / angle)
    phi = (s / route.length) * angle
    return route.rotation @ (jnp.eye(3, dtype=k.dtype) + jnp.sin(phi) * k + (1.0 - jnp.cos(phi)) * (k @ k))


def rotation_log(rotation: np.ndarray) -> np.ndarray:
    """The rotation vector w [3] (rad, |w| <= pi) with exp([w]x) = rotation [3, 3] (numpy, via the unit
    quaternion, accurate near 0 and pi)."""
    r = np.asarray(rotation, float)
    tr = np.trace(r)
    cands = [tr, r[0, 0], r[1, 1], r[2, 2]]
    i = int(np.argmax(cands))
    if i == 0:
        w = np.sqrt(1.0 + tr) / 2.0
        x, y, z = (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)
    else:
        j, k = [(1, 2), (2, 0), (0, 1)][i - 1]
        ii = i - 1
        v = np.zeros(3)
        v[ii] = np.sqrt(max(1.0 + 2 * r[ii, ii] - tr, 0.0)) / 2.0
        w = (r[k, j] - r[j, k]) / (4 * v[ii])
        v[j] = (r[j, ii] + r[ii, j]) / (4 * v[ii])
        v[k] = (r[k, ii] + r[ii, k]) / (4 * v[ii])
        x, y, z = v
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    vec = np.array([x, y, z])
    sin_half = np.linalg.norm(vec)
    if sin_half < 1e-300:
        return np.zeros(3)
    angle = 2.0 * np.arctan2(sin_half, w)
    return vec / sin_half * angle


class Branch(NamedTuple):
    """Inverse-kinematics branch at the route's start (each +1 or -1).

    shoulder = +1: theta_1 nearest atan2(y, x) of the wrist centre (arm in front);
    elbow = +1: elbow above the line from the shoulder to the wrist centre (elbow up);
    wrist = +1: theta_5 >= 0.
    """

    shoulder: int = 1
    elbow: int = 1
    wrist: int = 1


def make_route(start, end, rpy_deg=(180.0, 0.0, 0.0), rpy_deg_end=None) -> Route:
    """Build a Route; raises RouteError (naming the field) for a degenerate segment or non-finite numbers.

    rpy_deg_end: the tool orientation at the end (interpolated along the segment); None keeps rpy_deg. A
    pure reorientation (start = end) needs it."""
    start = np.asarray(start, float)
    end = np.asarray(end, float)
    if start.shape != (3,) or end.shape != (3,):
        raise RouteError("expected 3 numbers each for start and end", field="start" if start.shape != (3,) else "end")
    if not (np.all(np.isfinite(start)) and np.all(np.isfinite(end)) and np.all(np.isfinite(rpy_deg))):
        raise RouteError("start, end and rpy_deg must be finite")
    rot = rpy_to_matrix(rpy_deg)
    turn = np.zeros(3)
    if rpy_deg_end is not None:
        if not np.all(np.isfinite(rpy_deg_end)) or np.shape(rpy_deg_end) != (3,):
            raise RouteError("expected 3 finite numbers", field="rpy_deg_end")
        turn = rotation_log(rot.T @ rpy_to_matrix(rpy_deg_end))
    moves = np.linalg.norm(end - start) >= 1e-9
    turns = np.linalg.norm(turn) >= 1e-9
    if not moves and not turns:
        raise RouteError("must differ from start (zero-length route; give rpy_deg_end for a pure reorientation)",
                         field="end")
    motion = "turn" if turns else "line"
    if not moves:
        end = start.copy()
    return Route(jnp.asarray(start), jnp.asarray(end), jnp.asarray(rot), jnp.asarray(turn), motion)


def point(route: Route, s):
    """Tool-point position (world, m) at path parameter s, eq. 2.28 (s arc length in m on a moving route).
    s scalar -> [3]. Another route kind gives its own ``point(s)`` (static dispatch, as ``orientation``)."""
    if not isinstance(route, Route):
        return route.point(s)
    direction = (route.end - route.start) / route.length
    return route.start + direction * s


# The thesis's case-study routes (Table 6.1) with this project's decisions (docs/method.md):
# route 1's missing end z is 0.5 (a horizontal line like routes 2 and 3), the tool points down.
THESIS_ROUTES = {
    1: ((0.4, 0.0, 0.5), (0.15, 0.0, 0.5)),
    2: ((0.3, 0.2, 0.05), (-0.3, 0.2, 0.05)),
    3: ((0.4, 0.25, 0.5), (-0.4, 0.25, 0.5)),
}
TOOL_DOWN_RPY_DEG = (180.0, 0.0, 0.0)


def thesis_route(number: int) -> Route:
    """Thesis route 1, 2 or 3 (Table 6.1) with the tool pointing down."""
    start, end = THESIS_ROUTES[number]
    return make_route(start, end, TOOL_DOWN_RPY_DEG)
