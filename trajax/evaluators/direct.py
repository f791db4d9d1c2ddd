"""The direct evaluator: joint path -> exact joint rates -> RNEA at every sample -> Summary (thesis sections
2.3, 5.2, 5.3 eq. 5.2, 5.4 eq. 5.7). The reference the path-dynamics evaluator is checked against.

The joint path (``trajax.joint_path``) is sampled at the trajectory's own N path parameters s_i = L sigma(u_i),
and the joint rates are exact along it:
  qd = q'(s) s_dot,  qdd = q'(s) s_ddot + q''(s) s_dot^2.
Where the robot has drives (``trajax.drives``) the torques are the drive torques tau_d = tau_rnea + N^2 J_m qdd
+ b qd + f sign(qd): the limits, eq. 5.2 and the work use them; the bus power gives E_elec.

``evaluate`` returns one trajectory in full; ``evaluate_at`` the same trajectory's states and torques at any
given times (a controller's period); ``summarize`` only the scalars, and ``batch_summary`` is
``jit(lax.map(summarize))`` over a population of (shape, tf) pairs. ``joint_states`` is the kinematic half
(the joint path's states along one trajectory), and ``evaluate_jit`` runs it and the dynamics as stored
programs.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from trajax.aot import persistent_jit
from trajax.batching import pad_rows
from trajax.compiled import path_points
from trajax.drives import bus_power, drive_torque, electrical_energy
from trajax.dynamics import rnea
from trajax.evaluators.common import DEFAULT_SAMPLES, Summary, make_summary, time_samples
from trajax.joint_path import sample_path
from trajax.robot import Robot
from trajax.scaling import ProfileScaling, Trajectory, uniform_times
from trajax.xla_options import ELEMENTAL, ONE_SHOT
from trajax.xla_options import jit as xla_jit


class EvalResult(NamedTuple):
    """One trajectory in full (N samples, n joints) with its summary."""

    t: jnp.ndarray  # [N] s
    s: jnp.ndarray  # [N] path parameter (m along a Cartesian line)
    position: jnp.ndarray  # [N, 3] m, tool point in the world frame
    q: jnp.ndarray  # [N, n] rad
    qd: jnp.ndarray  # [N, n] rad/s
    qdd: jnp.ndarray  # [N, n] rad/s^2
    tau: jnp.ndarray  # [N, n] N m, the drive torque tau_d (the rigid-body torque when the robot has no drives)
    summary: Summary
    power: jnp.ndarray | None = None  # [N] W, bus power P = sum_i (tau_d qd + R i^2) (trajax.drives)


def _trapezoid(y, dt):
    return dt * (jnp.sum(y, axis=0) - 0.5 * (y[0] + y[-1]))


class JointStates(NamedTuple):
    """The joint path along one trajectory, without dynamics (N samples, n joints)."""

    t: jnp.ndarray  # [N] s
    s: jnp.ndarray  # [N] path parameter
    q: jnp.ndarray  # [N, n] rad
    qd: jnp.ndarray  # [N, n] rad/s
    qdd: jnp.ndarray  # [N, n] rad/s^2
    position: jnp.ndarray  # [N, 3] m, tool point in the world frame
    valid: jnp.ndarray  # () bool, every sample reachable (the path's own flag)


def _chain(path, t, sd, sdd, pts) -> JointStates:
    """qd = q' s_dot, qdd = q' s_ddot + q'' s_dot^2 (eq. 2.28) at the path's points ``pts`` (its s, q, q', q'' at
    the trajectory's samples) and the profile's t, s_dot, s_ddot there, with the tool's positions."""
    qd = pts.dq * sd[:, None]
    qdd = pts.dq * sdd[:, None] + pts.ddq * (sd**2)[:, None]
    return JointStates(t, pts.s, pts.q, qd, qdd, jax.vmap(path.tool_position)(pts.s), pts.valid)


def _states(path, shape, tf, samples: int, profile: str) -> JointStates:
    """The joint path's states at the trajectory's samples (``_chain``), inside the caller's program."""
    t, s, sd, sdd = time_samples(path.length, shape, tf, samples, profile)
    return _chain(path, t, sd, sdd, sample_path(path, s, 2, None))


@persistent_jit(static_argnames=("samples", "profile"), compiler_options=ONE_SHOT)
def _time_samples(length, shape, tf, *, samples: int, profile: str):
    return time_samples(length, shape, tf, samples, profile)


@persistent_jit(compiler_options=ONE_SHOT)
def states_at(path, t, sd, sdd, pts) -> JointStates:
    """``_chain`` as a program of its own, on the points of ``path_points``."""
    return _chain(path, t, sd, sdd, pts)


def joint_states(path, shape, tf, *, samples: int = DEFAULT_SAMPLES, profile: str = "octic") -> JointStates:
    """``JointStates`` of one trajectory (shape, tf: () arrays), compiled: the kinematic half of
    ``evaluate``, for an answer whose torques come from the path-dynamics tables. Three programs at
    ``ONE_SHOT``: the profile's samples, the path at them (``trajax.compiled.path_points``: the program the
    path tables' nodes use, one per path type; a path that solves its IK per sample is solved there first, by
    a program with LLVM's full optimisation, ``trajax.compiled.solve_path``) and the chain rule
    qd = q' s_dot, qdd = q' s_ddot + q'' s_dot^2 (eq. 2.28) with the tool's positions."""
    t, s, sd, sdd = _time_samples(path.length, shape, tf, samples=samples, profile=profile)
    pts = path_points(path, s)
    return states_at(path, t, sd, sdd, pts._replace(dddq=None))


def _finish(robot: Robot, st, tau, tf) -> EvalResult:
    """The trajectory with its torques tau [N, n] (drive torques where the robot has drives): eq. 5.2, the
    work, the bus power, E_elec and the limits. st: the JointStates (or an EvalResult) it is computed on."""
    dt = tf / (st.t.shape[0] - 1)
    energy = _trapezoid(jnp.sum(jnp.abs(tau) * jnp.abs(st.qd), axis=1), dt)
    work = _trapezoid(jnp.sum(tau * st.qd, axis=1), dt)
    power = bus_power(robot, tau, st.qd)
    valid = st.valid if isinstance(st, JointStates) else st.summary.ok
    summary = make_summary(robot, energy, work, jnp.max(jnp.abs(tau), axis=0), jnp.max(jnp.abs(st.qd), axis=0),
                           valid, electrical_energy(robot, power, dt))
    return EvalResult(st.t, st.s, st.position, st.q, st.qd, st.qdd, tau, summary, power)


def _dynamics(robot: Robot, st: JointStates, tf) -> EvalResult:
    """RNEA at every sample of ``st`` (and the drive terms), then ``_finish``."""
    tau = jax.vmap(lambda a, b, c: rnea(robot, a, b, c))(st.q, st.qd, st.qdd)
    return _finish(robot, st, drive_torque(robot, tau, st.qd, st.qdd), tf)


def evaluate(robot: Robot, path, shape, tf, *, samples: int = DEFAULT_SAMPLES,
             profile: str = "octic") -> EvalResult:
    """One trajectory in full. path: a joint path; shape: the profile's shape parameter (index_m for the
    octic profile, cruise_ratio for the trapezoid); tf: travel time, s."""
    return _dynamics(robot, _states(path, shape, tf, samples, profile), tf)


@jax.jit
def _trajectory_at(robot: Robot, traj: Trajectory, t):
    sc = traj.scaling.sample(jnp.clip(t, 0.0, traj.duration))
    st = _chain(traj.path, t, sc.sd, sc.sdd, sample_path(traj.path, sc.s, 2, None))
    tau = drive_torque(robot, jax.vmap(lambda a, b, c: rnea(robot, a, b, c))(st.q, st.qd, st.qdd), st.qd, st.qdd)
    return EvalResult(st.t, st.s, st.position, st.q, st.qd, st.qdd, tau, None, bus_power(robot, tau, st.qd)), st.valid


def trajectory_at(robot: Robot, traj: Trajectory, t) -> tuple[EvalResult, jnp.ndarray]:
    """A trajectory (``trajax.scaling.Trajectory``: any joint path and time scaling) at the given times t [M]
    s (sorted ascending, >= 0; a time past its duration is the rest at the end): the scaling at t, the joint
    path at s(t), eq. 2.28, RNEA and the drive terms at every time, not interpolated. Returns (EvalResult with
    ``summary=None``: t [M], s [M], position [M, 3], q, qd, qdd, tau [M, n], power [M] W; valid: () bool,
    every time's sample reachable).

    The path is sampled from s = 0 (a sample prepended and dropped), so that the continuous joint angles
    start where ``evaluate``'s do; t is padded to a power of two (by its last time) so that rates and travel
    times of similar length share one compiled program."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size == 0 or np.any(np.diff(t) < 0) or t[0] < 0:
        raise ValueError("trajectory_at: t must be a non-empty ascending array of times >= 0")
    size = max(64, 1 << int(np.ceil(np.log2(t.size + 1))))
    padded = np.concatenate([[0.0], t, np.full(size - t.size - 1, t[-1])])
    res, valid = _trajectory_at(robot, traj, jnp.asarray(padded, robot.mass.dtype))
    cut = lambda a: None if a is None else a[1:t.size + 1]
    return res._replace(**{k: cut(getattr(res, k)) for k in ("t", "s", "position", "q", "qd", "qdd", "tau",
                                                             "power")}), valid


def evaluate_at(robot: Robot, path, shape, tf, t, *, profile: str = "octic") -> tuple[EvalResult, jnp.ndarray]:
    """``trajectory_at`` of the profile's trajectory (shape, tf) on ``path``: what ``evaluate`` computes at a
    sample (the profile at u = t / tf, the joint path at s = L sigma(u)), at any times t [M] s."""
    dtype = robot.mass.dtype
    scaling = ProfileScaling(jnp.asarray(path.length, dtype), jnp.asarray(shape, dtype), jnp.asarray(tf, dtype),
                             profile)
    return trajectory_at(robot, Trajectory(path, scaling), t)


def trajectory_states(traj: Trajectory, t) -> JointStates:
    """The joint states of a trajectory at sorted times t [N] (compiled: the scaling, the joint path at s(t)
    by ``path_points``, the chain rule)."""
    t = jnp.asarray(t, jnp.result_type(traj.path.length))
    sc = _scaling_at(traj.scaling, t)
    pts = path_points(traj.path, sc.s)
    return states_at(traj.path, t, sc.sd, sc.sdd, pts._replace(dddq=None))


@jax.jit
def _scaling_at(scaling, t):
    return scaling.sample(t)


def trajectory_jerk(traj: Trajectory, t) -> np.ndarray:
    """The joint jerks d^3 q / dt^3 [N, n] (rad/s^3) of a trajectory whose scaling has a finite path jerk
    (``JerkGridScaling``) at sorted times t [N], by the chain rule
    q_sss s_dot^3 + 3 q_ss s_dot s_ddot + q_s s_dddot (q_s = dq/ds, ...). A scaling without one (s_ddot jumps:
    an impulsive joint jerk) raises ValueError."""
    t = jnp.asarray(t, jnp.result_type(traj.path.length))
    sc = _scaling_at(traj.scaling, t)
    if sc.sddd is None:
        raise ValueError(f"{type(traj.scaling).__name__} has no finite path jerk: its joint jerk is impulsive")
    pts = path_points(traj.path, sc.s)
    sd, sdd, sddd = (np.asarray(v)[:, None] for v in (sc.sd, sc.sdd, sc.sddd))
    return np.asarray(pts.dddq) * sd**3 + 3.0 * np.asarray(pts.ddq) * sd * sdd + np.asarray(pts.dq) * sddd


def evaluate_trajectory(robot: Robot, traj: Trajectory, *, samples: int = DEFAULT_SAMPLES) -> EvalResult:
    """Any trajectory (joint path + time scaling, ``trajax.scaling``) sampled at N times uniform in [0, T] and
    evaluated in full: RNEA at every sample, the drive torques, eq. 5.2, E_elec and the limits, as
    ``evaluate_jit``. The reference evaluation of a timing that is not a profile (``trajax.timing``)."""
    duration = jnp.asarray(traj.duration, robot.mass.dtype)
    return evaluate_states(robot, trajectory_states(traj, uniform_times(duration, samples)), duration)


def summarize(robot: Robot, path, shape, tf, *, samples: int = DEFAULT_SAMPLES, profile: str = "octic") -> Summary:
    """The scalars of ``evaluate`` (the per-sample arrays are not returned)."""
    return evaluate(robot, path, shape, tf, samples=samples, profile=profile).summary


@persistent_jit(compiler_options=ONE_SHOT)
def _evaluate_dynamics(robot: Robot, st: JointStates, tf) -> EvalResult:
    return _dynamics(robot, st, tf)


@persistent_jit(compiler_options=ONE_SHOT)
def _with_drives(robot: Robot, rigid: EvalResult, tf) -> EvalResult:
    """The drive terms on a rigid-body trajectory: tau_d, eq. 5.2, the work, E_elec and the limits."""
    return _finish(robot, rigid, drive_torque(robot, rigid.tau, rigid.qd, rigid.qdd), tf)


def _as_array(x, robot: Robot):
    """A concrete Python or numpy scalar as a () array of the robot's dtype; anything else as it is."""
    if isinstance(x, (int, float, np.number, np.ndarray)) and np.ndim(x) == 0:
        return jnp.asarray(x, robot.mass.dtype)
    return x


def evaluate_jit(robot: Robot, path, shape, tf, *, samples: int = DEFAULT_SAMPLES,
                 profile: str = "octic") -> EvalResult:
    """``evaluate``, compiled as the joint path's states (``joint_states``: its path program is the path
    tables', one per path type, whatever the robot's dynamics) and the RNEA with the summary (one per robot
    structure and sample count, whatever the path and profile). A robot with
    drives runs the rigid-body program (its drive switch cleared) and then the drive terms in a third, small
    one. A Python or numpy scalar shape or tf is passed as an array of the robot's dtype, so that every caller
    shares these programs (the values are the same either way)."""
    shape, tf = _as_array(shape, robot), _as_array(tf, robot)
    return evaluate_states(robot, joint_states(path, shape, tf, samples=samples, profile=profile), tf)


def evaluate_states(robot: Robot, st: JointStates, tf) -> EvalResult:
    """The dynamics half of ``evaluate_jit`` on joint states ``st`` at N samples uniform in [0, tf] (from any
    time scaling): RNEA at every sample, then the drive terms (a small third program where the robot has
    drives, so that the rigid-body program is shared), eq. 5.2, E_elec and the limits."""
    if not robot.has_drives:
        return _evaluate_dynamics(robot, st, tf)
    rigid = _evaluate_dynamics(dataclasses.replace(robot, has_drives=False), st, tf)
    return _with_drives(robot, rigid, jnp.asarray(tf, rigid.t.dtype))


@xla_jit(static_argnames=("samples", "profile"), compiler_options=ELEMENTAL)
def batch_summary(robot: Robot, path, shape, tf, *, samples: int = DEFAULT_SAMPLES,
                  profile: str = "octic") -> Summary:
    """Summaries of a population: shape [B], tf [B] -> Summary of [B] arrays. One compiled call.

    The population is mapped one trajectory at a time (``lax.map``), each vectorised over its own samples:
    every trajectory runs the same loop body whatever B is, so on one device its values do not depend on the
    population's size or on its neighbours (a population of one runs as two), and the memory holds one
    trajectory's intermediates, not B of them (a ``vmap`` over the population puts [B, N, ...] intermediates
    through memory). Through ``jax.shard_map`` over several
    devices XLA would compile this program through its SPMD pipeline, which optimises it otherwise (the last
    bits of some energies and ratios would differ from one device's), so the population evaluator runs each
    device's block with this program (``shard_batched(..., spmd=False)``): the same bits on any device count.
    A caller's compiled loop inlines ``vmapped_summary`` instead."""
    fn = functools.partial(summarize, samples=samples, profile=profile)
    count = shape.shape[0]
    trips = max(count, 2)  # XLA inlines a loop of one trip and optimises it otherwise: one runs as two
    out = jax.lax.map(lambda xs: fn(robot, path, *xs), (pad_rows(shape, trips), pad_rows(tf, trips)))
    return out if trips == count else jax.tree_util.tree_map(lambda a: a[:count], out)


@xla_jit(static_argnames=("samples", "profile"), compiler_options=ELEMENTAL)
def vmapped_summary(robot: Robot, path, shape, tf, *, samples: int = DEFAULT_SAMPLES,
                    profile: str = "octic") -> Summary:
    """``batch_summary``'s values as one ``vmap`` over the population: the program a caller's compiled loop
    inlines (``make_population_evaluator``'s ``traced_fn``: a GA's generations). Inside a loop its [B, N, ...]
    intermediates are allocated once for all iterations rather than once per call. Its last bits depend on
    B."""
    fn = functools.partial(summarize, samples=samples, profile=profile)
    return jax.vmap(fn, in_axes=(None, None, 0, 0))(robot, path, shape, tf)
