"""The trajectory evaluator: profile -> path -> closed-form IK -> exact joint rates -> RNEA -> objectives
(thesis sections 2.3, 5.2, 5.3 eq. 5.2, 5.4 eq. 5.7).

One trajectory is a route, a profile shape (``index_m`` for the octic profile, ``cruise_ratio`` for the
trapezoid) and a travel time ``tf``. It is sampled at N points uniform in normalised time u = t / tf, so tf
is a traced value: changing it never recompiles. Joint rates are exact along the path:
  qd = q'(s) s_dot,  qdd = q'(s) s_ddot + q''(s) s_dot^2,
with q' and q'' by forward-mode differentiation of the closed-form IK (no finite differences).

Objectives (per trajectory):
  energy E = sum_i int |tau_i| |qd_i| dt  (eq. 5.2, trapezoid rule over the samples), J
  max torque ratio max_{i,t} |tau_i| / tau_max_i (eq. 5.7) and its joint (1-based)
  max speed ratio  max_{i,t} |qd_i| / qd_max_i and its joint
  feasible = both ratios <= 1; ``ok`` = every sample reachable and every number finite.

``evaluate`` returns one trajectory in full; ``summarize`` only the scalars, and ``batch_summary`` is
``jit(vmap(summarize))`` over a population of (shape, tf) pairs: the unit every optimiser calls.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from trajax.dynamics import rnea
from trajax.kinematics import arm_solution, ik_algebraic, resolve_branch, wrap_angle, wrist_line_angle
from trajax.profiles import profile as profile_fn
from trajax.robot import Robot
from trajax.route import Branch, Route, point

DEFAULT_SAMPLES = 1001


class Summary(NamedTuple):
    """Scalar results of one trajectory (a leading batch axis [B] when batched)."""

    energy: jnp.ndarray  # () J, eq. 5.2
    work: jnp.ndarray  # () J, signed int tau . qd dt
    max_torque_ratio: jnp.ndarray  # () max |tau_i| / tau_max_i
    max_torque_joint: jnp.ndarray  # () int, 1-based joint of that maximum
    max_speed_ratio: jnp.ndarray  # () max |qd_i| / qd_max_i
    max_speed_joint: jnp.ndarray  # () int, 1-based
    feasible: jnp.ndarray  # () bool: both ratios <= 1 and ok
    ok: jnp.ndarray  # () bool: reachable everywhere and all values finite


class EvalResult(NamedTuple):
    """One trajectory in full (N samples) with its summary."""

    t: jnp.ndarray  # [N] s
    s: jnp.ndarray  # [N] m, arc length along the route
    position: jnp.ndarray  # [N, 3] m, tool point in the world frame
    q: jnp.ndarray  # [N, 6] rad
    qd: jnp.ndarray  # [N, 6] rad/s
    qdd: jnp.ndarray  # [N, 6] rad/s^2
    tau: jnp.ndarray  # [N, 6] N m
    summary: Summary


class PathSamples(NamedTuple):
    """Joint path and its s-derivatives at the samples, plus the time profile."""

    t: jnp.ndarray  # [N] s
    s: jnp.ndarray  # [N] m
    sd: jnp.ndarray  # [N] m/s
    sdd: jnp.ndarray  # [N] m/s^2
    q: jnp.ndarray  # [N, 6] rad
    dq: jnp.ndarray  # [N, 6] rad/m, dq/ds
    ddq: jnp.ndarray  # [N, 6] rad/m^2
    reachable: jnp.ndarray  # () bool


def time_samples(route: Route, shape, tf, samples: int, profile: str):
    """t, s, s_dot, s_ddot at N samples uniform in u = t / tf (eq. 2.28 with the chosen profile)."""
    dtype = route.start.dtype
    u = jnp.linspace(0.0, 1.0, samples, dtype=dtype)
    prof = profile_fn(profile, u, shape)
    length = route.length
    return u * tf, length * prof.sigma, length * prof.dsigma / tf, length * prof.ddsigma / tf**2


def theta4_reference(robot: Robot, route: Route, s, sigma, e, theta4_start):
    """Continuous theta_4 reference at arc lengths s [N] (section 5.2).

    phi = atan2(A, B) is theta_4 modulo pi; it is unwrapped with period pi along the samples so that the wrist
    passes theta_5 = 0 by a sign change of theta_5 (theta_4 kept) rather than a 180 deg flip of theta_4 and
    theta_6. Exactly singular samples take the previous sample's value (the thesis's theta_4(i) = theta_4(i-1)).
    Returns (reference [N] rad, reachable () bool).
    """
    def one(si):
        arm = arm_solution(robot, point(route, si), route.rotation, sigma, e)
        phi, singular = wrist_line_angle(arm)
        return phi, singular, (arm.rad1 >= 0) & (arm.rad3 >= 0)

    phi, singular, reach = jax.vmap(one)(s)
    idx = jnp.arange(s.shape[0])
    last_valid = jax.lax.cummax(jnp.where(singular, 0, idx), axis=0)
    phi = jnp.where(singular[last_valid], theta4_start, phi[last_valid])
    phi = jnp.unwrap(phi, period=jnp.pi)
    shift = jnp.pi * jnp.round((theta4_start - phi[0]) / jnp.pi)
    return jax.lax.stop_gradient(phi + shift), jnp.all(reach)


def path_samples(robot: Robot, route: Route, shape, tf, *, samples: int = DEFAULT_SAMPLES,
                 profile: str = "octic", branch: Branch = Branch()) -> PathSamples:
    """q(s), q'(s), q''(s) at the trajectory's samples, by nested forward-mode differentiation of the IK."""
    t, s, sd, sdd = time_samples(route, shape, tf, samples, profile)
    alg = resolve_branch(robot, route.start, route.rotation, branch)
    ref, reachable = theta4_reference(robot, route, s, alg.sigma, alg.e, alg.theta4)

    def one(si, ref_i):
        path = lambda x: ik_algebraic(robot, point(route, x), route.rotation, alg.sigma, alg.e, ref_i)
        first = lambda x: jax.jvp(path, (x,), (jnp.ones_like(x),))
        (q, dq), (_, ddq) = jax.jvp(first, (si,), (jnp.ones_like(si),))
        return q, dq, ddq

    q, dq, ddq = jax.vmap(one)(s, ref)
    # No 2 pi jumps: unwrap along the samples, then start in (-pi, pi].
    q = jnp.unwrap(q, axis=0)
    q = q - (q[0] - wrap_angle(q[0]))
    return PathSamples(t, s, sd, sdd, q, dq, ddq, reachable)


def _trapezoid(y, dt):
    return dt * (jnp.sum(y, axis=0) - 0.5 * (y[0] + y[-1]))


def summarize_samples(robot: Robot, tf, qd, tau, reachable, samples: int) -> Summary:
    """Objectives from per-sample rates qd [N, 6] and torques tau [N, 6]."""
    dt = tf / (samples - 1)
    energy = _trapezoid(jnp.sum(jnp.abs(tau) * jnp.abs(qd), axis=1), dt)
    work = _trapezoid(jnp.sum(tau * qd, axis=1), dt)
    torque = jnp.max(jnp.abs(tau), axis=0) / robot.tau_max
    speed = jnp.max(jnp.abs(qd), axis=0) / robot.qd_max
    ok = reachable & jnp.all(jnp.isfinite(tau)) & jnp.all(jnp.isfinite(qd)) & jnp.isfinite(energy)
    max_torque = jnp.max(torque)
    max_speed = jnp.max(speed)
    feasible = ok & (max_torque <= 1.0) & (max_speed <= 1.0)
    return Summary(energy, work, max_torque, jnp.argmax(torque) + 1, max_speed, jnp.argmax(speed) + 1,
                   feasible, ok)


def evaluate(robot: Robot, route: Route, index_m, tf, *, samples: int = DEFAULT_SAMPLES,
             profile: str = "octic", branch: Branch = Branch()) -> EvalResult:
    """One trajectory in full. index_m: profile shape (octic index_m or trapezoid cruise_ratio); tf s."""
    path = path_samples(robot, route, index_m, tf, samples=samples, profile=profile, branch=branch)
    qd = path.dq * path.sd[:, None]
    qdd = path.dq * path.sdd[:, None] + path.ddq * (path.sd**2)[:, None]
    tau = jax.vmap(lambda a, b, c: rnea(robot, a, b, c))(path.q, qd, qdd)
    position = jax.vmap(lambda x: point(route, x))(path.s)
    summary = summarize_samples(robot, tf, qd, tau, path.reachable, samples)
    return EvalResult(path.t, path.s, position, path.q, qd, qdd, tau, summary)


def summarize(robot: Robot, route: Route, index_m, tf, *, samples: int = DEFAULT_SAMPLES,
              profile: str = "octic", branch: Branch = Branch()) -> Summary:
    """The scalars of ``evaluate`` (the per-sample arrays are not returned)."""
    return evaluate(robot, route, index_m, tf, samples=samples, profile=profile, branch=branch).summary


evaluate_jit = jax.jit(evaluate, static_argnames=("samples", "profile", "branch"))


@functools.partial(jax.jit, static_argnames=("samples", "profile", "branch"))
def batch_summary(robot: Robot, route: Route, index_m, tf, *, samples: int = DEFAULT_SAMPLES,
                  profile: str = "octic", branch: Branch = Branch()) -> Summary:
    """Summaries of a population: index_m [B], tf [B] -> Summary of [B] arrays. One compiled call."""
    fn = functools.partial(summarize, samples=samples, profile=profile, branch=branch)
    return jax.vmap(fn, in_axes=(None, None, 0, 0))(robot, route, index_m, tf)
