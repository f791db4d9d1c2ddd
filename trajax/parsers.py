"""Robot files: the robot TOML parser (modified or standard DH rows, ``robot_from_dict``), the file resolver
(built-in names, paths relative to a run config) and the loaders that dispatch on the suffix to it or to the
URDF parser (``trajax.urdf``). The model itself, and its validation, is ``trajax.robot``; this module knows
file formats, the model does not.

Units in files: lengths m, angles deg (``*_deg`` keys), masses kg, inertias kg m^2 about the centre of mass.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from trajax.errors import ModelError
from trajax.robot import DRIVE_KEYS, Robot, check_inertia, make_robot, modified_dh_origins, standard_dh_chain
from trajax.route import rpy_to_matrix
from trajax.urdf import robot_from_urdf

BUILTIN_DIR = Path(__file__).parent / "robots"

# ----------------------------------------------------------------------------------------------------------
# TOML loading and validation
# ----------------------------------------------------------------------------------------------------------

_TOP_KEYS = {"name": True, "convention": True, "gravity": True, "base_xyz": True, "tool_xyz": False,
             "base_rpy_deg": False, "tool_rpy_deg": False, "joints": True, "regen_efficiency": False}
_JOINT_KEYS = {"alpha_deg": True, "a": True, "d": True, "theta_offset_deg": False, "tau_max": True,
               "qd_max": True, "mass": True, "com": True, "inertia": True, "q_min_deg": False,
               "q_max_deg": False, "drive": False, "name": False}
CONVENTIONS = ("modified-dh", "standard-dh")


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelError(f"{where}: expected a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ModelError(f"{where}: must be finite, got {value}")
    return value


def _vector(where: str, value: Any, n: int) -> np.ndarray:
    if not isinstance(value, list) or len(value) != n:
        raise ModelError(f"{where}: expected a list of {n} numbers, got {value!r}")
    return np.array([_number(f"{where}[{i}]", v) for i, v in enumerate(value)])


def _matrix3(where: str, value: Any) -> np.ndarray:
    if not isinstance(value, list) or len(value) != 3:
        raise ModelError(f"{where}: expected a 3x3 list of lists, got {value!r}")
    return np.stack([_vector(f"{where}[{i}]", row, 3) for i, row in enumerate(value)])


def parse_drive_table(where: str, table: Any) -> dict:
    """One joint's ``drive`` table -> {key: float} (keys of ``DRIVE_KEYS``; ranges checked by
    ``check_drives``, types and unknown keys here). ``torque_constant`` is required when ``resistance`` > 0."""
    if not isinstance(table, dict):
        raise ModelError(f"{where}: drive: expected a table")
    out = {}
    for key, value in table.items():
        if key not in DRIVE_KEYS:
            raise ModelError(f"{where}: drive: unknown key '{key}' (expected one of {', '.join(DRIVE_KEYS)})",
                             field="drive")
        out[key] = _number(f"{where}: drive.{key}", value)
    if out.get("resistance", 0.0) > 0.0 and "torque_constant" not in out:
        raise ModelError(f"{where}: drive.torque_constant: required when drive.resistance > 0",
                         field="drive.torque_constant")
    return out


def drive_columns(where_of, tables: list) -> dict:
    """Per-joint drive tables (dicts from ``parse_drive_table``, or None) -> {key: [n] array} with defaults,
    every value range-checked with the joint named (``where_of(i)``: the prefix for joint i, 0-based)."""
    n = len(tables)
    cols = {k: np.full(n, DRIVE_KEYS[k][0]) for k in DRIVE_KEYS}
    for i, table in enumerate(tables):
        for key, value in (table or {}).items():
            cols[key][i] = value
            default, low, strict = DRIVE_KEYS[key]
            if (value <= low) if strict else (value < low):
                raise ModelError(f"{where_of(i)}: drive.{key}: must be {'>' if strict else '>='} {low:g}, "
                                 f"got {value}")
    return cols


def _rpy(where: str, value: Any) -> np.ndarray:
    """[roll, pitch, yaw] deg -> R = Rz(yaw) Ry(pitch) Rx(roll) (exact at multiples of 90 deg)."""
    return rpy_to_matrix(_vector(where, value, 3))


def _check_keys(table: dict, keys: dict, where: str) -> None:
    """Refuse a key of ``table`` not in ``keys`` ({key: required}) and a required one it lacks."""
    for key in table:
        if key not in keys:
            raise ModelError(f"{where}: unknown key '{key}'")
    for key, required in keys.items():
        if required and key not in table:
            raise ModelError(f"{where}: missing key '{key}'")


def robot_from_dict(data: dict, source: str = "<robot>") -> Robot:
    """Build and validate a Robot from the parsed TOML mapping. Errors name ``source``, joint and key.

    ``convention = "modified-dh"`` (Craig; rows alpha_{i-1}, a_{i-1}, d_i) or ``"standard-dh"`` (rows
    alpha_i, a_i, d_i; com, inertia and tool_xyz in the DH frames {i}); both become the general chain.
    Optional ``base_rpy_deg`` / ``tool_rpy_deg`` rotate the base and the tool; ``gravity`` is in the world.
    """
    _check_keys(data, _TOP_KEYS, source)
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise ModelError(f"{source}: name: expected a non-empty string")
    convention = data["convention"]
    if convention not in CONVENTIONS:
        raise ModelError(f"{source}: convention: expected \"modified-dh\" or \"standard-dh\", got {convention!r}")
    gravity = _vector(f"{source}: gravity", data["gravity"], 3)
    base_xyz = _vector(f"{source}: base_xyz", data["base_xyz"], 3)
    tool_xyz = _vector(f"{source}: tool_xyz", data.get("tool_xyz", [0.0, 0.0, 0.0]), 3)
    base_rot = _rpy(f"{source}: base_rpy_deg", data.get("base_rpy_deg", [0.0, 0.0, 0.0]))
    tool_rot = _rpy(f"{source}: tool_rpy_deg", data.get("tool_rpy_deg", [0.0, 0.0, 0.0]))
    joints = data["joints"]
    if not isinstance(joints, list) or not 1 <= len(joints) <= 64:
        n = len(joints) if isinstance(joints, list) else type(joints).__name__
        raise ModelError(f"{source}: joints: expected 1 to 64 [[joints]] tables (revolute), got {n}")
    cols = {k: [] for k in _JOINT_KEYS}
    drive_tables = []
    names = []
    for j, joint in enumerate(joints, start=1):
        where = f"{source}: joint {j}"
        if not isinstance(joint, dict):
            raise ModelError(f"{where}: expected a table")
        _check_keys(joint, _JOINT_KEYS, where)
        for key in ("alpha_deg", "a", "d", "tau_max", "qd_max", "mass"):
            cols[key].append(_number(f"{where}: {key}", joint[key]))
        cols["theta_offset_deg"].append(_number(f"{where}: theta_offset_deg", joint.get("theta_offset_deg", 0.0)))
        for key, default in (("q_min_deg", -math.inf), ("q_max_deg", math.inf)):
            cols[key].append(_number(f"{where}: {key}", joint[key]) if key in joint else default)
        if cols["q_min_deg"][-1] >= cols["q_max_deg"][-1]:
            raise ModelError(f"{where}: q_min_deg must be below q_max_deg")
        for key in ("tau_max", "qd_max", "mass"):
            if cols[key][-1] <= 0.0:
                raise ModelError(f"{where}: {key}: must be > 0, got {cols[key][-1]}")
        cols["com"].append(_vector(f"{where}: com", joint["com"], 3))
        inertia = _matrix3(f"{where}: inertia", joint["inertia"])
        check_inertia(f"{where}: inertia", inertia)
        cols["inertia"].append(inertia)
        drive_tables.append(parse_drive_table(where, joint["drive"]) if "drive" in joint else None)
        jname = joint.get("name", f"joint{j}")  # a label (trajectory files' columns), default joint1..jointn
        if not isinstance(jname, str) or not jname:
            raise ModelError(f"{where}: name: expected a non-empty string, got {jname!r}")
        names.append(jname)
    n = len(joints)
    if len(set(names)) != n:
        raise ModelError(f"{source}: joints: names must be distinct, got {names}")
    drives = drive_columns(lambda i: f"{source}: joint {i + 1}", drive_tables)
    if "regen_efficiency" in data:
        eta = _number(f"{source}: regen_efficiency", data["regen_efficiency"])
        if not 0.0 <= eta <= 1.0:
            raise ModelError(f"{source}: regen_efficiency: must be in [0, 1], got {eta}", field="regen_efficiency")
        drives["regen_efficiency"] = eta
    alpha = np.radians(np.array(cols["alpha_deg"]))
    a = np.array(cols["a"])
    d = np.array(cols["d"])
    com = np.stack(cols["com"])
    inertia = np.stack(cols["inertia"])
    if convention == "modified-dh":
        joint_rot, joint_xyz = modified_dh_origins(alpha, a, d)
        dh = (alpha, a, d)
    else:
        joint_rot, joint_xyz, com, inertia, tool_rot, tool_xyz = standard_dh_chain(
            alpha, a, d, com, inertia, tool_rot, tool_xyz)
        dh = None
    return make_robot(
        name=name, joint_rot=joint_rot, joint_xyz=joint_xyz, axis=np.tile([0.0, 0.0, 1.0], (n, 1)),
        theta_offset=np.radians(cols["theta_offset_deg"]), mass=cols["mass"], com=com, inertia=inertia,
        tau_max=cols["tau_max"], qd_max=cols["qd_max"], gravity=base_rot.T @ gravity,
        q_min=np.radians(cols["q_min_deg"]), q_max=np.radians(cols["q_max_deg"]), base_rot=base_rot,
        base_xyz=base_xyz, tool_rot=tool_rot, tool_xyz=tool_xyz, dh=dh, joint_names=names, drives=drives,
        source=source)


def _resolve(spec: str | Path, relative_to: Path | None) -> Path:
    spec_str = str(spec)
    builtin = BUILTIN_DIR / f"{spec_str}.toml"
    if "/" not in spec_str and not spec_str.endswith((".toml", ".urdf")) and builtin.exists():
        return builtin
    path = Path(spec_str)
    if not path.is_absolute() and relative_to is not None:
        path = relative_to / path
    if not path.exists():
        names = sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))
        raise ModelError(f"no built-in robot or file named {spec_str!r} "
                         f"(built-ins: {', '.join(names)})", field="model")
    if path.is_dir():
        raise ModelError(f"{str(path)!r} is a folder, not a robot file (a robot TOML or a .urdf)", field="model")
    return path


def load_robot_with_warnings(spec: str | Path, relative_to: Path | None = None, *, base_link: str | None = None,
                             tip_link: str | None = None, limits: dict | None = None,
                             gravity=None) -> tuple[Robot, list[str]]:
    """Load a robot and the loader's warnings (one line each; the library never prints).

    ``spec``: a built-in name (``"thesis"``, ``"ur5"``), a robot TOML file or a ``.urdf`` file (dispatch on
    the suffix). Relative paths are resolved against ``relative_to`` (the directory of the run config).
    ``base_link``, ``tip_link``, ``limits`` and ``gravity`` apply to URDF files only (``trajax.urdf``).
    """
    path = _resolve(spec, relative_to)
    if path.suffix.lower() == ".urdf":
        return robot_from_urdf(path, base_link=base_link, tip_link=tip_link, limits=limits, gravity=gravity)
    for key, value in (("base_link", base_link), ("tip_link", tip_link), ("limits", limits),
                       ("gravity", gravity)):
        if value is not None:
            raise ModelError(f"{path}: {key} applies to URDF robots only", field=key)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise ModelError(f"{path}: not UTF-8 text", field="model") from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"{path}: not valid TOML: {exc}", field="model") from None
    except OSError as exc:
        raise ModelError(f"{path}: cannot be read ({exc.strerror or exc})", field="model") from None
    return robot_from_dict(data, source=str(path)), []


def load_robot(spec: str | Path, relative_to: Path | None = None, **urdf_options) -> Robot:
    """Load a robot: a built-in name (``"thesis"``), a robot TOML file or a URDF (warnings dropped; use
    ``load_robot_with_warnings`` to see them). Relative paths are resolved against ``relative_to``."""
    return load_robot_with_warnings(spec, relative_to, **urdf_options)[0]


def builtin_robot(name: str = "thesis") -> Robot:
    """The robot shipped with trajax under ``name`` (``trajax/robots/<name>.toml``)."""
    return load_robot(name)
