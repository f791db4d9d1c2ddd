"""The visual geometry of a URDF (``<link><visual>``), placed in the frames of a loaded robot's chain.

Separate from ``trajax.urdf``, whose model of the dynamics ignores visuals: this parse only reads where each
``<visual>`` sits and what it is, for drawing (``trajax.app.viewer``). Conventions as in ``trajax.urdf``
(URDF specification, wiki.ros.org/urdf/XML): metres, radians, rpy fixed-axis roll-pitch-yaw; a ``<visual>``'s
``<origin>`` places its geometry in its link's frame; a ``<cylinder>`` is along the z axis of that frame and
centred on it; ``<box size>`` is centred; ``<mesh scale>`` scales the file's coordinates per axis.

Frames: the robot's frames {0}..{n} (``trajax.robot``): {i} is the child link of the i-th moving joint named
in ``Robot.joint_names``, {0} the parent link of the first. Every other link is rigidly attached to one of
them: through fixed joints, or through joints off the chain, which are held at q = 0 as the loader holds
them; links above {0} (the base link and its parents) are attached to {0}. The library reads no mesh files:
it only resolves their paths.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from trajax.errors import ModelError
from trajax.urdf import Transform, _floats, _origin

GEOMETRY_KINDS = ("mesh", "box", "cylinder", "sphere")


@dataclasses.dataclass(frozen=True)
class Visual:
    """One ``<visual>`` in the robot's frames.

    frame: the robot frame it moves with (0..n); pose: the geometry's frame in that frame (x_frame = rot @
    x_geometry + xyz); kind: "mesh", "box", "cylinder" or "sphere"; size: box [3] m, cylinder (radius,
    length) m, sphere (radius,) m, mesh scale [3]; mesh: the resolved mesh file (None when ``filename`` was
    not found, or for primitives); filename as written; rgba: the URDF material's colour or None.
    """

    link: str
    frame: int
    pose: Transform
    kind: str
    size: tuple
    mesh: Path | None = None
    filename: str = ""
    rgba: tuple | None = None


def resolve_mesh_path(filename: str, urdf_dir: Path, package_dirs=()) -> Path | None:
    """The file a URDF ``<mesh filename>`` names, or None when it does not exist.

    ``package://pkg/rest`` is looked up as ``D/pkg/rest`` and ``D/rest`` for each folder D of
    ``package_dirs`` (in order), then in the URDF's folder and each folder above it (``A/pkg/rest``, and
    ``A/rest`` where A itself is named pkg); ``file://`` is an absolute path; anything else is relative to
    the URDF's folder.
    """
    urdf_dir = Path(urdf_dir).resolve()
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        pkg, _, sub = rest.partition("/")
        candidates = []
        for d in package_dirs:
            d = Path(d)
            candidates += [d / pkg / sub, d / sub]
        for a in (urdf_dir, *urdf_dir.parents):
            candidates.append(a / pkg / sub)
            if a.name == pkg:
                candidates.append(a / sub)
    elif filename.startswith("file://"):
        candidates = [Path(filename[len("file://"):])]
    else:
        candidates = [urdf_dir / filename]
    for c in candidates:
        if c.is_file():
            return c.resolve()
    return None


def _required(where: str, text: str | None, n: int) -> np.ndarray:
    if text is None:
        raise ModelError(f"{where}: missing")
    return _floats(where, text, n, None)


def _rgba(where: str, material, named: dict) -> tuple | None:
    if material is None:
        return None
    color = material.find("color")
    if color is not None and color.get("rgba") is not None:
        return tuple(float(v) for v in _required(f"{where}: color rgba", color.get("rgba"), 4))
    return named.get(material.get("name"))


def _geometry(where: str, geom) -> tuple[str, tuple, str]:
    """(kind, size, filename) of a ``<geometry>`` element."""
    if geom is None:
        raise ModelError(f"{where}: <visual> without <geometry>")
    for kind in GEOMETRY_KINDS:
        el = geom.find(kind)
        if el is None:
            continue
        if kind == "mesh":
            filename = el.get("filename")
            if not filename:
                raise ModelError(f"{where}: <mesh> without a filename")
            return kind, tuple(_floats(f"{where}: mesh scale", el.get("scale"), 3, [1.0, 1.0, 1.0])), filename
        if kind == "box":
            return kind, tuple(_required(f"{where}: box size", el.get("size"), 3)), ""
        if kind == "cylinder":
            return kind, (float(_required(f"{where}: cylinder radius", el.get("radius"), 1)[0]),
                          float(_required(f"{where}: cylinder length", el.get("length"), 1)[0])), ""
        return kind, (float(_required(f"{where}: sphere radius", el.get("radius"), 1)[0]),), ""
    raise ModelError(f"{where}: <geometry> has none of {', '.join(GEOMETRY_KINDS)}")


def _inverse(t: Transform) -> Transform:
    return Transform(t.rot.T, -t.rot.T @ t.xyz)


def urdf_visuals(text: str, joint_names, urdf_dir: Path, package_dirs=(),
                 source: str = "<urdf>") -> tuple[list[Visual], list[str]]:
    """The ``<visual>`` elements of URDF ``text`` in the frames of the robot whose moving joints are
    ``joint_names`` (``Robot.joint_names``, in chain order), and warnings (one line each: mesh files not
    found). Mesh paths are resolved by ``resolve_mesh_path``. Raises ModelError when a joint name is not in
    the document or a visual is malformed."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"{source}: not valid XML: {exc}", field="model") from None
    named = {}
    for m in root.findall("material"):
        c = m.find("color")
        if m.get("name") and c is not None and c.get("rgba") is not None:
            named[m.get("name")] = tuple(float(v) for v in _required(f"{source}: material", c.get("rgba"), 4))
    links = {el.get("name"): el for el in root.findall("link")}
    joints = []
    for el in root.findall("joint"):
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise ModelError(f"{source}: joint '{el.get('name')}' without a parent or child")
        joints.append((el.get("name"), parent.get("link"), child.get("link"),
                       _origin(f"{source}: joint '{el.get('name')}'", el.find("origin"))))
    by_name = {j[0]: j for j in joints}
    names = list(joint_names)
    missing = [n for n in names if n not in by_name]
    if missing or not names:
        raise ModelError(f"{source}: no joint named {missing[0] if missing else '(none)'!r} for the robot's chain")
    chain = {n: i for i, n in enumerate(names)}

    # Walk the tree as an undirected graph from frame {0} (the first moving joint's parent link): going down
    # a chain joint starts its frame; every other joint (fixed, or off the chain and held at 0) is rigid.
    start = by_name[names[0]][1]
    place = {start: (0, Transform.identity())}
    todo = [start]
    while todo:
        link = todo.pop()
        frame, pose = place[link]
        for name, parent, child, origin in joints:
            if parent == link and child not in place:
                place[child] = (chain[name] + 1, Transform.identity()) if name in chain else (frame, pose @ origin)
                todo.append(child)
            elif child == link and parent not in place and name not in chain:
                place[parent] = (frame, pose @ _inverse(origin))
                todo.append(parent)

    visuals, warnings = [], []
    for link, (frame, pose) in place.items():
        el = links.get(link)
        if el is None:
            continue
        for k, vis in enumerate(el.findall("visual")):
            where = f"{source}: link '{link}' visual {k + 1}"
            kind, size, filename = _geometry(where, vis.find("geometry"))
            mesh = None
            if kind == "mesh":
                mesh = resolve_mesh_path(filename, urdf_dir, package_dirs)
                if mesh is None:
                    warnings.append(f"link '{link}': mesh {filename!r} not found (drawn as a capsule)")
            visuals.append(Visual(link, frame, pose @ _origin(where, vis.find("origin")), kind, size, mesh,
                                  filename, _rgba(where, vis.find("material"), named)))
    return visuals, warnings


def visual_array(v: Visual) -> np.ndarray:
    """The visual's pose in its frame as a 4x4 homogeneous matrix."""
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = v.pose.rot, v.pose.xyz
    return m
