"""Robot files: the built-in model, the schema's checks, and the thesis's own (invalid) inertia tensors."""
import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

from trajax.errors import ModelError
from trajax.robot import check_inertia
from trajax.parsers import BUILTIN_DIR, builtin_robot, robot_from_dict

BUILTIN = tomllib.loads((BUILTIN_DIR / "thesis.toml").read_text())


def test_builtin_matches_shipped_reference():
    """The built-in robot file equals the reference copy in tests/data (see its README for the origin)."""
    ref = Path(__file__).resolve().parent / "data" / "thesis_robot.toml"
    assert tomllib.loads(ref.read_text(encoding="utf-8")) == BUILTIN  # a missing file is an error, not a skip
    robot = builtin_robot("thesis")
    assert robot.ik_family == "puma" and robot.n_joints == 6
    np.testing.assert_allclose(np.degrees(robot.alpha), [0, -90, 0, -90, 90, -90])
    np.testing.assert_allclose(robot.a[1:3], [0.138, 0.21])
    np.testing.assert_allclose(robot.d[3], 0.215)
    np.testing.assert_allclose(robot.tau_max, [20, 25, 7, 0.32, 1.1, 0.32])  # Table 6.2


def _with(path, value):
    data = copy.deepcopy(BUILTIN)
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


@pytest.mark.parametrize("path, value, message", [
    (("joints", 1, "mass"), 0.0, "joint 2: mass: must be > 0"),
    (("joints", 0, "tau_max"), -1.0, "joint 1: tau_max: must be > 0"),
    (("joints", 2, "qd_max"), 0.0, "joint 3: qd_max: must be > 0"),
    (("joints", 3, "com"), [0.0, 0.0], "joint 4: com: expected a list of 3"),
    (("joints", 4, "a"), "x", "joint 5: a: expected a number"),
    (("joints", 5, "d"), float("nan"), "joint 6: d: must be finite"),
    (("joints", 0, "colour"), 1.0, "joint 1: unknown key 'colour'"),
    (("joints", 0, "inertia"), KeyError, "joint 1: missing key 'inertia'"),
    (("gravity",), [0, 0], "gravity: expected a list of 3"),
    (("base_rpy_deg",), [0.0, 90.0], "base_rpy_deg: expected a list of 3"),
    (("convention",), "dh", "convention: expected"),
    (("extra",), 1, "unknown key 'extra'"),
    (("name",), KeyError, "missing key 'name'"),
    (("joints", 1, "inertia"), [[1e-3, 1e-4, 0], [0, 1e-3, 0], [0, 0, 1e-3]], "not symmetric"),
])
def test_validation_names_joint_and_key(path, value, message):
    with pytest.raises(ModelError, match=message.replace("(", r"\(").replace("[", r"\[")) as info:
        robot_from_dict(_with(path, value), source="arm.toml")
    assert str(info.value).startswith("arm.toml")


def test_any_number_of_joints_but_not_none():
    data = copy.deepcopy(BUILTIN)
    data["joints"] = data["joints"][:5]
    five = robot_from_dict(data, "arm.toml")
    assert five.n_joints == 5 and five.ik_family == "none"  # no closed form off the PUMA class
    data["joints"] = []
    with pytest.raises(ModelError, match="expected 1 to 64"):
        robot_from_dict(data, "arm.toml")


# The thesis's tensors (section 2.2.1), about each link's CoM: Ie1, Ie3 have negative moments (the
# parallel-axis theorem applied with the wrong sign); Ie5 breaks the triangle inequality; Ie6 is singular.
THESIS_TENSORS = {
    1: np.diag([0.0012, -0.034, -0.0047]),
    3: np.diag([-0.004, 0.0006, -0.0039]),
    5: np.diag([0.000065, 0.000002, 0.00007]),
    6: np.diag([0.00025, 0.0, 0.0004]),
}


@pytest.mark.parametrize("link", sorted(THESIS_TENSORS))
def test_thesis_tensors_are_refused(link):
    data = _with(("joints", link - 1, "inertia"), THESIS_TENSORS[link].tolist())
    with pytest.raises(ModelError, match=rf"joint {link}: inertia") as info:
        robot_from_dict(data, "thesis-original.toml")
    msg = str(info.value)
    if link in (1, 3):
        assert "not positive definite" in msg and "parallel-axis" in msg
    elif link == 5:
        assert "triangle inequality" in msg
    else:
        assert "not positive definite" in msg


def test_thesis_link2_and_4_tensors_pass_the_checks():
    check_inertia("Ie2", np.diag([0.0021, 0.0434, 0.0429]))
    check_inertia("Ie4", np.diag([0.003, 0.0007, 0.0029]))


def test_triangle_inequality_on_principal_moments_of_rotated_tensor():
    rot = np.array([[0.6, -0.8, 0], [0.8, 0.6, 0], [0, 0, 1]])
    bad = rot @ np.diag([1.0, 1.0, 2.5]) @ rot.T
    with pytest.raises(ModelError, match="triangle"):
        check_inertia("x", bad)
    check_inertia("x", rot @ np.diag([1.0, 1.5, 2.4]) @ rot.T)


def test_non_puma_geometry_is_flagged():
    data = _with(("joints", 3, "alpha_deg"), 90.0)
    assert robot_from_dict(data, "x").ik_family == "none"
