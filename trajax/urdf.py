"""URDF robots as the general chain of ``trajax.robot`` (read with the standard library's ElementTree).

Conventions (the URDF specification, wiki.ros.org/urdf/XML): a joint places its child link's frame at
``<origin xyz rpy>`` in the parent link's frame and then turns it about ``<axis xyz>`` (in the child's frame,
default x) by q; rpy are fixed-axis roll, pitch, yaw, R = Rz(yaw) Ry(pitch) Rx(roll); ``<inertial><origin>``
places the centre of mass and the axes of ``<inertia>``, which is about the centre of mass. Metres, radians,
kg, N m (effort) and rad/s (velocity).

The chain runs from ``base_link`` (default: the root link) to ``tip_link`` (default: the single leaf of the
moving chain). Routes are given in the base link's frame; the tool frame is the tip link's frame.
- Fixed joints between the base link and the first moving joint make the base pose (base_rot, base_xyz);
  fixed joints between two moving joints fold into the next moving joint's origin; fixed joints after the
  last one make the tool pose.
- Every link rigidly attached to a moving link (through fixed joints: flanges, tool0; or through joints off
  the chain, which are locked at q = 0 with a warning: a locked gripper) has its mass merged into that
  link by the parallel-axis theorem. Links fixed to the base do not move and do not enter the dynamics.
- ``continuous`` joints are revolute joints without position limits; prismatic, floating and planar joints
  on the chain, and mimic joints on the chain, are refused. Meshes and ``package://`` paths are ignored.
- Limits: tau_max from ``<limit effort>``, qd_max from ``<limit velocity>``; a missing or zero value is an
  error unless the ``limits`` argument gives it ({joint_name: {"tau_max": N m, "qd_max": rad/s}}, which also
  overrides values in the file). q_min, q_max from ``<limit lower upper>`` (+-inf for continuous joints).
- Gravity: [0, 0, -9.81] m/s^2 in the base link's frame unless given.

The loader returns warnings (one line each) beside the robot; the library never prints.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from trajax.errors import ModelError
from trajax.robot import Robot, axis_rotation, check_inertia, make_robot

DEFAULT_GRAVITY = (0.0, 0.0, -9.81)
MOVING = ("revolute", "continuous")
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
# Inertial data at or below these are reported as probable placeholders (a warning, not a refusal).
TINY_MASS = 1e-3  # kg
TINY_MOMENT = 1e-6  # kg m^2
LIMIT_KEYS = ("tau_max", "qd_max")


# ----------------------------------------------------------------------------------------------------------
# Rigid transforms and bodies (numpy)
# ----------------------------------------------------------------------------------------------------------

def rpy_matrix(rpy) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) [3, 3] from (roll, pitch, yaw) in radians."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


def matrix_rpy(rot) -> tuple[float, float, float]:
    """(roll, pitch, yaw) rad of a rotation matrix, inverse of ``rpy_matrix``; at pitch = +-90 deg (gimbal
    lock, where only roll - yaw or roll + yaw is defined) yaw is taken as 0."""
    rot = np.asarray(rot, float)
    cos_pitch = math.hypot(rot[0, 0], rot[1, 0])
    pitch = math.atan2(-rot[2, 0], cos_pitch)
    if cos_pitch > 1e-12:
        return math.atan2(rot[2, 1], rot[2, 2]), pitch, math.atan2(rot[1, 0], rot[0, 0])
    return math.atan2(-rot[1, 2], rot[1, 1]), pitch, 0.0


@dataclasses.dataclass(frozen=True)
class Transform:
    """A rigid transform: x_parent = rot @ x_child + xyz."""

    rot: np.ndarray
    xyz: np.ndarray

    @staticmethod
    def identity() -> "Transform":
        return Transform(np.eye(3), np.zeros(3))

    def __matmul__(self, other: "Transform") -> "Transform":
        return Transform(self.rot @ other.rot, self.rot @ other.xyz + self.xyz)


@dataclasses.dataclass(frozen=True)
class Body:
    """Rigid-body inertial data: mass kg, com [3] m and inertia [3, 3] kg m^2 about the com, in one frame."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    @staticmethod
    def massless() -> "Body":
        return Body(0.0, np.zeros(3), np.zeros((3, 3)))

    def is_massless(self) -> bool:
        return self.mass == 0.0 and not np.any(self.inertia)

    def moved(self, t: Transform) -> "Body":
        """The same body expressed in the parent frame of ``t``."""
        return Body(self.mass, t.rot @ self.com + t.xyz, t.rot @ self.inertia @ t.rot.T)

    def merged(self, other: "Body") -> "Body":
        """Both bodies as one (same frame): parallel-axis theorem I = sum_k I_k + m_k (|r_k|^2 E - r_k r_k^T),
        r_k = c_k - c. A massless, inertia-free body leaves the other unchanged (bit for bit)."""
        if other.is_massless():
            return self
        if self.is_massless():
            return other
        mass = self.mass + other.mass
        com = (self.mass * self.com + other.mass * other.com) / mass if mass > 0 else np.zeros(3)
        inertia = np.zeros((3, 3))
        for b in (self, other):
            r = b.com - com
            inertia = inertia + b.inertia + b.mass * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
        return Body(mass, com, inertia)


# ----------------------------------------------------------------------------------------------------------
# Parsing
# ----------------------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Joint:
    name: str
    type: str
    parent: str
    child: str
    origin: Transform
    axis: np.ndarray
    effort: float | None
    velocity: float | None
    lower: float | None
    upper: float | None
    mimic: str | None


@dataclasses.dataclass(frozen=True)
class Model:
    """The parsed URDF tree: links (name -> Body or None when it has no <inertial>) and joints by name."""

    name: str
    links: dict
    joints: dict
    parent_joint: dict  # child link -> Joint
    child_joints: dict  # link -> [Joint]


def _floats(where: str, text: str | None, n: int, default) -> np.ndarray:
    if text is None:
        return np.array(default, float)
    parts = text.split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ModelError(f"{where}: expected {n} numbers, got {text!r}") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise ModelError(f"{where}: expected {n} finite numbers, got {text!r}")
    return np.array(values)


def _attr_float(where: str, elem, key: str) -> float | None:
    text = elem.get(key)
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise ModelError(f"{where}: {key}: expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise ModelError(f"{where}: {key}: must be finite, got {text!r}")
    return value


def _origin(where: str, elem) -> Transform:
    if elem is None:
        return Transform.identity()
    xyz = _floats(f"{where}: origin xyz", elem.get("xyz"), 3, [0.0, 0.0, 0.0])
    rpy = _floats(f"{where}: origin rpy", elem.get("rpy"), 3, [0.0, 0.0, 0.0])
    return Transform(rpy_matrix(rpy), xyz)


def _inertial(source: str, name: str, link, warnings: list[str]) -> Body | None:
    inertial = link.find("inertial")
    if inertial is None:
        return None
    where = f"{source}: link '{name}'"
    frame = _origin(f"{where}: inertial", inertial.find("origin"))
    mass_el = inertial.find("mass")
    mass = 0.0 if mass_el is None else _attr_float(f"{where}: mass", mass_el, "value")
    if mass is None or mass < 0.0:
        raise ModelError(f"{where}: mass: expected a number >= 0")
    inertia_el = inertial.find("inertia")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    vals = {k: 0.0 for k in keys}
    if inertia_el is not None:
        for k in keys:
            v = _attr_float(f"{where}: inertia", inertia_el, k)
            vals[k] = 0.0 if v is None else v
    inertia = np.array([[vals["ixx"], vals["ixy"], vals["ixz"]],
                        [vals["ixy"], vals["iyy"], vals["iyz"]],
                        [vals["ixz"], vals["iyz"], vals["izz"]]])
    if not np.any(inertia):
        if mass > 0.0:
            warnings.append(f"link '{name}': mass {mass} kg with a zero inertia tensor: taken as a point mass")
    else:
        check_inertia(f"{where}: inertia", inertia)
        if mass > 0.0:
            largest = float(np.linalg.eigvalsh(inertia)[-1])
            if mass <= TINY_MASS or largest <= TINY_MOMENT:
                warnings.append(f"link '{name}': tiny inertial data (mass {mass:g} kg, largest principal moment "
                                f"{largest:g} kg m^2): probably a placeholder")
    # The centre of mass is the inertial frame's origin; the tensor is given in the inertial frame's axes.
    return Body(mass, frame.xyz, frame.rot @ inertia @ frame.rot.T)


def parse_urdf(text: str, source: str, warnings: list[str]) -> Model:
    """Parse URDF text into a ``Model`` (links, joints, tree maps). Errors name ``source`` and the element."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"{source}: not valid XML: {exc}", field="model") from None
    if root.tag != "robot":
        raise ModelError(f"{source}: the root element is <{root.tag}>, expected <robot>", field="model")
    links: dict = {}
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            raise ModelError(f"{source}: a <link> without a name")
        if name in links:
            raise ModelError(f"{source}: link '{name}' is defined twice")
        links[name] = _inertial(source, name, link, warnings)
    joints: dict = {}
    parent_joint: dict = {}
    child_joints: dict = {name: [] for name in links}
    for el in root.findall("joint"):
        name = el.get("name")
        if not name:
            raise ModelError(f"{source}: a <joint> without a name")
        where = f"{source}: joint '{name}'"
        if name in joints:
            raise ModelError(f"{where} is defined twice")
        jtype = el.get("type")
        if jtype not in JOINT_TYPES:
            raise ModelError(f"{where}: unknown type {jtype!r} (expected one of {', '.join(JOINT_TYPES)})")
        ends = {}
        for tag in ("parent", "child"):
            e = el.find(tag)
            link_name = None if e is None else e.get("link")
            if link_name is None:
                raise ModelError(f"{where}: missing <{tag} link=...>")
            if link_name not in links:
                raise ModelError(f"{where}: {tag} link '{link_name}' is not defined")
            ends[tag] = link_name
        if ends["child"] in parent_joint:
            raise ModelError(f"{where}: link '{ends['child']}' already has the parent joint "
                             f"'{parent_joint[ends['child']].name}'")
        axis = np.array([1.0, 0.0, 0.0])
        if jtype not in ("fixed", "floating"):
            axis = _floats(f"{where}: axis xyz", None if el.find("axis") is None else el.find("axis").get("xyz"),
                           3, [1.0, 0.0, 0.0])
            norm = float(np.linalg.norm(axis))
            if norm == 0.0:
                raise ModelError(f"{where}: axis is the zero vector")
            if abs(norm - 1.0) > 1e-6:
                warnings.append(f"joint '{name}': axis {axis.tolist()} normalised (norm {norm:g})")
            axis = axis / norm if abs(norm - 1.0) > 1e-15 else axis
        limit = el.find("limit")
        lim = {k: None if limit is None else _attr_float(f"{where}: limit", limit, k)
               for k in ("effort", "velocity", "lower", "upper")}
        mimic = el.find("mimic")
        joint = Joint(name, jtype, ends["parent"], ends["child"], _origin(where, el.find("origin")), axis,
                      lim["effort"], lim["velocity"], lim["lower"], lim["upper"],
                      None if mimic is None else (mimic.get("joint") or "?"))
        joints[name] = joint
        parent_joint[joint.child] = joint
        child_joints[joint.parent].append(joint)
    return Model(root.get("name") or "urdf-robot", links, joints, parent_joint, child_joints)


# ----------------------------------------------------------------------------------------------------------
# The chain
# ----------------------------------------------------------------------------------------------------------

# The tree walks are iterative (an explicit stack): a URDF may hang thousands of fixed links below one link,
# deeper than Python's recursion limit.
def _subtree_preorder(model: Model, link: str, skip: str | None = None) -> list[tuple[object, str]]:
    """(joint into it or None, link) of ``link``'s subtree in depth-first pre-order, children in file order,
    leaving out the child joint ``skip`` of ``link`` and everything below it."""
    order, stack = [], [(None, link)]
    while stack:
        joint, name = stack.pop()
        order.append((joint, name))
        children = [j for j in model.child_joints[name] if not (name == link and j.name == skip)]
        stack.extend((j, j.child) for j in reversed(children))
    return order


def _has_moving(model: Model, link: str) -> bool:
    return any(j is not None and j.type != "fixed" for j, _ in _subtree_preorder(model, link))


def _leaves(model: Model, link: str) -> list[str]:
    return [name for _, name in _subtree_preorder(model, link) if not model.child_joints[name]]


def _root(model: Model, source: str) -> str:
    roots = [name for name in model.links if name not in model.parent_joint]
    if len(roots) != 1:
        if not roots:
            raise ModelError(f"{source}: the joints form a cycle: no root link")
        raise ModelError(f"{source}: several root links ({', '.join(roots)}): give base_link", field="base_link")
    return roots[0]


def _default_tip(model: Model, base: str, source: str) -> str:
    link = base
    while True:
        moving = [j for j in model.child_joints[link] if j.type != "fixed" or _has_moving(model, j.child)]
        if len(moving) > 1:
            raise ModelError(
                f"{source}: the moving chain branches at link '{link}' (towards "
                f"{', '.join(repr(j.child) for j in moving)}): give tip_link", field="tip_link")
        if not moving:
            break
        link = moving[0].child
    leaves = _leaves(model, link)
    if len(leaves) > 1:
        raise ModelError(f"{source}: several links after the last moving joint ({', '.join(leaves)}): "
                         "give tip_link", field="tip_link")
    return leaves[0]


def _locked_subtree(model: Model, link: str, skip: str | None, owner: str, warnings: list[str]) -> Body:
    """The inertia of ``link`` and everything below it except the child joint ``skip``, in ``link``'s frame;
    joints that are not fixed are locked at q = 0 (a warning names them)."""
    order = _subtree_preorder(model, link, skip)
    for j, _ in order:
        if j is not None and j.type != "fixed":
            warnings.append(f"joint '{j.name}' ({j.type}) is not on the chain: locked at 0, its links merged "
                            f"into link '{owner}'")
    bodies: dict = {}
    for _, name in reversed(order):  # children before their parent: each subtree's body, merged in file order
        body = model.links[name] or Body.massless()
        for j in model.child_joints[name]:
            if name == link and j.name == skip:
                continue
            body = body.merged(bodies.pop(j.child).moved(j.origin))
        bodies[name] = body
    return bodies[link]


def _limits(source: str, joint: Joint, override: dict, warnings: list[str]):
    where = f"{source}: joint '{joint.name}'"
    values = {}
    for key, attr in (("tau_max", "effort"), ("qd_max", "velocity")):
        value = override.get(key, getattr(joint, attr))
        if value is None or value == 0.0:
            state = "missing" if value is None else "zero"
            raise ModelError(f"{where}: <limit {attr}> is {state}: give limits['{joint.name}']['{key}']",
                             field="limits")
        if value < 0.0:
            raise ModelError(f"{where}: {key} must be > 0, got {value}", field="limits")
        values[key] = float(value)
    if joint.type == "continuous":
        q_min, q_max = -math.inf, math.inf
    elif joint.lower is None and joint.upper is None:
        warnings.append(f"joint '{joint.name}': revolute without <limit lower upper>: no position limits")
        q_min, q_max = -math.inf, math.inf
    else:
        q_min = -math.inf if joint.lower is None else joint.lower
        q_max = math.inf if joint.upper is None else joint.upper
        if q_min > q_max:
            raise ModelError(f"{where}: limit lower {q_min} is above upper {q_max}")
    return values["tau_max"], values["qd_max"], q_min, q_max


def _check_limits_arg(source: str, limits: dict | None, moving_names: list[str]) -> dict:
    if limits is None:
        return {}
    if not isinstance(limits, dict):
        raise ModelError(f"{source}: limits: expected a mapping joint name -> {{tau_max, qd_max}}", field="limits")
    for name, entry in limits.items():
        if name not in moving_names:
            raise ModelError(f"{source}: limits: no moving joint '{name}' on the chain "
                             f"(joints: {', '.join(moving_names)})", field="limits")
        if not isinstance(entry, dict):
            raise ModelError(f"{source}: limits['{name}']: expected a mapping with tau_max and/or qd_max",
                             field="limits")
        for key, value in entry.items():
            if key not in LIMIT_KEYS:
                raise ModelError(f"{source}: limits['{name}']: unknown key '{key}' (expected tau_max, qd_max)",
                                 field="limits")
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value <= 0:
                raise ModelError(f"{source}: limits['{name}']['{key}']: expected a number > 0, got {value!r}",
                                 field="limits")
    return limits


def robot_from_urdf_string(text: str, source: str = "<urdf>", *, base_link: str | None = None,
                           tip_link: str | None = None, limits: dict | None = None,
                           gravity=None) -> tuple[Robot, list[str]]:
    """The chain base_link -> tip_link of a URDF document as a Robot, and the loader's warnings."""
    warnings: list[str] = []
    model = parse_urdf(text, source, warnings)
    for key, name in (("base_link", base_link), ("tip_link", tip_link)):
        if name is not None and name not in model.links:
            raise ModelError(f"{source}: {key} '{name}': no such link (links: {', '.join(model.links)})",
                             field=key)
    base = base_link if base_link is not None else _root(model, source)
    tip = tip_link if tip_link is not None else _default_tip(model, base, source)
    path = []  # joints from base to tip
    link = tip
    while link != base:
        joint = model.parent_joint.get(link)
        if joint is None:
            raise ModelError(f"{source}: tip_link '{tip}' is not below base_link '{base}'", field="tip_link")
        path.append(joint)
        link = joint.parent
    path.reverse()
    for joint in path:
        if joint.type not in MOVING and joint.type != "fixed":
            raise ModelError(f"{source}: joint '{joint.name}' is {joint.type}: only revolute, continuous and "
                             f"fixed joints can be on the chain from '{base}' to '{tip}'")
        if joint.mimic is not None:
            raise ModelError(f"{source}: joint '{joint.name}' mimics joint '{joint.mimic}': mimic joints are "
                             "not supported on the chain")
    moving = [j for j in path if j.type in MOVING]
    if not moving:
        raise ModelError(f"{source}: no revolute or continuous joint between '{base}' and '{tip}'")
    for j in moving:
        if model.links[j.child] is None:
            warnings.append(f"link '{j.child}' (moved by joint '{j.name}') has no <inertial>: taken as massless "
                            "(links fixed to it still count)")
    override = _check_limits_arg(source, limits, [j.name for j in moving])

    # Walk the path: T is the transform from the current segment's frame (the base, then the link of each
    # moving joint) to the current path link; bodies collect into the link of the last moving joint.
    t = Transform.identity()
    base_pose = None
    origins, bodies, current = [], [], None
    link = base
    moving_link_name = None
    for joint in path + [None]:
        if current is not None:  # inside a moving segment: merge this path link and what hangs off it
            skip = joint.name if joint is not None else None
            current = current.merged(_locked_subtree(model, link, skip, moving_link_name, warnings).moved(t))
        if joint is None:
            break
        if joint.type == "fixed":
            t = t @ joint.origin
        else:
            if base_pose is None:
                base_pose = t
                origins.append(joint.origin)
            else:
                origins.append(t @ joint.origin)
                bodies.append(current)
            t = Transform.identity()
            current = Body.massless()
            moving_link_name = joint.child
        link = joint.child
    bodies.append(current)
    tool = t

    rows = [_limits(source, j, override.get(j.name, {}), warnings) for j in moving]
    g_world = np.asarray(DEFAULT_GRAVITY if gravity is None else gravity, float)
    if g_world.shape != (3,) or not np.all(np.isfinite(g_world)):
        raise ModelError(f"{source}: gravity: expected 3 finite numbers", field="gravity")
    robot = make_robot(
        name=model.name, joint_rot=np.stack([o.rot for o in origins]), joint_xyz=np.stack([o.xyz for o in origins]),
        axis=np.stack([j.axis for j in moving]), theta_offset=np.zeros(len(moving)),
        mass=[b.mass for b in bodies], com=np.stack([b.com for b in bodies]),
        inertia=np.stack([b.inertia for b in bodies]), tau_max=[r[0] for r in rows], qd_max=[r[1] for r in rows],
        q_min=[r[2] for r in rows], q_max=[r[3] for r in rows], gravity=base_pose.rot.T @ g_world,
        base_rot=base_pose.rot, base_xyz=base_pose.xyz, tool_rot=tool.rot, tool_xyz=tool.xyz,
        joint_names=[j.name for j in moving], source=source)
    return robot, warnings


def robot_from_urdf(path: str | Path, **options) -> tuple[Robot, list[str]]:
    """Load a ``.urdf`` file (``robot_from_urdf_string`` for the options). Returns (robot, warnings)."""
    path = Path(path)
    if path.is_dir():
        raise ModelError(f"{path}: is a folder, not a URDF file", field="model")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ModelError(f"{path}: not UTF-8 text", field="model") from None
    except OSError as exc:
        raise ModelError(f"{path}: cannot be read ({exc.strerror or exc})", field="model") from None
    return robot_from_urdf_string(text, str(path), **options)


# ----------------------------------------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------------------------------------

def _num(value) -> str:
    """17 significant digits (float64 round trip); -0.0 written as 0.0."""
    return repr(float(value) + 0.0)


def _fmt(values) -> str:
    return " ".join(_num(v) for v in np.ravel(values))


def _origin_xml(t: Transform) -> str:
    return f'<origin xyz="{_fmt(t.xyz)}" rpy="{_fmt(matrix_rpy(t.rot))}"/>'


def robot_to_urdf(robot: Robot, comments: list[str] | None = None) -> str:
    """The robot as URDF text: root link ``world`` (the routes' frame), a fixed joint to ``base_link``
    (frame {0}), one link per joint (``link1``..), and a fixed joint to ``tool0`` (the tool frame).

    Numbers are written with 17 significant digits (float64 round trip); joint offsets are folded into
    the origins; joints without position limits become ``continuous``. Loading the text back gives the
    same chain to rounding of the rpy angles (bit-exact for the DH robots of this project).
    """
    np_ = lambda x: np.asarray(x, float)
    joint_rot, joint_xyz, axis = np_(robot.joint_rot), np_(robot.joint_xyz), np_(robot.axis)
    offset, q_min, q_max = np_(robot.theta_offset), np_(robot.q_min), np_(robot.q_max)
    lines = ['<?xml version="1.0"?>']
    for c in comments or []:
        lines.append(f"<!-- {c} -->")
    lines.append(f'<robot name="{robot.name}">')
    lines.append('  <link name="world"/>')
    lines.append('  <joint name="base_mount" type="fixed">')
    lines.append('    <parent link="world"/>\n    <child link="base_link"/>')
    lines.append(f"    {_origin_xml(Transform(np_(robot.base_rot), np_(robot.base_xyz)))}")
    lines.append('  </joint>')
    lines.append('  <link name="base_link"/>')
    parent = "base_link"
    for i in range(robot.n_joints):
        rot = joint_rot[i] if offset[i] == 0.0 else joint_rot[i] @ axis_rotation(axis[i], offset[i])
        limited = math.isfinite(q_min[i]) or math.isfinite(q_max[i])
        name = robot.joint_names[i] if robot.joint_names else f"joint{i + 1}"
        lines.append(f'  <joint name="{name}" type="{"revolute" if limited else "continuous"}">')
        lines.append(f'    <parent link="{parent}"/>\n    <child link="link{i + 1}"/>')
        lines.append(f"    {_origin_xml(Transform(rot, joint_xyz[i]))}")
        lines.append(f'    <axis xyz="{_fmt(axis[i])}"/>')
        bounds = f' lower="{_num(q_min[i])}" upper="{_num(q_max[i])}"' if limited else ""
        lines.append(f'    <limit effort="{_num(robot.tau_max[i])}" velocity="{_num(robot.qd_max[i])}"{bounds}/>')
        lines.append('  </joint>')
        inertia = np_(robot.inertia[i])
        lines.append(f'  <link name="link{i + 1}">')
        lines.append('    <inertial>')
        lines.append(f'      <origin xyz="{_fmt(robot.com[i])}" rpy="0.0 0.0 0.0"/>')
        lines.append(f'      <mass value="{_num(robot.mass[i])}"/>')
        lines.append(f'      <inertia ixx="{_num(inertia[0, 0])}" ixy="{_num(inertia[0, 1])}" '
                     f'ixz="{_num(inertia[0, 2])}" iyy="{_num(inertia[1, 1])}" iyz="{_num(inertia[1, 2])}" '
                     f'izz="{_num(inertia[2, 2])}"/>')
        lines.append('    </inertial>')
        lines.append('  </link>')
        parent = f"link{i + 1}"
    lines.append('  <joint name="tool_mount" type="fixed">')
    lines.append(f'    <parent link="{parent}"/>\n    <child link="tool0"/>')
    lines.append(f"    {_origin_xml(Transform(np_(robot.tool_rot), np_(robot.tool_xyz)))}")
    lines.append('  </joint>')
    lines.append('  <link name="tool0"/>')
    lines.append('</robot>')
    return "\n".join(lines) + "\n"
