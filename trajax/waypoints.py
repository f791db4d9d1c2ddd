"""Paths through waypoints without stopping: a Cartesian polyline with blended corners, and the natural cubic
spline that joins joint-space waypoints (one move, timed from rest to rest like a line).

Cartesian waypoints (``make_waypoint_route``). Points P_0 .. P_{W-1} (world, m), segment directions
u_i = (P_{i+1} - P_i) / L_i. Each inner point P_j gets a blend of radius r_j: the straight segments stop at
A_j = P_j - r_j u_{j-1} and restart at B_j = P_j + r_j u_j, and between them runs the quintic Bezier curve
with the control points (h_j in (0, 1/2], the spacing)

    b_0 = P_j - r_j u_{j-1},  b_1 = P_j - (1 - h_j) r_j u_{j-1},  b_2 = P_j - (1 - 2 h_j) r_j u_{j-1},
    b_3 = P_j + (1 - 2 h_j) r_j u_j,  b_4 = P_j + (1 - h_j) r_j u_j,  b_5 = P_j + r_j u_j,

in u = (s - s_A) / l_j with the parameter length l_j = 5 h_j r_j. Why it is C2 in the path parameter s:
b'(0) = 5 (b_1 - b_0) = 5 h_j r_j u_{j-1}, so dp/ds = b'(u) / l_j = u_{j-1}, the unit tangent of the straight
part (whose s is arc length); b''(0) = 20 (b_2 - 2 b_1 + b_0) = 0 because b_0, b_1, b_2 are evenly spaced on
one line, so d2p/ds2 = 0 = the straight part's, and the curvature |p' x p''| / |p'|^3 is 0 on both sides;
the same holds at u = 1 with u_j. Position, tangent and curvature are therefore continuous (the third
derivative jumps: a blend continuous in it too would need a septic). Every control point lies on the two
segments within r_j of P_j and the curve lies in their convex hull, so the tool stays inside the ball of
radius r_j about the corner. The spacing is free: h_j is the one of 81 in [0.1, 0.5] that gives the least
peak curvature (``blend_spacing``; it depends on the corner's angle alone: about 0.33 at 30 deg, 0.3 at
90 deg, 0.2 at 135 deg, with a peak curvature 1.2 to 1.4 times that of the circular arc tangent at A_j and
B_j, and |dp/ds| within [1, 1.15] at 90 deg); collinear segments take h = 2/5, for which the control points
are evenly spaced, the blend is the straight line itself and s is exactly arc length. A radius must be > 0
(0 is a stop: it belongs in a cycle of moves) and <= half of each neighbouring segment (neighbouring blends
never overlap).

Every piece (straight or blend) is stored as a polynomial of degree 5 in the local parameter t = s - s_k
(power basis, m): p(s) = sum_m c_km t^m. The piece is found by ``searchsorted`` on the knots (an integer,
constant between knots), so p(s) is a polynomial of s that autodiff differentiates to any order.

Orientation: one rotation for the whole path (fixed, returned exactly), or one per point interpolated by a
natural cubic spline through the unit quaternions q_i (signs aligned, q_i . q_{i+1} >= 0) at the knots S_i
(the ends, and the middle of each blend: the place nearest its point), normalised: R(s) is the rotation of
the unnormalised quaternion q(s) (R = the homogeneous quaternion matrix / |q|^2). q(s) is C2 in s, so the angular velocity and acceleration are continuous everywhere (at a blend and at
the orientation knots alike); R(S_i) = R_i exactly (to rounding).

Joint-space waypoints (``natural_cubic``): q_0 .. q_{K-1} [n] at the chord-length knots sigma_k =
sum_{i<k} |q_{i+1} - q_i| / sum_i |q_{i+1} - q_i| in [0, 1] (Euclidean in rad), joined by the natural cubic
spline (C2, q'' = 0 at both ends). Why: among every C2 interpolant the natural cubic spline minimises
int |q''|^2 ds (the least bending), its q''' is piecewise constant (the seam's third derivative in closed form),
and two points give the joint-space line itself; chord length makes |q'| roughly uniform, where a uniform
parameter overshoots around unequal gaps. The rest at the ends comes from the time profile (s' = 0), so no
end slope needs to be imposed.

Units: m, rad; the Cartesian path parameter is in m, the joint spline's is dimensionless ([0, 1]).
"""

from __future__ import annotations

import dataclasses
from math import comb

import jax
import jax.numpy as jnp
import numpy as np

from trajax.errors import RouteError

# The candidate spacings h / r of the blend's control points (see above), and the curve parameters u at which
# each candidate's curvature is sampled.
_SPACINGS = np.linspace(0.1, 0.5, 81)
_U = np.linspace(0.0, 1.0, 401)
MIN_SEGMENT = 1e-9  # m: consecutive points closer than this are the same point
# |u_in + u_out| below this: the path turns back on itself (the blend's speed would vanish at its middle).
REVERSAL_TOL = 1e-6


def _bezier_to_power(ctrl: np.ndarray, span: float) -> np.ndarray:
    """Power-basis coefficients [6, 3] in t in [0, span] of the quintic Bezier curve with control points
    ctrl [6, 3] in u = t / span: a_m = C(5, m) sum_k (-1)^(m-k) C(m, k) b_k, c_m = a_m / span^m."""
    out = np.zeros((6, 3))
    for m in range(6):
        a = sum((-1) ** (m - k) * comb(m, k) * ctrl[k] for k in range(m + 1)) * comb(5, m)
        out[m] = a / span**m
    return out


def blend_control(u_in, u_out, h) -> np.ndarray:
    """The blend's control points [6, 3] about the corner (at the origin) in units of the radius, for the unit
    directions u_in, u_out [3] and the spacing h (in units of r): -1, -1 + h, -1 + 2 h along -u_in and
    1 - 2 h, 1 - h, 1 along u_out."""
    return np.array([c * leg for c, leg in zip((-1.0, -1.0 + h, -1.0 + 2 * h, 1.0 - 2 * h, 1.0 - h, 1.0),
                                               (u_in, u_in, u_in, u_out, u_out, u_out))])


def blend_spacing(u_in, u_out) -> float:
    """The spacing h / r in [0.1, 0.5] of the blend's control points that gives the least peak curvature
    (r max_u kappa(u), sampled at 401 u), among 81 candidates: it depends on the corner's angle alone."""
    if np.linalg.norm(np.asarray(u_in, float) - np.asarray(u_out, float)) < 1e-12:
        return 0.4  # collinear: evenly spaced control points, the line itself at unit speed
    u = _U[:, None]
    best, best_h = np.inf, 0.4
    for h in _SPACINGS:
        b = blend_control(np.asarray(u_in, float), np.asarray(u_out, float), h)
        d1 = sum(5 * comb(4, k) * (b[k + 1] - b[k]) * u**k * (1 - u) ** (4 - k) for k in range(5))
        d2 = sum(20 * comb(3, k) * (b[k + 2] - 2 * b[k + 1] + b[k]) * u**k * (1 - u) ** (3 - k) for k in range(4))
        kappa = np.linalg.norm(np.cross(d1, d2), axis=1) / np.linalg.norm(d1, axis=1) ** 3
        if kappa.max() < best - 1e-12:
            best, best_h = kappa.max(), float(h)
    return best_h


def _piece_eval(knots, coeffs, s):
    """sum_m c_km (s - knots_k)^m of the piece k holding s (Horner): coeffs [P, D, ...] -> [...]."""
    k = jnp.clip(jnp.searchsorted(knots, s, side="right") - 1, 0, coeffs.shape[0] - 1)
    t = s - knots[k]
    c = coeffs[k]
    out = c[-1]
    for m in range(c.shape[0] - 2, -1, -1):
        out = out * t + c[m]
    return out


def quaternion_from_matrix(r) -> np.ndarray:
    """The unit quaternion (w, x, y, z), w >= 0, of a rotation matrix [3, 3] (numpy, Shepperd's method)."""
    r = np.asarray(r, float)
    tr = np.trace(r)
    i = int(np.argmax([tr, r[0, 0], r[1, 1], r[2, 2]]))
    if i == 0:
        w = np.sqrt(1.0 + tr) / 2.0
        q = np.array([w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)])
    else:
        a = i - 1
        b, c = [(1, 2), (2, 0), (0, 1)][a]
        v = np.zeros(3)
        v[a] = np.sqrt(max(1.0 + 2 * r[a, a] - tr, 0.0)) / 2.0
        v[b] = (r[b, a] + r[a, b]) / (4 * v[a])
        v[c] = (r[c, a] + r[a, c]) / (4 * v[a])
        q = np.array([(r[c, b] - r[b, c]) / (4 * v[a]), *v])
    q = q / np.linalg.norm(q)
    return -q if q[0] < 0 else q


def quaternion_matrix(q):
    """The rotation [3, 3] of a nonzero, not necessarily unit, quaternion q = (w, x, y, z) [4]: the
    homogeneous form divided by |q|^2 (no square root: smooth in q wherever q != 0)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    n = w * w + x * x + y * y + z * z
    rows = [[w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]]
    return jnp.stack([jnp.stack(r) for r in rows]) / n


def natural_cubic(knots, values) -> np.ndarray:
    """The natural cubic spline through values [K, d] at increasing knots [K] (K >= 2): coefficients
    [K - 1, 4, d] of y(s) = sum_m c_km (s - knots_k)^m on each interval (numpy). With M_k = y''(knots_k),
    M_0 = M_{K-1} = 0 and h_{k-1} M_{k-1} + 2 (h_{k-1} + h_k) M_k + h_k M_{k+1} = 6 (delta_k - delta_{k-1})
    for the inner knots (delta_k the slope of interval k): the unique C2 piecewise cubic with y'' = 0 at the
    ends."""
    x = np.asarray(knots, float)
    y = np.asarray(values, float)
    k = x.shape[0]
    h = np.diff(x)
    delta = np.diff(y, axis=0) / h[:, None]
    m = np.zeros_like(y)
    if k > 2:
        a = np.zeros((k - 2, k - 2))
        for i in range(k - 2):
            a[i, i] = 2.0 * (h[i] + h[i + 1])
            if i > 0:
                a[i, i - 1] = h[i]
            if i < k - 3:
                a[i, i + 1] = h[i + 1]
        m[1:-1] = np.linalg.solve(a, 6.0 * (delta[1:] - delta[:-1]))
    c = np.zeros((k - 1, 4, y.shape[1]))
    c[:, 0] = y[:-1]
    c[:, 1] = delta - h[:, None] * (2.0 * m[:-1] + m[1:]) / 6.0
    c[:, 2] = m[:-1] / 2.0
    c[:, 3] = (m[1:] - m[:-1]) / (6.0 * h[:, None])
    return c


def chord_knots(q) -> np.ndarray:
    """The normalised chord-length knots [K] in [0, 1] of joint waypoints q [K, n] (rad)."""
    chords = np.linalg.norm(np.diff(np.asarray(q, float), axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(chords)]) / np.sum(chords)


@dataclasses.dataclass(frozen=True)
class WaypointRoute:
    """A Cartesian path through W >= 3 points with blended corners (see the module docstring).

    Leaves: knots [P + 1] (m, the pieces' path parameters, P = 2 W - 3 pieces alternating straight and blend),
    coeffs [P, 6, 3] (power basis in t = s - knots_k, m), points [W, 3] (world, m), radii [W - 2] (m),
    rotation [3, 3] (the tool orientation at the start), rot_knots [W] (m, S_i: the points' places),
    rot_coeffs [W - 1, 4, 4] (the natural cubic spline of the quaternion). Static: ``turns`` (the orientation
    is interpolated; False: ``rotation`` throughout).
    """

    knots: jax.Array
    coeffs: jax.Array
    points: jax.Array
    radii: jax.Array
    rotation: jax.Array
    rot_knots: jax.Array
    rot_coeffs: jax.Array
    turns: bool = False

    motion = "waypoints"

    @property
    def length(self) -> jax.Array:
        """() the path parameter's range [0, length] (m): the straight parts' lengths plus the blends'
        parameter lengths 5 h_j r_j (the polyline's length where every h_j = 2/5)."""
        return self.knots[-1]

    @property
    def start(self) -> jax.Array:
        return self.points[0]

    @property
    def end(self) -> jax.Array:
        return self.points[-1]

    @property
    def rotation_end(self) -> jax.Array:
        return self.orientation(self.length)

    def point(self, s):
        """Tool point (world, m) at path parameter s: scalar -> [3]."""
        return _piece_eval(self.knots, self.coeffs, s)

    def orientation(self, s):
        """Tool orientation (world) at path parameter s: scalar -> [3, 3]."""
        if not self.turns:
            return self.rotation
        return quaternion_matrix(_piece_eval(self.rot_knots, self.rot_coeffs, s))

    def astype(self, dtype) -> "WaypointRoute":
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), self)


jax.tree_util.register_dataclass(
    WaypointRoute, data_fields=["knots", "coeffs", "points", "radii", "rotation", "rot_knots", "rot_coeffs"],
    meta_fields=["turns"])


def make_waypoint_route(points, blend_radius, rotations) -> WaypointRoute:
    """The blended path through ``points`` [W, 3] (m, W >= 3) with ``blend_radius`` (m: one value, or one per
    inner point [W - 2]) and ``rotations`` ([3, 3]: one tool orientation for the whole path, or [W, 3, 3]: one
    per point). Raises RouteError naming the field (points, blend_radius) for a degenerate path."""
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 3:
        raise RouteError(f"expected three or more points of 3 numbers, got shape {p.shape}", field="points")
    if not np.all(np.isfinite(p)):
        raise RouteError("must be finite", field="points")
    w = p.shape[0]
    seg = np.diff(p, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    if np.any(lengths < MIN_SEGMENT):
        i = int(np.argmax(lengths < MIN_SEGMENT))
        raise RouteError(f"points {i} and {i + 1} (0-based) coincide: a segment of length 0", field="points")
    u = seg / lengths[:, None]
    r = np.broadcast_to(np.asarray(blend_radius, float), (w - 2,)).astype(float) if np.ndim(blend_radius) == 0 \
        else np.asarray(blend_radius, float)
    if r.shape != (w - 2,):
        raise RouteError(f"expected one radius or one per inner point ({w - 2}), got {r.size}", field="blend_radius")
    for j in range(1, w - 1):
        rj = r[j - 1]
        if not np.isfinite(rj) or rj <= 0.0:
            raise RouteError(f"must be > 0 at point {j} (0-based), got {rj}: a radius of 0 stops there, and a stop "
                             "belongs in a cycle of [[moves]]", field="blend_radius")
        half = 0.5 * min(lengths[j - 1], lengths[j])
        if rj > half * (1.0 + 1e-12):
            raise RouteError(f"{rj:g} m at point {j} (0-based) is larger than half the shorter neighbouring segment "
                             f"({half:.6g} m)", field="blend_radius")
        if np.linalg.norm(u[j - 1] + u[j]) < REVERSAL_TOL:
            raise RouteError(f"the path turns back on itself at point {j} (0-based)", field="points")
    rad = np.concatenate([[0.0], r, [0.0]])  # the end points are not blended
    knots, coeffs = [0.0], []
    for i in range(w - 1):
        a = p[i] + rad[i] * u[i]  # the straight part of segment i: a -> b
        line = np.zeros((6, 3))
        line[0], line[1] = a, u[i]
        coeffs.append(line)
        knots.append(knots[-1] + lengths[i] - rad[i] - rad[i + 1])
        if i < w - 2:
            rj = rad[i + 1]
            h = blend_spacing(u[i], u[i + 1])
            coeffs.append(_bezier_to_power(p[i + 1] + rj * blend_control(u[i], u[i + 1], h), 5.0 * h * rj))
            knots.append(knots[-1] + 5.0 * h * rj)
    knots = np.asarray(knots)
    # the points' places: the ends, and the middle of each blend (u = 1/2, nearest its corner)
    s_points = np.concatenate([[0.0], 0.5 * (knots[1:-1:2] + knots[2::2]), [knots[-1]]])
    rots = np.asarray(rotations, float)
    turns = rots.ndim == 3
    if turns and rots.shape != (w, 3, 3):
        raise RouteError(f"expected one orientation or one per point ({w}), got {rots.shape[0]}", field="rpy_deg")
    if turns:
        quats = [quaternion_from_matrix(rots[0])]
        for rr in rots[1:]:
            qq = quaternion_from_matrix(rr)
            quats.append(-qq if qq @ quats[-1] < 0 else qq)
        quats = np.array(quats)
        if np.max(np.abs(quats - quats[0])) < 1e-15:  # every orientation the same: fixed
            turns = False
    start_rot = rots[0] if rots.ndim == 3 else rots
    rot_coeffs = natural_cubic(s_points, quats) if turns else np.zeros((w - 1, 4, 4))
    return WaypointRoute(jnp.asarray(knots), jnp.asarray(np.array(coeffs)), jnp.asarray(p), jnp.asarray(r),
                         jnp.asarray(start_rot), jnp.asarray(s_points), jnp.asarray(rot_coeffs), bool(turns))


def polyline_places(route: WaypointRoute) -> np.ndarray:
    """S_i [W] (m): the path parameter at each point's place (the blend's middle at an inner point)."""
    return np.asarray(route.rot_knots)


def blend_spans(route: WaypointRoute) -> np.ndarray:
    """[W - 2, 2] (m): the path parameters where each blend starts and ends."""
    k = np.asarray(route.knots)
    return np.stack([k[1:-1:2], k[2::2]], axis=1)
