"""viewer.html: one self-contained page that animates the arm in 3-D in a browser, offline.

The page embeds three.js (the pinned npm build in ``viewer_assets/``, see its README), the scene's geometry
and the trajectory; it needs no network and no server (open the file). Everything numerical happens here in
Python: the link frames of every shown frame (``trajax.kinematics.link_frames``, vmapped) are embedded as
world poses, so the page only sets transforms.

Frames shown: the trajectory resampled uniformly in time at ``FPS`` frames per second of real time (joint
angles interpolated linearly between the evaluated samples, which are far denser), at most ``MAX_FRAMES``
(a longer motion is shown at a lower frame rate, still in real time). Geometry:
- a URDF robot's ``<visual>`` elements (``trajax.urdf_visuals``): meshes (STL, OBJ, DAE read with trimesh;
  DAE through pycollada) scaled and placed in their link frames, boxes, cylinders and spheres; meshes over
  ``TRIANGLE_BUDGET`` triangles in all are decimated (quadric decimation, fast-simplification);
- every frame of the chain without a drawable visual (every frame of a DH robot; a URDF without meshes, or
  whose mesh files are missing): a capsule from its origin to the next joint's origin (or the tool point)
  and a cylinder along its joint axis.
Also drawn: the world frame (the routes' frame) and the floor grid z = 0, the planned path (the routes'
tool positions), the tool's trace up to the current time, the tool frame, and for a cycle the moves and
dwells as coloured bands along the time slider.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import os
import re
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from trajax.aot import persistent_jit
from trajax.app.outputs import atomic_write_bytes
from trajax.errors import ModelError
from trajax.kinematics import link_frames
from trajax.urdf_visuals import urdf_visuals, visual_array
from trajax.xla_options import ONE_SHOT

ASSETS = Path(__file__).parent / "viewer_assets"
FPS = 60  # frames per second of real time
MAX_FRAMES = 3600  # a minute at FPS; longer motions are shown at MAX_FRAMES / duration frames per second
MAX_PATH_POINTS = 2000  # planned-path points kept (evenly)
TRIANGLE_BUDGET = 150_000  # triangles of all meshes together; above it each mesh is decimated in proportion
LINK_COLOUR = (0.85, 0.55, 0.2, 1.0)
JOINT_COLOUR = (0.25, 0.25, 0.3, 1.0)
MESH_COLOUR = (0.7, 0.72, 0.75, 1.0)
PEDESTAL_COLOUR = (0.62, 0.62, 0.6, 1.0)


@dataclasses.dataclass(frozen=True)
class Segment:
    """A stretch of the timeline: ``kind`` "move" or "dwell", [t0, t1] s, and its label."""

    kind: str
    t0: float
    t1: float
    label: str


def frame_times(t, fps: float = FPS, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Times [F] s of the shown frames: t[0] to t[-1] evenly, ``fps`` per second (at most ``max_frames``;
    at least 2 when the motion lasts)."""
    t = np.asarray(t, float)
    duration = float(t[-1] - t[0])
    if duration <= 0:
        return t[:1].copy()
    count = int(min(max_frames, max(2, np.floor(duration * fps + 1e-9) + 1)))
    times = t[0] + duration * np.linspace(0.0, 1.0, count)
    return times


def resample(t, q, times) -> np.ndarray:
    """q [N, n] at ``times`` [F] by linear interpolation in t [N] (non-decreasing; a repeated time, where one
    move ends and the next starts, is a step of zero width)."""
    t, q = np.asarray(t, float), np.asarray(q, float)
    return np.stack([np.interp(times, t, q[:, j]) for j in range(q.shape[1])], axis=1)


@persistent_jit(compiler_options=ONE_SHOT)
def _frames(robot, q):
    """Link frames {1}..{n} of q [F, n] in the base frame: (R [F, n, 3, 3], p [F, n, 3])."""
    return jax.vmap(lambda qq: link_frames(robot, qq))(q)


def world_poses(robot, q) -> np.ndarray:
    """Frames {0}..{n} in the world for q [F, n]: [F, n + 1, 3, 4] (rotation | origin, m).

    One compiled program per power of two of F (at least 64): q is padded with its last row, so that runs
    of different lengths share programs (and the persistent compilation cache)."""
    q = np.asarray(q, float)
    f = q.shape[0]
    bucket = max(64, 1 << int(np.ceil(np.log2(max(f, 1)))))
    padded = np.concatenate([q, np.repeat(q[-1:], bucket - f, axis=0)])
    rots, poss = (np.asarray(x)[:f] for x in _frames(robot, jnp.asarray(padded)))
    base_rot, base_xyz = np.asarray(robot.base_rot, float), np.asarray(robot.base_xyz, float)
    f = rots.shape[0]
    out = np.empty((f, robot.n_joints + 1, 3, 4))
    out[:, 0, :, :3], out[:, 0, :, 3] = base_rot, base_xyz
    out[:, 1:, :, :3] = np.einsum("ij,fnjk->fnik", base_rot, rots)
    out[:, 1:, :, 3] = np.einsum("ij,fnj->fni", base_rot, poss) + base_xyz
    return out


def stride_indices(n: int, most: int) -> np.ndarray:
    """At most ``most`` indices of range(n), evenly spread, first and last kept."""
    return np.unique(np.linspace(0, n - 1, min(n, most)).round().astype(int))


def polyline(points, min_step: float):
    """``points`` [P, 3] without steps shorter than ``min_step`` (a dwell, a slow start): (the kept points
    [M, 3], and for each input point the number of kept points up to it [P])."""
    points = np.asarray(points, float)
    keep, last = [0], points[0]
    for i in range(1, len(points)):
        if np.linalg.norm(points[i] - last) >= min_step:
            keep.append(i)
            last = points[i]
    if keep[-1] != len(points) - 1 and len(points) > 1:  # the end point is the end, however close
        if np.linalg.norm(points[-1] - points[keep[-1]]) > 0:
            keep.append(len(points) - 1)
    count = np.searchsorted(np.asarray(keep), np.arange(len(points)), side="right")
    return points[keep], count


def _b64(a, dtype) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()).decode()


def _y_to(direction, centre) -> np.ndarray:
    """4x4 taking three.js's y-aligned primitives (capsule, cylinder) to ``direction`` [3] at ``centre``."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    x = np.cross(d, helper)
    x /= np.linalg.norm(x)
    z = np.cross(x, d)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, d, z, centre
    return m


def _item(frame: int, kind: str, matrix, colour, **extra) -> dict:
    return {"frame": int(frame), "type": kind, "matrix": np.asarray(matrix, float).ravel().tolist(),
            "color": [float(c) for c in colour], **extra}


def reach(robot) -> float:
    """The chain's length (m): the sum of the joint offsets and the tool offset (sets drawing sizes)."""
    return float(np.sum(np.linalg.norm(np.asarray(robot.joint_xyz), axis=1))
                 + np.linalg.norm(np.asarray(robot.tool_xyz)))


def skeleton_items(robot, frames) -> list[dict]:
    """Capsules and joint cylinders of the chain for the robot frames in ``frames`` (0..n)."""
    r = float(np.clip(0.03 * reach(robot), 0.004, 0.08))
    xyz, axes = np.asarray(robot.joint_xyz, float), np.asarray(robot.axis, float)
    items = []
    n = robot.n_joints
    for k in sorted(frames):
        end = xyz[k] if k < n else np.asarray(robot.tool_xyz, float)
        length = float(np.linalg.norm(end))
        if length > 1e-9:
            items.append(_item(k, "capsule", _y_to(end, end / 2), LINK_COLOUR, radius=r, length=length))
        if k == 0:
            items.append(_item(0, "cylinder", _y_to([0, 0, 1], [0, 0, -0.5 * r]), JOINT_COLOUR,
                               radius=2.2 * r, length=r))
            items += pedestal_items(robot, r)
        else:
            items.append(_item(k, "cylinder", _y_to(axes[k - 1], np.zeros(3)), JOINT_COLOUR,
                               radius=1.35 * r, length=3.2 * r))
    return items


def pedestal_items(robot, r: float) -> list[dict]:
    """A grey column from the floor z = 0 (world) up to the base frame {0}, when the base is above it."""
    base_rot, base_xyz = np.asarray(robot.base_rot, float), np.asarray(robot.base_xyz, float)
    if base_xyz[2] <= 2 * r:
        return []
    foot = base_rot.T @ (np.array([base_xyz[0], base_xyz[1], 0.0]) - base_xyz)  # in {0}
    top = base_rot.T @ np.array([0.0, 0.0, -r])  # just under the base plate, in {0}
    return [_item(0, "cylinder", _y_to(top - foot, (foot + top) / 2), PEDESTAL_COLOUR, radius=1.6 * r,
                  length=float(np.linalg.norm(top - foot)))]


def _load_mesh(path: Path):
    import trimesh  # at mesh time: its import takes most of a second

    mesh = trimesh.load(str(path), force="mesh")
    colour = None
    visual = getattr(mesh, "visual", None)
    try:
        if getattr(visual, "kind", None) == "texture":
            colour = np.asarray(visual.material.main_color, float) / 255.0
        elif getattr(visual, "kind", None) in ("face", "vertex"):
            colour = np.asarray(visual.main_color, float) / 255.0
    except (AttributeError, ValueError):
        colour = None
    return mesh, colour


def visual_items(visuals) -> tuple[list[dict], set, list[str]]:
    """Scene items of URDF visuals (``trajax.urdf_visuals.Visual``), the robot frames they cover and
    warnings (meshes that could not be read)."""
    items, covered, warnings = [], set(), []
    meshes: dict = {}
    for v in visuals:
        if v.kind == "mesh" and v.mesh is not None and v.mesh not in meshes:
            try:
                meshes[v.mesh] = _load_mesh(v.mesh)
            except Exception as exc:  # noqa: BLE001 - a file trimesh cannot read is drawn as a capsule
                meshes[v.mesh] = None
                warnings.append(f"link '{v.link}': mesh {v.filename!r} could not be read ({exc})")
    total = sum(len(m[0].faces) for m in meshes.values() if m is not None)
    keep = 1.0 if total <= TRIANGLE_BUDGET else TRIANGLE_BUDGET / total
    for v in visuals:
        m = visual_array(v)
        if v.kind == "mesh":
            loaded = meshes.get(v.mesh)
            if loaded is None:
                continue
            mesh, colour = loaded
            if keep < 1.0 and len(mesh.faces) > 100:
                mesh = mesh.simplify_quadric_decimation(face_count=max(100, int(len(mesh.faces) * keep)))
            vertices = np.asarray(mesh.vertices, float) * np.asarray(v.size, float)
            faces = np.asarray(mesh.faces, np.int64)
            index_type = "<u2" if len(vertices) < 65536 else "<u4"
            rgba = v.rgba or (tuple(colour) if colour is not None else MESH_COLOUR)
            items.append(_item(v.frame, "mesh", m, rgba, positions=_b64(vertices, "<f4"),
                               indices=_b64(faces, index_type), index16=index_type == "<u2",
                               triangles=int(len(faces)), name=v.link))
        elif v.kind == "box":
            items.append(_item(v.frame, "box", m, v.rgba or MESH_COLOUR, size=list(v.size), name=v.link))
        elif v.kind == "cylinder":
            # a URDF cylinder is along z; three.js's along y: turn y onto z first
            turn = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], float)
            items.append(_item(v.frame, "cylinder", m @ turn, v.rgba or MESH_COLOUR, radius=v.size[0],
                               length=v.size[1], name=v.link))
        else:
            items.append(_item(v.frame, "sphere", m, v.rgba or MESH_COLOUR, radius=v.size[0], name=v.link))
        covered.add(v.frame)
    return items, covered, warnings


def _item_points(items, poses) -> np.ndarray:
    """Points [P, 3] (world) that bound the items at the frames' ``poses`` [F, n + 1, 3, 4]: each item's
    centre plus and minus its bounding radius along the world axes."""
    out = [np.zeros((0, 3))]
    for it in items:
        m = np.reshape(it["matrix"], (4, 4))
        if it["type"] == "mesh":
            v = _f32(it["positions"]).reshape(-1, 3)
            centre_local = (v.min(axis=0) + v.max(axis=0)) / 2
            radius = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))) / 2
            centre_local = m[:3, :3] @ centre_local + m[:3, 3]
        else:
            centre_local = m[:3, 3]
            radius = {"box": lambda: float(np.linalg.norm(it["size"])) / 2,
                      "sphere": lambda: float(it["radius"]),
                      "cylinder": lambda: float(np.hypot(it["radius"], it["length"] / 2)),
                      "capsule": lambda: float(it["length"] / 2 + it["radius"])}[it["type"]]()
        pose = poses[:, it["frame"]]
        centres = np.einsum("fij,j->fi", pose[:, :, :3], centre_local) + pose[:, :, 3]
        out += [centres + radius * d for d in np.concatenate([np.eye(3), -np.eye(3)])]
    return np.concatenate(out)


def _f32(b64: str) -> np.ndarray:
    return np.frombuffer(base64.b64decode(b64), "<f4").astype(float)


def _camera(points) -> dict:
    """A camera that sees every point: from +x +y, 25 deg above, 45 deg field of view, z up."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    target = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 0.05)
    fov = 45.0
    dist = 0.95 * radius / np.sin(np.radians(fov) / 2)  # the box's half-diagonal over-covers its points
    az, el = np.radians(40.0), np.radians(25.0)
    eye = target + dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return {"position": eye.tolist(), "target": target.tolist(), "fov": fov, "near": dist / 100,
            "far": dist * 100, "radius": radius}


def scene(robot, t, q, *, planned=None, segments=(), visuals=(), title: str = "") -> tuple[dict, list[str]]:
    """The page's data (JSON-able) for a trajectory t [N] s, q [N, n] rad, and the warnings.

    ``planned`` [M, 3] m: the planned tool path in the world (None: the trajectory's own tool positions);
    ``segments``: the timeline's moves and dwells (``Segment``; empty: one move); ``visuals``: the robot's
    URDF visuals (``trajax.urdf_visuals.urdf_visuals``).
    """
    t, q = np.asarray(t, float), np.asarray(q, float)
    times = frame_times(t)
    shown = resample(t, q, times)
    f = len(times)
    if planned is None:  # the trajectory's own tool path, from its samples
        shown = np.concatenate([shown, q[stride_indices(len(t), MAX_PATH_POINTS)]])
    both = world_poses(robot, shown)  # one compiled call for the frames and the path
    tool_xyz = np.asarray(robot.tool_xyz, float)
    tips = np.einsum("fij,j->fi", both[:, -1, :, :3], tool_xyz) + both[:, -1, :, 3]
    poses, tool = both[:f], tips[:f]
    if planned is None:
        planned = tips[f:]
    planned = np.asarray(planned, float)[stride_indices(len(planned), MAX_PATH_POINTS)]
    items, covered, warnings = visual_items(visuals)
    items += skeleton_items(robot, set(range(robot.n_joints + 1)) - covered)
    tool_m = np.eye(4)
    tool_m[:3, :3], tool_m[:3, 3] = np.asarray(robot.tool_rot, float), tool_xyz
    base = np.asarray(robot.base_xyz, float)
    floor = np.array([[base[0], base[1], min(base[2], 0.0)]])  # the floor below the base stays in view
    pts = np.concatenate([poses[:, :, :, 3].reshape(-1, 3), tool, planned, floor,
                          _item_points(items, poses[stride_indices(len(poses), 9)])])
    if not segments:
        segments = (Segment("move", float(t[0]), float(t[-1]), "move"),)
    step = 1e-4 * reach(robot)
    trace, trace_count = polyline(tool, step)
    data = {
        "title": title or robot.name,
        "robot": robot.name,
        "frames": {"count": int(len(times)), "links": robot.n_joints + 1, "t0": float(times[0]),
                   "dt": float(times[1] - times[0]) if len(times) > 1 else 1.0,
                   "duration": float(times[-1] - times[0]),
                   "poses": _b64(poses.reshape(len(times), -1), "<f4")},
        # the trace: the tool's points without the steps too short to draw, and how many of them each frame
        # shows (a tube drawn through them up to there)
        "trace": _b64(trace, "<f4"), "trace_count": trace_count.tolist(),
        "planned": _b64(polyline(planned, step)[0], "<f4"),
        "tool_matrix": tool_m.ravel().tolist(),
        "items": items,
        "segments": [dataclasses.asdict(s) for s in segments],
        "camera": _camera(pts),
        "axis_length": float(max(0.05, 0.15 * reach(robot))),
        "line_radius": float(np.clip(0.004 * reach(robot), 0.001, 0.02)),
    }
    return data, warnings


def html(data: dict) -> str:
    """The page: three.js and OrbitControls as data: modules behind an import map, the scene as JSON."""
    def module(name: str) -> str:
        return "data:text/javascript;base64," + base64.b64encode((ASSETS / name).read_bytes()).decode()

    imports = json.dumps({"imports": {"three": module("three.module.min.js"),
                                      "three/addons/controls/OrbitControls.js": module("OrbitControls.js")}})
    # "</" inside a <script> element would end it: JSON allows "<\/" for it
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    page = (ASSETS / "viewer.html").read_text(encoding="utf-8")
    title = (data.get("title") or "trajax").replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    fields = {"TITLE": title, "IMPORTMAP": imports, "SCENE": payload,
              "SCRIPT": (ASSETS / "viewer.js").read_text(encoding="utf-8")}
    # one pass, so that text substituted in (a title) is never substituted again
    return re.sub(r"\{\{(TITLE|IMPORTMAP|SCENE|SCRIPT)\}\}", lambda m: fields[m.group(1)], page)


def robot_visuals(robot, model: str | None, base_dir: Path | None, package_dirs=()) -> tuple[list, list[str]]:
    """The URDF visuals of ``robot`` when ``model`` (the config's ``[robot] model``) is a ``.urdf`` file,
    resolved against ``base_dir``; else none."""
    if not model or not str(model).lower().endswith(".urdf"):
        return [], []

    path = Path(model)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    return urdf_visuals(path.read_text(encoding="utf-8"), robot.joint_names, path.parent, package_dirs,
                        source=str(path))


def write_viewer(path, robot, t, q, *, planned=None, segments=(), visuals=(), title: str = "") -> list[str]:
    """Write viewer.html to ``path`` atomically; returns the warnings (meshes not found or unreadable)."""
    data, warnings = scene(robot, t, q, planned=planned, segments=segments, visuals=visuals, title=title)
    atomic_write_bytes(Path(path), html(data).encode("utf-8"))
    return warnings


def planned_path(paths, points: int = 200) -> np.ndarray:
    """The tool positions [M, 3] m (world) along joint paths (``trajax.joint_path`` sources), in order: the
    route for a Cartesian move, the forward kinematics of the joint line for a joint move."""
    parts = []
    for p in paths:
        s = jnp.linspace(0.0, 1.0, points) * p.length
        parts.append(np.asarray(jax.vmap(p.tool_position)(s)))
    return np.concatenate(parts)


def cycle_segments(moves, results) -> list[Segment]:
    """The timeline of a cycle: each move's span (``results[k].t``, s, from 0) and its dwell (``dwell_s`` of
    the move specs ``moves``), back to back from t = 0."""
    out, t0 = [], 0.0
    for mv, res in zip(moves, results):
        dwell = mv.dwell_s
        t1 = t0 + float(np.asarray(res.t)[-1])
        out.append(Segment("move", t0, t1, f"move {mv.number}"))
        t0 = t1
        if dwell > 0:
            out.append(Segment("dwell", t0, t0 + float(dwell), f"dwell {mv.number}"))
            t0 += float(dwell)
    return out


def package_dirs() -> list[Path]:
    """Folders to look for ``package://`` meshes in first: ``$ROS_PACKAGE_PATH`` (``os.pathsep``-separated,
    as ROS sets it), then the URDF's own folder and those above it (``trajax.urdf_visuals``)."""
    return [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]


def write_run_viewer(files, cfg, robot, t, q, paths, title: str = "", segments=()) -> None:
    """viewer.html of a run's answer into ``files`` (``trajax.app.outputs.OutputDir``): the robot of
    ``cfg`` (its URDF visuals when ``[robot] model`` is a URDF), t [N] s, q [N, n] rad, the planned path of
    ``paths``; warnings (mesh files missing or unreadable) go to stderr, one line each (nothing else is
    printed: it takes well under a second once its program is compiled or cached)."""
    try:
        visuals, warnings = robot_visuals(robot, cfg.robot_model, cfg.base_dir, package_dirs())
    except ModelError as exc:  # the run's answer stands; only the drawing falls back to capsules
        visuals, warnings = [], [f"visuals not drawn: {exc}"]
    warnings += write_viewer(files.path("viewer.html"), robot, t, q, planned=planned_path(paths),
                             segments=segments, visuals=visuals, title=title)
    for w in warnings:
        print(f"viewer.html: {w}", file=sys.stderr, flush=True)
