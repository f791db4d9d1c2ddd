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
  * ``JerkGridScaling``: a rest-to-rest scaling with a continuous path acceleration (so a finite path jerk):
    b_k and a_k = s_ddot(s_k) at the nodes, a linear in s on the interior intervals and pure-jerk segments
    s = c t^3 on the first and last ones (``trajax.timing.jerk``'s joint-jerk-limited timings).

``trajax.evaluators.direct.evaluate_trajectory`` samples a trajectory at N times uniform in [0, T] and runs the
direct evaluator's dynamics (RNEA at every sample, the drive terms, eq. 5.2, the limits): the reference
evaluation of any timing; ``trajectory_at`` evaluates it at any given times (a controller's period).

Units: s in the path's unit (m along a Cartesian line, 1 for a joint line), t in s.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from trajax.profiles import profile as profile_fn


class ScalingSample(NamedTuple):
    """A time scaling at times t [N]: s [N], s_dot [N], s_ddot [N], and the path jerk s_dddot [N] where the
    scaling has a finite one (``JerkGridScaling``; None for the others)."""

    s: jax.Array
    sd: jax.Array
    sdd: jax.Array
    sddd: jax.Array | None = None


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


def _cumulative(dt) -> jax.Array:
    """Node times [K + 1] from interval times dt [K]: t_0 = 0."""
    return jnp.concatenate([jnp.zeros(1, dt.dtype), jnp.cumsum(dt)])


def _interval(tk, t) -> jax.Array:
    """The interval k [N] of each time t [N] between the node times tk [K + 1] (the last one includes its end)."""
    return jnp.clip(jnp.searchsorted(tk, t, side="right") - 1, 0, tk.shape[0] - 2)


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
        return _cumulative(2.0 * (self.s[1:] - self.s[:-1]) / (sd[:-1] + sd[1:]))

    @property
    def duration(self) -> jax.Array:
        return self.node_times[-1]

    def sample(self, t) -> ScalingSample:
        tk = self.node_times
        k = _interval(tk, t)
        r = t - tk[k]
        sd0 = jnp.sqrt(self.b[k])
        a = self.acceleration[k]
        s = jnp.clip(self.s[k] + sd0 * r + 0.5 * a * r * r, self.s[0], self.s[-1])
        return ScalingSample(s, jnp.maximum(sd0 + a * r, 0.0), a)


jax.tree_util.register_dataclass(GridScaling, data_fields=["s", "b"], meta_fields=[])

# Gauss-Legendre rule on [0, 1] for the interior intervals' times: 1 / sqrt(b) is smooth there (b > 0), and
# 16 points integrate it to rounding for the variations of b a grid interval sees (a factor 2^(4/3) next to a
# rest end, measured error < 1e-15 relative).
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(16)
_GL_X, _GL_W = 0.5 * (_GL_NODES + 1.0), 0.5 * _GL_WEIGHTS
# |z| below this: the series of the Stumpff-type functions below (error < 0.1^9 / 18! relative)
_SERIES_Z = 0.1


def _stumpff(z):
    """(C0, C1, C2)(z) = (cosh sqrt(z), sinh sqrt(z) / sqrt(z), (cosh sqrt(z) - 1) / z), continued by cos and
    sin for z < 0 and by their series near 0: with kappa = z / r^2, sigma(r) = a r^2 C2 + v r C1 solves
    sigma'' = a + kappa sigma, sigma(0) = 0, sigma'(0) = v, and sigma' = a r C1 + v C0."""
    small = jnp.abs(z) < _SERIES_Z
    zs = jnp.where(small, 0.0, z)  # the closed forms away from 0 only: no 0 / 0 in the branch not taken
    root = jnp.sqrt(jnp.abs(zs))
    c0 = jnp.where(zs > 0, jnp.cosh(root), jnp.cos(root))
    c1 = jnp.where(zs > 0, jnp.sinh(root), jnp.sin(root)) / jnp.where(small, 1.0, root)
    c2 = (c0 - 1.0) / jnp.where(small, 1.0, zs)
    s0, s1, s2 = jnp.zeros_like(z), jnp.zeros_like(z), jnp.zeros_like(z)
    for n in range(8, -1, -1):  # Horner: sum_n z^n / (2n)!, z^n / (2n + 1)!, z^n / (2n + 2)!
        s0 = s0 * z + 1.0 / math.factorial(2 * n)
        s1 = s1 * z + 1.0 / math.factorial(2 * n + 1)
        s2 = s2 * z + 1.0 / math.factorial(2 * n + 2)
    return jnp.where(small, s0, c0), jnp.where(small, s1, c1), jnp.where(small, s2, c2)


@dataclasses.dataclass(frozen=True)
class JerkGridScaling:
    """A rest-to-rest scaling with a continuous path acceleration: nodes s [K + 1] (sorted, s_0 = 0, s_K = L,
    K >= 3, widths h_k = s_{k+1} - s_k), squared path speeds b [K + 1] and path accelerations a [K + 1]
    (path units / s^2) at them, b_0 = b_K = a_0 = a_K = 0 (the rests; their stored values are not read).

    Interior intervals (k = 1 .. K - 2): a(s) is linear in s, so with sigma = s - s_k
      b(sigma) = b_k + 2 a_k sigma + (a_{k+1} - a_k) sigma^2 / h_k,  b_{k+1} = b_k + h_k (a_k + a_{k+1})
    (the caller keeps b > 0 on them); the interval lasts int_0^h_k dsigma / sqrt(b) (Gauss-Legendre), and in time
    sigma'' = a_k + kappa sigma (kappa = (a_{k+1} - a_k) / h_k) is solved in closed form (``_stumpff``).
    End intervals: pure jerk from and to rest, s = c t^3 (s_dot = 3 c t^2, s_ddot = 6 c t, s_dddot = 6 c):
    b(s) = b_1 (s / h_0)^(4/3), so c = b_1^(3/2) / (27 h_0^2), the interval lasts 3 h_0 / sqrt(b_1) and ends with
    s_ddot = 2 b_1 / (3 h_0); mirrored at the end (s_ddot = -2 b_{K-1} / (3 h_{K-1}) at s_{K-1}). The
    acceleration is continuous where a_1 and a_{K-1} take these values (the timing programs impose them)."""

    s: jax.Array
    b: jax.Array
    a: jax.Array

    @property
    def interval_times(self) -> jax.Array:
        """dt_k [K] s: 3 h / sqrt(b) on the end intervals, int ds / sqrt(b(s)) on the interior ones."""
        h = self.s[1:] - self.s[:-1]
        b0, a0, a1 = self.b[:-1], self.a[:-1], self.a[1:]
        sig = h[:, None] * _GL_X[None, :]
        bq = b0[:, None] + 2.0 * a0[:, None] * sig + ((a1 - a0) / h)[:, None] * sig**2
        inner = h[1:-1] * jnp.sum(_GL_W[None, :] / jnp.sqrt(bq[1:-1]), axis=1)
        ends = 3.0 * h[jnp.array([0, -1])] / jnp.sqrt(self.b[jnp.array([1, -2])])
        return jnp.concatenate([ends[:1], inner, ends[1:]])

    @property
    def node_times(self) -> jax.Array:
        """t_k [K + 1] s, t_0 = 0."""
        return _cumulative(self.interval_times)

    @property
    def duration(self) -> jax.Array:
        return self.node_times[-1]

    def sample(self, t) -> ScalingSample:
        """s, s_dot, s_ddot, s_dddot at times t [N] (clipped to [0, duration])."""
        tk = self.node_times
        K = self.s.shape[0] - 1
        k = _interval(tk, t)
        dt = tk[k + 1] - tk[k]
        r = jnp.clip(t - tk[k], 0.0, dt)
        h = self.s[k + 1] - self.s[k]
        # interior: the closed form of sigma'' = a_k + kappa sigma from (0, sqrt(b_k))
        kappa = (self.a[k + 1] - self.a[k]) / h
        v0, a0 = jnp.sqrt(jnp.maximum(self.b[k], 0.0)), self.a[k]
        c0, c1, c2 = _stumpff(kappa * r * r)
        sig = jnp.clip(a0 * r * r * c2 + v0 * r * c1, 0.0, h)
        sd = a0 * r * c1 + v0 * c0
        sdd = a0 + kappa * sig
        # ends: s = c t^3 from the start, s = L - c (T - t)^3 to the end
        first, last = k == 0, k == K - 1
        bend = jnp.where(first, self.b[1], self.b[K - 1])
        c = jnp.maximum(bend, 0.0) ** 1.5 / (27.0 * h * h)
        rho = jnp.where(first, r, dt - r)
        sig_end = jnp.where(first, c * rho**3, h - c * rho**3)
        end = first | last
        s = self.s[k] + jnp.clip(jnp.where(end, sig_end, sig), 0.0, h)
        return ScalingSample(s, jnp.maximum(jnp.where(end, 3.0 * c * rho**2, sd), 0.0),
                             jnp.where(first, 6.0 * c * rho, jnp.where(last, -6.0 * c * rho, sdd)),
                             jnp.where(end, 6.0 * c, kappa * sd))


jax.tree_util.register_dataclass(JerkGridScaling, data_fields=["s", "b", "a"], meta_fields=[])


class Trajectory(NamedTuple):
    """A joint path (``trajax.joint_path``) and a time scaling over it: q(s(t)), t in [0, duration]. Sampled
    and evaluated at any times by ``trajax.evaluators.direct`` (``trajectory_states``, ``evaluate_trajectory``,
    ``trajectory_at``)."""

    path: object
    scaling: ProfileScaling | GridScaling | JerkGridScaling

    @property
    def duration(self) -> jax.Array:
        return self.scaling.duration


def uniform_times(duration, samples: int):
    """t_i = i T / (N - 1) [N]."""
    return jnp.linspace(0.0, 1.0, samples, dtype=jnp.result_type(duration)) * duration
