"""viewer.html in a real browser, the URDF visuals it embeds, and the GIF's timing.

The browser is Debian's headless ``chromium`` (software WebGL, SwiftShader): two page loads in all. The
first is a command-line run of a two-move cycle on the thesis robot: the page must run without a console
message other than its own "ok", and its screenshot, with everything but the arm hidden, must show the arm
where an independent pinhole projection of ``chain_points`` at the shown time puts it (the camera's pose is
the page's; the arm's is the kinematics'), and nothing far from it. The second loads a page built from a
small URDF with an STL cube (package:// path), whose triangles must be the ones embedded. A missing
browser fails these tests: it never skips them.
"""
import base64
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from trajax.app import plots, viewer
from trajax.kinematics import chain_points
from trajax.parsers import builtin_robot, load_robot
from trajax.run import main
from trajax.urdf_visuals import resolve_mesh_path, urdf_visuals

SIZE = (800, 600)  # the browser window, px
BAR_PX, LEGEND_PX = 56, 70  # the control bar at the bottom and the title / legend lines at the top
HIDE = "hide=grid,world,path,trace,tool"
CYCLE = """
[robot]
model = "thesis"
[trajectory]
samples = 41
[[moves]]
kind = "joint"
q_start_deg = [0, -30, 40, 0, 20, 0]
q_end_deg = [60, -10, 20, 30, 40, 45]
index_m = 1.8
tf = 0.8
dwell_s = 0.25
[[moves]]
kind = "joint"
q_end_deg = [0, -30, 40, 0, 20, 0]
index_m = 1.6
tf = 0.6
"""


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.fail("chromium is not installed (Debian: apt-get install -y chromium): the viewer is tested in a "
                    "real browser")
    return exe


def _load(page: Path, fragment: str, tmp: Path) -> tuple[np.ndarray, list[str]]:
    """Open ``page#fragment`` in headless chromium: the screenshot [H, W, 3] and the page's console lines."""
    shot = tmp / "shot.png"
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-dev-shm-usage", "--no-first-run",
           "--use-angle=swiftshader", "--enable-unsafe-swiftshader", f"--user-data-dir={tmp / 'profile'}",
           f"--window-size={SIZE[0]},{SIZE[1]}", "--virtual-time-budget=5000", f"--screenshot={shot}",
           "--enable-logging=stderr", "--v=0", f"{page.resolve().as_uri()}#{fragment}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0 and shot.exists(), proc.stderr[-3000:]
    console = re.findall(r":CONSOLE(?:\(\d+\))?:?\d*\] (.*)", proc.stderr)
    # the one message WebGL itself logs because the screenshot reads the pixels back
    console = [c for c in console if "GPU stall due to ReadPixels" not in c]
    with Image.open(shot) as im:
        return np.asarray(im.convert("RGB")), console


def _scene(page: Path) -> dict:
    text = page.read_text(encoding="utf-8")
    m = re.search(r'<script type="application/json" id="trajax-scene">(.*?)</script>', text, re.S)
    return json.loads(m.group(1))


def _f32(b64: str) -> np.ndarray:
    return np.frombuffer(base64.b64decode(b64), "<f4").astype(float)


def _project(camera: dict, points, size) -> np.ndarray:
    """Pixel (column, row) of world points [P, 3] through a pinhole camera at camera["position"] looking at
    camera["target"], z up, vertical field of view camera["fov"] deg, the window's aspect ratio."""
    w, h = size
    eye, target = np.asarray(camera["position"]), np.asarray(camera["target"])
    f = (target - eye) / np.linalg.norm(target - eye)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = np.asarray(points) - eye
    depth = d @ f
    k = np.tan(np.radians(camera["fov"]) / 2)
    x, y = (d @ r) / (depth * k * w / h), (d @ u) / (depth * k)
    return np.stack([(x + 1) / 2 * w, (1 - y) / 2 * h], axis=1)


def _ink(image) -> np.ndarray:
    """Pixels that are not the white background (any channel below 235)."""
    return np.any(image < 235, axis=2)


def test_cycle_viewer_runs_in_chromium_and_shows_the_arm(tmp_path):
    cfg = tmp_path / "cycle.toml"
    cfg.write_text(CYCLE)
    out = tmp_path / "out"
    assert main([str(cfg), "--out", str(out), "--no-animation"]) == 0
    page = out / "viewer.html"
    assert page.stat().st_size < 1_500_000
    data = _scene(page)
    result = json.loads((out / "result.json").read_text())
    assert "viewer.html" in result["files"]
    # the timeline: each move, then its dwell, back to back, ending at the cycle time
    seg = data["segments"]
    assert [(s["kind"], s["label"]) for s in seg] == [("move", "move 1"), ("dwell", "dwell 1"), ("move", "move 2")]
    ends = np.cumsum([0.8, 0.25, 0.6])
    np.testing.assert_allclose([s["t1"] for s in seg], ends, rtol=1e-12)
    np.testing.assert_allclose([s["t0"] for s in seg], [0.0, *ends[:-1]], rtol=1e-12)
    frames = data["frames"]
    assert frames["count"] == int(np.floor(result["cycle_time_s"] * viewer.FPS)) + 1  # 60 frames per second
    assert frames["dt"] * (frames["count"] - 1) == pytest.approx(result["cycle_time_s"], rel=1e-12)

    # the frame shown: in the second move; the arm there by the kinematics, from the CSV's joint angles
    csv = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    k = int(round(1.4 / frames["dt"]))
    time = frames["t0"] + k * frames["dt"]
    robot = builtin_robot("thesis")
    q = np.array([np.interp(time, csv["t_s"], csv[f"q_{name}_rad"]) for name in robot.joint_names])
    pts = np.asarray(chain_points(robot, q))  # base, frames {1}..{6}, tool (world, m)
    poses = _f32(frames["poses"]).reshape(frames["count"], robot.n_joints + 1, 3, 4)
    np.testing.assert_allclose(poses[k, :, :, 3], pts[:-1], atol=2e-6)  # float32 poses
    # the trace drawn at frame k ends at the tool (to the trace's spacing, 1e-4 of the arm's length)
    trace = _f32(data["trace"]).reshape(-1, 3)
    assert np.linalg.norm(trace[data["trace_count"][k] - 1] - pts[-1]) < 1e-4
    assert data["trace_count"][-1] == len(trace) and len(trace) < frames["count"]  # the dwell adds no points

    image, console = _load(page, f"paused&time={time!r}&{HIDE}", tmp_path)
    assert console and all(c.startswith('"trajax-viewer: ok') for c in console), console
    assert image.shape[:2] == (SIZE[1], SIZE[0])
    ink = _ink(image)
    ink[:LEGEND_PX], ink[-BAR_PX:] = False, False
    # every link long enough to be seen has ink at its middle
    mids = [(a + b) / 2 for a, b in zip(pts[:-1], pts[1:]) if np.linalg.norm(b - a) > 0.05]
    assert len(mids) >= 3
    for col, row in _project(data["camera"], mids, SIZE).round().astype(int):
        assert ink[row - 3:row + 4, col - 3:col + 4].any(), (col, row)
    # and the ink is the arm: inside the box of its projected points (and the pedestal down to the floor)
    floor = np.array([[pts[0, 0], pts[0, 1], 0.0]])
    px = _project(data["camera"], np.concatenate([pts, floor]), SIZE)
    lo, hi = px.min(axis=0) - 40, px.max(axis=0) + 40
    rows, cols = np.nonzero(ink)
    inside = (cols >= lo[0]) & (cols <= hi[0]) & (rows >= lo[1]) & (rows <= hi[1])
    assert rows.size > 2000 and inside.mean() > 0.99


# --------------------------------------------------------------------------- #
# a URDF with an STL mesh
# --------------------------------------------------------------------------- #
def _cube_triangles(half: float) -> np.ndarray:
    """The 12 triangles [12, 3, 3] of the cube [-half, half]^3."""
    tris = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u, v = [a for a in range(3) if a != axis]
            quad = []
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis], p[u], p[v] = sign * half, du * half, dv * half
                quad.append(p)
            tris += [[quad[0], quad[1], quad[2]], [quad[0], quad[2], quad[3]]]
    return np.array(tris)


def _write_stl(path: Path, tris) -> None:
    lines = ["solid cube"]
    for tri in tris:
        lines += ["facet normal 0 0 0", " outer loop"]
        lines += ["  vertex " + " ".join(repr(float(c)) for c in p) for p in tri]
        lines += [" endloop", "endfacet"]
    path.write_text("\n".join(lines + ["endsolid cube"]) + "\n")


INERTIAL = ('<inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'
            '</inertial>')
URDF = f"""<?xml version="1.0"?>
<robot name="tinybot">
  <material name="steel"><color rgba="0.2 0.4 0.8 1.0"/></material>
  <link name="base_link"/>
  <joint name="j1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit effort="50" velocity="2" lower="-3" upper="3"/>
  </joint>
  <link name="link1">{INERTIAL}</link>
  <joint name="cover_mount" type="fixed">
    <parent link="link1"/><child link="cover"/>
    <origin xyz="0.1 0 0" rpy="0 0 1.5707963267948966"/>
  </joint>
  <link name="cover">
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><mesh filename="package://tinybot/meshes/cube.stl" scale="0.5 0.5 2.0"/></geometry>
      <material name="steel"/>
    </visual>
  </link>
  <joint name="j2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.4 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit effort="50" velocity="2" lower="-3" upper="3"/>
  </joint>
  <link name="link2">{INERTIAL}
    <visual><origin xyz="0.15 0 0"/><geometry><box size="0.3 0.05 0.05"/></geometry></visual>
    <visual><geometry><mesh filename="meshes/missing.stl"/></geometry></visual>
  </link>
</robot>
"""


def test_urdf_stl_mesh_is_embedded_and_drawn(tmp_path):
    pkg = tmp_path / "tinybot"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "urdf").mkdir()
    tris = _cube_triangles(0.1)
    _write_stl(pkg / "meshes" / "cube.stl", tris)
    urdf = pkg / "urdf" / "tinybot.urdf"
    urdf.write_text(URDF)
    robot = load_robot(urdf)
    visuals, warnings = urdf_visuals(URDF, robot.joint_names, urdf.parent)
    assert warnings == ["link 'link2': mesh 'meshes/missing.stl' not found (drawn as a capsule)"]
    cover = [v for v in visuals if v.link == "cover"][0]
    assert cover.frame == 1 and cover.mesh == (pkg / "meshes" / "cube.stl").resolve()  # package:// found above the URDF
    assert cover.rgba == (0.2, 0.4, 0.8, 1.0)  # the named material

    t = np.linspace(0.0, 0.5, 11)
    q = np.outer(t, [1.0, -0.5])
    page = tmp_path / "viewer.html"
    assert viewer.write_viewer(page, robot, t, q, visuals=visuals) == []
    data = _scene(page)
    meshes = [it for it in data["items"] if it["type"] == "mesh"]
    assert len(meshes) == 1 and meshes[0]["frame"] == 1 and meshes[0]["triangles"] == 12
    m = meshes[0]
    pos = _f32(m["positions"]).reshape(-1, 3)
    idx = np.frombuffer(base64.b64decode(m["indices"]), "<u2" if m["index16"] else "<u4").reshape(-1, 3)
    embedded = {tuple(sorted(map(tuple, np.round(pos[i], 6)))) for i in idx}
    expected = {tuple(sorted(map(tuple, np.round(tri * [0.5, 0.5, 2.0], 6)))) for tri in tris}
    assert embedded == expected  # the STL's triangles, scaled by <mesh scale>
    # placed in frame {1} by the fixed joint then the visual's origin: x_1 = Rz(90 deg) (x + (0, 0, 0.05)) + (0.1, 0, 0)
    np.testing.assert_allclose(np.reshape(m["matrix"], (4, 4)),
                               [[0, -1, 0, 0.1], [1, 0, 0, 0], [0, 0, 1, 0.05], [0, 0, 0, 1]], atol=1e-12)
    boxes = [it for it in data["items"] if it["type"] == "box"]
    assert len(boxes) == 1 and boxes[0]["frame"] == 2 and boxes[0]["size"] == [0.3, 0.05, 0.05]
    # the base frame {0} has no visual: the chain's capsule from it to joint 2's... origin is drawn instead
    assert {it["frame"] for it in data["items"] if it["type"] == "capsule"} == {0}

    image, console = _load(page, "paused", tmp_path)
    assert console and all(c.startswith('"trajax-viewer: ok') for c in console), console
    assert "meshes=1" in console[0]
    # the cube's colour (blue, lit) is on screen
    blue = (image[..., 2].astype(int) - image[..., 0] > 60)[LEGEND_PX:-BAR_PX]
    assert blue.sum() > 200


def test_mesh_paths_resolve(tmp_path, monkeypatch):
    (tmp_path / "share" / "pkg" / "meshes").mkdir(parents=True)
    (tmp_path / "robot").mkdir()
    target = tmp_path / "share" / "pkg" / "meshes" / "a.stl"
    target.write_text("solid a\nendsolid a\n")
    where = tmp_path / "robot"
    assert resolve_mesh_path("package://pkg/meshes/a.stl", where) is None
    assert resolve_mesh_path("package://pkg/meshes/a.stl", where, [tmp_path / "share"]) == target.resolve()
    assert resolve_mesh_path("package://pkg/meshes/a.stl", where, [tmp_path / "share" / "pkg"]) == target.resolve()
    assert resolve_mesh_path("../share/pkg/meshes/a.stl", where) == target.resolve()
    assert resolve_mesh_path(f"file://{target}", where) == target.resolve()
    assert resolve_mesh_path("meshes/a.stl", tmp_path / "share" / "pkg") == target.resolve()
    monkeypatch.setenv("ROS_PACKAGE_PATH", f"{tmp_path / 'elsewhere'}:{tmp_path / 'share'}")
    assert resolve_mesh_path("package://pkg/meshes/a.stl", where, viewer.package_dirs()) == target.resolve()


# --------------------------------------------------------------------------- #
# the GIF's timing
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("duration, frames, delay, speed", [
    (1.0, 51, 0.02, 1.0),  # real time at 50 frames per second
    (0.52, 27, 0.02, 1.0),
    (2.4, 49, 0.05, 1.0),  # real time, fewer frames per second to fit in 60 frames
    (0.1, 12, 0.02, 0.1 / (11 * 0.02)),  # too short for 12 frames at 20 ms: slow motion
    (30.0, 60, 0.1, 30.0 / (59 * 0.1)),  # too long for 60 frames at 100 ms: faster than real time
])
def test_gif_frame_times(duration, frames, delay, speed):
    t = np.linspace(0.0, duration, 1001)
    times, d, s = plots.gif_frame_times(t, max_frames=60)
    assert times.size == frames and d == pytest.approx(delay, abs=1e-15) and s == pytest.approx(speed, rel=1e-12)
    np.testing.assert_allclose(np.diff(times), duration / (frames - 1), rtol=1e-9)
    assert (frames - 1) * d * s == pytest.approx(duration, rel=1e-12)  # the speed: real over played time


def test_gif_plays_at_its_stated_speed_without_a_straight_route(tmp_path):
    t = np.linspace(0.0, 0.1, 30)
    th = np.linspace(0, 1, 30)
    chain = np.stack([np.zeros((30, 3)), np.stack([np.cos(th), np.sin(th), 0.5 + 0 * th], 1)], axis=1)
    times, delay, speed = plots.gif_frame_times(t)
    frames = np.stack([np.interp(times, t, chain[:, k, c]) for k in range(2) for c in range(3)], 1)
    frames = frames.reshape(-1, 2, 3)
    path = plots.animate_arm(tmp_path / "a.gif", frames, chain[:, -1], fps=1 / delay, t=times, speed=speed)
    with Image.open(path) as im:
        assert im.n_frames == times.size == 12
        assert im.info["duration"] == 20  # ms, the delay gif_frame_times chose
    anim = plots.build_arm_animation(frames, chain[:, -1], t=times, speed=speed)
    texts = [x.get_text() for x in anim.fig.texts]
    assert "playback: 0.45x real time (slow motion)" in texts
    assert not [ln for ln in anim.ax.get_lines() if ln.get_linestyle() == "--"]  # no dashed straight route
    assert plots.speed_label(1.004) == "real time" and plots.speed_label(2.5) == "2.5x real time"


def test_meshes_over_the_budget_are_decimated(tmp_path, monkeypatch):
    """Above TRIANGLE_BUDGET the meshes are decimated in proportion, and stay the same shape: a unit
    icosphere of 1,280 triangles kept to about 300 still has its vertices on the unit sphere."""
    import trimesh

    from trajax.urdf import Transform
    from trajax.urdf_visuals import Visual

    sphere = tmp_path / "sphere.stl"
    trimesh.creation.icosphere(subdivisions=3).export(sphere)
    v = Visual("l", 1, Transform.identity(), "mesh", (1.0, 1.0, 1.0), sphere, "sphere.stl", None)
    monkeypatch.setattr(viewer, "TRIANGLE_BUDGET", 300)
    items, covered, warnings = viewer.visual_items([v])
    assert covered == {1} and warnings == []
    n = items[0]["triangles"]
    assert 150 <= n <= 330
    radius = np.linalg.norm(_f32(items[0]["positions"]).reshape(-1, 3), axis=1)
    np.testing.assert_allclose(radius, 1.0, atol=0.05)


@pytest.mark.parametrize("suffix", ["obj", "dae"])
def test_obj_and_dae_meshes_are_read(tmp_path, suffix):
    """The other two mesh formats URDFs use: a box written as OBJ and as COLLADA (DAE, read through pycollada)
    embeds its 12 triangles, with the box's extent."""
    import trimesh

    from trajax.urdf import Transform
    from trajax.urdf_visuals import Visual

    mesh = tmp_path / f"box.{suffix}"
    trimesh.creation.box((0.1, 0.2, 0.3)).export(mesh)
    v = Visual("l", 2, Transform.identity(), "mesh", (1.0, 1.0, 1.0), mesh, mesh.name, None)
    items, covered, warnings = viewer.visual_items([v])
    assert warnings == [] and covered == {2} and items[0]["triangles"] == 12
    pos = _f32(items[0]["positions"]).reshape(-1, 3)
    np.testing.assert_allclose(pos.max(axis=0) - pos.min(axis=0), [0.1, 0.2, 0.3], rtol=1e-6)
