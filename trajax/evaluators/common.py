"""What both evaluators share: the time sampling of a trajectory and the one place a ``Summary`` is
assembled from per-sample torques and rates (thesis section 5.3 eq. 5.2, section 5.4 eq. 5.7).

A trajectory is a joint path (``trajax.joint_path``), a time profile with its shape parameter (index_m for
the octic profile, cruise_ratio for the trapezoid, ignored by the quintic and cubic) and a travel time tf. It
is sampled at N points uniform in normalised time u = t / tf, so tf is a traced value: changing it never
recompiles.

Objectives (per trajectory):
  energy E = sum_i int |tau_i| |qd_i| dt  (eq. 5.2, trapezoid rule over the samples), J (tau = tau_d with drives)
  electrical energy E_elec = int max(P, 0) dt - eta int max(-P, 0) dt, P the bus power (``trajax.drives``), J
  work W = int tau . qd dt (signed), J
  max torque ratio max_{i,t} |tau_i| / tau_max_i (eq. 5.7) and its joint (1-based)
  max speed ratio  max_{i,t} |qd_i| / qd_max_i and its joint
  ok = every sample solved and every number finite; feasible = ok and both ratios <= 1.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from trajax.profiles import profile as profile_fn

DEFAULT_SAMPLES = 1001


class Summary(NamedTuple):
    """Scalar results of one trajectory (a leading batch shape [...] when batched)."""

    energy: jnp.ndarray | None  # () J, eq. 5.2 (None where not asked for: ``path_summary``'s totals)
    work: jnp.ndarray | None  # () J, signed int tau . qd dt (None where not asked for)
    max_torque_ratio: jnp.ndarray  # () max |tau_i| / tau_max_i
    max_torque_joint: jnp.ndarray  # () int, 1-based joint of that maximum
    max_speed_ratio: jnp.ndarray  # () max |qd_i| / qd_max_i
    max_speed_joint: jnp.ndarray  # () int, 1-based
    feasible: jnp.ndarray  # () bool: both ratios <= 1 and ok
    ok: jnp.ndarray  # () bool: every sample solved and all values finite
    # () J, E_elec of trajax.drives (bus energy, regeneration credited); None in Summaries built by hand and
    # where not asked for
    energy_electrical: jnp.ndarray | None = None


def make_summary(robot, energy, work, tau_peak, qd_peak, valid, energy_electrical=None) -> Summary:
    """The Summary from accumulated quantities: energy [...] J, work [...] J, tau_peak [..., n] = max_t |tau|
    (N m), qd_peak [..., n] = max_t |qd| (rad/s), valid [...] bool (the joint path solved everywhere),
    energy_electrical [...] J (``trajax.drives``). Torques are the drive torques tau_d where the robot has
    drives (the limits apply to them), else the rigid-body torques. A total given as None (not asked for) is not
    part of ok: ok = valid, finite peaks and finite totals."""
    torque = tau_peak / robot.tau_max
    speed = qd_peak / robot.qd_max
    ok = valid & jnp.all(jnp.isfinite(tau_peak), axis=-1) & jnp.all(jnp.isfinite(qd_peak), axis=-1)
    for total in (energy, work, energy_electrical):
        if total is not None:
            ok = ok & jnp.isfinite(total)
    max_torque = jnp.max(torque, axis=-1)
    max_speed = jnp.max(speed, axis=-1)
    feasible = ok & (max_torque <= 1.0) & (max_speed <= 1.0)
    return Summary(energy, work, max_torque, jnp.argmax(torque, axis=-1) + 1, max_speed,
                   jnp.argmax(speed, axis=-1) + 1, feasible, ok, energy_electrical)


TOTALS = ("energy", "work", "energy_electrical")  # the Summary's integrals over the trajectory


def check_totals(totals) -> tuple[str, ...]:
    """``totals`` as a tuple of distinct names of TOTALS, or ValueError."""
    totals = tuple(totals)
    if len(set(totals)) != len(totals) or not set(totals) <= set(TOTALS):
        raise ValueError(f"totals must be distinct names of {TOTALS}, got {totals!r}")
    return totals


def unit_samples(samples: int, dtype):
    """u_i = i / (N - 1), i = 0 .. N - 1: [N]."""
    return jnp.linspace(0.0, 1.0, samples, dtype=dtype)


def time_samples(length, shape, tf, samples: int, profile: str):
    """t, s, s_dot, s_ddot [N] at N samples uniform in u = t / tf (eq. 2.28 with the chosen profile) for a
    path parameter running over [0, length]."""
    u = unit_samples(samples, jnp.result_type(length))
    prof = profile_fn(profile, u, shape)
    return u * tf, length * prof.sigma, length * prof.dsigma / tf, length * prof.ddsigma / tf**2
