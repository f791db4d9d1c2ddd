"""Write the URDF fixtures of tests/data/ (run from the repository root; the files are committed).

- thesis.urdf: the thesis robot (trajax/robots/thesis.toml) through ``trajax.urdf.robot_to_urdf``.
- ur5.urdf: the UR5 in the link layout of ROS-Industrial's ur_description (pre-2020 ur5.urdf.xacro: joint
  axes along y and z, the lateral offsets 0.13585, -0.1197 and 0.093 m that sum to the DH d4 = 0.10915 m,
  a fixed ``base`` frame turned by pi about z, which is Universal Robots' DH base frame), with a fixed
  ``flange`` and ``tool0`` after wrist 3. Its inertial data are those of trajax/robots/ur5.toml (Universal
  Robots' published DH, masses and centres of mass; approximate inertias: see that file), moved from the
  DH link frames into the URDF link frames; wrist 3's 0.1879 kg is split into the wrist_3_link body and a
  0.03 kg flange disc on the flange link, so that the loader has a fixed child's mass to merge back.
The frame changes are computed here with plain numpy (not with trajax's kinematics).
"""
import math
from pathlib import Path

import numpy as np

import trajax
from trajax.parsers import builtin_robot
from trajax.urdf import matrix_rpy, robot_to_urdf

trajax.configure()  # float64 and the library's XLA options (trajax.precision)

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"


def rot(axis, angle):
    c, s = math.cos(angle), math.sin(angle)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis].astype(float)


def hom(r, p):
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = r, p
    return t


def rpy(r, p, y):
    return rot("z", y) @ rot("y", p) @ rot("x", r)


# ur_description (ROS-Industrial), ur5.urdf.xacro before the 2020 rewrite: name, parent, child, xyz, rpy, axis.
UR5_JOINTS = [
    ("shoulder_pan_joint", "base_link", "shoulder_link", (0, 0, 0.089159), (0, 0, 0), (0, 0, 1)),
    ("shoulder_lift_joint", "shoulder_link", "upper_arm_link", (0, 0.13585, 0), (0, math.pi / 2, 0), (0, 1, 0)),
    ("elbow_joint", "upper_arm_link", "forearm_link", (0, -0.1197, 0.425), (0, 0, 0), (0, 1, 0)),
    ("wrist_1_joint", "forearm_link", "wrist_1_link", (0, 0, 0.39225), (0, math.pi / 2, 0), (0, 1, 0)),
    ("wrist_2_joint", "wrist_1_link", "wrist_2_link", (0, 0.093, 0), (0, 0, 0), (0, 0, 1)),
    ("wrist_3_joint", "wrist_2_link", "wrist_3_link", (0, 0, 0.09465), (0, 0, 0), (0, 1, 0)),
]
# Fixed frames: 'base' (UR's DH base: base_link turned by -pi about z), flange (x along the tool axis, as
# ur_description's ee_link) and tool0 (ur_description's tool0 in wrist_3_link: xyz 0 0.0823 0, rpy -pi/2 0 0).
T_BASE = hom(rpy(0, 0, -math.pi), np.zeros(3))
T_FLANGE = hom(rpy(0, 0, math.pi / 2), np.array([0, 0.0823, 0]))
T_TOOL0_IN_WRIST3 = hom(rpy(-math.pi / 2, 0, 0), np.array([0, 0.0823, 0]))
FLANGE_MASS, FLANGE_R, FLANGE_H = 0.03, 0.0315, 0.006  # a steel-like disc, assumed (kg, m, m)


def urdf_links_at_zero():
    """URDF link frames in base_link at q = 0 (4x4)."""
    t, out = np.eye(4), []
    for _, _, _, xyz, r, _ in UR5_JOINTS:
        t = t @ hom(rpy(*r), np.array(xyz, float))
        out.append(t)
    return out


def dh_links_at_zero(alpha, a, d):
    """Standard-DH frames {1}..{6} in UR's base at q = 0 (4x4)."""
    t, out = np.eye(4), []
    for al, ai, di in zip(alpha, a, d):
        t = t @ hom(np.eye(3), np.array([0, 0, di])) @ hom(rot("x", al), np.array([ai, 0, 0]))
        out.append(t)
    return out


def s(r):
    return np.dot(r, r) * np.eye(3) - np.outer(r, r)


def fmt(v):
    return " ".join(repr(float(x) + 0.0) for x in np.ravel(v))


def inertial_xml(mass, com, inertia, indent="    "):
    i = [repr(float(v) + 0.0) for v in np.ravel(inertia)]
    return (f"{indent}<inertial>\n{indent}  <origin xyz=\"{fmt(com)}\" rpy=\"0.0 0.0 0.0\"/>\n"
            f"{indent}  <mass value=\"{float(mass)!r}\"/>\n"
            f"{indent}  <inertia ixx=\"{i[0]}\" ixy=\"{i[1]}\" ixz=\"{i[2]}\" iyy=\"{i[4]}\" "
            f"iyz=\"{i[5]}\" izz=\"{i[8]}\"/>\n{indent}</inertial>\n")


def ur5_urdf() -> str:
    toml = Path(__file__).resolve().parents[1] / "trajax" / "robots" / "ur5.toml"
    import tomllib

    rows = tomllib.loads(toml.read_text())["joints"]
    alpha = [math.radians(r["alpha_deg"]) for r in rows]
    dh = dh_links_at_zero(alpha, [r["a"] for r in rows], [r["d"] for r in rows])
    links = urdf_links_at_zero()
    bodies = []  # (mass, com, inertia) in the URDF link frame
    for k, row in enumerate(rows):
        x = np.linalg.inv(links[k]) @ T_BASE @ dh[k]  # DH frame {k+1} in URDF link k+1 (constant)
        rx, px = x[:3, :3], x[:3, 3]
        com = rx @ np.array(row["com"], float) + px
        inertia = rx @ np.array(row["inertia"], float) @ rx.T
        bodies.append((float(row["mass"]), com, 0.5 * (inertia + inertia.T)))
    # Split wrist 3 into the wrist_3_link body and the flange disc (on the flange's axis, 3 mm inside the
    # flange face), so that merging them again gives ur5.toml's link 6.
    m6, c6, i6 = bodies[5]
    t_fl = T_FLANGE
    axis_w3 = t_fl[:3, :3] @ np.array([1.0, 0, 0])  # flange x = the tool axis, in wrist_3_link
    c_f = t_fl[:3, 3] - 0.003 * axis_w3
    i_f_flange = np.diag([FLANGE_MASS * FLANGE_R**2 / 2] + [FLANGE_MASS * (3 * FLANGE_R**2 + FLANGE_H**2) / 12] * 2)
    i_f = t_fl[:3, :3] @ i_f_flange @ t_fl[:3, :3].T
    m_w = m6 - FLANGE_MASS
    c_w = (m6 * c6 - FLANGE_MASS * c_f) / m_w
    i_w = i6 - (i_f + FLANGE_MASS * s(c_f - c6)) - m_w * s(c_w - c6)
    assert np.linalg.eigvalsh(i_w).min() > 0
    bodies[5] = (m_w, c_w, i_w)
    flange_body = (FLANGE_MASS, np.linalg.inv(t_fl)[:3, :3] @ (c_f - t_fl[:3, 3]), i_f_flange)
    tool0_in_flange = np.linalg.inv(T_FLANGE) @ T_TOOL0_IN_WRIST3

    out = ['<?xml version="1.0"?>',
           "<!-- UR5 (CB3) test fixture, written by experiments/write_test_urdfs.py.",
           "     Link layout: ROS-Industrial universal_robot, ur_description ur5.urdf.xacro (before 2020):",
           "     shoulder height 0.089159, shoulder offset 0.13585, upper arm 0.425, elbow offset 0.1197,",
           "     forearm 0.39225, wrist lengths 0.093, 0.09465, 0.0823 m; 'base' = UR's DH base frame.",
           "     Kinematics equal Universal Robots' published standard DH (support article 'DH Parameters for",
           "     calculations of kinematics and dynamics'; d1 = 0.089159, a2 = -0.425, a3 = -0.39225,",
           "     d4 = 0.10915 = 0.13585 - 0.1197 + 0.093, d5 = 0.09465, d6 = 0.0823).",
           "     Masses: ur_description config/ur5/physical_parameters.yaml (3.7, 8.393, 2.275, 1.219, 1.219,",
           "     0.1879 kg; wrist 3's mass split into wrist_3_link and a 0.03 kg flange disc, assumed).",
           "     Centres of mass: the UR article (its UR5e rows), approximate; inertias: cylinder approximations,",
           "     see trajax/robots/ur5.toml. Limits: ur_description config/ur5/joint_limits.yaml. -->",
           '<robot name="ur5">']
    out.append('  <link name="base_link"/>')
    out.append('  <joint name="base_link-base_fixed_joint" type="fixed">\n    <parent link="base_link"/>\n'
               f'    <child link="base"/>\n    <origin xyz="0.0 0.0 0.0" rpy="{fmt(matrix_rpy(T_BASE[:3, :3]))}"/>\n'
               '  </joint>\n  <link name="base"/>')
    for k, (name, parent, child, xyz, r, axis) in enumerate(UR5_JOINTS):
        row = rows[k]
        out.append(f'  <joint name="{name}" type="revolute">\n    <parent link="{parent}"/>\n'
                   f'    <child link="{child}"/>\n    <origin xyz="{fmt(xyz)}" rpy="{fmt(r)}"/>\n'
                   f'    <axis xyz="{fmt(axis)}"/>\n'
                   f'    <limit effort="{row["tau_max"]!r}" velocity="{row["qd_max"]!r}" '
                   f'lower="{math.radians(row["q_min_deg"])!r}" upper="{math.radians(row["q_max_deg"])!r}"/>\n'
                   '  </joint>')
        m, c, i = bodies[k]
        out.append(f'  <link name="{child}">\n{inertial_xml(m, c, i)}  </link>')
    out.append('  <joint name="wrist_3_link-flange_fixed_joint" type="fixed">\n    <parent link="wrist_3_link"/>\n'
               f'    <child link="flange"/>\n    <origin xyz="{fmt(T_FLANGE[:3, 3])}" '
               f'rpy="{fmt(matrix_rpy(T_FLANGE[:3, :3]))}"/>\n  </joint>')
    out.append(f'  <link name="flange">\n{inertial_xml(*flange_body)}  </link>')
    out.append('  <joint name="flange-tool0_fixed_joint" type="fixed">\n    <parent link="flange"/>\n'
               f'    <child link="tool0"/>\n    <origin xyz="{fmt(tool0_in_flange[:3, 3])}" '
               f'rpy="{fmt(matrix_rpy(tool0_in_flange[:3, :3]))}"/>\n  </joint>')
    out.append('  <link name="tool0"/>')
    out.append("</robot>")
    return "\n".join(out) + "\n"


def main():
    DATA.mkdir(parents=True, exist_ok=True)
    thesis = robot_to_urdf(builtin_robot("thesis"), comments=[
        "The thesis robot (Perez Bailon 2011, Table 2.1 geometry, Table 6.2 limits; mass data as repaired in",
        "trajax/robots/thesis.toml), written by experiments/write_test_urdfs.py with trajax.urdf.robot_to_urdf.",
        "Frames: world = the routes' frame; base_link = DH frame {0}; link i = Craig's frame {i}; tool0 = tool.",
    ])
    (DATA / "thesis.urdf").write_text(thesis, encoding="utf-8")
    (DATA / "ur5.urdf").write_text(ur5_urdf(), encoding="utf-8")


if __name__ == "__main__":
    main()
