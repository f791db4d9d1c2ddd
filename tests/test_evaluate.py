"""The evaluator: the shipped reference values, batched against one-at-a-time, work-energy, profiles."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trajax.dynamics import kinetic_energy, potential_energy
from trajax.joint_path import closed_form_path
from trajax.evaluators.direct import evaluate_jit
from trajax.parsers import builtin_robot
from trajax.route import make_route

ROBOT = builtin_robot()
N_REFERENCE = 1001  # the reference values' sample count (tests/data/values.md)
N_FAST = 201  # where the property does not depend on the discretisation

# tests/data/values.md (the `reference` fixture): an independent float64 implementation, N = 1001, branch
# (+1, +1, +1), printed with 6 decimals.
_REL = 1e-6
_ROUNDING = 5e-7  # half a unit of the 6th decimal


# Kinetic and potential energy [N] along a trajectory, jitted once (eagerly, each primitive would compile).
_energies = jax.jit(jax.vmap(lambda robot, q, qd: (kinetic_energy(robot, q, qd), potential_energy(robot, q)),
                             in_axes=(None, 0, 0)))


def _close(got, want):
    assert abs(got - want) <= max(_REL * abs(want), _ROUNDING), (got, want)


@pytest.mark.parametrize("route_no", [1, 2, 3])
def test_reference_values(reference, paths, route_no):
    ref = reference["routes"][route_no]
    s = evaluate_jit(ROBOT, paths[route_no], ref["index_m"], ref["tf"], samples=N_REFERENCE).summary
    _close(float(s.energy), ref["energy"])
    _close(float(s.max_torque_ratio), ref["torque"])
    _close(float(s.max_speed_ratio), ref["speed"])
    assert int(s.max_torque_joint) == ref["tj"] and int(s.max_speed_joint) == ref["sj"]
    assert bool(s.feasible) and bool(s.ok)


def test_route_1_signed_work_equals_potential_energy_change(reference, paths):
    res = evaluate_jit(ROBOT, paths[1], 1.8, 1.0, samples=N_REFERENCE)
    _close(float(res.summary.work), reference["route1_work"])
    _, pe = _energies(ROBOT, res.q, res.qd)
    dpe = float(pe[-1] - pe[0])
    assert float(res.summary.work) == pytest.approx(dpe, rel=1e-6)


# The cubic starts and stops with a jump in acceleration: its trapezoid-rule error at N = 1001 is 2e-6.
@pytest.mark.parametrize("profile, shape, rel", [("octic", 1.6, 1e-6), ("quintic", 0.0, 1e-6), ("cubic", 0.0, 5e-6)])
def test_work_energy_on_an_oblique_route(profile, shape, rel):
    """int tau . qd dt = dKE + dPE (both ends at rest, so dKE = 0) for another route and orientation."""
    route = make_route([0.35, -0.1, 0.3], [0.1, 0.25, 0.45], [150.0, 20.0, -35.0])
    res = evaluate_jit(ROBOT, closed_form_path(ROBOT, route), shape, 0.8, samples=N_REFERENCE, profile=profile)
    assert bool(res.summary.ok)
    ke, pe = _energies(ROBOT, res.q, res.qd)
    assert max(float(ke[0]), float(ke[-1])) < 1e-20
    dpe = float(pe[-1] - pe[0])
    assert float(res.summary.work) == pytest.approx(dpe, rel=rel)


def test_work_energy_kinetic_part_midway(paths):
    """Up to the middle sample (moving), the trapezoid work equals dKE + dPE to the rule's accuracy."""
    res = evaluate_jit(ROBOT, paths[3], 1.9, 0.9, samples=N_REFERENCE)
    half = 500
    power = np.sum(np.asarray(res.tau) * np.asarray(res.qd), axis=1)[: half + 1]
    dt = float(res.t[1] - res.t[0])
    work = dt * (power.sum() - 0.5 * (power[0] + power[-1]))
    ke, pe = _energies(ROBOT, res.q, res.qd)
    dke = float(ke[half] - ke[0])
    dpe = float(pe[half] - pe[0])
    assert dke > 0.1
    assert work == pytest.approx(dke + dpe, rel=1e-5)


def test_batched_equals_one_at_a_time(paths, direct_summary):
    """The population call (padded to the shared batch shape) against single-trajectory calls."""
    index_m = np.array([1.46, 1.7, 1.9, 2.18])
    tf = np.array([0.5, 0.8, 1.0, 1.4])
    batch = direct_summary(ROBOT, paths[2], index_m, tf, samples=N_REFERENCE)
    for k in range(4):
        one = evaluate_jit(ROBOT, paths[2], jnp.asarray(index_m[k]), jnp.asarray(tf[k]), samples=N_REFERENCE).summary
        for name in one._fields:
            np.testing.assert_allclose(getattr(batch, name)[k], getattr(one, name), rtol=1e-13, atol=1e-12)


def test_a_trajectorys_batched_values_are_its_own(paths, direct_summary):
    """``batch_summary`` maps the population one trajectory at a time: a trajectory's values, bit for bit, do not
    depend on the population's size, its order or its neighbours (a population of one, which XLA would
    inline as a loop of one trip, included). A vmap over the population fails this at size 3."""
    from trajax.evaluators.direct import batch_summary

    rng = np.random.default_rng(11)
    index_m, tf = rng.uniform(35 / 24, 35 / 16, 16), rng.uniform(0.4, 1.5, 16)
    whole = direct_summary(ROBOT, paths[2], index_m, tf, samples=N_FAST)  # the shared program of 16
    order = rng.permutation(16)
    shuffled = direct_summary(ROBOT, paths[2], index_m[order], tf[order], samples=N_FAST)
    pick = np.array([9, 2, 13])
    three = batch_summary(ROBOT, paths[2], jnp.asarray(index_m[pick]), jnp.asarray(tf[pick]), samples=N_FAST)
    one = batch_summary(ROBOT, paths[2], jnp.asarray(index_m[5:6]), jnp.asarray(tf[5:6]), samples=N_FAST)
    for name in whole._fields:
        w = np.asarray(getattr(whole, name))
        assert np.array_equal(np.asarray(getattr(shuffled, name)), w[order]), name
        assert np.array_equal(np.asarray(getattr(three, name)), w[pick]), name
        assert np.array_equal(np.asarray(getattr(one, name)), w[5:6]), name


def test_two_compiled_halves_equal_evaluate_in_one_program():
    """evaluate_jit runs joint_states and the dynamics as two programs (with drives, a third): every field of
    the result against ``evaluate`` traced whole into one jit, on a joint-space move (a cheap compile; the
    path's own sampling is checked in tests/test_joint_path.py), rigid and with drives."""
    from trajax.evaluators.direct import evaluate
    from trajax.joint_path import joint_line_path
    from trajax.robot import with_drives

    path = joint_line_path(ROBOT, np.radians([0.0, -30.0, 20.0, 0.0, 40.0, 0.0]),
                           np.radians([40.0, -10.0, 50.0, 20.0, 60.0, 30.0]))
    whole = jax.jit(evaluate, static_argnames=("samples",))
    drives = with_drives(ROBOT, gear_ratio=[100.0] * 6, rotor_inertia=[1e-5] * 6, viscous=[0.01] * 6,
                         coulomb=[0.1] * 6, resistance=[0.5] * 6, torque_constant=[0.05] * 6)
    for robot in (ROBOT, drives):
        got = evaluate_jit(robot, path, 1.7, 0.9, samples=51)
        want = whole(robot, path, jnp.asarray(1.7), jnp.asarray(0.9), samples=51)
        for (key, a), b in zip(jax.tree_util.tree_leaves_with_path(got), jax.tree_util.tree_leaves(want)):
            b = np.asarray(b)
            np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13 * max(1.0, float(np.abs(b).max())),
                                       err_msg=jax.tree_util.keystr(key))
    assert float(got.summary.energy_electrical) != float(evaluate_jit(ROBOT, path, 1.7, 0.9, samples=51)
                                                         .summary.energy_electrical)


def test_compile_counter_sees_a_compile(count_compiles):
    """The conftest counter is not blind: a program never seen before compiles exactly once."""
    x, y = jnp.arange(3.0), jnp.arange(3.0) + 1.0
    f = jax.jit(lambda v: jnp.sin(v) * 3.0 + v)  # a new function object: not in any jit cache
    with count_compiles() as c:
        f(x).block_until_ready()
    assert c.count == 1
    with count_compiles() as again:
        f(y).block_until_ready()  # same shape and dtype: cached
    assert again.count == 0


def test_changing_tf_route_or_shape_does_not_recompile(paths, count_compiles):
    """Robot, joint path, shape and tf are traced: a new tf, index_m or route reuses the compiled program."""
    evaluate_jit(ROBOT, paths[1], 1.8, 1.0, samples=N_REFERENCE).summary.energy.block_until_ready()
    with count_compiles() as c:
        evaluate_jit(ROBOT, paths[1], 1.7, 0.6, samples=N_REFERENCE).summary.energy.block_until_ready()
        evaluate_jit(ROBOT, paths[3], 2.0, 1.3, samples=N_REFERENCE).summary.energy.block_until_ready()
    assert c.count == 0


# Time scaling of one path (Hollerbach 1984): the same normalised samples at another tf give q' = q,
# qd' = qd tf / tf', and the inertial and Coriolis torques tau - g(q) scale as (tf / tf')^2 exactly; what is
# left is the rounding of the sample times t_k = k tf / (N - 1) (relative ~1e-15, amplified by the IK).
_SCALING_RTOL = 1e-9


def test_torques_and_speeds_scale_with_travel_time_like_the_dynamics_say(paths):
    """On route 3 at tf = 0.7, 1.0, 1.5 s: (tau - g(q)) tf^2 and qd tf do not depend on tf, nor do the
    path's positions; so max_speed_ratio * tf is one number, the work equals the potential-energy change
    whatever tf (rest to rest), and the energy exceeds |work| (sum of |power| >= |sum of power|)."""
    from trajax.dynamics import gravity_torque

    assert not ROBOT.has_drives  # a drive's viscous friction would scale as 1/tf, not 1/tf^2
    runs = {tf: evaluate_jit(ROBOT, paths[3], 1.8, tf, samples=N_REFERENCE) for tf in (0.7, 1.0, 1.5)}
    ref = runs[1.0]
    g_ref = np.asarray(jax.vmap(lambda q: gravity_torque(ROBOT, q))(ref.q))
    inertial_ref = np.asarray(ref.tau) - g_ref
    scale = np.max(np.abs(inertial_ref))
    for tf, r in runs.items():
        np.testing.assert_allclose(r.q, ref.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(r.qd) * tf, ref.qd, rtol=0, atol=_SCALING_RTOL * np.max(np.abs(ref.qd)))
        g = np.asarray(jax.vmap(lambda q: gravity_torque(ROBOT, q))(r.q))
        np.testing.assert_allclose((np.asarray(r.tau) - g) * tf**2, inertial_ref, rtol=0, atol=_SCALING_RTOL * scale)
        np.testing.assert_allclose(float(r.summary.max_speed_ratio) * tf, float(ref.summary.max_speed_ratio),
                                   rtol=_SCALING_RTOL)
        s = r.summary
        assert float(s.energy) >= abs(float(s.work))
    works = [float(r.summary.work) for r in runs.values()]
    delta_pe = float(potential_energy(ROBOT, ref.q[-1]) - potential_energy(ROBOT, ref.q[0]))
    # the trapezoid rule's error on the work integral at N = 1001 (its power is smooth): below 1e-6 of the
    # energy (route 3 ends at its start's height: delta_pe is rounding and the work nearly cancels)
    energy = min(float(r.summary.energy) for r in runs.values())
    np.testing.assert_allclose(works, delta_pe, rtol=0, atol=1e-6 * energy)
    assert float(runs[0.7].summary.max_torque_ratio) > float(runs[1.5].summary.max_torque_ratio)


def test_float32_is_close_to_float64(paths):
    s64 = evaluate_jit(ROBOT, paths[1], 1.8, 1.0, samples=N_REFERENCE).summary
    s32 = evaluate_jit(ROBOT.astype(jnp.float32), paths[1].astype(jnp.float32), jnp.float32(1.8),
                       jnp.float32(1.0), samples=N_REFERENCE).summary
    assert s32.energy.dtype == jnp.float32
    assert float(s32.energy) == pytest.approx(float(s64.energy), rel=1e-3)
    assert float(s32.max_torque_ratio) == pytest.approx(float(s64.max_torque_ratio), rel=1e-3)


def test_unreachable_samples_are_flagged_not_nan():
    """A route that leaves the workspace (0.9 m out): the summary says so (ok and feasible false) and no NaN
    or Inf reaches any number, summary or per-sample array (they are never read as answers, but a NaN there
    would poison a population's reductions)."""
    route = make_route([0.4, 0.0, 0.5], [0.9, 0.0, 0.5])
    r = evaluate_jit(ROBOT, closed_form_path(ROBOT, route), 1.8, 1.0, samples=N_REFERENCE)
    s = r.summary
    assert not bool(s.ok) and not bool(s.feasible)
    numbers = {k: v for k, v in s._asdict().items() if v is not None and np.asarray(v).dtype.kind == "f"}
    assert {"energy", "work", "max_torque_ratio", "max_speed_ratio"} <= set(numbers)
    for name, value in [*numbers.items(), ("q", r.q), ("qd", r.qd), ("qdd", r.qdd), ("tau", r.tau)]:
        assert np.all(np.isfinite(np.asarray(value))), name
