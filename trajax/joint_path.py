"""The joint path of a move: q(s) and its derivatives with respect to the path parameter s — the seam
between kinematics and dynamics (thesis sections 2.1, 2.3 and 5.2).

A joint path is built once per (robot, route, branch) by one of its sources and then sampled at any sorted
array of path parameters s [N] in [0, length]. The evaluators (``trajax.evaluators.direct``: RNEA at every
sample; ``trajax.evaluators.path_tables``: tables on a grid of nodes) only consume it; neither runs IK.

Sources (each a frozen pytree with a ``sample(s, order)`` method and a ``length``):
  * ``ClosedFormPath``: a straight Cartesian line at a fixed tool orientation through the closed-form
    PUMA-class IK (``trajax.kinematics``); s is arc length in metres. q', q'', q''' by nested forward-mode
    differentiation of the IK (exact, no finite differences).
  * ``NumericalIKPath``: a Cartesian line through a numerical IK for any 6-joint chain (Levenberg-Marquardt
    at the start from a seed, or a multi-start search over seeds spread over the joint ranges that keeps the
    start configuration which follows the route best, ``trajax.compiled.search_start``; Newton continuation
    over the sorted samples, the s-derivatives by the implicit-function theorem on the pose residual,
    autodiff of the FK); s is arc length in metres.
  * ``JointLinePath``: a straight line in joint space q(s) = q0 + s (q1 - q0), s in [0, 1], any n.
  * ``JointSplinePath``: the natural cubic spline through joint waypoints (``trajax.waypoints``), s in [0, 1]
    (chord length), any n; every derivative in closed form.

The Cartesian sources follow any route kind: a line (``trajax.route.Route``) or a blended polyline through
waypoints (``trajax.waypoints.WaypointRoute``), through ``point(route, s)`` and ``orientation(route, s)``.

Sampling is sequential along s (the samples must be sorted ascending, as every time profile of
``trajax.profiles`` gives them): the closed-form source unwraps its theta_4 reference and q along the
samples, and a continuation method follows its previous solution.

Units: radians; the path parameter's unit is the source's (m for Cartesian lines), so q' is rad/m etc.

Everything here is a pure function (traceable, no compiled program of its own; the rule: ``trajax.aot``).
The calls that run it as compiled programs on concrete arrays (a path's samples, the numerical IK's start
search and its checks) are ``trajax.compiled``'s.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

from trajax import small_linalg
from trajax.errors import RouteError
from trajax.kinematics import (Pose, arm_solution, fk, ik, ik_algebraic, link_frames, require_closed_form,
                               resolve_branch, skew, tool_pose, wrap_angle, wrist_line_angle)
from trajax.precision import require_float64
from trajax.robot import Robot
from trajax.route import Branch, Route, orientation, point
from trajax.waypoints import chord_knots, natural_cubic

class PathPoints(NamedTuple):
    """A joint path at N sorted path parameters."""

    s: jax.Array  # [N] path parameter
    q: jax.Array  # [N, n] rad (continuous along s, q[0] in (-pi, pi] for revolute joints)
    dq: jax.Array  # [N, n] dq/ds
    ddq: jax.Array  # [N, n] d2q/ds2
    dddq: Optional[jax.Array]  # [N, n] d3q/ds3 (order 3), else None
    valid: jax.Array  # () bool: every sample solved (reachable, converged, finite)


def _nested_jvp(fn, x, order: int):
    """fn(x) and its first ``order`` derivatives (2 or 3) by nested forward mode; x scalar."""
    one = jnp.ones_like(x)
    f1 = lambda y: jax.jvp(fn, (y,), (one,))
    if order == 2:
        (q, q1), (_, q2) = jax.jvp(f1, (x,), (one,))
        return q, q1, q2, None
    f2 = lambda y: jax.jvp(f1, (y,), (one,))
    (((q, q1), (_, q2)), (_, (_, q3))) = jax.jvp(f2, (x,), (one,))
    return q, q1, q2, q3


def _kinematic(robot: Robot) -> Robot:
    """The robot as a joint path keeps it, for its kinematics only: its drive switch (static) cleared, so
    that the paths of one arm with and without drives share every compiled program that takes a path."""
    return dataclasses.replace(robot, has_drives=False) if robot.has_drives else robot


def _continuous(q):
    """Unwrap q [N, n] along the samples (no 2 pi jumps), then start in (-pi, pi]."""
    q = jnp.unwrap(q, axis=0)
    return q - (q[0] - wrap_angle(q[0]))


class _SourceBase:
    """What every joint-path source shares: its joint count and a cast of every leaf (float32 option)."""

    # Sampling iterates (Newton's method per sample, ``NumericalIKPath``): a one-shot program takes the
    # path's ``trajax.compiled.solve_path`` solution, compiled apart with LLVM's full optimisation, as an
    # argument.
    solves_ik = False

    @property
    def n_joints(self) -> int:
        return self.robot.n_joints

    def astype(self, dtype):
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), self)


class _CartesianLine(_SourceBase):
    """A source along a Cartesian route: the path parameter and the tool point are the route's."""

    @property
    def length(self) -> jax.Array:
        """() the path parameter's range [0, length] (m along a moving route; 1 for a pure turn)."""
        return self.route.length

    def tool_position(self, s) -> jax.Array:
        """Tool point in the world frame at path parameter s (eq. 2.28): scalar -> [3] m."""
        return point(self.route, s)


@dataclasses.dataclass(frozen=True)
class ClosedFormPath(_CartesianLine):
    """A Cartesian line through the closed-form IK. Built by ``closed_form_path``.

    Leaves: the robot and the route. Static: the geometric branch at the route's start; its algebraic IK
    signs (sigma, e: the theta_1 and theta_3 roots) and start theta_4 are resolved inside ``sample`` (a few
    flops), so that the compiled per-trajectory program is the same on one and on several devices.
    """

    robot: Robot
    route: Route
    branch: Branch = Branch()

    def theta4_reference(self, s):
        """Continuous theta_4 reference at sorted arc lengths s [N] (section 5.2).

        phi = atan2(A, B) is theta_4 modulo pi; it is unwrapped with period pi along the samples so that the
        wrist passes theta_5 = 0 by a sign change of theta_5 (theta_4 kept) rather than a 180 deg flip of
        theta_4 and theta_6. Exactly singular samples take the previous sample's value (the thesis's
        theta_4(i) = theta_4(i-1)). Returns (reference [N] rad, reachable () bool).
        """
        robot, route = self.robot, self.route
        alg = self.algebraic_branch()

        def one(si):
            arm = arm_solution(robot, point(route, si), orientation(route, si), alg.sigma, alg.e)
            phi, singular = wrist_line_angle(arm)
            return phi, singular, (arm.rad1 >= 0) & (arm.rad3 >= 0)

        phi, singular, reach = jax.vmap(one)(s)
        idx = jnp.arange(s.shape[0])
        last_valid = jax.lax.cummax(jnp.where(singular, 0, idx), axis=0)
        phi = jnp.where(singular[last_valid], alg.theta4, phi[last_valid])
        phi = jnp.unwrap(phi, period=jnp.pi)
        shift = jnp.pi * jnp.round((alg.theta4 - phi[0]) / jnp.pi)
        return jax.lax.stop_gradient(phi + shift), jnp.all(reach)

    def algebraic_branch(self):
        """The algebraic IK signs (sigma, e) and the DH theta_4 that realise ``branch`` at the start."""
        return resolve_branch(self.robot, self.route.start, self.route.rotation, self.branch)

    def sample(self, s, order: int = 2) -> PathPoints:
        """The path at sorted arc lengths s [N] m; ``order`` (static, 2 or 3) derivatives."""
        ref, reachable = self.theta4_reference(s)
        robot, route = self.robot, self.route
        alg = self.algebraic_branch()

        def one(si, ref_i):
            fn = lambda x: ik_algebraic(robot, point(route, x), orientation(route, x), alg.sigma, alg.e, ref_i)
            return _nested_jvp(fn, si, order)

        q, dq, ddq, dddq = jax.vmap(one)(s, ref)
        return PathPoints(s, _continuous(q), dq, ddq, dddq, reachable)


jax.tree_util.register_dataclass(ClosedFormPath, data_fields=["robot", "route"], meta_fields=["branch"])


def closed_form_path(robot: Robot, route: Route, branch: Branch = Branch()) -> ClosedFormPath:
    """The joint path of ``route`` by the closed-form IK, with the geometric ``branch`` at its start.

    Raises ``NoClosedFormIK`` when the robot's geometry is outside the PUMA class. Works on traced robots and
    routes (inside ``jit``) too.
    """
    require_float64("closed_form_path")
    require_closed_form(robot)
    return ClosedFormPath(_kinematic(robot), route, Branch(*(int(b) for b in branch)))


BRANCHES = tuple(Branch(*b) for b in itertools.product((1, -1), repeat=3))  # the 8 geometric branches


def branch_configurations(robot: Robot, position, rotation):
    """The closed-form IK of one pose (world position [3] m, rotation [3, 3]) on the 8 geometric branches of
    BRANCHES, in that order: [8, 6] rad."""
    return jnp.stack([ik(robot, Pose(position, rotation), b) for b in BRANCHES])


# ----------------------------------------------------------------------------------------------------------
# A straight line in joint space (the point-to-point move of industrial controllers)
# ----------------------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class JointLinePath(_SourceBase):
    """q(s) = q_start + s (q_end - q_start), s in [0, 1] (dimensionless), for any number of joints.

    Leaves: the robot (for the tool position only), q_start [n] rad, q_end [n] rad.
    """

    robot: Robot
    q_start: jax.Array
    q_end: jax.Array

    @property
    def length(self) -> jax.Array:
        """() the path parameter's range [0, 1]."""
        return jnp.ones((), jnp.result_type(self.q_start))

    def tool_position(self, s) -> jax.Array:
        """Tool point in the world frame at s: scalar -> [3] m (forward kinematics of q(s))."""
        return fk(self.robot, self.q_start + s * (self.q_end - self.q_start)).position

    def sample(self, s, order: int = 2) -> PathPoints:
        """The line at s [N]: q' = q_end - q_start, q'' = q''' = 0."""
        step = self.q_end - self.q_start
        q = self.q_start[None, :] + s[:, None] * step[None, :]
        dq = jnp.broadcast_to(step, q.shape)
        zero = jnp.zeros_like(q)
        valid = jnp.all(jnp.isfinite(q))
        return PathPoints(s, q, dq, zero, zero if order >= 3 else None, valid)


jax.tree_util.register_dataclass(JointLinePath, data_fields=["robot", "q_start", "q_end"], meta_fields=[])


def joint_line_path(robot: Robot, q_start, q_end) -> JointLinePath:
    """The joint-space line from q_start [n] to q_end [n] (rad). Raises RouteError on a bad shape."""
    require_float64("joint_line_path")
    q_start = jnp.asarray(q_start, jnp.float64)
    q_end = jnp.asarray(q_end, jnp.float64)
    n = robot.n_joints
    for name, q in (("q_start", q_start), ("q_end", q_end)):
        if q.shape != (n,):
            raise RouteError(f"expected {n} joint angles, got shape {tuple(q.shape)}", field=name)
        if not bool(jnp.all(jnp.isfinite(q))):
            raise RouteError("joint angles must be finite", field=name)
    return JointLinePath(_kinematic(robot), q_start, q_end)


# ----------------------------------------------------------------------------------------------------------
# A spline through joint-space waypoints (``trajax.waypoints.natural_cubic``)
# ----------------------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class JointSplinePath(_SourceBase):
    """The natural cubic spline through joint waypoints at their chord-length knots, s in [0, 1]
    (dimensionless), for any number of joints (``trajax.waypoints``: why this spline). C2 in s; the third
    derivative is constant on each interval. Built by ``joint_spline_path``.

    Leaves: the robot (for the tool position only), knots [K] (0 .. 1), coeffs [K - 1, 4, n] (power basis in
    t = s - knots_k, rad), waypoints [K, n] rad.
    """

    robot: Robot
    knots: jax.Array
    coeffs: jax.Array
    waypoints: jax.Array

    @property
    def length(self) -> jax.Array:
        """() the path parameter's range [0, 1]."""
        return self.knots[-1]

    def _local(self, s):
        k = jnp.clip(jnp.searchsorted(self.knots, s, side="right") - 1, 0, self.coeffs.shape[0] - 1)
        return s - self.knots[k], self.coeffs[k]

    def joint_angles(self, s):
        """q(s) [n] rad at a scalar s."""
        t, c = self._local(s)
        return c[0] + t * (c[1] + t * (c[2] + t * c[3]))

    def tool_position(self, s) -> jax.Array:
        """Tool point in the world frame at s: scalar -> [3] m (forward kinematics of q(s))."""
        return fk(self.robot, self.joint_angles(s)).position

    def sample(self, s, order: int = 2) -> PathPoints:
        """The spline at sorted s [N] to ``order``, in closed form."""
        t, c = jax.vmap(self._local)(s)  # t [N], c [N, 4, n]
        t = t[:, None]
        q = c[:, 0] + t * (c[:, 1] + t * (c[:, 2] + t * c[:, 3]))
        dq = c[:, 1] + t * (2.0 * c[:, 2] + 3.0 * t * c[:, 3])
        ddq = 2.0 * c[:, 2] + 6.0 * t * c[:, 3]
        dddq = 6.0 * c[:, 3] if order >= 3 else None
        return PathPoints(s, q, dq, ddq, dddq, jnp.all(jnp.isfinite(q)))


jax.tree_util.register_dataclass(JointSplinePath, data_fields=["robot", "knots", "coeffs", "waypoints"],
                                 meta_fields=[])


def joint_spline_path(robot: Robot, q_waypoints) -> JointSplinePath:
    """The natural cubic spline through q_waypoints [K, n] rad (K >= 2; two points: the joint-space line) at
    chord-length knots. Raises RouteError (field ``q_deg``) on a bad shape, non-finite angles or two equal
    consecutive waypoints."""
    require_float64("joint_spline_path")
    q = np.asarray(q_waypoints, float)
    n = robot.n_joints
    if q.ndim != 2 or q.shape[1] != n or q.shape[0] < 2:
        raise RouteError(f"expected two or more waypoints of {n} joint angles, got shape {q.shape}", field="q_deg")
    if not np.all(np.isfinite(q)):
        raise RouteError("joint angles must be finite", field="q_deg")
    gaps = np.max(np.abs(np.diff(q, axis=0)), axis=1)
    if np.any(gaps < 1e-9):
        i = int(np.argmax(gaps < 1e-9))
        raise RouteError(f"waypoints {i} and {i + 1} (0-based) are the same configuration", field="q_deg")
    knots = chord_knots(q)
    return JointSplinePath(_kinematic(robot), jnp.asarray(knots), jnp.asarray(natural_cubic(knots, q)),
                           jnp.asarray(q))


# ----------------------------------------------------------------------------------------------------------
# Numerical IK along a Cartesian line (any 6-joint chain)
# ----------------------------------------------------------------------------------------------------------

# Pose residual below which a sample counts as solved (m, and rad-equivalent for the rotation part).
IK_TOLERANCE = 1e-10
# Smallest singular value of the 6 x 6 pose Jacobian below which the path counts as singular (m or rad per
# rad): at 1e-3 a 1 cm/s tool speed already asks ~10 rad/s of some joint. Thesis route 2 crosses the
# wrist singularity theta_5 = 0 exactly (sigma_min 2e-4 at the nearest of 4097 nodes): the closed form
# follows it (theta_4 held), the numerical IK reports it.
IK_SINGULAR_SIGMA = 1e-3
# Largest joint step between consecutive samples that still counts as continuous (rad).
IK_MAX_STEP = 0.5
_NEWTON_STEPS = 6  # at most, per sample, from the previous sample's solution (quadratic convergence)
NEWTON_STEP_TOL = 1e-9  # rad: a Newton step below this is the last one (the next moves q by ~1e-18)


def pose_residual(robot: Robot, q, position, rotation):
    """F(q) [6] = [p(q) - p*, vee(R*^T R(q) - R(q)^T R*) / 2]: zero exactly at the target pose (m, rad)."""
    return _pose_error(fk(robot, q), position, rotation)


def _vee_half_difference(m):
    """vee((M - M^T) / 2) [..., 3] of M [..., 3, 3]."""
    return 0.5 * jnp.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
                           axis=-1)


def _pose_error(pose, position, rotation):
    """``pose_residual`` of the tool pose ``pose`` against the target (position [3], rotation [3, 3])."""
    return jnp.concatenate([pose.position - position, _vee_half_difference(rotation.T @ pose.rotation)])


class PoseResidual(NamedTuple):
    """``pose_residual_and_jacobian``'s result."""

    f: jax.Array  # [6] F(q) (m, rad)
    jac: jax.Array  # [6, n] dF/dq (m/rad, 1)


def pose_residual_and_jacobian(robot: Robot, q, position, rotation) -> PoseResidual:
    """F(q) [6] of ``pose_residual`` and its Jacobian dF/dq [6, n] in closed form from one pass over the
    chain (the geometric Jacobian; ``jax.jacfwd`` of F costs 7 passes).

    Joint i turns frame {i} and everything after it about the world axis z_i = R0 R_i u_i through the
    world origin o_i of {i} (base_rot R0; the joint's rotation follows its translation). So the tool point
    moves by z_i x (p - o_i) per rad and the tool rotation R by dR = [z_i]x R: with E = R*^T R the rotation
    part of F, vee(E - E^T) / 2, changes by vee(D - D^T) / 2 for D = R*^T [z_i]x R."""
    rots, poss = link_frames(robot, q)
    pose = tool_pose(robot, rots, poss)
    base = robot.base_rot
    axes = jnp.einsum("ij,njk,nk->ni", base, rots, robot.axis)  # [n, 3] world joint axes z_i
    origins = poss @ base.T + robot.base_xyz  # [n, 3] world origins o_i
    linear = jnp.cross(axes, pose.position[None, :] - origins)  # [n, 3]
    d = jnp.einsum("ji,njk,kl->nil", rotation, jax.vmap(skew)(axes), pose.rotation)  # [n, 3, 3] R*^T [z_i]x R
    jac = jnp.concatenate([linear, _vee_half_difference(d)], axis=1).T
    return PoseResidual(_pose_error(pose, position, rotation), jac)


def _newton(robot: Robot, q, position, rotation, steps: int):
    """At most ``steps`` Newton steps on the pose residual from q [6]: it stops after a step that moves no
    joint by NEWTON_STEP_TOL or more (convergence is quadratic: the next step would move q by rounding) or
    that is not finite (a singular Jacobian: q is then not finite either, which the diagnostics report)."""
    def more(st):
        k, _, moved = st
        return (k < steps) & (moved >= NEWTON_STEP_TOL)

    def body(st):
        k, qq, _ = st
        f, jac = pose_residual_and_jacobian(robot, qq, position, rotation)
        dq = small_linalg.solve(jac, f)
        return k + 1, qq - dq, jnp.max(jnp.abs(dq))

    _, q, _ = jax.lax.while_loop(more, body, (jnp.asarray(0, jnp.int32), q, jnp.asarray(jnp.inf, q.dtype)))
    return q


_LINE_SEARCH = (1.0, 0.5, 0.25, 0.125, 0.0625)  # step fractions tried by ``levenberg_marquardt``, in order


class PoseSolve(NamedTuple):
    """What ``levenberg_marquardt`` returns."""

    q: jax.Array  # [6] rad, the last accepted iterate
    norm: jax.Array  # () |F(q)| (m / rad)
    iterations: jax.Array  # () int32, as ``levenberg_marquardt`` counts them


def levenberg_marquardt(robot: Robot, position, rotation, q_seed, tol, *, max_iter: int,
                        full: bool = False) -> PoseSolve:
    """Levenberg-Marquardt with a backtracking line search from q_seed [6] to the pose (world position [3] m,
    rotation [3, 3]), as one while loop: each iteration solves (J^T J + lam I) dq = -J^T F, tries steps 1,
    1/2, ... 1/16 and keeps the first that lowers |F|; lam shrinks on success and grows on failure. It stops
    when |F| < tol (the iteration count is the one at which that was seen) or after max_iter (static)
    iterations (its compiled program: ``trajax.compiled.levenberg_marquardt``, which ``solve_pose`` runs).
    ``full``: on the residual (p(q) - p*, R(q) - R*), 12 numbers, instead (its Jacobian by forward mode),
    which vanishes at the target pose alone: from a seed far from every solution the pose residual's rotation
    part also leads to poses turned by a half turn, where it vanishes too (of 256 seeds spread over the
    thesis robot's joint ranges 237 did)."""
    if full:
        def residual(q):
            pose = fk(robot, q)
            return jnp.concatenate([pose.position - position, (pose.rotation - rotation).ravel()])

        jacobian = jax.jacfwd(residual)
    else:
        residual = lambda q: pose_residual(robot, q, position, rotation)
        jacobian = lambda q: pose_residual_and_jacobian(robot, q, position, rotation).jac
    fractions = jnp.asarray(_LINE_SEARCH, q_seed.dtype)

    def unsolved(st):
        it, _, _, norm, _ = st
        return (it <= max_iter) & ~(norm < tol)

    def iteration(st):
        it, q, f, norm, lam = st
        jac = jacobian(q)
        step = -small_linalg.solve(jac.T @ jac + lam * jnp.eye(6, dtype=q.dtype), jac.T @ f)
        trials = q[None, :] + fractions[:, None] * step[None, :]
        f_trials = jax.vmap(residual)(trials)
        n_trials = jnp.linalg.norm(f_trials, axis=1)
        better = n_trials < norm  # the first fraction that lowers |F| is taken (NaN never does)
        found, k = jnp.any(better), jnp.argmax(better)
        q, f = jnp.where(found, trials[k], q), jnp.where(found, f_trials[k], f)
        norm = jnp.where(found, n_trials[k], norm)
        lam = jnp.where(found, jnp.maximum(lam / 10.0, 1e-12), jnp.minimum(lam * 10.0, 1e6))
        return it + 1, q, f, norm, lam

    f0 = residual(q_seed)
    start = (jnp.asarray(1, jnp.int32), q_seed, f0, jnp.linalg.norm(f0), jnp.asarray(1e-3, q_seed.dtype))
    it, q, _, norm, _ = jax.lax.while_loop(unsolved, iteration, start)
    return PoseSolve(q, norm, jnp.minimum(it, max_iter))


def solve_from_seeds(robot: Robot, position, rotation, q_seeds, tol, *, max_iter: int):
    """``levenberg_marquardt`` from every seed of q_seeds [M, 6] at once (one vmapped while loop), each result
    polished by Newton steps on the pose residual: (PoseSolve of [M],
    the Frobenius norm |R(q) - R*| [M] of each result's orientation error). The pose residual's rotation part
    vee(E - E^T) / 2 also vanishes where E = R*^T R(q) is a half turn, so a seed far from the solutions can
    converge to a pose turned by 180 deg; |R(q) - R*| tells those apart."""
    def one(q):
        far = levenberg_marquardt(robot, position, rotation, q, tol, max_iter=max_iter, full=True)
        q = _newton(robot, far.q, position, rotation, _NEWTON_STEPS)  # the pose residual's own zero
        return PoseSolve(q, jnp.linalg.norm(pose_residual(robot, q, position, rotation)), far.iterations)

    res = jax.vmap(one)(q_seeds)
    turn = jax.vmap(lambda q: jnp.linalg.norm(fk(robot, q).rotation - rotation))(res.q)
    return res, turn


def _derivative(fn, k: int):
    """The k-th derivative (k >= 1, static) of fn: scalar -> array, at 0, by nested forward mode."""
    g = fn
    for _ in range(k):
        g = (lambda h: (lambda t: jax.jvp(h, (t,), (jnp.ones_like(t),))[1]))(g)
    return g


def _implicit_derivatives(robot: Robot, route: Route, q, s, order: int):
    """q', q'', ... (``order`` of them) of the implicit path F(q(s), s) = 0 at a solved point (q, s).

    Order by order: with c_{k-1}(t) = q + sum_{j<k} q^(j) t^j / j!, the k-th t-derivative of
    F(c_{k-1}(t), s + t) at t = 0 is everything in d^k F(q(s), s) / ds^k but F_q q^(k), hence
    q^(k) = -F_q^{-1} d^k/dt^k F(c_{k-1}(t), s + t) |_{t=0} (exact, no finite differences)."""
    residual = lambda qq, ss: pose_residual(robot, qq, point(route, ss), orientation(route, ss))
    jac = pose_residual_and_jacobian(robot, q, point(route, s), orientation(route, s)).jac  # F_q
    coeffs = []
    factorial = 1.0
    for k in range(1, order + 1):
        def curve(t, coeffs=tuple(coeffs)):
            qq, fact = q, 1.0
            for j, c in enumerate(coeffs, start=1):
                fact *= j
                qq = qq + c * t**j / fact
            return residual(qq, s + t)

        rest = _derivative(curve, k)(jnp.zeros_like(s))
        coeffs.append(-small_linalg.solve(jac, rest))
        factorial *= k
    return coeffs


class PathDiagnostics(NamedTuple):
    """Per-sample health of a numerically solved path."""

    residual: jax.Array  # [N] |F(q)| after the solve (m / rad)
    sigma_min: jax.Array  # [N] smallest singular value of the pose Jacobian
    step: jax.Array  # [N] max |q_i - q_{i-1}| (rad), 0 at the first sample


class IKSolution(NamedTuple):
    """A numerical IK path solved at sorted path parameters s [N] (``trajax.compiled.solve_path``)."""

    s: jax.Array  # [N] path parameter (m)
    q: jax.Array  # [N, 6] rad
    diagnostics: PathDiagnostics


@dataclasses.dataclass(frozen=True)
class NumericalIKPath(_CartesianLine):
    """A Cartesian line through a numerical IK, continued along the sorted samples from ``q_start``.

    Leaves: robot, route, q_start [6] rad (the solved start configuration). At each sample the solution of
    the previous one seeds Newton's method (the pose Jacobian in closed form, ``pose_residual_and_jacobian``);
    the s-derivatives follow from the implicit-function theorem applied to the pose residual F(q, s) = 0
    (``_implicit_derivatives``: F_q in closed form, the rest by autodiff of the FK, no finite differences).
    A sample counts as solved when |F| < IK_TOLERANCE, the Jacobian's smallest singular value exceeds
    IK_SINGULAR_SIGMA and the joint step from the previous sample is below IK_MAX_STEP; ``valid`` is all of
    them.
    """

    solves_ik = True

    robot: Robot
    route: Route
    q_start: jax.Array

    def solve(self, s, q_prev=None):
        """Joint angles at sorted arc lengths s [N] by continuation from q_prev [6] (default q_start), the
        solution just before s[0]: (q [N, 6], PathDiagnostics). Only the Newton steps run sample after
        sample; the residual and singular value at the solved points are taken for all samples at once."""
        robot, route = self.robot, self.route

        def body(q_before, si):
            q = _newton(robot, q_before, point(route, si), orientation(route, si), _NEWTON_STEPS)
            return q, q

        def health(q, si):  # at the solved point, for all samples at once after the sequential loop
            target = (point(route, si), orientation(route, si))
            f, jac = pose_residual_and_jacobian(robot, q, *target)
            return jnp.linalg.norm(f), small_linalg.smallest_singular_value(jac)

        q_first = self.q_start if q_prev is None else q_prev
        _, q = jax.lax.scan(body, q_first, s)
        res, sig = jax.vmap(health)(q, s)
        step = jnp.max(jnp.abs(q - jnp.concatenate([q_first[None, :], q[:-1]])), axis=1)
        return q, PathDiagnostics(res, sig, step)

    def sample(self, s, order: int = 2, solution: IKSolution | None = None) -> PathPoints:
        """The path at sorted s [N] to ``order``; ``solution``: this path's ``trajax.compiled.solve_path`` at the
        same s (the continuation is then not run again: a program compiled at ``ONE_SHOT`` takes its q from
        ``solve_path``, whose sequential Newton steps need LLVM's full optimisation)."""
        q, diag = self.solve(s) if solution is None else (solution.q, solution.diagnostics)
        q = jax.lax.stop_gradient(q)
        robot, route = self.robot, self.route
        ders = jax.vmap(lambda qi, si: _implicit_derivatives(robot, route, qi, si, order))(q, s)
        dq, ddq = ders[0], ders[1]
        dddq = ders[2] if order >= 3 else None
        valid = (jnp.all(diag.residual < IK_TOLERANCE) & jnp.all(diag.sigma_min > IK_SINGULAR_SIGMA)
                 & jnp.all(diag.step < IK_MAX_STEP) & jnp.all(jnp.isfinite(q)))
        return PathPoints(s, q, dq, ddq, dddq, valid)


jax.tree_util.register_dataclass(NumericalIKPath, data_fields=["robot", "route", "q_start"], meta_fields=[])


def numerical_ik_path_from(robot: Robot, route, q_start) -> NumericalIKPath:
    """The numerical IK path of ``route`` from the start configuration q_start [6] rad as given: neither solved
    nor followed here (``trajax.compiled.numerical_ik_start`` finds a start and checks the path)."""
    return NumericalIKPath(_kinematic(robot), route, jnp.asarray(q_start))


# Seeds of the multi-start IK and the tolerance below which two of its solutions are the same (rad, max over
# the joints of the difference modulo 2 pi: converged solutions agree to ~1e-12, distinct ones of a 6R arm
# differ by at least one joint's flip).
IK_SEEDS = 256
IK_DISTINCT_TOL = 1e-6
# Solutions whose smallest singular values along the route agree to this (relative) count as equally far from
# a singularity, and the one farther from the position limits is chosen (a spherical wrist's flip leaves the
# singular values unchanged).
IK_SIGMA_TIE = 1e-3


def halton(count: int, dims: int) -> np.ndarray:
    """The first ``count`` points [count, dims] of the Halton sequence in [0, 1)^dims (bases 2, 3, 5, ...):
    deterministic and evenly spread, so that every run tries the same seeds."""
    primes = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37][:dims]
    out = np.zeros((count, dims))
    for d, b in enumerate(primes):
        for i in range(count):
            f, r, k = 1.0, 0.0, i + 1
            while k > 0:
                f /= b
                r += f * (k % b)
                k //= b
            out[i, d] = r
    return out


def ik_seeds(robot: Robot, count: int = IK_SEEDS) -> np.ndarray:
    """``count`` seeds [count, n] rad spread over the joint ranges (each clipped to [-pi, pi]: every
    configuration has a representative there) by the Halton sequence."""
    lo = np.maximum(np.asarray(robot.q_min, float), -np.pi)
    hi = np.minimum(np.asarray(robot.q_max, float), np.pi)
    return lo + halton(count, robot.n_joints) * (hi - lo)


def into_limits(robot: Robot, q) -> np.ndarray:
    """q [n] wrapped to (-pi, pi], each joint shifted by 2 pi where that brings it inside its limits."""
    q = np.asarray(wrap_angle(jnp.asarray(q)))
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    for shift in (2 * np.pi, -2 * np.pi):
        out = (q < lo) | (q > hi)
        moved = q + shift
        ok = out & (moved >= lo) & (moved <= hi)
        q = np.where(ok, moved, q)
    return q


def continue_path(path: NumericalIKPath, q_prev, s):
    """``path.solve(s, q_prev)`` and its last configuration [6] rad, the next chunk's start (without an eager
    slice between the chunks' calls): (q [N, 6], PathDiagnostics, q[-1]); ``trajax.compiled.solve_path`` runs
    its program chunk by chunk."""
    q, diagnostics = path.solve(s, q_prev)
    return q, diagnostics, q[-1]


def sample_path(path, s, order: int, solution: IKSolution | None) -> PathPoints:
    """``path.sample`` at s [N] to ``order``; from ``solution`` (``trajax.compiled.solve_path`` of a numerical IK
    path at the same samples, its own s, as that program computed them) where one is given."""
    return path.sample(s, order) if solution is None else path.sample(solution.s, order, solution=solution)


def path_failure(path, s, res, sig, step) -> RouteError | None:
    """The RouteError of the first sample of s [N] that the continuation did not follow (None: all did)."""
    length, samples = float(path.length), s.shape[0]
    bad = ~((res < IK_TOLERANCE) & (sig > IK_SINGULAR_SIGMA) & (step < IK_MAX_STEP) & np.isfinite(res))
    if not bad.any():
        return None
    i = int(np.argmax(bad))
    why = (f"the Jacobian is singular (smallest singular value {sig[i]:.1e} < {IK_SINGULAR_SIGMA:g})"
           if not sig[i] > IK_SINGULAR_SIGMA else
           f"the joints jump by {step[i]:.3f} rad" if not step[i] < IK_MAX_STEP else
           f"the solver does not converge (pose error {res[i]:.1e})")
    return RouteError(f"the numerical IK cannot follow the route at s = {float(s[i]):.4f} m of {length:.4f} m "
                      f"({100 * i / (samples - 1):.1f} %): {why}")


JointPath = ClosedFormPath | JointLinePath | JointSplinePath | NumericalIKPath  # the sources


# ----------------------------------------------------------------------------------------------------------
# Joint position limits along a path (independent of the timing)
# ----------------------------------------------------------------------------------------------------------

POSITION_LIMIT_SLACK = 1e-9  # rad: rounding at a limit that the path only touches


class LimitViolation(NamedTuple):
    """The first place where a joint path leaves the robot's position limits."""

    joint: int  # 1-based
    s: float  # path parameter where it happens
    fraction: float  # s / length, in [0, 1]
    q: float  # rad, the joint's angle there
    bound: float  # rad, the limit it crosses
