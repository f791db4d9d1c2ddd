"""Joint-jerk-limited best timings (trajax.timing.jerk) and their scaling (trajax.scaling.JerkGridScaling)
against independent oracles: closed forms of the scaling's pieces (constant acceleration: GridScaling's
formulas; pure jerk: s = c t^3), forward-mode derivatives of s(t), the sampled trajectory's joint jerk by finite
differences of the direct evaluator's joint accelerations, its limits by the direct evaluator, and the
constant-acceleration program's optima as bounds."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trajax.compiled import path_points
from trajax.scaling import GridScaling, JerkGridScaling
from trajax.timing import Trajectory, evaluate_trajectory, optimal_timing, path_dynamics, trajectory_states

K = 100  # grid intervals of the programs here (one path-dynamics table for all tests)
J = 1000.0  # rad/s^3: binds on thesis route 1 (the least time grows from 0.26 s to 0.38 s)
SAMPLES = 4001  # the sampled trajectory's times for its jerk
JERK_SLACK = 1e-3  # the jerk rows hold at the nodes and midpoints; between them (measured: <= 1.3e-4), to this
RATIO_SLACK = 1e-3
# compiled once: eager, each scaling call would dispatch (and compile) its dozens of small operations
_sample = jax.jit(lambda sc, t: sc.sample(t))
_interval_times = jax.jit(lambda sc: sc.interval_times)
_node_times = jax.jit(lambda sc: sc.node_times)


@jax.jit
def _rates_by_autodiff(sc, t):
    """d/dt of s, s_dot and s_ddot at times t [N] by forward mode."""
    one = lambda f: jax.vmap(jax.jacfwd(lambda u: f(u[None])[0]))(t)
    return tuple(one(lambda u, name=name: getattr(sc.sample(u), name)) for name in ("s", "sd", "sdd"))


def _scaling() -> tuple[JerkGridScaling, float, float]:
    """A consistent JerkGridScaling on K = 8 nodes of h = 1/8: pure-jerk ends, constant acceleration a on
    interior intervals 1 and 2 and -c on 4, 5 and 6 (interval 3 linear between), c chosen so that the last
    interval's pure jerk meets a_7 = -2 b_7 / (3 h). Returns it, a and c."""
    k, h = 8, 0.125
    b, a = np.zeros(k + 1), np.zeros(k + 1)
    b[1] = 0.3
    acc = 2.0 * b[1] / (3.0 * h)
    a[1:4] = acc
    b[2], b[3] = b[1] + 2 * h * acc, b[1] + 4 * h * acc
    c = 2.0 * (b[3] + h * acc) / (17.0 * h)
    a[4:8] = -c
    b[4] = b[3] + h * (acc - c)
    b[5:8] = b[4] - 2.0 * h * c * np.arange(1, 4)
    return JerkGridScaling(jnp.arange(k + 1) * h, jnp.asarray(b), jnp.asarray(a)), acc, c


def test_constant_acceleration_intervals_match_grid_scaling():
    """Where a_k = a_{k+1}, an interval lasts 2 h / (sqrt(b_k) + sqrt(b_{k+1})) and is sampled as
    GridScaling's s_k + sqrt(b_k) r + a r^2 / 2; the path acceleration is continuous at every node."""
    sc, _, _ = _scaling()
    grid = GridScaling(sc.s, sc.b)
    dt, gdt = np.asarray(_interval_times(sc)), np.diff(np.asarray(_node_times(grid)))
    const = [1, 2, 4, 5, 6]
    np.testing.assert_allclose(dt[const], gdt[const], rtol=1e-13)
    tk, gk = np.asarray(_node_times(sc)), np.asarray(_node_times(grid))
    frac = np.linspace(0.05, 0.95, 7)
    for k in const:
        x, y = _sample(sc, jnp.asarray(tk[k] + frac * dt[k])), _sample(grid, jnp.asarray(gk[k] + frac * gdt[k]))
        np.testing.assert_allclose(np.asarray(x.s), np.asarray(y.s), rtol=1e-13)
        np.testing.assert_allclose(np.asarray(x.sd), np.asarray(y.sd), rtol=1e-12)
        np.testing.assert_allclose(np.asarray(x.sdd), np.asarray(y.sdd), rtol=1e-12)
        np.testing.assert_allclose(np.asarray(x.sddd), 0.0, atol=1e-12)
    eps = 1e-9
    left, right = _sample(sc, jnp.asarray(tk[1:-1] - eps)), _sample(sc, jnp.asarray(tk[1:-1] + eps))
    np.testing.assert_allclose(np.asarray(left.sdd), np.asarray(right.sdd), atol=1e-6)


def test_end_intervals_are_pure_jerk():
    """On the first interval s = c t^3 with c = b_1^(3/2) / (27 h^2), for 3 h / sqrt(b_1); mirrored at the end:
    s = L - c' (T - t)^3."""
    sc, _, _ = _scaling()
    h, b = 0.125, np.asarray(sc.b)
    c0, c1 = b[1] ** 1.5 / (27 * h * h), b[7] ** 1.5 / (27 * h * h)
    dt = np.asarray(_interval_times(sc))
    assert dt[0] == pytest.approx(3 * h / np.sqrt(b[1]), rel=1e-14)
    assert dt[-1] == pytest.approx(3 * h / np.sqrt(b[7]), rel=1e-14)
    T = float(np.asarray(_node_times(sc))[-1])
    t = np.linspace(0.0, 0.99, 9) * dt[0]  # t = dt_0 is node 1, where interval 1 begins
    x = _sample(sc, jnp.asarray(t))
    np.testing.assert_allclose(np.asarray(x.s), c0 * t**3, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(np.asarray(x.sd), 3 * c0 * t**2, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(np.asarray(x.sdd), 6 * c0 * t, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(np.asarray(x.sddd), 6 * c0, rtol=1e-13)
    rho = np.linspace(0.0, 1.0, 9) * dt[-1]
    y = _sample(sc, jnp.asarray(T - rho[::-1]))
    np.testing.assert_allclose(np.asarray(y.s), 1.0 - c1 * rho[::-1] ** 3, rtol=1e-13)
    np.testing.assert_allclose(np.asarray(y.sdd), -6 * c1 * rho[::-1], rtol=1e-12, atol=1e-13)


def test_nodes_and_rates():
    """sample at the node times (and just before them, from the interval they end) returns the nodes' s,
    s_dot = sqrt(b) and a; s_dot, s_ddot and s_dddot are the forward-mode derivatives of s(t)."""
    sc, _, _ = _scaling()
    tk = _node_times(sc)
    for t in (tk, tk[1:] * (1 - 1e-15)):
        x = _sample(sc, t)
        idx = slice(None) if t.shape[0] == tk.shape[0] else slice(1, None)
        np.testing.assert_allclose(np.asarray(x.s), np.asarray(sc.s)[idx], atol=1e-12)
        np.testing.assert_allclose(np.asarray(x.sd) ** 2, np.asarray(sc.b)[idx], atol=1e-11)
        np.testing.assert_allclose(np.asarray(x.sdd), np.asarray(sc.a)[idx], atol=1e-9)
    t = jnp.linspace(0.01, 0.99, 41) * tk[-1]
    x = _sample(sc, t)
    ds, dsd, dsdd = _rates_by_autodiff(sc, t)
    np.testing.assert_allclose(ds, x.sd, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(dsd, x.sdd, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(dsdd, x.sddd, rtol=1e-10, atol=1e-10)


@pytest.fixture(scope="module")
def route(robot, paths):
    """Route 1's path, dynamics at K intervals, and the constant-acceleration program's least time and least
    energy at 1 s (no jerk limit)."""
    pd = path_dynamics(robot, paths[1], K)
    return dict(path=paths[1], pd=pd, time=optimal_timing(robot, paths[1], "time", dynamics=pd),
                energy=optimal_timing(robot, paths[1], "thesis", 1.0, dynamics=pd))


@pytest.fixture(scope="module")
def jerk_time(robot, route):
    """{J: the jerk-limited least time} for a binding limit and two loose ones."""
    return {j: optimal_timing(robot, route["path"], "time", dynamics=route["pd"], joint_jerk_max=j)
            for j in (J, 1e4, 1e5)}


def _joint_jerk(path, scaling, t):
    """d^3 q / dt^3 [N, n] at times t two ways: the chain rule on the scaling's s..s_dddot and the path's
    q'..q''' at s(t), and central differences of the direct evaluator's joint accelerations (at the
    midpoints of t)."""
    x = _sample(scaling, jnp.asarray(t))
    pts = path_points(path, x.s)
    sd, sdd, sddd = (np.asarray(v)[:, None] for v in (x.sd, x.sdd, x.sddd))
    chain = np.asarray(pts.dq) * sddd + 3 * np.asarray(pts.ddq) * sd * sdd + np.asarray(pts.dddq) * sd**3
    qdd = np.asarray(trajectory_states(Trajectory(path, scaling), t).qdd)
    return chain, np.diff(qdd, axis=0) / np.diff(t)[:, None]


def test_least_time_meets_jerk_and_limits(robot, route, jerk_time):
    """The jerk-limited least time's trajectory, sampled at 4001 times: its joint jerk (chain rule and finite
    differences of the evaluator's qdd) stays within J to JERK_SLACK and reaches it (the limit binds); the
    direct evaluator's torque and speed ratios stay within 1 + RATIO_SLACK; the time is longer than without
    the limit, and the SCP answers a local optimum after a few programs."""
    ans = jerk_time[J]
    assert ans.feasible and not ans.global_optimum and 2 <= ans.iterations <= 30
    assert isinstance(ans.scaling, JerkGridScaling)
    assert max(ans.kkt) < 1e-6
    t = np.linspace(0.0, ans.duration, SAMPLES)
    chain, fd = _joint_jerk(route["path"], ans.scaling, t)
    assert np.max(np.abs(chain)) / J <= 1 + JERK_SLACK
    assert np.max(np.abs(fd)) / J <= 1 + JERK_SLACK
    assert np.max(np.abs(chain)) / J > 0.99
    summary = evaluate_trajectory(robot, Trajectory(route["path"], ans.scaling), samples=1001).summary
    assert bool(summary.ok)
    assert float(summary.max_torque_ratio) <= 1 + RATIO_SLACK
    assert float(summary.max_speed_ratio) <= 1 + RATIO_SLACK
    assert ans.duration > 1.2 * route["time"].duration
    assert ans.duration == pytest.approx(ans.value, rel=1e-4)  # Simpson's time against the exact one


def test_least_time_tends_to_the_jerk_free_one(route, jerk_time):
    """The least time falls as J grows, to this formulation's optimum without jerk rows (``lower_bound``,
    within 1e-4 at J = 1e5), which is itself longer than the constant-acceleration program's (the pure-jerk
    end intervals; the gap shrinks as sqrt(h): 12 % at K = 100)."""
    times = [jerk_time[j].value for j in (J, 1e4, 1e5)]
    assert times[0] > times[1] > times[2] * (1 - 1e-9)
    loose = jerk_time[1e5]
    assert loose.value == pytest.approx(loose.lower_bound, rel=1e-4)
    assert loose.lower_bound >= route["time"].value
    assert loose.duration == pytest.approx(route["time"].duration, rel=0.15)


def test_least_energy_with_jerk(robot, route, jerk_time):
    """The least thesis energy at 1 s under the jerk limit: at least the constant-acceleration program's and
    this formulation's jerk-free one (``lower_bound``), the motion ends by 1 s, its sampled jerk within J and
    its resampled energy agrees with the program's."""
    ans = optimal_timing(robot, route["path"], "thesis", 1.0, dynamics=route["pd"], joint_jerk_max=J)
    assert ans.feasible and ans.objective == "thesis"
    assert ans.value >= route["energy"].value
    assert ans.value >= ans.lower_bound
    assert 0.999 < ans.duration <= 1.0
    t = np.linspace(0.0, ans.duration, SAMPLES)
    chain, _ = _joint_jerk(route["path"], ans.scaling, t)
    assert np.max(np.abs(chain)) / J <= 1 + JERK_SLACK
    summary = evaluate_trajectory(robot, Trajectory(route["path"], ans.scaling), samples=1001).summary
    assert float(summary.max_torque_ratio) <= 1 + RATIO_SLACK
    assert float(summary.energy) == pytest.approx(ans.value, rel=5e-3)


def test_too_short_for_the_jerk_limit_is_infeasible(robot, route, jerk_time):
    """A duration the constant-acceleration program meets but the jerk limit does not: an answer with
    feasible False and the jerk-limited least time."""
    short = 0.5 * (route["time"].duration + jerk_time[J].duration)
    ans = optimal_timing(robot, route["path"], "thesis", short, dynamics=route["pd"], joint_jerk_max=J)
    assert not ans.feasible and ans.scaling is None
    assert ans.min_time == pytest.approx(jerk_time[J].value, rel=1e-9)
    with pytest.raises(ValueError):
        optimal_timing(robot, route["path"], "electrical", 1.0, dynamics=route["pd"], joint_jerk_max=J)
