"""URDF robots: the project's fixtures against Pinocchio's URDF parser, against the TOML models they encode,
and the loader's one-line refusals.

Oracles: ``pinocchio.buildModelFromUrdf`` on the same file (its own parser, fixed-joint merging and RNEA);
the thesis TOML (thesis.urdf must reproduce it to 1e-12); the standard-DH UR5 TOML (ur5.urdf has the
ROS-Industrial link layout: other frames, y axes, lateral offsets, a fixed flange with mass), which must give
the same tool pose (up to UR's base frame, turned by pi about z from base_link) and the same torques.
"""
from pathlib import Path

import jax
import numpy as np
import pinocchio as pin
import pytest

from trajax.dynamics import rnea
from trajax.errors import ModelError
from trajax.kinematics import fk
from trajax.parsers import builtin_robot, load_robot, load_robot_with_warnings
from trajax.urdf import robot_from_urdf_string, robot_to_urdf

DATA = Path(__file__).parent / "data"
FIXTURES = {"thesis": (DATA / "thesis.urdf", "tool0"), "ur5": (DATA / "ur5.urdf", "tool0")}
_REL = 1e-10  # against Pinocchio: round-off only
_SAME = 1e-12  # the same model written two ways


def _states(n, count, seed):
    rng = np.random.default_rng(seed)
    return [tuple(rng.uniform(-lim, lim, n) for lim in (np.pi, 3.0, 10.0)) for _ in range(count)]


def _close(got, expected, tol):
    got, expected = np.asarray(got), np.asarray(expected)
    scale = max(float(np.max(np.abs(expected))), 1.0)
    np.testing.assert_allclose(got, expected, rtol=tol, atol=tol * scale)


def _pin_q(model, q):
    """Pinocchio configuration: continuous joints are (cos q, sin q) there (nq = 2)."""
    parts = []
    for joint, qi in zip(model.joints[1:], q):
        parts.extend([np.cos(qi), np.sin(qi)] if joint.nq == 2 else [qi])
    return np.array(parts)


def _kernels(robot):
    return jax.jit(lambda q, qd, qdd: (fk(robot, q), rnea(robot, q, qd, qdd)))


@pytest.mark.parametrize("name", sorted(FIXTURES))
def test_fixture_matches_pinocchio(name):
    path, tool = FIXTURES[name]
    robot, warnings = load_robot_with_warnings(path)
    assert warnings == []
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    assert model.nv == robot.n_joints == 6
    assert [model.names[i] for i in range(1, model.njoints)] == list(robot.joint_names)
    frame = model.getFrameId(tool)
    f = _kernels(robot)
    for q, qd, qdd in _states(6, 10, 0):
        pose, tau = f(q, qd, qdd)
        pq = _pin_q(model, q)
        pin.framesForwardKinematics(model, data, pq)
        _close(pose.position, data.oMf[frame].translation, _REL)
        _close(pose.rotation, data.oMf[frame].rotation, _REL)
        _close(tau, pin.rnea(model, data, pq, qd, qdd), _REL)


def test_thesis_urdf_is_the_thesis_toml():
    toml, urdf = builtin_robot("thesis"), load_robot(DATA / "thesis.urdf")
    for field in ("joint_rot", "joint_xyz", "axis", "mass", "com", "inertia", "gravity", "base_rot", "base_xyz",
                  "tool_rot", "tool_xyz", "tau_max", "qd_max", "q_min", "q_max"):
        np.testing.assert_array_equal(getattr(urdf, field), getattr(toml, field), err_msg=field)
    f_toml, f_urdf = _kernels(toml), _kernels(urdf)
    for q, qd, qdd in _states(6, 5, 1):
        (p0, t0), (p1, t1) = f_toml(q, qd, qdd), f_urdf(q, qd, qdd)
        _close(p1.position, p0.position, _SAME)
        _close(p1.rotation, p0.rotation, _SAME)
        _close(t1, t0, _SAME)


def test_ur5_urdf_layout_is_the_published_standard_dh():
    """Other link frames (y axes, lateral offsets 0.13585 - 0.1197 + 0.093 = d4), the flange's mass split
    off wrist 3: the same arm as ur5.toml. tool0 in base_link = Rz(pi) (UR's DH base) * DH tool pose."""
    toml, urdf = builtin_robot("ur5"), load_robot(DATA / "ur5.urdf")
    assert not urdf.z_axes and toml.z_axes
    np.testing.assert_allclose(urdf.mass, toml.mass, rtol=1e-15)  # the flange's 0.03 kg merged back
    turn = np.diag([-1.0, -1.0, 1.0])
    f_toml, f_urdf = _kernels(toml), _kernels(urdf)
    for q, qd, qdd in _states(6, 10, 2):
        (p0, t0), (p1, t1) = f_toml(q, qd, qdd), f_urdf(q, qd, qdd)
        _close(p1.position, turn @ p0.position, _SAME)
        _close(p1.rotation, turn @ p0.rotation, _SAME)
        _close(t1, t0, _SAME)


def test_round_trip_through_urdf_keeps_rotations_offsets_and_limits(tmp_path):
    import tomllib

    from trajax.parsers import BUILTIN_DIR, robot_from_dict

    data = tomllib.loads((BUILTIN_DIR / "thesis.toml").read_text())
    data.update(base_rpy_deg=[0.0, 0.0, 30.0], tool_xyz=[0.0, 0.01, 0.1], tool_rpy_deg=[0.0, 90.0, 0.0])
    data["joints"][1]["theta_offset_deg"] = 20.0
    data["joints"][2].update(q_min_deg=-100.0, q_max_deg=120.0)
    robot = robot_from_dict(data, "rotated")
    path = tmp_path / "rotated.urdf"
    path.write_text(robot_to_urdf(robot))
    back = load_robot(path)
    np.testing.assert_allclose(back.q_min[2], np.radians(-100.0), rtol=1e-15)
    assert np.isinf(back.q_max[0]) and back.base_xyz.tolist() == robot.base_xyz.tolist()
    f0, f1 = _kernels(robot), _kernels(back)
    for q, qd, qdd in _states(6, 5, 3):
        (p0, t0), (p1, t1) = f0(q, qd, qdd), f1(q, qd, qdd)
        _close(p1.position, p0.position, _SAME)
        _close(p1.rotation, p0.rotation, _SAME)
        _close(t1, t0, _SAME)


# ---------------------------------------------------------------------------------------------------------
# Small documents for the loader's rules
# ---------------------------------------------------------------------------------------------------------

_INERTIAL = ('<inertial><origin xyz="0.1 0 0"/><mass value="{m}"/>'
             '<inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/></inertial>')


def _urdf(joints, links=None, mass=1.0, inertia=0.01):
    """A chain base -> l1 -> l2 ...: joints = [(name, type, extra xml)]."""
    names = ["base"] + [f"l{k + 1}" for k in range(len(joints))]
    links = links or names
    body = "".join(f'<link name="{n}">{_INERTIAL.format(m=mass, i=inertia) if n != "base" else ""}</link>'
                   for n in links)
    js = "".join(f'<joint name="{name}" type="{jtype}"><parent link="{names[k]}"/><child link="{names[k + 1]}"/>'
                 f'<origin xyz="0 0 0.1" rpy="0.1 0 0"/><axis xyz="0 1 0"/>{extra}</joint>'
                 for k, (name, jtype, extra) in enumerate(joints))
    return f'<robot name="t">{body}{js}</robot>'


LIMIT = '<limit effort="10" velocity="2" lower="-1" upper="1"/>'


def _one_line_error(text, match, **options):
    with pytest.raises(ModelError, match=match) as info:
        robot_from_urdf_string(text, "arm.urdf", **options)
    message = str(info.value)
    assert "\n" not in message and message.startswith("arm.urdf")
    return info.value


def test_missing_tip_link():
    err = _one_line_error(_urdf([("j1", "revolute", LIMIT)]), r"tip_link 'hand': no such link", tip_link="hand")
    assert err.field == "tip_link"


def test_mimic_joint_is_refused():
    text = _urdf([("j1", "revolute", LIMIT), ("j2", "revolute", LIMIT + '<mimic joint="j1"/>')])
    _one_line_error(text, r"joint 'j2' mimics joint 'j1': mimic joints are not supported")


@pytest.mark.parametrize("jtype", ["prismatic", "floating", "planar"])
def test_non_revolute_joint_on_the_chain_is_refused(jtype):
    text = _urdf([("j1", "revolute", LIMIT), ("slide", jtype, LIMIT)])
    _one_line_error(text, rf"joint 'slide' is {jtype}: only revolute, continuous and fixed joints")


def test_zero_effort_limit_is_an_error_unless_overridden():
    text = _urdf([("j1", "revolute", LIMIT), ("j2", "revolute", '<limit effort="0" velocity="2"/>')])
    err = _one_line_error(text, r"joint 'j2': <limit effort> is zero: give limits\['j2'\]\['tau_max'\]")
    assert err.field == "limits"
    robot, warnings = robot_from_urdf_string(text, "arm.urdf", limits={"j2": {"tau_max": 7.5}})
    np.testing.assert_array_equal(robot.tau_max, [10.0, 7.5])
    assert warnings == ["joint 'j2': revolute without <limit lower upper>: no position limits"]
    _one_line_error(_urdf([("j1", "continuous", "")]), r"joint 'j1': <limit effort> is missing")
    _one_line_error(text, r"limits: no moving joint 'j9'", limits={"j9": {"tau_max": 1.0}})
    _one_line_error(text, r"limits\['j2'\]: unknown key 'effort'", limits={"j2": {"effort": 1.0}})


def test_continuous_joints_are_unlimited_and_position_limits_are_read():
    robot, _ = robot_from_urdf_string(_urdf([("j1", "continuous", LIMIT), ("j2", "revolute", LIMIT)]))
    np.testing.assert_array_equal(robot.q_min, [-np.inf, -1.0])
    np.testing.assert_array_equal(robot.q_max, [np.inf, 1.0])
    np.testing.assert_array_equal(robot.axis, [[0.0, 1.0, 0.0]] * 2)


def test_bad_inertia_names_the_link_and_tiny_inertia_is_a_warning():
    bad = _urdf([("j1", "revolute", LIMIT)]).replace('ixx="0.01"', 'ixx="-0.01"')
    _one_line_error(bad, r"link 'l1': inertia: inertia tensor is not positive definite")
    _, warnings = robot_from_urdf_string(_urdf([("j1", "revolute", LIMIT)], mass=0.001, inertia=1e-6))
    assert len(warnings) == 1 and warnings[0].startswith("link 'l1': tiny inertial data")


def test_default_tip_is_the_single_leaf_and_branches_are_ambiguous():
    text = _urdf([("j1", "revolute", LIMIT), ("fix", "fixed", "")])
    robot, _ = robot_from_urdf_string(text)
    assert robot.n_joints == 1 and robot.joint_names == ("j1",)
    np.testing.assert_allclose(robot.mass, [2.0])  # l2 (fixed to l1) merged
    branched = _urdf([("j1", "revolute", LIMIT), ("j2", "revolute", LIMIT)]).replace(
        "</robot>", f'<link name="side"/><joint name="j3" type="prismatic"><parent link="l1"/><child link="side"/>'
                    f'{LIMIT}</joint></robot>')
    _one_line_error(branched, r"the moving chain branches at link 'l1' \(towards 'l2', 'side'\): give tip_link")
    robot, warnings = robot_from_urdf_string(branched, tip_link="l2")
    assert robot.n_joints == 2
    assert warnings == ["joint 'j3' (prismatic) is not on the chain: locked at 0, its links merged into link 'l1'"]
    leaves = text.replace("</robot>", '<link name="cam"/><joint name="c" type="fixed"><parent link="l1"/>'
                                      '<child link="cam"/></joint></robot>')
    _one_line_error(leaves, r"several links after the last moving joint \(l2, cam\): give tip_link")


def test_fixed_child_merges_like_pinocchio(tmp_path):
    """A fixed child with mass, a link fixed to the base and a rotated inertial frame: Pinocchio agrees."""
    text = _urdf([("j0", "fixed", ""), ("j1", "revolute", LIMIT), ("j2", "revolute", LIMIT), ("fix", "fixed", "")])
    text = text.replace('<origin xyz="0.1 0 0"/>', '<origin xyz="0.1 0.02 -0.03" rpy="0.3 -0.2 1.1"/>')
    path = tmp_path / "t.urdf"
    path.write_text(text)
    robot = load_robot(path)
    assert robot.n_joints == 2
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    frame = model.getFrameId("l4")
    f = _kernels(robot)
    for q, qd, qdd in _states(2, 5, 4):
        pose, tau = f(q, qd, qdd)
        pin.framesForwardKinematics(model, data, q)
        _close(pose.position, data.oMf[frame].translation, _REL)
        _close(pose.rotation, data.oMf[frame].rotation, _REL)
        _close(tau, pin.rnea(model, data, q, qd, qdd), _REL)


def test_toml_robots_refuse_urdf_options():
    with pytest.raises(ModelError, match="tip_link applies to URDF robots only"):
        load_robot("thesis", tip_link="tool0")


def test_thousands_of_fixed_links_after_the_tip_load_without_recursion():
    """3,000 fixed links hanging below the last moving link, as one chain (deeper than Python's recursion
    limit): the default tip is the chain's end, and every link's mass is merged into the moving link (an
    oracle: the total mass, and the centre of mass of equal masses spaced along the chain)."""
    import sys

    n_fixed = 3000
    assert n_fixed > sys.getrecursionlimit()
    joints = [("j1", "revolute", LIMIT)] + [(f"f{k}", "fixed", "") for k in range(n_fixed)]
    text = _urdf(joints).replace('rpy="0.1 0 0"', 'rpy="0 0 0"')  # every origin 0.1 m up z
    robot, warnings = robot_from_urdf_string(text)
    assert robot.n_joints == 1 and warnings == []
    np.testing.assert_allclose(robot.mass, [n_fixed + 1.0], rtol=1e-12)
    # link l1 at z = 0 in its frame; link l(k+1) at z = 0.1 k; each com is 0.1 m along its link's x
    np.testing.assert_allclose(np.asarray(robot.com)[0], [0.1, 0.0, 0.1 * n_fixed / 2], rtol=1e-9)
    np.testing.assert_allclose(robot.tool_xyz, [0.0, 0.0, 0.1 * n_fixed], rtol=1e-12)


def test_a_moving_link_without_inertial_is_a_warning():
    text = _urdf([("j1", "revolute", LIMIT), ("j2", "revolute", LIMIT)]).replace(
        '<link name="l1">' + _INERTIAL.format(m=1.0, i=0.01) + '</link>', '<link name="l1"></link>')
    robot, warnings = robot_from_urdf_string(text)
    assert warnings == ["link 'l1' (moved by joint 'j1') has no <inertial>: taken as massless (links fixed to "
                        "it still count)"]
    np.testing.assert_array_equal(robot.mass, [0.0, 1.0])
