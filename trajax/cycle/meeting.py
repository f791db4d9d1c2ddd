"""Where consecutive moves of a cycle meet: the same pose and the same joint configuration.

Consecutive moves meet in the same pose (within ``MEET_POSE_TOL`` m and rad) and the same joint configuration
(within ``MEET_Q_TOL`` rad, angles compared modulo 2 pi): ``check_meeting`` checks a cycle's paths. A line
move after another move takes the IK branch (closed form) or the seed (numerical IK) that starts where the
previous move ended (``continue_line``, from the route of ``line_from``). A gap or a jump is a ``RouteError``
whose ``field`` names the move.

Units: m, rad. Poses are the tool's in the base frame (``trajax.kinematics.fk``).
"""

from __future__ import annotations

import hashlib
import itertools
from typing import NamedTuple, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from trajax.aot import persistent_jit
from trajax.errors import RouteError
from trajax.compiled import check_route_reachable, numerical_ik_path, path_q
from trajax.joint_path import closed_form_path
from trajax.kinematics import Pose, fk, ik
from trajax.route import Branch, Route, rotation_log
from trajax.xla_options import ONE_SHOT

MEET_POSE_TOL = 1e-9  # m (position) and rad (orientation): consecutive moves meet in the same pose
MEET_Q_TOL = 1e-6  # rad: ... and in the same joint configuration (modulo 2 pi)
_PATH_NODES = 1025  # nodes on which a path's end configurations are read (as the position-limit check does)


def wrapped(dq) -> np.ndarray:
    """Angle differences mapped to [-pi, pi) (rad)."""
    return (np.asarray(dq) + np.pi) % (2.0 * np.pi) - np.pi


# The value of a path -> its end configurations: a cycle's set-up asks for each move's ends several times (its
# own start, the next move's seed, the meetings, the dwells), and a numerical IK path's come from a
# continuation over the whole move. Keyed by value, an entry answers for equal paths only (they have the same
# ends), whatever objects hold them.
_ENDS: dict = {}
_ENDS_KEPT = 64


def _path_key(path) -> Optional[tuple]:
    """The value of a path as a dict key: its pytree structure (the types and static fields) and a digest of
    its leaves' dtypes, shapes and bytes; None for a leaf that is not an array of numbers (its bytes would be
    an object's address, not its value)."""
    leaves, tree = jax.tree_util.tree_flatten(path)
    digest = hashlib.blake2b(digest_size=32)
    for leaf in leaves:
        a = np.ascontiguousarray(leaf)
        if a.dtype.hasobject:
            return None
        digest.update(f"{a.dtype.str}{a.shape}".encode())
        digest.update(a.tobytes())
    return tree, digest.digest()


def path_end_configurations(path) -> tuple[np.ndarray, np.ndarray]:
    """(q at s = 0, q at s = L) [n] rad of a joint path, read from its continuation on 1025 nodes (computed
    once per path value in a process: equal paths share the answer; the arrays are read-only)."""
    key = _path_key(path)
    hit = None if key is None else _ENDS.get(key)
    if hit is not None:
        return hit
    s = jnp.linspace(0.0, 1.0, _PATH_NODES) * path.length
    q = np.asarray(path_q(path, s))
    ends = (q[0].copy(), q[-1].copy())
    for end in ends:
        end.setflags(write=False)
    if key is not None:
        if len(_ENDS) >= _ENDS_KEPT:
            _ENDS.clear()
        _ENDS[key] = ends
    return ends


@persistent_jit(compiler_options=ONE_SHOT)
def _tool_pose(robot, q):
    """fk(robot, q) as one compiled program (the cycle's set-up asks for a few poses; op by op each cost
    ~0.1 s of dispatch)."""
    return fk(robot, q)


def pose_gap(robot, q_a, q_b) -> tuple[float, float]:
    """(position gap m, orientation gap rad) between the tool poses of q_a and q_b [n]."""
    pa, pb = _tool_pose(robot, jnp.asarray(q_a)), _tool_pose(robot, jnp.asarray(q_b))
    dp = float(np.linalg.norm(np.asarray(pa.position) - np.asarray(pb.position)))
    dr = float(np.linalg.norm(rotation_log(np.asarray(pa.rotation).T @ np.asarray(pb.rotation))))
    return dp, dr


class Meeting(NamedTuple):
    """How move k + 1 starts where move k ended (0-based k)."""

    move: int  # k + 1, the later move (0-based)
    position_gap: float  # m
    orientation_gap: float  # rad
    joint_gap: float  # rad, max over joints, modulo 2 pi


def check_meeting(robot, paths: Sequence, labels: Sequence[str], *, pose_tol: float = MEET_POSE_TOL,
                  q_tol: float = MEET_Q_TOL) -> list[Meeting]:
    """Check that every move starts in the pose and configuration where the previous one ended.

    paths: the K joint paths; labels: K names for the error's ``field`` (e.g. "moves[2]"). Raises RouteError
    naming the later move of the first pair that does not meet (a gap in the pose, or a jump in the joints).
    Returns one Meeting per consecutive pair.
    """
    out = []
    ends = [path_end_configurations(p) for p in paths]
    for k in range(1, len(paths)):
        q_end, q_start = ends[k - 1][1], ends[k][0]
        dp, dr = pose_gap(robot, q_end, q_start)
        dq = float(np.max(np.abs(wrapped(q_start - q_end))))
        if dp > pose_tol or dr > pose_tol:
            raise RouteError(f"does not start where move {k} ends: a gap of {dp:.3g} m and {dr:.3g} rad in the "
                             f"tool pose (tolerance {pose_tol:g})", field=labels[k])
        if dq > q_tol:
            raise RouteError(f"starts in the pose where move {k} ends but in another joint configuration: a jump of "
                             f"{dq:.3g} rad (tolerance {q_tol:g} rad)", field=labels[k])
        out.append(Meeting(k, dp, dr, dq))
    return out


def pose_of(robot, q) -> tuple[np.ndarray, np.ndarray]:
    """(position [3] m, rotation [3, 3]) of the tool at q [n] (forward kinematics)."""
    p = _tool_pose(robot, jnp.asarray(q, jnp.float64))
    return np.asarray(p.position), np.asarray(p.rotation)


def line_from(start, rotation, end, rotation_end=None) -> Route:
    """A Cartesian line move from a pose (start [3] m, rotation [3, 3]) to ``end`` [3] m, keeping the
    orientation or turning to ``rotation_end`` [3, 3] (the route of ``trajax.route.make_route`` for poses given
    as matrices: the start of a move that begins where the previous one ended)."""
    start, end, rotation = (np.asarray(x, float) for x in (start, end, rotation))
    turn = np.zeros(3) if rotation_end is None else rotation_log(rotation.T @ np.asarray(rotation_end, float))
    moves = np.linalg.norm(end - start) >= 1e-9
    turns = np.linalg.norm(turn) >= 1e-9
    if not moves and not turns:
        raise RouteError("must differ from the move's start (zero-length move)", field="end")
    return Route(jnp.asarray(start), jnp.asarray(end if moves else start), jnp.asarray(rotation),
                 jnp.asarray(turn), "turn" if turns else "line")


ALL_BRANCHES = tuple(Branch(*b) for b in itertools.product((1, -1), repeat=3))


@persistent_jit(compiler_options=ONE_SHOT)
def _branch_starts(robot, position, rotation):
    """The closed-form IK of one pose on every branch of ALL_BRANCHES: [8, n] rad, in that order."""
    return jnp.stack([ik(robot, Pose(position, rotation), b) for b in ALL_BRANCHES])


def continue_line(robot, route: Route, q_prev, branch: Optional[Branch] = None, *, q_tol: float = MEET_Q_TOL):
    """The joint path of a Cartesian line move that starts in the configuration q_prev [n] rad where the
    previous move ended (branch and seed continuity).

    PUMA-class arms (closed form): ``branch`` when given (checked), else the geometric branch whose start
    configuration is q_prev (the 8 branches tried). Other arms: the numerical IK seeded with q_prev. Raises
    RouteError when no such path starts within ``q_tol`` rad of q_prev (a jump between the moves).
    """
    q_prev = np.asarray(q_prev, float)
    if robot.ik_family == "puma":
        check_route_reachable(robot, route)
        starts = np.asarray(_branch_starts(robot, route.start, route.rotation))
        cands = [branch] if branch is not None else list(ALL_BRANCHES)
        gaps = [float(np.max(np.abs(wrapped(starts[ALL_BRANCHES.index(Branch(*b))] - q_prev)))) for b in cands]
        i = int(np.argmin(gaps))
        if gaps[i] > 1e-3:  # the closed form at a single pose: far from q_prev on every branch
            which = f"branch {tuple(cands[0])}" if branch is not None else "any IK branch"
            raise RouteError(f"no joint path of this line starts in the previous move's end configuration "
                             f"({which}: {gaps[i]:.3g} rad away)")
        path = closed_form_path(robot, route, cands[i])
    else:
        path = numerical_ik_path(robot, route, q_prev)
    q0, _ = path_end_configurations(path)
    gap = float(np.max(np.abs(wrapped(q0 - q_prev))))
    if gap > q_tol:
        raise RouteError(f"the line's joint path starts {gap:.3g} rad from the previous move's end configuration "
                         f"(tolerance {q_tol:g} rad): a jump between the moves")
    return path
