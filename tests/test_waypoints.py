"""Paths through waypoints against oracles: the blended Cartesian path (continuity of position, tangent and
curvature at every blend end; the power basis against de Casteljau's evaluation of the control points; inside
the blend radius of each corner, on the straight parts), its orientation spline, the joint-space natural
spline (its defining conditions, its closed-form derivatives against autodiff, two points = the joint line,
position limits between the waypoints), fk(q) of the trajectory against the geometric path (closed form on
the thesis robot, numerical IK on the UR5 through the command line, whose torques are checked against
Pinocchio's RNEA), the minimum time of a blended path against the same points as a stop-and-go cycle, and
the multi-start IK (all eight closed-form solutions of a PUMA-class pose; UR5 solutions that solve their
pose)."""
import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trajax.app.config import parse_config
from trajax.app.errors import ConfigError
from trajax.compiled import numerical_ik_start, pose_solutions, position_limit_violation
from trajax.errors import RouteError
from trajax.joint_path import IK_SEEDS, closed_form_path, joint_line_path, joint_spline_path
from trajax.kinematics import Pose, fk, ik
from trajax.parsers import builtin_robot, load_robot
from trajax.route import orientation, point, rpy_to_matrix
from trajax.run import main
from trajax.waypoints import blend_control, blend_spans, make_waypoint_route

ROBOT = builtin_robot()
UR5 = Path(__file__).resolve().parent / "data" / "ur5.urdf"
sample2 = jax.jit(lambda path, s: path.sample(s, 2))  # one program per path type and shape, shared by the tests
CONTINUITY_TOL = 1e-9  # the two sides of a knot, one ulp apart in s: rounding of a degree-5 polynomial
# Corners of 90, about 34 and about 120 deg, one out of the plane, and one radius per inner point.
POINTS = np.array([[0.4, -0.15, 0.35], [0.4, -0.15, 0.5], [0.4, 0.05, 0.5], [0.3, 0.2, 0.45], [0.2, 0.05, 0.42]])
RADII = np.array([0.05, 0.08, 0.04])
RPY = [(170.0, 10.0, 0.0), (175.0, 5.0, 10.0), (180.0, -5.0, 30.0), (170.0, 0.0, 20.0), (165.0, 5.0, 0.0)]


def derivs(fn, order: int = 3):
    """[fn, fn', ..., fn^(order)] of a function of a scalar, by nested forward mode."""
    out = [fn]
    for _ in range(order):
        out.append((lambda g: (lambda s: jax.jvp(g, (s,), (jnp.ones_like(s),))[1]))(out[-1]))
    return out


@pytest.fixture(scope="module")
def route():
    return make_waypoint_route(POINTS, RADII, np.stack([rpy_to_matrix(r) for r in RPY]))


def sides(knot):
    """s just before a knot (one ulp) and at it: the two pieces that meet there."""
    return jnp.nextafter(jnp.asarray(knot), -jnp.inf), jnp.asarray(knot)


def test_blends_are_c2_in_the_path_parameter(route):
    p, p1, p2, _ = derivs(lambda s: point(route, s))
    curvature = lambda s: jnp.linalg.norm(jnp.cross(p1(s), p2(s))) / jnp.linalg.norm(p1(s)) ** 3
    spans = blend_spans(route)
    assert spans.shape == (3, 2)
    for knot in spans.ravel():
        left, right = sides(knot)
        for f in (p, p1, p2):
            np.testing.assert_allclose(f(left), f(right), rtol=0, atol=CONTINUITY_TOL)
        assert abs(float(curvature(left))) < CONTINUITY_TOL and abs(float(curvature(right))) < CONTINUITY_TOL
        np.testing.assert_allclose(jnp.linalg.norm(p1(right)), 1.0, atol=1e-12)  # arc length on the straight parts
    # a blend does bend: its curvature is far from 0 inside
    mid = float(spans[0].mean())
    assert float(curvature(jnp.asarray(mid))) > 1.0 / RADII[0]


def test_blend_is_the_bezier_curve_of_its_control_points(route):
    """The power basis (what the route evaluates) against de Casteljau's algorithm on the control points."""
    from trajax.waypoints import blend_spacing

    spans = blend_spans(route)
    for j in range(1, len(POINTS) - 1):
        u_in = (POINTS[j] - POINTS[j - 1]) / np.linalg.norm(POINTS[j] - POINTS[j - 1])
        u_out = (POINTS[j + 1] - POINTS[j]) / np.linalg.norm(POINTS[j + 1] - POINTS[j])
        ctrl = POINTS[j] + RADII[j - 1] * blend_control(u_in, u_out, blend_spacing(u_in, u_out))
        a, b = spans[j - 1]
        for u in (0.0, 0.3, 0.5, 0.9, 1.0):
            pts = ctrl.copy()
            for k in range(5, 0, -1):  # de Casteljau
                pts = (1 - u) * pts[:k] + u * pts[1:k + 1]
            np.testing.assert_allclose(point(route, jnp.asarray(a + u * (b - a))), pts[0], rtol=0, atol=1e-13)


def test_tool_stays_within_the_blend_radius_and_on_the_straight_parts(route):
    spans, knots = blend_spans(route), np.asarray(route.knots)
    along = jax.jit(jax.vmap(lambda s: point(route, s)))
    for j, (a, b) in enumerate(spans, start=1):
        xyz = np.asarray(along(jnp.linspace(a, b, 401)))
        dist = np.linalg.norm(xyz - POINTS[j], axis=1)
        assert dist.max() <= RADII[j - 1] * (1 + 1e-12)  # inside the ball about the corner
        assert dist.min() < 0.5 * RADII[j - 1]  # and it passes near the corner
    for i in range(len(POINTS) - 1):  # straight part i: on the segment P_i P_{i+1}
        s = jnp.linspace(knots[2 * i], knots[2 * i + 1], 33)
        xyz = np.asarray(along(s))
        u = (POINTS[i + 1] - POINTS[i]) / np.linalg.norm(POINTS[i + 1] - POINTS[i])
        off = xyz - POINTS[i]
        np.testing.assert_allclose(off - (off @ u)[:, None] * u, 0.0, atol=1e-15)
    np.testing.assert_allclose(point(route, jnp.asarray(0.0)), POINTS[0], atol=1e-15)
    np.testing.assert_allclose(point(route, route.length), POINTS[-1], atol=1e-15)


def test_orientation_is_c2_and_passes_the_points_orientations(route):
    """R(s) hits each point's orientation at its place and is C2 there (the spline's knots); the angular
    velocity vee(R^T R') has no jump anywhere, blend ends included."""
    from trajax.waypoints import polyline_places

    r, r1, r2, _ = derivs(lambda s: orientation(route, s))
    places = polyline_places(route)
    for rpy, s in zip(RPY, places):
        np.testing.assert_allclose(r(jnp.asarray(s)), rpy_to_matrix(rpy), atol=1e-13)
    for knot in [*places[1:-1], *blend_spans(route).ravel()]:
        left, right = sides(knot)
        for f in (r, r1, r2):
            np.testing.assert_allclose(f(left), f(right), rtol=0, atol=CONTINUITY_TOL)
    for s in np.linspace(0.0, float(route.length), 7):  # a rotation everywhere
        m = np.asarray(r(jnp.asarray(s)))
        np.testing.assert_allclose(m.T @ m, np.eye(3), atol=1e-14)
        assert np.linalg.det(m) > 0


def test_bad_blend_radius_is_one_line_naming_the_key():
    head = ('[robot]\nmodel = "thesis"\n[route]\nkind = "waypoints"\n'
            'points = [[0.4, 0.0, 0.4], [0.4, 0.0, 0.5], [0.15, 0.25, 0.5]]\n')
    tail = '[trajectory]\nindex_m = 1.8\ntf = 1.0\n'
    with pytest.raises(ConfigError, match=r"^route\.blend_radius: must be > 0 .*a stop belongs in a cycle"):
        parse_config(head + "blend_radius = 0.0\n" + tail)
    with pytest.raises(ConfigError, match=r"^route\.blend_radius: 0\.06 m at point 1 .* half the shorter"):
        parse_config(head + "blend_radius = 0.06\n" + tail)
    with pytest.raises(ConfigError, match=r"^route\.points: expected a list of 3 or more"):
        parse_config(head.replace(", [0.15, 0.25, 0.5]]", "]") + "blend_radius = 0.01\n" + tail)
    cfg = parse_config(head + "blend_radius = 0.05\n" + tail)
    assert cfg.route.kind == "waypoints" and cfg.route.to_json()["blend_radius"] == [0.05]


# ------------------------------------------------------------------------------------------------ joint path

def test_joint_path_follows_the_geometric_path_closed_form(route):
    """fk(q) of the closed-form joint path = the route's pose along the path; the joint path is C2 at the
    blend ends (q, q', q'' by nested forward mode of the closed form, from both sides of each knot)."""
    knots = blend_spans(route).ravel()
    ends = np.sort(np.concatenate([knots, np.nextafter(knots, -np.inf)]))
    s = np.sort(np.concatenate([np.linspace(0.0, float(route.length), 41), ends]))
    path = closed_form_path(ROBOT, route)
    pts = sample2(path, jnp.asarray(s))
    assert bool(pts.valid)
    pose = jax.vmap(lambda q: fk(ROBOT, q))(pts.q)
    np.testing.assert_allclose(pose.position, jax.vmap(lambda x: point(route, x))(pts.s), rtol=0, atol=1e-9)
    np.testing.assert_allclose(pose.rotation, jax.vmap(lambda x: orientation(route, x))(pts.s), atol=1e-9)
    at = np.searchsorted(s, ends)  # each knot's pair: one ulp before it, and at it
    for f in (pts.q, pts.dq, pts.ddq):
        f = np.asarray(f)[at]
        np.testing.assert_allclose(f[0::2], f[1::2], rtol=0, atol=CONTINUITY_TOL * max(1.0, np.abs(f).max()))


def test_start_given_as_joint_angles_starts_the_path_there(route):
    """start_q_deg: the route starts at fk of those angles and the closed-form path on their branch (elbow
    down here) starts in that configuration."""
    from trajax.app.modes.common import joint_path_of
    from trajax.route import Branch

    q0 = np.asarray(ik(ROBOT, Pose(route.start, route.rotation), Branch(1, -1, 1)))
    text = ('[robot]\nmodel = "thesis"\n[route]\nkind = "waypoints"\n'
            f"start_q_deg = {np.degrees(q0).tolist()}\npoints = {POINTS[1:].tolist()}\n"
            f"blend_radius = {RADII.tolist()}\nrpy_deg = {[list(r) for r in RPY[1:]]}\n"
            "[trajectory]\nindex_m = 1.8\ntf = 1.0\n")
    cfg = parse_config(text)
    np.testing.assert_allclose(cfg.route.route.start, POINTS[0], atol=1e-12)
    path = joint_path_of(cfg)
    assert path.branch == Branch(1, -1, 1)
    s = jnp.linspace(0.0, 1.0, 53) * path.length  # the shape of the test above: the same program
    np.testing.assert_allclose(sample2(path, s).q[0], q0, atol=1e-9)
    assert cfg.route.to_json()["points"] == POINTS[1:].tolist()  # the config's own points, to rerun it


def test_natural_spline_meets_its_defining_conditions():
    """Interpolation at the chord-length knots, C2 at the inner knots, q'' = 0 at both ends: the unique natural
    cubic spline; q', q'', q''' of ``sample`` against autodiff of q(s)."""
    q = np.radians([[0, -90, 90, -90, -90, 0], [30, -70, 80, -100, -80, 20], [45, -40, 60, -120, -90, 10],
                    [60, -60, 45, -120, -90, 30]])
    path = joint_spline_path(ROBOT, q)
    knots = np.asarray(path.knots)
    chords = np.linalg.norm(np.diff(q, axis=0), axis=1)
    np.testing.assert_allclose(np.diff(knots), chords / chords.sum(), atol=1e-15)
    f = derivs(path.joint_angles)
    for k, qk in zip(knots, q):
        np.testing.assert_allclose(f[0](jnp.asarray(k)), qk, atol=1e-14)
    for k in knots[1:-1]:
        left, right = sides(k)
        for g in f[:3]:
            np.testing.assert_allclose(g(left), g(right), rtol=0, atol=CONTINUITY_TOL)
    for end in (0.0, 1.0):
        np.testing.assert_allclose(f[2](jnp.asarray(end)), 0.0, atol=1e-11)
    s = jnp.linspace(0.0, 1.0, 23)
    pts = path.sample(s, 3)
    for got, g in zip((pts.q, pts.dq, pts.ddq, pts.dddq), f):
        np.testing.assert_allclose(got, jax.vmap(g)(s), rtol=0, atol=1e-11)
    # two waypoints: the joint-space line
    line, two = joint_line_path(ROBOT, q[0], q[-1]), joint_spline_path(ROBOT, q[[0, -1]])
    a, b = line.sample(s, 3), two.sample(s, 3)
    for x, y in zip(a[1:5], b[1:5]):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-14)


def test_joint_spline_limits_are_checked_between_the_waypoints():
    """A limit that every waypoint respects but the spline's overshoot between them crosses."""
    q = np.radians([[0, 0, 0, 0, 0, 0], [80, 0, 0, 0, 0, 0], [88, 10, 0, 0, 0, 0], [0, 20, 0, 0, 0, 0]])
    path = joint_spline_path(ROBOT, q)
    s = jnp.linspace(0.0, 1.0, 2001)
    peak = float(np.max(np.asarray(path.sample(s, 2).q)[:, 0]))
    assert peak > q[:, 0].max() + 1e-3  # the spline overshoots the largest waypoint
    limit = 0.5 * (peak + q[:, 0].max())
    robot = dataclasses.replace(ROBOT, q_max=ROBOT.q_max.at[0].set(limit))
    v = position_limit_violation(robot, path)
    assert v is not None and v.joint == 1 and 0.0 < v.fraction < 1.0 and v.q > limit
    assert position_limit_violation(dataclasses.replace(ROBOT, q_max=ROBOT.q_max.at[0].set(peak + 1e-6)), path) is None


# ------------------------------------------------------------------------------------------------ timing

def test_blended_path_is_faster_than_stop_and_go():
    """Octic minimum time over index_m (tf_min on an index_m grid from the path tables): the blended path
    through three points against the two line moves that stop at the middle point."""
    from trajax.evaluators.path_tables import build_tables, tf_min
    from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN
    from trajax.route import make_route

    pts = np.array([[0.4, -0.2, 0.45], [0.4, 0.05, 0.45], [0.25, 0.2, 0.45]])  # a 45 deg corner
    rpy = (170.0, 10.0, 0.0)
    grid = jnp.linspace(INDEX_M_MIN, INDEX_M_MAX, 17)

    def min_time(p):
        return float(np.min(np.asarray(tf_min(build_tables(ROBOT, p, grid=1025), ROBOT, grid, samples=201))))

    blended = min_time(closed_form_path(ROBOT, make_waypoint_route(pts, 0.1, rpy_to_matrix(rpy))))
    stops = [min_time(closed_form_path(ROBOT, make_route(a, b, rpy))) for a, b in ((pts[0], pts[1]), (pts[1], pts[2]))]
    assert np.isfinite(blended) and blended < 0.9 * sum(stops), (blended, stops)


# ------------------------------------------------------------------------------------------------ multi-start IK

def test_multi_start_finds_the_eight_closed_form_solutions():
    q = jnp.asarray([0.4, 0.9, 0.2, 1.7, 1.3, -2.0])  # a pose that all eight branches reach
    pose = fk(ROBOT, q)
    from trajax.route import Branch
    import itertools

    closed = np.array([np.asarray(ik(ROBOT, pose, Branch(*b))) for b in itertools.product((1, -1), repeat=3)])
    for c in closed:  # the oracle's precondition: eight solutions of this pose, all distinct
        got = fk(ROBOT, jnp.asarray(c))
        np.testing.assert_allclose(got.position, pose.position, atol=1e-12)
        np.testing.assert_allclose(got.rotation, pose.rotation, atol=1e-12)
    wrap = lambda d: (d + np.pi) % (2 * np.pi) - np.pi
    assert min(np.max(np.abs(wrap(a - b))) for a, b in itertools.combinations(closed, 2)) > 0.1
    found = pose_solutions(ROBOT, pose.position, pose.rotation, IK_SEEDS)
    assert len(found) == 8
    for c in closed:
        assert np.min(np.max(np.abs(wrap(found - c)), axis=1)) < 1e-8


UR5_ROUTE = f"""  # experiments/ur5_waypoints.toml's path (its programs shared with tests/test_cli_urdf.py's run of it)
[robot]
model = "{UR5.as_posix()}"
[route]
kind = "waypoints"
points = [[0.45, -0.25, 0.10], [0.45, -0.25, 0.30], [0.50, 0.00, 0.35], [0.45, 0.25, 0.30], [0.45, 0.25, 0.10]]
blend_radius = 0.05
rpy_deg = [180.0, 0.0, 0.0]
[trajectory]
samples = 51
index_m = 1.8
tf = 2.0
[objective]
kind = "evaluate"
"""


@pytest.fixture(scope="module")
def ur5_run(tmp_path_factory):
    """The command line on the UR5 through four points, no seed: the multi-start IK chooses the start."""
    tmp = tmp_path_factory.mktemp("ur5wp")
    (tmp / "c.toml").write_text(UR5_ROUTE)
    out = tmp / "out"
    assert main([str(tmp / "c.toml"), "--out", str(out), "--no-animation"]) == 0
    return out, json.loads((out / "result.json").read_text())


def csv_columns(out: Path) -> dict:
    """trajectory.csv by header name (the column order is not relied on)."""
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    return {name: data[:, i] for i, name in enumerate(header)}


def rows(cols, name, robot):
    """The joints' columns of one quantity (``q``, ``qd``, ``qdd``, ``tau``) [N, n], named after the joints
    (``q_<joint>_rad``, ...)."""
    unit = {"q": "rad", "qd": "rad_s", "qdd": "rad_s2", "tau": "Nm"}[name]
    return np.column_stack([cols[f"{name}_{joint}_{unit}"] for joint in robot.joint_names])


def test_ur5_waypoints_rows_follow_the_path_and_torques_are_pinocchio(ur5_run):
    import pinocchio as pin

    out, result = ur5_run
    start = result["ik_start"]
    assert start["distinct_solutions"] == 8 and start["solutions_that_follow"] >= 1
    robot = load_robot(UR5)
    cols = csv_columns(out)
    q = rows(cols, "q", robot)
    np.testing.assert_allclose(q[0], np.radians(start["chosen_q_deg"]), atol=1e-9)
    cfg = parse_config(UR5_ROUTE)
    route = cfg.route.route
    pose = jax.vmap(lambda qi: fk(robot, qi))(jnp.asarray(q))
    s = jnp.asarray(cols["s_path"])
    np.testing.assert_allclose(pose.position, jax.vmap(lambda x: point(route, x))(s), rtol=0, atol=1e-9)
    np.testing.assert_allclose(pose.rotation, jax.vmap(lambda x: orientation(route, x))(s), rtol=0, atol=1e-9)
    model = pin.buildModelFromUrdf(str(UR5))
    data = model.createData()
    qd, qdd, tau = rows(cols, "qd", robot), rows(cols, "qdd", robot), rows(cols, "tau", robot)
    expect = np.array([pin.rnea(model, data, a, b, c) for a, b, c in zip(q, qd, qdd)])
    np.testing.assert_allclose(tau, expect, rtol=0, atol=1e-9 * np.abs(expect).max())  # the CSV's 12 digits


def test_ur5_pose_solutions_solve_the_pose(ur5_run):
    robot = load_robot(UR5)
    pose = fk(robot, jnp.asarray([0.4, -1.2, 1.5, -1.9, -1.4, 0.3]))
    found = pose_solutions(robot, pose.position, pose.rotation, IK_SEEDS)
    assert len(found) == 8
    for qi in found:
        got = fk(robot, jnp.asarray(qi))
        np.testing.assert_allclose(got.position, pose.position, rtol=0, atol=1e-10)
        np.testing.assert_allclose(got.rotation, pose.rotation, rtol=0, atol=1e-10)


def test_ur5_ik_failure_names_a_seed_that_works(ur5_run):
    """The UR5 line that the zero seed cannot follow (singular at s = 0): the error names q_seed_deg and a
    value that follows the route, and that value does."""
    route = parse_config(UR5_ROUTE).route.route
    robot = load_robot(UR5)
    with pytest.raises(RouteError, match=r"q_seed = \[") as info:
        numerical_ik_start(robot, route, np.zeros(6))
    assert info.value.field == "q_seed"
    text = str(info.value)
    value = np.radians(json.loads(text[text.index("q_seed = ") + 9:text.index("]") + 1]))
    assert numerical_ik_start(robot, route, value).search is None


def test_a_cycle_move_through_joint_waypoints_starts_where_the_previous_ends():
    """[[moves]]: a line, then a joint spline whose q_deg lists the configurations after its start (the line's
    end configuration); the moves meet, and the spline passes through its waypoints."""
    from trajax.app.modes.cycle import build_paths

    text = ('[robot]\nmodel = "thesis"\n[[moves]]\nstart = [0.4, 0.0, 0.5]\nend = [0.15, 0.0, 0.5]\n'
            '[[moves]]\nkind = "joint_waypoints"\nq_deg = [[30, -70, 80, -100, -80, 20], [0, -60, 45, -90, -90, 0]]\n'
            'dwell_s = 0.2\n[trajectory]\nsamples = 51\n[objective]\nkind = "time"\n')
    cfg = parse_config(text)
    assert [m.kind for m in cfg.moves] == ["line", "joint_waypoints"]
    paths, meetings = build_paths(cfg)
    spline = paths[1]
    from trajax import cycle as C

    np.testing.assert_allclose(spline.waypoints[0], C.path_end_configurations(paths[0])[1], atol=1e-12)
    np.testing.assert_allclose(spline.waypoints[1:], np.radians(cfg.moves[1].q_deg), atol=1e-15)
    assert len(meetings) == 1 and meetings[0].joint_gap < 1e-9


def test_line_given_by_joint_angles_must_arrive_in_its_end_configuration():
    """start_q_deg and end_q_deg on a line: the poses are their forward kinematics; an end configuration on
    the path's own branch is accepted, the wrist-flipped one (the same pose) is refused naming the key."""
    from trajax.app.modes.common import joint_path_of
    from trajax.route import Branch, make_route

    q0 = np.asarray(ik(ROBOT, Pose(jnp.asarray([0.4, 0.0, 0.45]), jnp.asarray(rpy_to_matrix(RPY[0]))), Branch()))
    end = make_route([0.4, 0.0, 0.45], [0.3, 0.1, 0.4], RPY[0])
    on_branch = np.asarray(ik(ROBOT, Pose(end.end, end.rotation), Branch()))
    flipped = np.asarray(ik(ROBOT, Pose(end.end, end.rotation), Branch(1, 1, -1)))
    text = lambda q1: ('[robot]\nmodel = "thesis"\n[route]\n'
                       f"start_q_deg = {np.degrees(q0).tolist()}\nend_q_deg = {np.degrees(q1).tolist()}\n"
                       "[trajectory]\nindex_m = 1.8\ntf = 1.0\n")
    cfg = parse_config(text(on_branch))
    np.testing.assert_allclose(cfg.route.route.end, end.end, atol=1e-12)
    joint_path_of(cfg)
    with pytest.raises(ConfigError, match=r"^route\.end_q_deg: the joint path arrives in another configuration"):
        joint_path_of(parse_config(text(flipped)))
