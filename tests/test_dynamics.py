"""RNEA against Pinocchio (the thesis robot, and random valid robots drawn by hypothesis) and against the
Lagrangian built by autodiff of independent energy expressions."""
import copy
import dataclasses
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin  # a test dependency (the oracle): missing, the module errors instead of skipping
from hypothesis import given, settings
from hypothesis import strategies as st

from trajax.dynamics import gravity_torque, kinetic_energy, mass_matrix, potential_energy, rnea
from trajax.pinocchio_model import build_model
from trajax.parsers import BUILTIN_DIR, builtin_robot, robot_from_dict

ROBOT = builtin_robot()
_REL = 1e-10  # float64: the two formulations differ only by round-off

rnea_jit = jax.jit(lambda q, qd, qdd: rnea(ROBOT, q, qd, qdd))


def _states(n, seed):
    rng = np.random.default_rng(seed)
    return [tuple(rng.uniform(-lim, lim, 6) for lim in (np.pi, 3.0, 10.0)) for _ in range(n)]


def test_rnea_matches_pinocchio():
    model = build_model(ROBOT)
    data = model.createData()
    offset = np.asarray(ROBOT.theta_offset)
    for q, qd, qdd in _states(30, 0):
        expected = pin.rnea(model, data, q + offset, qd, qdd)
        got = np.asarray(rnea_jit(jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd)))
        scale = np.max(np.abs(expected))
        np.testing.assert_allclose(got, expected, rtol=_REL, atol=_REL * scale)


# Random valid robots: modified-DH geometry, masses, centres of mass, physical inertias (R diag(I) R^T with
# principal moments obeying the triangle inequality, so robot_from_dict's own check accepts them), gravity and
# joint offsets; one jitted RNEA for all of them (the robot is a traced argument, its static fields fixed).
_BUILTIN = tomllib.loads((BUILTIN_DIR / "thesis.toml").read_text())
_rnea_robot = jax.jit(jax.vmap(rnea, in_axes=(None, 0, 0, 0)))
_STATES = 4  # joint states per robot, in one call


def _floats(lo, hi, n):
    return st.lists(st.floats(lo, hi, allow_nan=False, allow_infinity=False), min_size=n, max_size=n)


@st.composite
def _inertia(draw):
    """R diag(I1, I2, I3) R^T: I1, I2 in [1e-4, 1e-1] kg m^2, I3 from just above |I1 - I2| (5 % of the way:
    positive definite even when I1 = I2) up to I1 + I2 (a thin plate), R from a unit quaternion."""
    i1, i2, t = draw(_floats(1e-4, 1e-1, 2)) + draw(_floats(0.05, 1.0, 1))
    i3 = abs(i1 - i2) + t * (i1 + i2 - abs(i1 - i2))
    quat = np.asarray(draw(_floats(-1.0, 1.0, 4)))
    quat = quat / np.linalg.norm(quat) if np.linalg.norm(quat) > 0.1 else np.array([1.0, 0, 0, 0])
    w, x, y, z = quat
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    tensor = rot @ np.diag([i1, i2, i3]) @ rot.T
    return (0.5 * (tensor + tensor.T)).tolist()


@st.composite
def _random_robot(draw):
    data = copy.deepcopy(_BUILTIN)
    data["gravity"] = draw(_floats(-10.0, 10.0, 3))
    for joint in data["joints"]:
        joint["alpha_deg"] = draw(st.floats(-180.0, 180.0))
        joint["a"], joint["d"] = draw(_floats(-0.5, 0.5, 2))
        joint["theta_offset_deg"] = draw(st.floats(-180.0, 180.0))
        joint["mass"] = draw(st.floats(0.05, 10.0))
        joint["com"] = draw(_floats(-0.2, 0.2, 3))
        joint["inertia"] = draw(_inertia())
    robot = robot_from_dict(data, "random")  # validates: every inertia is physical
    return dataclasses.replace(robot, ik_family="none")  # one static structure (the IK family is irrelevant)


@settings(max_examples=25, derandomize=True, deadline=None)
@given(robot=_random_robot(), seed=st.integers(0, 2**31 - 1))
def test_rnea_matches_pinocchio_on_random_valid_robots(robot, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (_STATES, 6))
    qd = rng.uniform(-3.0, 3.0, (_STATES, 6))
    qdd = rng.uniform(-10.0, 10.0, (_STATES, 6))
    got = np.asarray(_rnea_robot(robot, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd)))
    model = build_model(robot)
    data = model.createData()
    offset = np.asarray(robot.theta_offset)
    for k in range(_STATES):
        expected = pin.rnea(model, data, q[k] + offset, qd[k], qdd[k])  # Pinocchio has no joint offsets
        np.testing.assert_allclose(got[k], expected, rtol=_REL, atol=_REL * np.max(np.abs(expected)))


def test_gravity_is_gradient_of_potential_energy():
    grad_pe = jax.jit(jax.grad(lambda q: potential_energy(ROBOT, q)))
    g = jax.jit(lambda q: gravity_torque(ROBOT, q))
    for q, _, _ in _states(10, 1):
        np.testing.assert_allclose(g(q), grad_pe(q), rtol=_REL, atol=1e-12)


def test_mass_matrix_is_spd_and_the_hessian_of_kinetic_energy():
    mm = jax.jit(lambda q: mass_matrix(ROBOT, q))
    hess = jax.jit(lambda q: jax.hessian(lambda qd: kinetic_energy(ROBOT, q, qd))(jnp.zeros(6)))
    for q, _, _ in _states(10, 2):
        m = np.asarray(mm(q))
        np.testing.assert_allclose(m, m.T, atol=1e-14)
        assert np.linalg.eigvalsh(m).min() > 0
        np.testing.assert_allclose(m, hess(q), rtol=1e-10, atol=1e-14)


def test_rnea_equals_euler_lagrange_equations():
    """tau = d/dt dL/dqd - dL/dq with L = KE - PE, differentiated by JAX."""
    def lagrange(q, qd, qdd):
        dke_dqd = lambda q_, qd_: jax.grad(kinetic_energy, argnums=2)(ROBOT, q_, qd_)
        m = jax.jacobian(dke_dqd, argnums=1)(q, qd)
        c = jax.jacobian(dke_dqd, argnums=0)(q, qd)
        dke_dq = jax.grad(kinetic_energy, argnums=1)(ROBOT, q, qd)
        dpe_dq = jax.grad(potential_energy, argnums=1)(ROBOT, q)
        return m @ qdd + c @ qd - dke_dq + dpe_dq

    lj = jax.jit(lagrange)
    for q, qd, qdd in _states(10, 5):
        expected = np.asarray(lj(q, qd, qdd))
        np.testing.assert_allclose(rnea_jit(q, qd, qdd), expected, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))
