"""Time scalings s(t) and trajectories: the second seam, beside the joint path q(s).

A time scaling maps time t in [0, T] to the path parameter s in [0, L] with its rates s_dot, s_ddot. A
trajectory is a joint path plus a time scaling; it can be sampled at any times, and the joint rates follow by
the chain rule (eq. 2.28): qd = q'(s) s_dot, qdd = q'(s) s_ddot + q''(s) s_dot^2.

Scalings (frozen pytrees with ``duration`` and ``sample(t)``):
  * ``ProfileScaling``: one of the thesis's profiles (``trajax.profiles``: octic with index_m, quintic, cubic,
    trapezoid with cruise_ratio) over a travel time tf: s = L sigma(t / tf).
  * ``GridScaling``: a free-form scaling on nodes s_0 = 0 < ... < s_K = L with the squared path speed
    b_k = s_dot(s_k)^2 at the nodes and a constant path acceleration a_k = (b_{k+1} - b_k) / (2 (s_{k+1} - s_k))
    on each interval (so b is linear in s there). It is exact in time: on interval k, which lasts
    dt_k = 2 (s_{k+1} - s_k) / (sqrt(b_k) + sqrt(b_{k+1})), s(t_k + r) = s_k + sqrt(b_k) r + a_k r^2 / 2.
    The convex optimal timings of ``trajax.timing`` are of this form.

``trajax.evaluators.direct.evaluate_trajectory`` samples a trajectory at N times uniform in [0, T] and runs the
direct evaluator's dynamics (RNEA at every sample, the drive terms, eq. 5.2, the limits): the reference
evaluation of any timing; ``trajectory_at`` evaluates it at any given times (a controller's period).

Units: s in the path's unit (m along a Cartesian line, 1 for a joint line), t in s.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from trajax.profiles import profile as profile_fn


class ScalingSample(NamedTuple):
    """A time scaling at times t [N]: s [N], s_dot [N], s_ddot [N]."""

    s: jax.Array
    sd: jax.Array
    sdd: jax.Array


@dataclasses.dataclass(frozen=True)
class ProfileScaling:
    """s(t) = L sigma(t / tf) for a profile of ``trajax.profiles``. Leaves: length L, shape (index_m for the
    octic, cruise_ratio for the trapezoid, ignored otherwise), tf (s). Static: the profile's name."""

    length: jax.Array
    shape: jax.Array
    tf: jax.Array
    profile: str = "octic"

    @property
    def duration(self) -> jax.Array:
        return self.tf

    def sample(self, t) -> ScalingSample:
        prof = profile_fn(self.profile, t / self.tf, self.shape)
        return ScalingSample(self.length * prof.sigma, self.length * prof.dsigma / self.tf,
                             self.length * prof.ddsigma / self.tf**2)


jax.tree_util.register_dataclass(ProfileScaling, data_fields=["length", "shape", "tf"], meta_fields=["profile"])


@dataclasses.dataclass(frozen=True)
class GridScaling:
    """A free-form scaling: nodes s [K + 1] (sorted, s_0 = 0, s_K = L), squared path speeds b [K + 1] >= 0 at
    them. Derived: the constant path acceleration of each interval, a [K], and the node times t [K + 1]."""

    s: jax.Array
    b: jax.Array

    @property
    def acceleration(self) -> jax.Array:
        """a_k = (b_{k+1} - b_k) / (2 (s_{k+1} - s_k)) [K], path units / s^2."""
        return (self.b[1:] - self.b[:-1]) / (2.0 * (self.s[1:] - self.s[:-1]))

    @property
    def node_times(self) -> jax.Array:
        """t_k [K + 1] s: t_0 = 0, t_{k+1} = t_k + 2 (s_{k+1} - s_k) / (sqrt(b_k) + sqrt(b_{k+1}))."""
        sd = jnp.sqrt(self.b)
        dt = 2.0 * (self.s[1:] - self.s[:-1]) / (sd[:-1] + sd[1:])
        return jnp.concatenate([jnp.zeros(1, dt.dtype), jnp.cumsum(dt)])

    @property
    def duration(self) -> jax.Array:
        return self.node_times[-1]

    def sample(self, t) -> ScalingSample:
        tk = self.node_times
        k = jnp.clip(jnp.searchsorted(tk, t, side="right") - 1, 0, self.s.shape[0] - 2)
        r = t - tk[k]
        sd0 = jnp.sqrt(self.b[k])
        a = self.acceleration[k]
        s = jnp.clip(self.s[k] + sd0 * r + 0.5 * a * r * r, self.s[0], self.s[-1])
        return ScalingSample(s, jnp.maximum(sd0 + a * r, 0.0), a)


jax.tree_util.register_dataclass(GridScaling, data_fields=["s", "b"], meta_fields=[])


class Trajectory(NamedTuple):
    """A joint path (``trajax.joint_path``) and a time scaling over it: q(s(t)), t in [0, duration]. Sampled
    and evaluated at any times by ``trajax.evaluators.direct`` (``trajectory_states``, ``evaluate_trajectory``,
    ``trajectory_at``)."""

    path: object
    scaling: ProfileScaling | GridScaling

    @property
    def duration(self) -> jax.Array:
        return self.scaling.duration


def uniform_times(duration, samples: int):
    """t_i = i T / (N - 1) [N]."""
    return jnp.linspace(0.0, 1.0, samples, dtype=jnp.result_type(duration)) * duration
