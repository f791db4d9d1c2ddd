"""Robot model: an immutable pytree for a serial chain of revolute joints (thesis section 2.1, Table 2.1;
section 2.2.1). The model only: robot TOML files (modified or standard DH rows) and the built-ins are read by
``trajax.parsers``, URDF files by ``trajax.urdf``.

Conventions, once for the whole package:
- The general chain (what every algorithm uses). Joint i (1..n) has a fixed origin transform from the frame of
  joint i-1 (frame {0}, the base, for i = 1): rotation ``joint_rot[i-1]`` [3, 3] and translation
  ``joint_xyz[i-1]`` [3] m, followed by a rotation by theta_i = q_i + theta_offset_i about the unit axis
  ``axis[i-1]`` [3], expressed in joint i's own frame {i}:
      ^{i-1}T_i(q_i) = (joint_rot_i, joint_xyz_i) * Rot(axis_i, q_i + theta_offset_i)
  (the URDF joint semantics). Link i is the body that joint i moves; its mass (kg), centre of mass (m, in {i})
  and inertia tensor (kg m^2, about the centre of mass, in the axes of {i}) are given in frame {i}.
- Base and tool: frame {0} sits in the world (the frame routes use) at (``base_rot``, ``base_xyz``); the tool
  frame is (``tool_rot``, ``tool_xyz``) in frame {n}. ``gravity`` [3] m/s^2 is stored in frame {0} (robot
  files give it in the world; the two agree when the base is not rotated, as in every file before rotations).
- Modified DH (Craig 1986, eq. 2.3/2.7), row i = (alpha_{i-1}, a_{i-1}, d_i, theta_offset_i): joint_rot_i =
  Rx(alpha_{i-1}), joint_xyz_i = (a_{i-1}, -sin(alpha_{i-1}) d_i, cos(alpha_{i-1}) d_i), axis z; frames {i}
  are Craig's link frames. The table itself is kept (``alpha``, ``a``, ``d``) for the closed-form IK.
- Standard DH (Denavit-Hartenberg 1955; Corke; Universal Robots), row i = (d_i, a_i, alpha_i, theta_offset_i):
  ^{i-1}A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i). Joint frame {i} of the chain is the DH frame {i-1}
  turned by Rz(theta_i), so joint_rot_i = Rx(alpha_{i-1}), joint_xyz_i = (a_{i-1}, 0, d_{i-1}) (identity for
  i = 1); link data given in DH frame {i} are moved into the chain's frame {i} by Tz(d_i) Tx(a_i) Rx(alpha_i),
  and so is the tool (``tool_xyz`` of a standard-DH file is in DH frame {n}).
- Angles in radians inside the model (degrees only in files), lengths in metres.

``Robot`` follows Pinocchio's Model / MJX's Model: array fields are pytree leaves; the number of joints, the
inverse-kinematics family, whether every axis is +z and whether drives are present are static metadata, so
algorithms may branch on them in Python; the name and joint names are labels that do not key compiled
programs.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from trajax.errors import ModelError
from trajax.precision import require_float64

# Tolerance for recognising the PUMA-class geometry alpha = (0, -90, 0, -90, 90, -90) deg and zero lengths.
_GEOMETRY_TOL = 1e-9
PUMA_ALPHA_DEG = (0.0, -90.0, 0.0, -90.0, 90.0, -90.0)
# A joint axis within this of +z (component-wise) is treated as exactly +z; a rotation matrix must be
# orthonormal to this (float64 round-off of files written with 17 digits is ~1e-16).
_AXIS_TOL = 1e-12
_ROT_TOL = 1e-9


@dataclasses.dataclass(frozen=True)
class Robot:
    """A serial revolute arm as a general chain (see the module docstring for frames and conventions).

    Leaves (n = number of joints):
      joint_rot [n, 3, 3], joint_xyz [n, 3] m: origin of joint i in the frame of joint i-1;
      axis [n, 3] unit joint axes in the joint frames; theta_offset [n] rad (theta = q + theta_offset);
      mass [n] kg, com [n, 3] m in {i}, inertia [n, 3, 3] kg m^2 about the CoM in {i} axes;
      tau_max [n] N m, qd_max [n] rad/s, q_min [n], q_max [n] rad (-inf/+inf when unlimited);
      gravity [3] m/s^2 in {0}; base_rot [3, 3], base_xyz [3] m ({0} in the world);
      tool_rot [3, 3], tool_xyz [3] m (tool frame in {n});
      alpha, a, d [n] (rad, m, m): the modified-DH table when the robot was loaded from one, else None.
      Drives (``trajax.drives``; the defaults, "= x", give the thesis's rigid-body model exactly):
      gear_ratio [n] N = 1, rotor_inertia [n] J_m kg m^2 motor side = 0, viscous [n] b N m s/rad joint side
      = 0, coulomb [n] f N m joint side = 0, resistance [n] R ohm = 0, torque_constant [n] k_t N m/A motor
      side = 1 (unused while R = 0), regen_efficiency () eta in [0, 1] = 0 (one DC bus for all drives).
    Static: n_joints, ik_family ("puma" when the closed-form IK applies, else "none"), z_axes (every axis is exactly +z: the kinematics and RNEA take their cheaper fast path),
      has_drives (some J_m, b, f or R is non-zero: the evaluators add the drive terms; False keeps the
      thesis's arithmetic bit for bit). name and joint_names are labels: carried in the pytree structure
      but not part of a compiled program's key, so robots that differ only in names share compiled programs.
    """

    joint_rot: jax.Array
    joint_xyz: jax.Array
    axis: jax.Array
    theta_offset: jax.Array
    tau_max: jax.Array
    qd_max: jax.Array
    mass: jax.Array
    com: jax.Array
    inertia: jax.Array
    gravity: jax.Array
    base_xyz: jax.Array
    tool_xyz: jax.Array
    base_rot: jax.Array
    tool_rot: jax.Array
    q_min: jax.Array
    q_max: jax.Array
    alpha: jax.Array | None = None
    a: jax.Array | None = None
    d: jax.Array | None = None
    gear_ratio: jax.Array | None = None
    rotor_inertia: jax.Array | None = None
    viscous: jax.Array | None = None
    coulomb: jax.Array | None = None
    resistance: jax.Array | None = None
    torque_constant: jax.Array | None = None
    regen_efficiency: jax.Array | None = None
    name: str = "robot"
    n_joints: int = 6
    ik_family: str = "none"
    joint_names: tuple[str, ...] = ()
    z_axes: bool = True
    has_drives: bool = False

    def astype(self, dtype) -> "Robot":
        """The same robot with every array leaf cast to ``dtype`` (float32 for accelerators)."""
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), self)


_DATA_FIELDS = (
    "joint_rot", "joint_xyz", "axis", "theta_offset", "tau_max", "qd_max", "mass", "com", "inertia",
    "gravity", "base_xyz", "tool_xyz", "base_rot", "tool_rot", "q_min", "q_max", "alpha", "a", "d",
    "gear_ratio", "rotor_inertia", "viscous", "coulomb", "resistance", "torque_constant", "regen_efficiency",
)


class _Labels:
    """A robot's name and joint names in its pytree structure: carried along, but equal for every robot, so
    that two robots of the same structure (a copied file, a URDF and its TOML, a renamed arm) share every
    compiled program. The algorithms never branch on names."""

    __slots__ = ("name", "joint_names")

    def __init__(self, name: str, joint_names: tuple[str, ...]):
        self.name, self.joint_names = name, joint_names

    def __eq__(self, other) -> bool:
        return isinstance(other, _Labels)

    def __hash__(self) -> int:
        return 0

    def __aot_key__(self) -> tuple:
        """The part of it a compiled program depends on (``trajax.aot``): none."""
        return ()

    def __repr__(self) -> str:
        return f"_Labels({self.name!r})"


def _flatten(robot: Robot):
    return (tuple(getattr(robot, f) for f in _DATA_FIELDS),
            (robot.n_joints, robot.ik_family, robot.z_axes, robot.has_drives,
             _Labels(robot.name, robot.joint_names)))


def _unflatten(static, leaves) -> Robot:
    n_joints, ik_family, z_axes, has_drives, labels = static
    return Robot(**dict(zip(_DATA_FIELDS, leaves)), name=labels.name, n_joints=n_joints, ik_family=ik_family,
                 joint_names=labels.joint_names, z_axes=z_axes, has_drives=has_drives)


# Leaves: the arrays. Static (part of a compiled program's key): n_joints, ik_family, z_axes, has_drives;
# the name and joint names travel in the structure without being part of the key (``_Labels``).
jax.tree_util.register_pytree_node(Robot, _flatten, _unflatten)


def ik_family_of(alpha, a, d) -> str:
    """'puma' when the geometry admits the closed-form IK of ``trajax.kinematics`` (Table 2.2 generalised).

    The class: alpha = (0, -90, 0, -90, 90, -90) deg, a_0 = a_4 = a_5 = 0, d_5 = 0; a_1, a_2, a_3, d_1, d_2,
    d_3, d_4, d_6 free (the thesis robot: a_1 = 0.138, a_2 = 0.21, d_4 = 0.215; Craig's PUMA 560: a_2, a_3, d_3, d_4).
    """
    alpha = np.asarray(alpha, float)
    a = np.asarray(a, float)
    d = np.asarray(d, float)
    if alpha.shape != (6,):
        return "none"
    if np.max(np.abs(np.degrees(alpha) - np.array(PUMA_ALPHA_DEG))) > 1e-6:
        return "none"
    if abs(a[0]) > _GEOMETRY_TOL or abs(a[4]) > _GEOMETRY_TOL or abs(a[5]) > _GEOMETRY_TOL:
        return "none"
    if abs(d[4]) > _GEOMETRY_TOL:
        return "none"
    if abs(a[2]) < _GEOMETRY_TOL:  # a_2 is the upper-arm length; zero makes the elbow degenerate
        return "none"
    return "puma"


# ----------------------------------------------------------------------------------------------------------
# Building the general chain (numpy, at load time)
# ----------------------------------------------------------------------------------------------------------

def rot_x(angle) -> np.ndarray:
    """Rx(angle) [3, 3] (angle in rad; numpy cos/sin, as the DH tables always used)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def axis_rotation(axis, angle) -> np.ndarray:
    """Rot(axis, angle) [3, 3] by Rodrigues' formula (unit axis, rad)."""
    u = np.asarray(axis, float)
    k = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def modified_dh_origins(alpha, a, d):
    """Joint origins of a modified-DH table: (joint_rot [n, 3, 3] = Rx(alpha_{i-1}),
    joint_xyz [n, 3] = (a_{i-1}, -sin(alpha_{i-1}) d_i, cos(alpha_{i-1}) d_i)) (eq. 2.7 as Rx Tx Tz Rz)."""
    alpha, a, d = (np.asarray(x, float) for x in (alpha, a, d))
    rot = np.stack([rot_x(al) for al in alpha])
    xyz = np.stack([a, -np.sin(alpha) * d, np.cos(alpha) * d], axis=-1)
    return rot, xyz


def standard_dh_chain(alpha, a, d, com, inertia, tool_rot, tool_xyz):
    """Standard-DH rows (alpha_i, a_i, d_i; link data and tool in DH frames {i}) as the general chain.

    Returns joint_rot [n, 3, 3], joint_xyz [n, 3], com [n, 3], inertia [n, 3, 3], tool_rot [3, 3],
    tool_xyz [3], all in the chain's joint frames (module docstring).
    """
    alpha, a, d = (np.asarray(x, float) for x in (alpha, a, d))
    n = alpha.shape[0]
    # A_i = Tz(d_i) Tx(a_i) Rx(alpha_i): rotation Rx(alpha_i), translation (a_i, 0, d_i).
    a_rot = np.stack([rot_x(al) for al in alpha])
    a_xyz = np.stack([a, np.zeros(n), d], axis=-1)
    joint_rot = np.concatenate([np.eye(3)[None], a_rot[:-1]], axis=0)
    joint_xyz = np.concatenate([np.zeros((1, 3)), a_xyz[:-1]], axis=0)
    com_j = a_xyz + np.einsum("nij,nj->ni", a_rot, np.asarray(com, float))
    inertia_j = np.einsum("nij,njk,nlk->nil", a_rot, np.asarray(inertia, float), a_rot)
    tool_rot_j = a_rot[-1] @ np.asarray(tool_rot, float)
    tool_xyz_j = a_xyz[-1] + a_rot[-1] @ np.asarray(tool_xyz, float)
    return joint_rot, joint_xyz, com_j, inertia_j, tool_rot_j, tool_xyz_j


def _check_rotation(where: str, rot: np.ndarray) -> None:
    if rot.shape != (3, 3) or not np.all(np.isfinite(rot)):
        raise ModelError(f"{where}: expected a finite 3x3 rotation matrix")
    if np.max(np.abs(rot @ rot.T - np.eye(3))) > _ROT_TOL or np.linalg.det(rot) < 0:
        raise ModelError(f"{where}: not a proper rotation matrix (R R^T != I or det R < 0)")


# Drive parameters (``trajax.drives``): key -> (default, lower bound, whether the bound is strict).
DRIVE_KEYS = {"gear_ratio": (1.0, 0.0, True), "rotor_inertia": (0.0, 0.0, False), "viscous": (0.0, 0.0, False),
              "coulomb": (0.0, 0.0, False), "resistance": (0.0, 0.0, False),
              "torque_constant": (1.0, 0.0, True)}
# Parameters whose non-zero value changes the torques or the energy (N and k_t alone change nothing).
_ACTIVE_DRIVE_KEYS = ("rotor_inertia", "viscous", "coulomb", "resistance")


def check_drives(source: str, n: int, drives: dict | None, names=None) -> dict:
    """Validate drive arrays and fill the defaults: ``drives`` maps keys of ``DRIVE_KEYS`` to [n] arrays (or
    scalars) and optionally ``regen_efficiency`` to a number; returns every key as float64 numpy arrays.

    Each bad value raises ModelError naming the joint and the key (``joint 2: drive.viscous: must be >= 0``).
    ``torque_constant`` must be given (or come from a file) for every joint with a resistance > 0.
    """
    drives = dict(drives or {})
    unknown = set(drives) - set(DRIVE_KEYS) - {"regen_efficiency"}
    if unknown:
        raise ModelError(f"{source}: unknown drive parameter '{sorted(unknown)[0]}'")
    label = (lambda i: f"joint {i + 1}") if names is None else (lambda i: f"joint {i + 1} ({names[i]})")
    out = {}
    for key, (default, low, strict) in DRIVE_KEYS.items():
        value = drives.get(key)
        arr = np.full(n, default) if value is None else np.broadcast_to(np.asarray(value, np.float64), (n,)).copy()
        for i, v in enumerate(arr):
            where = f"{source}: {label(i)}: drive.{key}"
            if not np.isfinite(v):
                raise ModelError(f"{where}: must be finite, got {v}")
            if (v <= low) if strict else (v < low):
                raise ModelError(f"{where}: must be {'>' if strict else '>='} {low:g}, got {v}")
        out[key] = arr
    eta = drives.get("regen_efficiency", 0.0)
    eta = float(np.asarray(eta, np.float64))
    if not (np.isfinite(eta) and 0.0 <= eta <= 1.0):
        raise ModelError(f"{source}: regen_efficiency: must be in [0, 1], got {eta}", field="regen_efficiency")
    out["regen_efficiency"] = np.asarray(eta)
    return out


def make_robot(*, name: str, joint_rot, joint_xyz, axis, theta_offset, mass, com, inertia, tau_max, qd_max,
               gravity, q_min=None, q_max=None, base_rot=None, base_xyz=None, tool_rot=None, tool_xyz=None,
               dh=None, joint_names=None, drives: dict | None = None, source: str = "<robot>") -> Robot:
    """Validate the general-chain arrays (numpy, any n >= 1) and build the Robot pytree (float64 leaves).

    ``dh``: optional (alpha, a, d) modified-DH table that the origins came from (kept for the closed-form
    IK). ``gravity`` here is already in frame {0}. Inertias are not checked here (the loaders check them
    with the link's name). ``drives``: optional drive parameters (``check_drives``; absent: no drives).
    """
    require_float64(f"loading robot {name!r}")
    f64 = lambda x: np.asarray(x, dtype=np.float64)
    joint_rot, joint_xyz, axis = f64(joint_rot), f64(joint_xyz), f64(axis)
    n = joint_rot.shape[0] if joint_rot.ndim == 3 else 0
    if n < 1:
        raise ModelError(f"{source}: a robot needs at least one joint")
    shapes = {"joint_rot": (joint_rot, (n, 3, 3)), "joint_xyz": (joint_xyz, (n, 3)), "axis": (axis, (n, 3)),
              "theta_offset": (f64(theta_offset), (n,)), "mass": (f64(mass), (n,)), "com": (f64(com), (n, 3)),
              "inertia": (f64(inertia), (n, 3, 3)), "tau_max": (f64(tau_max), (n,)),
              "qd_max": (f64(qd_max), (n,)), "gravity": (f64(gravity), (3,))}
    for key, (arr, shape) in shapes.items():
        if arr.shape != shape:
            raise ModelError(f"{source}: {key}: expected shape {shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ModelError(f"{source}: {key}: must be finite")
    for i in range(n):
        _check_rotation(f"{source}: joint {i + 1}: origin rotation", joint_rot[i])
        norm = np.linalg.norm(axis[i])
        if abs(norm - 1.0) > 1e-9:
            raise ModelError(f"{source}: joint {i + 1}: axis {axis[i].tolist()} is not a unit vector")
    base_rot = np.eye(3) if base_rot is None else f64(base_rot)
    tool_rot = np.eye(3) if tool_rot is None else f64(tool_rot)
    _check_rotation(f"{source}: base rotation", base_rot)
    _check_rotation(f"{source}: tool rotation", tool_rot)
    base_xyz = np.zeros(3) if base_xyz is None else f64(base_xyz)
    tool_xyz = np.zeros(3) if tool_xyz is None else f64(tool_xyz)
    q_min = np.full(n, -np.inf) if q_min is None else f64(q_min)
    q_max = np.full(n, np.inf) if q_max is None else f64(q_max)
    if q_min.shape != (n,) or q_max.shape != (n,) or np.any(np.isnan(q_min)) or np.any(np.isnan(q_max)):
        raise ModelError(f"{source}: joint position limits: expected {n} numbers each")
    bad = np.nonzero(q_min > q_max)[0]
    if bad.size:
        raise ModelError(f"{source}: joint {bad[0] + 1}: lower position limit above the upper one")
    names = tuple(joint_names) if joint_names is not None else tuple(f"joint{i + 1}" for i in range(n))
    if len(names) != n:
        raise ModelError(f"{source}: expected {n} joint names, got {len(names)}")
    z = np.array([0.0, 0.0, 1.0])
    z_axes = bool(np.all(np.abs(axis - z) <= _AXIS_TOL))
    if z_axes:
        axis = np.tile(z, (n, 1))
    ik_family = "none"
    alpha = a = d = None
    if dh is not None:
        alpha, a, d = (f64(x) for x in dh)
        if z_axes and n == 6:
            ik_family = ik_family_of(alpha, a, d)
    drive = check_drives(source, n, drives)
    has_drives = bool(any(np.any(drive[k] != 0.0) for k in _ACTIVE_DRIVE_KEYS))
    j = lambda x: None if x is None else jnp.asarray(x)
    return Robot(
        joint_rot=j(joint_rot), joint_xyz=j(joint_xyz), axis=j(axis), theta_offset=j(shapes["theta_offset"][0]),
        tau_max=j(shapes["tau_max"][0]), qd_max=j(shapes["qd_max"][0]), mass=j(shapes["mass"][0]),
        com=j(shapes["com"][0]), inertia=j(shapes["inertia"][0]), gravity=j(shapes["gravity"][0]),
        base_xyz=j(base_xyz), tool_xyz=j(tool_xyz), base_rot=j(base_rot), tool_rot=j(tool_rot),
        q_min=j(q_min), q_max=j(q_max), alpha=j(alpha), a=j(a), d=j(d), name=name, n_joints=n,
        ik_family=ik_family, joint_names=names, z_axes=z_axes, has_drives=has_drives,
        **{k: j(v) for k, v in drive.items()})


def drive_parameters(robot: Robot) -> dict:
    """The robot's drive parameters as numpy arrays (keys of ``DRIVE_KEYS`` [n] and ``regen_efficiency``)."""
    return {k: np.asarray(getattr(robot, k), np.float64) for k in (*DRIVE_KEYS, "regen_efficiency")}


def with_drives(robot: Robot, **params) -> Robot:
    """``robot`` with drive parameters replaced (keys of ``DRIVE_KEYS``: [n] arrays or scalars broadcast to
    every joint; ``regen_efficiency``: a number), validated, with ``has_drives`` recomputed."""
    drive = {**drive_parameters(robot), **params}
    drive = check_drives(robot.name, robot.n_joints, drive, robot.joint_names)
    has_drives = bool(any(np.any(drive[k] != 0.0) for k in _ACTIVE_DRIVE_KEYS))
    dtype = robot.mass.dtype
    return dataclasses.replace(robot, has_drives=has_drives, **{k: jnp.asarray(v, dtype) for k, v in drive.items()})


def with_modified_dh(robot: Robot, **table) -> Robot:
    """``robot`` with entries of its modified-DH table replaced (``alpha``, ``a``, ``d``, ``theta_offset``;
    arrays [n]) and the chain's origins rebuilt from the new table (the only consistent way to edit a DH
    robot: ``dataclasses.replace(robot, d=...)`` alone would leave the origins as they were)."""
    if robot.alpha is None:
        raise ModelError(f"robot {robot.name!r} has no modified-DH table")
    unknown = set(table) - {"alpha", "a", "d", "theta_offset"}
    if unknown:
        raise ModelError(f"with_modified_dh: unknown keys {sorted(unknown)}")
    alpha, a, d = (np.asarray(table.get(k, getattr(robot, k)), float) for k in ("alpha", "a", "d"))
    rot, xyz = modified_dh_origins(alpha, a, d)
    np_ = lambda x: np.asarray(x, float)
    return make_robot(
        name=robot.name, joint_rot=rot, joint_xyz=xyz, axis=np.tile([0.0, 0.0, 1.0], (robot.n_joints, 1)),
        theta_offset=np_(table.get("theta_offset", robot.theta_offset)), mass=np_(robot.mass),
        com=np_(robot.com), inertia=np_(robot.inertia), tau_max=np_(robot.tau_max), qd_max=np_(robot.qd_max),
        gravity=np_(robot.gravity), q_min=np_(robot.q_min), q_max=np_(robot.q_max),
        base_rot=np_(robot.base_rot), base_xyz=np_(robot.base_xyz), tool_rot=np_(robot.tool_rot),
        tool_xyz=np_(robot.tool_xyz), dh=(alpha, a, d), joint_names=robot.joint_names,
        drives=drive_parameters(robot))


def check_inertia(where: str, inertia: np.ndarray) -> None:
    """Raise ModelError unless ``inertia`` is a physical rotational inertia about a centre of mass.

    Symmetric, positive definite, principal moments obeying the triangle inequality
    (I1 + I2 >= I3 and permutations). The thesis's Ie1, Ie3, Ie5, Ie6 (section 2.2.1) fail: the parallel-axis
    theorem there is applied with the wrong sign, giving negative moments.
    """
    scale = max(float(np.max(np.abs(inertia))), 1e-300)
    if np.max(np.abs(inertia - inertia.T)) > 1e-9 * scale:
        raise ModelError(f"{where}: inertia tensor is not symmetric")
    moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if moments[0] <= 0.0:
        raise ModelError(
            f"{where}: inertia tensor is not positive definite (principal moments {moments.tolist()}); "
            "negative moments usually mean the parallel-axis theorem was applied with the wrong sign "
            "(I_cm = I_o - m d^2, not I_o + m d^2 or the reverse)")
    i1, i2, i3 = moments
    slack = 1e-9 * scale
    if i1 + i2 < i3 - slack:
        raise ModelError(
            f"{where}: principal moments {moments.tolist()} violate the triangle inequality "
            "I1 + I2 >= I3: no physical body has this inertia")
