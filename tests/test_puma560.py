"""The shipped puma560 against Robotics Toolbox for Python's ``Puma560`` (Corke's DH model of Armstrong,
Khatib and Burdick 1986): the rigid-body torque and the drive torque tau_d from RTB's ``rne`` on random
states, to 1e-9 relative.

RTB's ``rne`` returns the motor-side-free joint torque with the drives included: tau + Jm G^2 qdd (rotor
inertia through the gear) minus its friction (viscous B G^2 qd and Coulomb |G| Tc, Tc two-sided). Its
gravity is [0, 0, -9.81] in the base frame, as the file's. Two changes make the models the same: RTB's
Coulomb friction made symmetric (Tc = +-mean(|Tc+|, |Tc-|), as the file's f = |N| mean), and RTB's link-3
inertia given the file's physical I_zz (the one documented change of the file). For the rigid-body torque
RTB's Jm, B and Tc are set to 0.
"""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trajax.drives import drive_torque
from trajax.dynamics import rnea
from trajax.parsers import builtin_robot

import roboticstoolbox as rtb  # a test dependency (the oracle): missing, the module errors instead of skipping

LINK3_INERTIA = np.diag([0.066, 0.086, 0.02])  # RTB: I_zz = 0.0125 (violates the triangle inequality)


def _rtb_model(drives: bool):
    model = rtb.models.DH.Puma560()
    model.links[2].I = LINK3_INERTIA
    for link in model.links:
        if drives:
            tc = 0.5 * (abs(link.Tc[0]) + abs(link.Tc[1]))
            link.Tc = [tc, -tc]
        else:
            link.Jm, link.B, link.Tc = 0.0, 0.0, [0.0, 0.0]
    return model


@pytest.fixture(scope="module")
def states():
    rng = np.random.default_rng(560)
    k = 12
    return rng.uniform(-np.pi, np.pi, (k, 6)), rng.uniform(-2.0, 2.0, (k, 6)), rng.uniform(-6.0, 6.0, (k, 6))


_torques = jax.jit(jax.vmap(lambda robot, q, qd, qdd: (rnea(robot, q, qd, qdd),
                                                        drive_torque(robot, rnea(robot, q, qd, qdd), qd, qdd)),
                            in_axes=(None, 0, 0, 0)))


def test_file_matches_rtb_parameters():
    """The drive numbers and masses the file copies from RTB, digit for digit (f = |G| mean|Tc|, b = G^2 B; the
    geometry, centres of mass and inertias are checked through the torques below; the position limits are
    not dynamics, and RTB's releases disagree on them)."""
    robot = builtin_robot("puma560")
    model = rtb.models.DH.Puma560()
    g = np.array([link.G for link in model.links])
    np.testing.assert_array_equal(robot.gear_ratio, np.abs(g))
    np.testing.assert_array_equal(robot.rotor_inertia, [link.Jm for link in model.links])
    np.testing.assert_allclose(robot.viscous, g**2 * np.array([link.B for link in model.links]), rtol=1e-15)
    tc = np.array([0.5 * (abs(link.Tc[0]) + abs(link.Tc[1])) for link in model.links])
    np.testing.assert_allclose(robot.coulomb, np.abs(g) * tc, rtol=1e-15)
    np.testing.assert_array_equal(robot.mass[1:], [link.m for link in model.links][1:])


def test_rigid_and_drive_torques_match_rtb_rne(states):
    robot = builtin_robot("puma560")
    q, qd, qdd = states
    tau, tau_d = (np.asarray(x) for x in _torques(robot, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd)))
    rigid, driven = _rtb_model(False), _rtb_model(True)
    for k in range(q.shape[0]):
        want = np.asarray(rigid.rne(q[k], qd[k], qdd[k]))
        want_d = np.asarray(driven.rne(q[k], qd[k], qdd[k]))
        np.testing.assert_allclose(tau[k], want, rtol=0, atol=1e-9 * np.max(np.abs(want)))
        np.testing.assert_allclose(tau_d[k], want_d, rtol=0, atol=1e-9 * np.max(np.abs(want_d)))
        # the drive terms are large here: the comparison checks them, not only the rigid body
        assert np.max(np.abs(want_d - want)) > 0.1 * np.max(np.abs(want))
    # gravity alone (the sign convention): rne(q, 0, 0) is the torque that holds the arm
    zero = np.zeros(6)
    np.testing.assert_allclose(np.asarray(rnea(robot, jnp.asarray(q[0]), jnp.zeros(6), jnp.zeros(6))),
                               rigid.rne(q[0], zero, zero), rtol=0, atol=1e-9 * 50)
