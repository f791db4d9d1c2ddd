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
    start configuration which follows the route best, ``search_start``; Newton continuation over the sorted samples, the s-derivatives by the
    implicit-function theorem on the pose residual, autodiff of the FK); s is arc length in metres.
  * ``JointLinePath``: a straight line in joint space q(s) = q0 + s (q1 - q0), s in [0, 1], any n.
  * ``JointSplinePath``: the natural cubic spline through joint waypoints (``trajax.waypoints``), s in [0, 1]
    (chord length), any n; every derivative in closed form.

The Cartesian sources follow any route kind: a line (``trajax.route.Route``) or a blended polyline through
waypoints (``trajax.waypoints.WaypointRoute``), through ``point(route, s)`` and ``orientation(route, s)``.

Sampling is sequential along s (the samples must be sorted ascending, as every time profile of
``trajax.profiles`` gives them): the closed-form source unwraps its theta_4 reference and q along the
samples, and a continuation method follows its previous solution.

Units: radians; the path parameter's unit is the source's (m for Cartesian lines), so q' is rad/m etc.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

from trajax import small_linalg
from trajax.precision import require_float64
from trajax.aot import persistent_jit
from trajax.batching import pad_rows
from trajax.errors import ModelError, RouteError
from trajax.kinematics import (arm_solution, fk, ik_algebraic, link_frames, resolve_branch, skew, tool_pose,
                               wrap_angle, wrist_line_angle)
from trajax.robot import Robot
from trajax.route import Branch, Route, orientation, point
from trajax.xla_options import ELEMENTAL, ONE_SHOT, tracing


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
    # path's ``solve_path`` solution, compiled apart with LLVM's full optimisation, as an argument.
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
    from trajax.kinematics import require_closed_form

    require_closed_form(robot)
    return ClosedFormPath(_kinematic(robot), route, Branch(*(int(b) for b in branch)))


@persistent_jit(compiler_options=ONE_SHOT)
def _branch_configurations(robot: Robot, position, rotation):
    """The closed-form IK of one pose on the 8 geometric branches (shoulder, elbow, wrist in +-1, in
    ``itertools.product`` order): [8, 6] rad."""
    import itertools

    from trajax.kinematics import Pose, ik

    return jnp.stack([ik(robot, Pose(position, rotation), Branch(*b))
                      for b in itertools.product((1, -1), repeat=3)])


def branch_of(robot: Robot, route, q, *, tol: float = 1e-6) -> Branch:
    """The geometric branch whose closed-form IK at the route's start is the configuration q [6] rad (modulo
    2 pi, within ``tol`` rad). Raises RouteError (field ``q_start``) when none is."""
    import itertools

    starts = np.asarray(_branch_configurations(robot, jnp.asarray(route.start), jnp.asarray(route.rotation)))
    gaps = np.max(np.abs((starts - np.asarray(q) + np.pi) % (2 * np.pi) - np.pi), axis=1)
    i = int(np.argmin(gaps))
    if gaps[i] > tol:
        raise RouteError(f"no closed-form IK branch starts in this configuration ({gaps[i]:.3g} rad away at the "
                         "nearest: a singular start?)", field="q_start")
    return Branch(*list(itertools.product((1, -1), repeat=3))[i])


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
    from trajax.waypoints import chord_knots, natural_cubic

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


_LINE_SEARCH = (1.0, 0.5, 0.25, 0.125, 0.0625)  # step fractions tried by ``solve_pose``, in order


class PoseSolve(NamedTuple):
    """What ``_solve_pose`` returns."""

    q: jax.Array  # [6] rad, the last accepted iterate
    norm: jax.Array  # () |F(q)| (m / rad)
    iterations: jax.Array  # () int32, as ``solve_pose`` counts them


@persistent_jit(static_argnames=("max_iter",), compiler_options=ELEMENTAL)
def _solve_pose(robot: Robot, position, rotation, q_seed, tol, *, max_iter: int) -> PoseSolve:
    """``solve_pose`` as one compiled while loop (a warm start loads it instead of dispatching its ~100 eager
    operations one by one)."""
    return _levenberg_marquardt(robot, position, rotation, q_seed, tol, max_iter)


@persistent_jit(static_argnames=("max_iter",), compiler_options=ELEMENTAL)
def _solve_poses(robot: Robot, position, rotation, q_seeds, tol, *, max_iter: int):
    """``solve_pose`` from every seed of q_seeds [M, 6] at once (one vmapped while loop): (PoseSolve of [M],
    the Frobenius norm |R(q) - R*| [M] of each result's orientation error). The pose residual's rotation part
    vee(E - E^T) / 2 also vanishes where E = R*^T R(q) is a half turn, so a seed far from the solutions can
    converge to a pose turned by 180 deg; |R(q) - R*| tells those apart."""
    def one(q):
        far = _levenberg_marquardt(robot, position, rotation, q, tol, max_iter, full=True)
        q = _newton(robot, far.q, position, rotation, _NEWTON_STEPS)  # the pose residual's own zero
        return PoseSolve(q, jnp.linalg.norm(pose_residual(robot, q, position, rotation)), far.iterations)

    res = jax.vmap(one)(q_seeds)
    turn = jax.vmap(lambda q: jnp.linalg.norm(fk(robot, q).rotation - rotation))(res.q)
    return res, turn


def _levenberg_marquardt(robot: Robot, position, rotation, q_seed, tol, max_iter: int,
                         full: bool = False) -> PoseSolve:
    """The iteration of ``solve_pose`` (traced by its compiled callers). ``full``: on the residual
    [p(q) - p*, R(q) - R*] [12] instead (its Jacobian by forward mode), which vanishes at the target pose
    alone: from a seed far from every solution the pose residual's rotation part also leads to poses turned
    by a half turn, where it vanishes too (of 256 seeds spread over the thesis robot's joint ranges 237 did)."""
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


def solve_pose(robot: Robot, position, rotation, q_seed, *, max_iter: int = 200, tol: float = IK_TOLERANCE):
    """Levenberg-Marquardt with a backtracking line search from q_seed [6]: (q [6], residual norm, iterations).

    Each iteration solves (J^T J + lam I) dq = -J^T F, tries steps 1, 1/2, ... 1/16 and keeps the first that
    lowers |F|; lam shrinks on success and grows on failure. It stops when |F| < tol (the iteration count is
    the one at which that was seen) or after max_iter iterations. One compiled program per robot structure
    and max_iter (use it once per path, at the start)."""
    f64 = lambda x: jnp.asarray(x, jnp.float64)
    res = _solve_pose(robot, f64(position), f64(rotation), f64(q_seed), f64(tol), max_iter=max_iter)
    return res.q, float(res.norm), int(res.iterations)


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
    """A numerical IK path solved at sorted path parameters s [N] (``solve_path``)."""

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
        """The path at sorted s [N] to ``order``; ``solution``: this path's ``solve_path`` at the same s (the
        continuation is then not run again: a program compiled at ``ONE_SHOT`` takes its q from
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


def numerical_ik_path(robot: Robot, route, q_seed=None, *, q_start=None, check_samples: int = 513,
                      seeds: int = None) -> NumericalIKPath:
    """The joint path of ``route`` by numerical IK (``numerical_ik_start``'s path; see there)."""
    return numerical_ik_start(robot, route, q_seed, q_start=q_start, check_samples=check_samples, seeds=seeds).path


class StartSearch(NamedTuple):
    """The multi-start IK at a route's start (``search_start``). Solutions are distinct modulo 2 pi."""

    solutions: np.ndarray  # [k, 6] rad, the distinct solutions of the start pose (wrapped, into the limits where
    #                        a shift by 2 pi brings a joint there)
    follows: np.ndarray  # [k] bool: the continuation follows the whole route from it (converged, no singularity,
    #                      no jump)
    inside: np.ndarray  # [k] bool: ... and stays inside the position limits
    sigma_min: np.ndarray  # [k] the smallest singular value of the pose Jacobian along the route (its minimum)
    limit_margin: np.ndarray  # [k] rad, the least distance to a position limit along the route (inf: unlimited)
    chosen: int  # index of the chosen solution, -1 when none follows
    seeds: int  # how many seeds were solved

    @property
    def q(self) -> np.ndarray | None:
        """[6] rad, the chosen start configuration (None: none follows the route)."""
        return None if self.chosen < 0 else self.solutions[self.chosen]

    def to_json(self) -> dict:
        """What result.json reports: the chosen start (deg), the count of distinct solutions and of those
        that follow the route."""
        out = {"seeds": self.seeds, "distinct_solutions": int(len(self.solutions)),
               "solutions_that_follow": int(np.sum(self.follows))}
        if self.chosen >= 0:
            out.update({"chosen_q_deg": np.degrees(self.q).tolist(),
                        "chosen_sigma_min": float(self.sigma_min[self.chosen]),
                        "chosen_limit_margin_deg": (float(np.degrees(self.limit_margin[self.chosen]))
                                                    if np.isfinite(self.limit_margin[self.chosen]) else None)})
        return out


class IKStart(NamedTuple):
    """``numerical_ik_start``'s result."""

    path: NumericalIKPath
    search: StartSearch | None  # the multi-start search, where one ran (no seed and no start given)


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


def _into_limits(robot: Robot, q) -> np.ndarray:
    """q [n] wrapped to (-pi, pi], each joint shifted by 2 pi where that brings it inside its limits."""
    q = np.asarray(wrap_angle(jnp.asarray(q)))
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    for shift in (2 * np.pi, -2 * np.pi):
        out = (q < lo) | (q > hi)
        moved = q + shift
        ok = out & (moved >= lo) & (moved <= hi)
        q = np.where(ok, moved, q)
    return q


def pose_solutions(robot: Robot, position, rotation, seeds: int = IK_SEEDS) -> np.ndarray:
    """The distinct IK solutions [k, 6] rad of one pose (world position [3] m, rotation [3, 3]) found by
    Levenberg-Marquardt from ``seeds`` seeds at once (``ik_seeds``; one vmapped compiled call): those with
    |F| < IK_TOLERANCE, distinct modulo 2 pi (IK_DISTINCT_TOL), in ``_into_limits`` form, sorted."""
    f64 = lambda x: jnp.asarray(x, jnp.float64)
    res, turn = _solve_poses(robot, f64(position), f64(rotation), f64(ik_seeds(robot, seeds)),
                             f64(IK_TOLERANCE), max_iter=200)
    q, norm, turn = np.asarray(res.q), np.asarray(res.norm), np.asarray(turn)
    kept: list[np.ndarray] = []
    for qi in q[(norm < IK_TOLERANCE) & (turn < 1e-6)]:  # a half turn has |R - R*| = 2 sqrt(2)
        qi = _into_limits(robot, qi)
        if all(np.max(np.abs(np.asarray(wrap_angle(jnp.asarray(qi - k))))) > IK_DISTINCT_TOL for k in kept):
            kept.append(qi)
    kept.sort(key=lambda x: tuple(np.round(x, 9)))
    return np.array(kept).reshape(-1, robot.n_joints)


def _follow(path: NumericalIKPath, samples: int):
    """The continuation of ``path`` on ``samples`` nodes: (follows, inside the limits, min sigma, limit margin
    rad, first failure's RouteError or None)."""
    robot = path.robot
    s = jnp.linspace(0.0, 1.0, samples) * path.length
    sol = solve_path(path, s)
    res, sig, step = (np.asarray(x) for x in sol.diagnostics)
    q = np.asarray(sol.q)
    failure = _path_failure(path, np.asarray(s), res, sig, step)
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    margin = float(np.min(np.minimum(q - lo, hi - q))) if np.all(np.isfinite(q)) else -np.inf
    return failure is None, margin >= -POSITION_LIMIT_SLACK, float(np.min(sig)), margin, failure


def search_start(robot: Robot, route, *, seeds: int = IK_SEEDS, check_samples: int = 513) -> StartSearch:
    """The multi-start IK of a route's start: every distinct solution of the start pose (``pose_solutions``),
    each followed along the whole route (continuation on ``check_samples`` nodes), and the one chosen to start
    the joint path: among those that follow (inside the position limits if any is), the largest smallest
    singular value along the route, and among those equal to it within IK_SIGMA_TIE the farthest from the
    position limits."""
    sols = pose_solutions(robot, route.start, route.rotation, seeds)
    follows, inside, sigma, margin = [], [], [], []
    for q0 in sols:
        f, ins, sg, mg, _ = _follow(NumericalIKPath(_kinematic(robot), route, jnp.asarray(q0)), check_samples)
        follows.append(f)
        inside.append(f and ins)
        sigma.append(sg)
        margin.append(mg)
    follows, inside = np.array(follows, bool), np.array(inside, bool)
    sigma, margin = np.array(sigma, float), np.array(margin, float)
    chosen = -1
    pool = np.nonzero(inside)[0] if inside.any() else np.nonzero(follows)[0]
    if pool.size:
        best = np.max(sigma[pool])
        tied = pool[sigma[pool] >= best * (1.0 - IK_SIGMA_TIE)]
        chosen = int(tied[np.argmax(margin[tied])])
    return StartSearch(sols, follows, inside, sigma, margin, chosen, int(seeds))


def _deg_list(q) -> str:
    return "[" + ", ".join(f"{v:.3f}" for v in np.degrees(np.asarray(q))) + "]"


def numerical_ik_start(robot: Robot, route, q_seed=None, *, q_start=None, check_samples: int = 513,
                       seeds: int = None) -> IKStart:
    """The joint path of ``route`` (a ``Route`` or ``trajax.waypoints.WaypointRoute``) by numerical IK, and
    how its start was found. Needs n = 6.

    * ``q_start`` [6] rad: the path starts in this configuration (it must solve the start pose: the route's
      start is its forward kinematics);
    * ``q_seed`` [6] rad: Levenberg-Marquardt from this seed (the solution it converges to, the nearest in
      practice);
    * neither: ``search_start`` with ``seeds`` seeds (default IK_SEEDS).

    The path is then followed on ``check_samples`` nodes. A failure raises RouteError naming the field to set
    (``q_seed`` or ``q_start``, as ``q_seed_deg`` / ``start_q_deg`` in a config) and, where the multi-start
    search found a start configuration that follows the route, that value in degrees."""
    require_float64("numerical_ik_start")
    n = robot.n_joints
    if n != 6:
        raise ModelError(f"robot {robot.name!r}: a Cartesian route needs 6 joints, the robot has {n}")
    seeds = IK_SEEDS if seeds is None else int(seeds)

    def suggestion(field):
        search = search_start(robot, route, seeds=seeds, check_samples=check_samples)
        if search.q is None:
            return search, ""
        return search, (f"; {field} = {_deg_list(search.q)} follows the route (one of {len(search.solutions)} "
                        f"distinct solutions of the start pose)")

    if q_seed is None and q_start is None:
        search = search_start(robot, route, seeds=seeds, check_samples=check_samples)
        if not len(search.solutions):
            raise RouteError(f"the numerical IK found no solution at the route's start from {seeds} seeds "
                             "spread over the joint ranges (out of reach?)", field="start")
        if search.q is None:
            fail = _follow(NumericalIKPath(_kinematic(robot), route, jnp.asarray(search.solutions[0])),
                           check_samples)[4]
            raise RouteError(f"none of the {len(search.solutions)} distinct IK solutions of the route's start follows "
                             f"the route (the first: {fail})", field="start")
        path = NumericalIKPath(_kinematic(robot), route, jnp.asarray(search.q))
        return IKStart(path, search)
    field = "q_start" if q_start is not None else "q_seed"
    given = jnp.asarray(q_start if q_start is not None else q_seed, jnp.float64)
    if given.shape != (n,):
        raise RouteError(f"expected {n} joint angles, got shape {tuple(given.shape)}", field=field)
    if q_start is not None:
        q0, norm = given, float(jnp.linalg.norm(pose_residual(robot, given, route.start, route.rotation)))
        if not norm < IK_TOLERANCE:
            raise RouteError(f"does not solve the route's start pose (pose error {norm:.2e})", field=field)
    else:
        q0, norm, _ = solve_pose(robot, route.start, route.rotation, given)
        if not norm < IK_TOLERANCE:
            _, hint = suggestion(field)
            raise RouteError(f"the numerical IK found no solution at the route's start from this seed "
                             f"(pose error {norm:.2e} after the solve){hint or '; try another q_seed_deg'}",
                             field=field)
    path = NumericalIKPath(_kinematic(robot), route, q0)
    fail = _follow(path, check_samples)[4]
    if fail is not None:
        _, hint = suggestion(field)
        raise RouteError(f"{fail}{hint}", field=field if hint else fail.field)
    return IKStart(path, None)


# Samples per call of the continuation program: one program for every sample count (the last chunk padded
# by repeating the last sample, where Newton's method stays on its solution).
CONTINUATION_CHUNK = 256


@persistent_jit(compiler_options=ELEMENTAL)
def _continue(path: NumericalIKPath, q_prev, s):
    q, diagnostics = path.solve(s, q_prev)
    return q, diagnostics, q[-1]  # the next chunk's start, without an eager slice between the calls


def solve_path(path: NumericalIKPath, s) -> IKSolution:
    """``path.solve(s)`` at sorted s [N] (concrete), compiled on its own with LLVM's full optimisation (its
    Newton steps run sample after sample: at level 0 they took twice as long) and run in chunks of
    CONTINUATION_CHUNK samples (one program for every N, each chunk from the end of the one before), so that
    the programs that take the derivatives and dynamics at these samples compile at ``ONE_SHOT``. The same
    values as ``path.solve(s)``, which it is inside a caller's trace (s or the path traced)."""
    if tracing((path, s)):
        return IKSolution(s, *path.solve(s))  # inside a caller's trace: part of its program
    s_host = np.asarray(s)
    count = s_host.shape[0]
    padded = np.concatenate([s_host, np.repeat(s_host[-1:], -count % CONTINUATION_CHUNK)])
    q_prev, parts = path.q_start, []
    for chunk in padded.reshape(-1, CONTINUATION_CHUNK):
        q, diagnostics, q_prev = _continue(path, q_prev, jnp.asarray(chunk, s_host.dtype))
        parts.append((q, diagnostics))
    joined = lambda *chunks: jnp.asarray(np.concatenate([np.asarray(c) for c in chunks])[:count])
    q, diagnostics = jax.tree_util.tree_map(joined, *parts)
    return IKSolution(jnp.asarray(s_host), q, diagnostics)


def sample_path(path, s, order: int, solution: IKSolution | None) -> PathPoints:
    """``path.sample`` at s [N] to ``order``; from ``solution`` (``solve_path`` of a numerical IK path at the
    same samples, its own s, as that program computed them) where one is given."""
    return path.sample(s, order) if solution is None else path.sample(solution.s, order, solution=solution)


def check_path(path: NumericalIKPath, samples: int = 513) -> None:
    """Raise RouteError with the path position of the first sample the continuation cannot follow."""
    s = jnp.linspace(0.0, 1.0, samples) * path.length
    res, sig, step = (np.asarray(x) for x in solve_path(path, s).diagnostics)
    fail = _path_failure(path, np.asarray(s), res, sig, step)
    if fail is not None:
        raise fail


def _path_failure(path, s, res, sig, step) -> RouteError | None:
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


# Points per call of ``path_points``'s program: the path tables' nodes (``trajax.evaluators.path_tables.
# DEFAULT_GRID``). Fewer points are padded to it, so that the tables, an answer's joint states and the position
# checks of one path type share one compiled program (measured on route 1, a first run: the tables' program
# split from its RNEA rows compiles in 2.4 s against 3.3 s whole, and an answer's joint states no longer
# compile a program of their own, 0.7 s more).
PATH_POINTS = 4097


@persistent_jit(compiler_options=ONE_SHOT)
def _path_points(path, s, solution):
    return sample_path(path, s, 3, solution)


def path_points(path, s) -> PathPoints:
    """The path to third order at sorted path parameters s [N] (``sample_path``; a numerical IK path is solved
    there first, ``solve_path``), by one compiled program per path type: N < PATH_POINTS points are padded to
    PATH_POINTS by repeating the last one (a numerical IK path's solution at the N points, so that the
    continuation runs at those alone) and cut back (numpy arrays, but inside a caller's trace). A point's
    values do not depend on the points after it (the wrist reference and the unwrapping run forward along s),
    so the padding changes none of them but by rounding."""
    count = int(s.shape[0])
    solution = solve_path(path, s) if path.solves_ik else None
    if count >= PATH_POINTS:
        return _path_points(path, s, solution)
    # the last row repeated: in numpy outside a trace (no eager concatenate to compile), jnp inside one
    pad = lambda a: pad_rows(a if isinstance(a, jax.core.Tracer) else np.asarray(a), PATH_POINTS)
    solution = None if solution is None else jax.tree_util.tree_map(pad, solution)
    pts = _path_points(path, pad(s), solution)
    cut = lambda a: a[:count] if isinstance(a, jax.core.Tracer) else np.asarray(a)[:count]
    return pts._replace(s=cut(pts.s), q=cut(pts.q), dq=cut(pts.dq), ddq=cut(pts.ddq), dddq=cut(pts.dddq))


def path_q(path, s):
    """q(s) [N, n] rad of a joint path at sorted path parameters s [N], compiled (a numerical IK path's
    ``solve_path``; another's ``path_points``)."""
    return solve_path(path, s).q if path.solves_ik else path_points(path, s).q


def position_limit_violation(robot: Robot, path, samples: int = 1025) -> Optional[LimitViolation]:
    """Check q(s) against robot.q_min/q_max [n] on ``samples`` nodes uniform in s (continuous joints have
    infinite limits). The path does not depend on the time profile, so a violation makes the move infeasible
    for every index_m and tf. Returns None when the path stays inside, else the first violation."""
    length = float(path.length)
    s = jnp.linspace(0.0, 1.0, samples) * length
    q = np.asarray(path_q(path, s))
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    below = q < lo - POSITION_LIMIT_SLACK
    above = q > hi + POSITION_LIMIT_SLACK
    bad = below | above
    if not bad.any():
        return None
    i, j = np.argwhere(bad)[0]
    bound = lo[j] if below[i, j] else hi[j]
    return LimitViolation(int(j) + 1, float(s[i]), i / (samples - 1), float(q[i, j]), float(bound))
