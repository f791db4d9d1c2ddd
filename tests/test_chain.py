"""The general chain against independent oracles.

- Modified DH: the general FK and RNEA against a private copy of the modified-DH formulas trajax used before
  the general chain (eq. 2.7-2.8, 2.19-2.27), on the thesis robot and Craig's PUMA 560 with a tool offset and
  joint offsets: they must agree to 1e-12.
- Standard DH: FK against Corke-style products Rz(theta) Tz(d) Tx(a) Rx(alpha) written here, RNEA against a
  Pinocchio model built here from the DH table with Pinocchio's own SE3 algebra.
- Arbitrary axes and origins (any n): FK and RNEA against Pinocchio (RevoluteUnaligned joints); the +z fast
  path against the general (Rodrigues) path.
- Base and tool rotations: FK composes them, RNEA sees gravity in the base frame, the closed-form IK
  inverts them.
"""
import copy
import dataclasses
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import pytest

from trajax.dynamics import kinetic_energy, potential_energy, rnea
from trajax.errors import ModelError
from trajax.kinematics import Pose, chain_points, fk, ik, link_frames
from trajax.robot import make_robot
from trajax.parsers import BUILTIN_DIR, builtin_robot, robot_from_dict
from trajax.route import Branch

_SAME = 1e-12  # general form vs the DH formulas: the same arithmetic up to a few roundings
_REL = 1e-10  # against Pinocchio (another implementation): round-off only

THESIS_TOML = tomllib.loads((BUILTIN_DIR / "thesis.toml").read_text())


# ---------------------------------------------------------------------------------------------------------
# The modified-DH formulas of trajax before the general chain (the oracle; kept verbatim in spirit)
# ---------------------------------------------------------------------------------------------------------

def _dh_transform(alpha, a, d, theta):
    ca, sa = jnp.cos(alpha), jnp.sin(alpha)
    ct, st = jnp.cos(theta), jnp.sin(theta)
    zero, one = jnp.zeros_like(ct), jnp.ones_like(ct)
    rot = jnp.stack([jnp.stack([ct, -st, zero]), jnp.stack([ca * st, ca * ct, -sa * one]),
                     jnp.stack([sa * st, sa * ct, ca * one])])
    return rot, jnp.stack([a * one, -sa * d * one, ca * d * one])


def _dh_frames(robot, q):
    theta = q + robot.theta_offset
    rot, pos = jnp.eye(3), jnp.zeros(3)
    rots, poss = [], []
    for i in range(robot.n_joints):
        r_i, p_i = _dh_transform(robot.alpha[i], robot.a[i], robot.d[i], theta[i])
        pos = pos + rot @ p_i
        rot = rot @ r_i
        rots.append(rot)
        poss.append(pos)
    return jnp.stack(rots), jnp.stack(poss)


def _dh_rnea(robot, q, qd, qdd):
    n = robot.n_joints
    theta = q + robot.theta_offset
    z = jnp.array([0.0, 0.0, 1.0])
    w, dw, dv = jnp.zeros(3), jnp.zeros(3), -robot.gravity
    rots, poss, forces, moments = [], [], [], []
    for i in range(n):
        rot, pos = _dh_transform(robot.alpha[i], robot.a[i], robot.d[i], theta[i])
        rt = rot.T
        dv = rt @ (jnp.cross(dw, pos) + jnp.cross(w, jnp.cross(w, pos)) + dv)
        w_in = rt @ w
        w = w_in + qd[i] * z
        dw = rt @ dw + jnp.cross(w_in, qd[i] * z) + qdd[i] * z
        pc = robot.com[i]
        dvc = jnp.cross(dw, pc) + jnp.cross(w, jnp.cross(w, pc)) + dv
        forces.append(robot.mass[i] * dvc)
        moments.append(robot.inertia[i] @ dw + jnp.cross(w, robot.inertia[i] @ w))
        rots.append(rot)
        poss.append(pos)
    f, m = jnp.zeros(3), jnp.zeros(3)
    tau = [None] * n
    for i in reversed(range(n)):
        f_next, m_next = jnp.zeros(3), jnp.zeros(3)
        if i + 1 < n:
            f_next = rots[i + 1] @ f
            m_next = rots[i + 1] @ m + jnp.cross(poss[i + 1], f_next)
        f = f_next + forces[i]
        m = moments[i] + m_next + jnp.cross(robot.com[i], forces[i])
        tau[i] = m[2]
    return jnp.stack(tau)


def _dh_tool(robot, q):
    rots, poss = _dh_frames(robot, q)
    return poss[-1] + rots[-1] @ robot.tool_xyz + robot.base_xyz, rots[-1]


def _puma560():
    """Craig 1986 section 3.7 (a2 = 0.4318, a3 = 0.0203, d3 = 0.15, d4 = 0.4318 m) with d1, a tool offset,
    joint offsets and full inertias: every term of the recursion is exercised."""
    data = copy.deepcopy(THESIS_TOML)
    data["name"] = "puma560"
    data["tool_xyz"] = [0.01, -0.02, 0.1]
    rng = np.random.default_rng(7)
    for i, joint in enumerate(data["joints"]):
        joint["alpha_deg"] = [0, -90, 0, -90, 90, -90][i]
        joint["a"] = [0, 0, 0.4318, 0.0203, 0, 0][i]
        joint["d"] = [0.05, 0, 0.15, 0.4318, 0, 0][i]
        joint["theta_offset_deg"] = [0, 5, -10, 0, 20, 30][i]
        rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        joint["inertia"] = (rot @ np.diag(rng.uniform(0.5, 1.0, 3) * 1e-2) @ rot.T).tolist()
        joint["com"] = (rng.normal(size=3) * 0.05).tolist()
    return robot_from_dict(data, "puma560")


def _states(n_joints, n, seed):
    rng = np.random.default_rng(seed)
    return [tuple(rng.uniform(-lim, lim, n_joints) for lim in (np.pi, 3.0, 10.0)) for _ in range(n)]


def _close(got, expected, tol):
    got, expected = np.asarray(got), np.asarray(expected)
    scale = max(float(np.max(np.abs(expected))), 1.0)
    np.testing.assert_allclose(got, expected, rtol=tol, atol=tol * scale)


@pytest.mark.parametrize("robot", [builtin_robot("thesis"), _puma560()], ids=["thesis", "puma560"])
def test_general_chain_equals_modified_dh_formulas(robot):
    new = jax.jit(lambda q, qd, qdd: (link_frames(robot, q), fk(robot, q), chain_points(robot, q),
                                      rnea(robot, q, qd, qdd), kinetic_energy(robot, q, qd),
                                      potential_energy(robot, q)))

    def old(q, qd, qdd):
        rots, poss = _dh_frames(robot, q)
        com = poss + jnp.einsum("nij,nj->ni", rots, robot.com)
        pe = -jnp.sum(robot.mass * (com @ robot.gravity))
        return (rots, poss), _dh_tool(robot, q), _dh_rnea(robot, q, qd, qdd), pe

    old = jax.jit(old)
    for q, qd, qdd in _states(6, 20, 0):
        (rots, poss), pose, pts, tau, ke, pe = new(q, qd, qdd)
        (rots0, poss0), (p0, r0), tau0, pe0 = old(q, qd, qdd)
        _close(rots, rots0, _SAME)
        _close(poss, poss0, _SAME)
        _close(pose.position, p0, _SAME)
        _close(pose.rotation, r0, _SAME)
        _close(pts[1:-1], poss0 + robot.base_xyz, _SAME)
        _close(tau, tau0, _SAME)
        _close(pe, pe0, _SAME)
        # KE from the oracle's frames: 1/2 qd^T M qd with M from the oracle RNEA columns.
        zero = np.zeros(6)
        g0 = np.asarray(_dh_rnea(robot, q, zero, zero))
        mass = np.stack([np.asarray(_dh_rnea(robot, q, zero, e)) - g0 for e in np.eye(6)], axis=1)
        _close(ke, 0.5 * qd @ mass @ qd, _SAME)


# ---------------------------------------------------------------------------------------------------------
# Standard DH
# ---------------------------------------------------------------------------------------------------------

def _corke_fk(alpha, a, d, theta):
    """Standard DH: T = prod_i Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) (Corke, Robotics Toolbox)."""
    t = np.eye(4)
    for al, ai, di, th in zip(alpha, a, d, theta):
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
        t = t @ np.array([[ct, -st * ca, st * sa, ai * ct], [st, ct * ca, -ct * sa, ai * st],
                          [0, sa, ca, di], [0, 0, 0, 1]])
    return t


def _standard_dh_pinocchio(rows, gravity):
    """Pinocchio model of standard-DH rows: joint i at A_{i-1} = Tz(d) Tx(a) Rx(alpha) of row i-1; link i's
    inertia (given in DH frame {i}) placed by A_i with Pinocchio's SE3 action."""
    model = pin.Model()
    parent = 0
    placements = [pin.SE3(pin.utils.rotate("x", r["alpha"]), np.array([r["a"], 0.0, r["d"]])) for r in rows]
    for i, row in enumerate(rows):
        placement = pin.SE3.Identity() if i == 0 else placements[i - 1]
        joint = model.addJoint(parent, pin.JointModelRZ(), placement, f"j{i + 1}")
        inertia = pin.Inertia(row["mass"], np.array(row["com"]), np.array(row["inertia"]))
        model.appendBodyToJoint(joint, placements[i].act(inertia), pin.SE3.Identity())
        parent = joint
    model.gravity.linear = np.asarray(gravity, float)
    return model


def test_standard_dh_ur5_against_corke_fk_and_pinocchio():
    data = tomllib.loads((BUILTIN_DIR / "ur5.toml").read_text())
    robot = builtin_robot("ur5")
    assert robot.alpha is None and robot.ik_family == "none" and robot.n_joints == 6
    rows = [{"alpha": np.radians(j["alpha_deg"]), "a": j["a"], "d": j["d"], "mass": j["mass"], "com": j["com"],
             "inertia": j["inertia"]} for j in data["joints"]]
    model = _standard_dh_pinocchio(rows, data["gravity"])
    pdata = model.createData()
    f = jax.jit(lambda q, qd, qdd: (fk(robot, q), rnea(robot, q, qd, qdd)))
    for q, qd, qdd in _states(6, 10, 1):
        pose, tau = f(q, qd, qdd)
        t = _corke_fk([r["alpha"] for r in rows], [r["a"] for r in rows], [r["d"] for r in rows], q)
        _close(pose.position, t[:3, 3], _REL)
        _close(pose.rotation, t[:3, :3], _REL)
        _close(tau, pin.rnea(model, pdata, q, qd, qdd), _REL)
    # Universal Robots' zero pose: x = a2 + a3, y = -(d4 + d6), z = d1 - d5.
    np.testing.assert_allclose(fk(robot, jnp.zeros(6)).position, [-0.81725, -0.19145, 0.089159 - 0.09465],
                               atol=1e-15)


def test_standard_dh_tool_offset_is_in_the_last_dh_frame():
    data = tomllib.loads((BUILTIN_DIR / "ur5.toml").read_text())
    data["tool_xyz"] = [0.01, 0.02, 0.15]
    data["tool_rpy_deg"] = [10.0, -20.0, 30.0]
    robot = robot_from_dict(data, "ur5+tool")
    from trajax.route import rpy_to_matrix

    q = np.array([0.3, -1.2, 0.8, 0.4, -0.9, 2.0])
    t = _corke_fk(np.radians([j["alpha_deg"] for j in data["joints"]]), [j["a"] for j in data["joints"]],
                  [j["d"] for j in data["joints"]], q)
    pose = fk(robot, jnp.asarray(q))
    _close(pose.position, t[:3, 3] + t[:3, :3] @ np.array(data["tool_xyz"]), _REL)
    _close(pose.rotation, t[:3, :3] @ rpy_to_matrix(data["tool_rpy_deg"]), _REL)


# ---------------------------------------------------------------------------------------------------------
# Any axes, any n
# ---------------------------------------------------------------------------------------------------------

def _random_chain(n, seed):
    rng = np.random.default_rng(seed)
    rots = np.linalg.qr(rng.normal(size=(n, 3, 3)))[0]
    rots = rots * np.sign(np.linalg.det(rots))[:, None, None]  # proper rotations
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    frames = np.linalg.qr(rng.normal(size=(n, 3, 3)))[0]
    inertia = np.einsum("nij,nj,nkj->nik", frames, rng.uniform(0.5, 1.0, (n, 3)) * 1e-2, frames)
    return make_robot(name=f"random{n}", joint_rot=rots, joint_xyz=rng.normal(size=(n, 3)) * 0.2, axis=axes,
                      theta_offset=rng.uniform(-1, 1, n), mass=rng.uniform(0.5, 3.0, n),
                      com=rng.normal(size=(n, 3)) * 0.05, inertia=inertia, tau_max=np.ones(n), qd_max=np.ones(n),
                      gravity=[0.3, -1.0, -9.7])


@pytest.mark.parametrize("n", [1, 3, 7])
def test_arbitrary_axes_against_pinocchio(n):
    from trajax.pinocchio_model import build_model

    robot = _random_chain(n, n)
    assert not robot.z_axes
    model = build_model(robot)
    pdata = model.createData()
    offset = np.asarray(robot.theta_offset)
    f = jax.jit(lambda q, qd, qdd: (link_frames(robot, q), rnea(robot, q, qd, qdd)))
    for q, qd, qdd in _states(n, 5, 10 + n):
        (rots, poss), tau = f(q, qd, qdd)
        pin.forwardKinematics(model, pdata, q + offset)
        for i in range(n):
            _close(rots[i], pdata.oMi[i + 1].rotation, _REL)
            _close(poss[i], pdata.oMi[i + 1].translation, _REL)
        _close(tau, pin.rnea(model, pdata, q + offset, qd, qdd), _REL)


def test_z_fast_path_equals_the_general_path():
    robot = _puma560()
    general = dataclasses.replace(robot, z_axes=False)
    f = jax.jit(lambda r, q, qd, qdd: (fk(r, q), rnea(r, q, qd, qdd)))
    for q, qd, qdd in _states(6, 5, 3):
        (pose, tau), (pose_g, tau_g) = f(robot, q, qd, qdd), f(general, q, qd, qdd)
        _close(pose.position, pose_g.position, _SAME)
        _close(pose.rotation, pose_g.rotation, _SAME)
        _close(tau, tau_g, _SAME)


# ---------------------------------------------------------------------------------------------------------
# Base and tool rotations
# ---------------------------------------------------------------------------------------------------------

def _rotated_thesis():
    data = copy.deepcopy(THESIS_TOML)
    data["base_rpy_deg"] = [180.0, 0.0, 30.0]  # hung from the ceiling, turned 30 deg
    data["base_xyz"] = [0.1, -0.2, 1.5]
    data["tool_xyz"] = [0.0, 0.03, 0.12]
    data["tool_rpy_deg"] = [0.0, 90.0, 15.0]
    return data, robot_from_dict(data, "thesis-rotated")


def test_base_and_tool_rotation_compose_and_rotate_gravity():
    from trajax.route import rpy_to_matrix

    data, robot = _rotated_thesis()
    plain = builtin_robot("thesis")
    rb, rt = rpy_to_matrix(data["base_rpy_deg"]), rpy_to_matrix(data["tool_rpy_deg"])
    np.testing.assert_allclose(robot.gravity, rb.T @ np.array([0.0, 0.0, -9.81]), atol=1e-15)
    assert robot.ik_family == "puma"
    for q, qd, qdd in _states(6, 5, 4):
        rots, poss = link_frames(plain, jnp.asarray(q))
        pose = fk(robot, jnp.asarray(q))
        expected = rb @ (poss[-1] + rots[-1] @ np.array(data["tool_xyz"])) + np.array(data["base_xyz"])
        _close(pose.position, expected, _SAME)
        _close(pose.rotation, rb @ rots[-1] @ rt, _SAME)
        # gravity along the base's +z (the arm hangs): the plain robot with gravity (0, 0, +9.81) agrees.
        flipped = dataclasses.replace(plain, gravity=jnp.asarray(robot.gravity))
        _close(rnea(robot, q, qd, qdd), rnea(flipped, q, qd, qdd), _SAME)


def test_closed_form_ik_inverts_base_and_tool_rotations():
    _, robot = _rotated_thesis()
    fkj = jax.jit(lambda q: fk(robot, q))
    ikj = jax.jit(lambda p, r: ik(robot, Pose(p, r), Branch(1, 1, 1)))
    rng = np.random.default_rng(5)
    for _ in range(10):  # every branch reaches every reachable pose: fk(ik(fk(q))) = fk(q)
        pose = fkj(rng.uniform(-2.5, 2.5, 6))
        back = fkj(ikj(pose.position, pose.rotation))
        _close(back.position, pose.position, 1e-9)
        _close(back.rotation, pose.rotation, 1e-9)


def test_shapes_and_axes_are_validated():
    base = dict(name="x", joint_rot=np.eye(3)[None], joint_xyz=np.zeros((1, 3)), theta_offset=[0.0],
                mass=[1.0], com=np.zeros((1, 3)), inertia=np.eye(3)[None] * 1e-3, tau_max=[1.0], qd_max=[1.0],
                gravity=[0, 0, -9.81])
    make_robot(axis=[[0.0, 1.0, 0.0]], **base)
    with pytest.raises(ModelError, match="joint 1: axis .* is not a unit vector"):
        make_robot(axis=[[0.0, 2.0, 0.0]], **base)
    with pytest.raises(ModelError, match="not a proper rotation"):
        make_robot(axis=[[0.0, 0.0, 1.0]], **{**base, "joint_rot": -np.eye(3)[None]})
    with pytest.raises(ModelError, match="at least one joint"):
        make_robot(axis=np.zeros((0, 3)), **{**base, "joint_rot": np.zeros((0, 3, 3))})
