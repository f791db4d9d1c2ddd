"""Tests for trajax.app.plots: what each figure draws (through the public ``build_*`` functions), and that
the ``plot_*`` functions write it atomically in the right format."""
import os
import warnings

import numpy as np
import pytest
from matplotlib.contour import ContourSet
from matplotlib.text import Text
from PIL import Image

from trajax.app import plots

PNG = b"\x89PNG"
GIF = b"GIF8"

# The r = 1 contour is interpolated linearly between grid nodes; on the test grids below the analytic r
# curves by at most ~1e-3 between neighbouring nodes (second derivative x h^2 / 8).
_CONTOUR_TOL = 5e-3


def _check(path, out, magic=PNG):
    """``out`` is ``path``, non-empty, right magic, and nothing else in the folder."""
    assert os.fspath(out) == os.fspath(path)
    data = path.read_bytes()
    assert len(data) > 100
    assert data[:4] == magic
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name], "temp file left behind"


def _by_gid(ax, gid):
    found = [a for a in ax.get_children() if a.get_gid() == gid]
    assert len(found) == 1, f"expected one artist with gid {gid!r}, found {len(found)}"
    return found[0]


def _bboxes(fig, *artists):
    """The artists' window extents after one draw of the figure (a draw lays the figure out; each one costs
    as much as saving it)."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    return [a.get_window_extent(renderer) for a in artists]


def _texts(fig):
    return [t.get_text() for t in fig.findobj(Text)]


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def _sweep(M, T):
    m = np.linspace(0, 1000, M)
    tf = np.linspace(1.0, 3.0, T)
    mm, tt = np.meshgrid(m, tf, indexing="ij")
    energy = 50 + 10 * np.sin(mm / 200.0) + 30 / tt
    ratio = 1.8 / tt + 0.1 * np.cos(mm / 300.0)
    return m, tf, energy, ratio, ratio <= 1.0


def _ratio_fn(m, t):
    return 1.8 / t + 0.1 * np.cos(m / 300.0)


# --------------------------------------------------------------------------- #
# torques and speeds
# --------------------------------------------------------------------------- #
def _torques_case():
    t = np.linspace(0, 2, 101)
    tau = np.sin(np.outer(t, np.arange(1, 7))) * np.arange(10, 70, 10)
    tau_max = np.array([80, 80, 40, 20, 20, 20.0])
    tau[:, 2] = np.clip(3 * tau[:, 2], -40, 40)  # joint 3 runs along its limit
    qd = np.cos(np.outer(t, np.arange(1, 7)))
    qd_max = np.array([1.5, 1.5, 1.5, 1.0, 2.0, 1.5])
    return t, tau, qd, tau_max, qd_max


def test_torques_speeds_draws_the_trajectory_and_its_limits():
    t, tau, qd, tau_max, qd_max = _torques_case()
    fig = plots.build_torques_speeds(t, tau, qd, tau_max, qd_max, title="demo")
    axes = np.array(fig.axes).reshape(6, 2)
    for i in range(6):
        for c, (name, val, lim) in enumerate((("torque", tau, tau_max), ("speed", qd, qd_max))):
            ax = axes[i, c]
            line = _by_gid(ax, f"{name} {i + 1}")
            np.testing.assert_array_equal(line.get_xdata(), t)
            np.testing.assert_array_equal(line.get_ydata(), val[:, i])
            for gid, sign in (("+limit", 1.0), ("-limit", -1.0)):
                y = np.asarray(_by_gid(ax, gid).get_ydata(), dtype=float)
                np.testing.assert_array_equal(y, sign * lim[i])
            lo, hi = ax.get_ylim()
            assert lo < -lim[i] and hi > lim[i], "a limit line is off the axes"
            peak = np.max(np.abs(val[:, i])) / lim[i]
            assert ax.get_title(loc="right") == f"peak {peak:.2f} of limit"


def test_torques_speeds_legend_is_outside_every_axes():
    t, tau, qd, tau_max, qd_max = _torques_case()
    fig = plots.build_torques_speeds(t, tau, qd, tau_max, qd_max, title="a long title for route 1")
    assert len(fig.legends) == 1 and not any(ax.get_legend() for ax in fig.axes)
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["torque", "speed", "±limit"]
    title = [t for t in fig.texts if t.get_gid() == "title"][0]
    assert title.get_text() == "a long title for route 1"
    leg, title_box, *panels = _bboxes(fig, fig.legends[0], title, *fig.axes)
    for box in panels:
        assert not leg.overlaps(box), "the legend covers a panel"
    assert not leg.overlaps(title_box)
    assert fig.bbox.contains(leg.x0, leg.y0) and fig.bbox.contains(leg.x1, leg.y1)


@pytest.mark.parametrize("torque_scale, speed_scale", [(1.0, 1.0), (60.0, 0.013)])
def test_torques_speeds_text_stays_in_the_figure_and_off_the_other_panels(torque_scale, speed_scale):
    """The fixed layout leaves room for wide tick labels (-2000 N m, -0.0125 rad/s), the two-line joint labels,
    the panels' peak lines and the title: no text leaves the figure or reaches into another panel."""
    t, tau, qd, tau_max, qd_max = _torques_case()
    fig = plots.build_torques_speeds(t, tau * torque_scale, qd * speed_scale, tau_max * torque_scale,
                                     qd_max * speed_scale, title="a long title for route 1")
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    frame = fig.bbox
    panels = [ax.get_window_extent(renderer) for ax in fig.axes]
    for k, ax in enumerate(fig.axes):
        drawn = [label for axis in (ax.xaxis, ax.yaxis) for label, at in zip(axis.get_ticklabels(), axis.get_ticklocs())
                 if min(axis.get_view_interval()) <= at <= max(axis.get_view_interval())]
        texts = [ax.yaxis.label, ax.xaxis.label, *drawn, *(c for c in ax.get_children() if isinstance(c, Text))]
        for txt in texts:
            if not txt.get_visible() or not txt.get_text():
                continue
            box = txt.get_window_extent(renderer)
            assert frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1, \
                f"{txt.get_text()!r} leaves the figure"
            for j, other in enumerate(panels):
                assert j == k or not box.overlaps(other), f"{txt.get_text()!r} reaches into panel {j}"
    title = [t for t in fig.texts if t.get_gid() == "title"][0].get_window_extent(renderer)
    assert not any(title.overlaps(p) for p in panels)
    assert title.y1 <= frame.y1


def test_torques_speeds_names_the_drive_torque():
    """With drives the limits apply to tau_d, and the torque column says so."""
    t, tau, qd, tau_max, qd_max = _torques_case()
    heads = [plots.build_torques_speeds(t, tau, qd, tau_max, qd_max, **kw).axes[0].get_title(loc="left")
             for kw in ({}, {"torque_label": "drive torque τ_d"})]
    assert heads == ["joint torque", "drive torque τ_d"]


def test_torques_speeds_written(tmp_path):
    t, tau, qd, tau_max, qd_max = _torques_case()
    p = tmp_path / "ts.png"
    _check(p, plots.plot_torques_speeds(p, t, tau, qd, tau_max, qd_max, title="demo"))
    with Image.open(p) as im:
        assert im.size == (1000, round((1.75 * 6 + 1.2) * 100))


def test_torques_speeds_shape_mismatch(tmp_path):
    with pytest.raises(ValueError):
        plots.plot_torques_speeds(tmp_path / "x.png", np.arange(5), np.zeros((4, 6)),
                                  np.zeros((5, 6)), np.ones(6), np.ones(6))
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- #
# convergence and search
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("G", [1, 2, 40])
def test_convergence_draws_best_and_mean(tmp_path, G, rng):
    best = 100 * np.exp(-np.arange(G) / 10) + 20
    mean = best + rng.uniform(1, 10, G)
    fig = plots.build_convergence(best, mean, title="GA")
    ax = fig.axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    np.testing.assert_array_equal(lines["best"].get_ydata(), best)
    np.testing.assert_array_equal(lines["population mean"].get_ydata(), mean)
    np.testing.assert_array_equal(lines["best"].get_xdata(), np.arange(1, G + 1))
    p = tmp_path / "conv.png"
    _check(p, plots.plot_convergence(p, best, mean, title="GA"))


def test_convergence_nonfinite_and_no_mean():
    fig = plots.build_convergence([np.inf, 5.0, 4.0], None, ylabel="time (s)")
    ax = fig.axes[0]
    assert [ln.get_label() for ln in ax.get_lines()] == ["best"]
    y = ax.get_lines()[0].get_ydata()
    assert np.isnan(y[0]) and list(y[1:]) == [5.0, 4.0]
    assert ax.get_ylabel() == "time (s)"


def _search_steps():
    steps, lo, hi = [], 0.5, 4.0
    for _ in range(8):
        tf = (lo + hi) / 2
        r = 1.6 / tf
        ok = r <= 1
        hi, lo = (tf, lo) if ok else (hi, tf)
        steps.append(dict(tf=tf, ratio=r, feasible=ok, tf_lo=lo, tf_hi=hi))
    steps[0]["tf_hi"] = None  # bracket end not yet known
    return steps


def test_search_time_draws_tf_and_max_ratio(tmp_path):
    steps = _search_steps()
    fig = plots.build_search_time(steps)
    ax1, ax2 = fig.axes
    np.testing.assert_array_equal(_by_gid(ax1, "tf").get_ydata(), [s["tf"] for s in steps])
    np.testing.assert_array_equal(_by_gid(ax2, "ratio").get_ydata(), [s["ratio"] for s in steps])
    np.testing.assert_array_equal(_by_gid(ax2, "r=1").get_ydata(), [1.0, 1.0])
    assert "max ratio r" in ax2.get_ylabel()
    assert not any("torque ratio r" in s or "max torque ratio" in s for s in _texts(fig))
    best = min(s["tf"] for s in steps if s["feasible"])
    assert f"best feasible tf = {best:.4g} s" in [ln.get_label() for ln in ax1.get_lines()]
    p = tmp_path / "search.png"
    _check(p, plots.plot_search_time(p, steps))


def test_search_time_empty_and_single(tmp_path):
    p = tmp_path / "s.png"
    _check(p, plots.plot_search_time(p, []))
    p.unlink()
    fig = plots.build_search_time([dict(tf=1.0, ratio=1.2, feasible=False, tf_lo=1.0, tf_hi=float("inf"))])
    _, ax2 = fig.axes
    infeasible = [ln for ln in ax2.get_lines() if ln.get_label() == "infeasible"][0]
    assert list(infeasible.get_ydata()) == [1.2]


# --------------------------------------------------------------------------- #
# exhaustive
# --------------------------------------------------------------------------- #
def test_minmax_decimation_keeps_extremes(rng):
    y = rng.normal(size=729_167)
    y[123_456] = -50.0
    y[654_321] = 50.0
    y[1000:2000] = np.nan
    idx = plots.minmax_indices(y, 5000)
    assert idx.size <= 5000
    assert 123_456 in idx and 654_321 in idx
    assert np.all(np.diff(idx) > 0)
    assert np.isfinite(y[idx]).all()
    np.testing.assert_array_equal(plots.minmax_indices(y[:100], 5000), np.arange(100))


def test_stride_keeps_ends():
    idx = plots.stride(200, 60)
    assert idx.size == 60 and idx[0] == 0 and idx[-1] == 199 and np.all(np.diff(idx) > 0)
    np.testing.assert_array_equal(plots.stride(5, 60), np.arange(5))


def test_exhaustive_large_keeps_envelope_and_marks_minimum(tmp_path, rng):
    n = 729_167
    m = np.arange(n, dtype=float)
    v = 100 + 20 * np.sin(m / 5e4) + rng.normal(0, 2, n)
    v[::97] = np.inf  # infeasible candidates
    k = int(np.argmin(v))
    fig = plots.build_exhaustive(m, v, m[k], v[k])
    ax = fig.axes[0]
    curve, star = ax.get_lines()[0], ax.get_lines()[1]
    y = curve.get_ydata()
    assert y.size <= plots.MAX_POINTS
    assert np.nanmin(y) == v[k] and np.nanmax(y) == np.max(v[np.isfinite(v)])
    assert list(star.get_xdata()) == [m[k]] and list(star.get_ydata()) == [v[k]]
    p = tmp_path / "exh.png"
    _check(p, plots.plot_exhaustive(p, m, v, m[k], v[k]))


def test_exhaustive_small_no_best(tmp_path):
    fig = plots.build_exhaustive([3, 1, 2], [5.0, 4.0, 6.0], None, None, ylabel="cost")
    ax = fig.axes[0]
    assert len(ax.get_lines()) == 1  # no minimum marked
    np.testing.assert_array_equal(ax.get_lines()[0].get_xdata(), [1, 2, 3])
    np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), [4.0, 6.0, 5.0])


# --------------------------------------------------------------------------- #
# sweep maps
# --------------------------------------------------------------------------- #
def _contours(ax):
    return {c.get_gid(): c for c in ax.collections if isinstance(c, ContourSet)}


def test_energy_map_levels_frontier_hatching_and_optimum():
    m, tf, e, r, feas = _sweep(30, 20)
    fig = plots.build_energy_map(m, tf, e, feas, ratio=r)
    ax = fig.axes[0]
    cs = _contours(ax)
    levels = cs["energy"].levels
    assert levels[0] <= e.min() and levels[-1] >= e.max(), "contour levels do not span the data"
    assert levels[0] == pytest.approx(e.min()) and levels[-1] == pytest.approx(e.max())
    front = cs["frontier"]
    assert list(front.levels) == [1.0]
    verts = np.concatenate([p.vertices for p in front.get_paths()])
    assert verts.shape[0] > 10
    np.testing.assert_allclose(_ratio_fn(verts[:, 0], verts[:, 1]), 1.0, atol=_CONTOUR_TOL)
    hatched = cs["infeasible"]
    assert hatched.hatches == ["///"] and hatched.levels[0] == 1.0  # the r > 1 side
    i, j = np.unravel_index(np.argmin(np.where(feas, e, np.inf)), e.shape)
    star = _by_gid(ax, "optimum")
    assert list(star.get_xdata()) == [m[i]] and list(star.get_ydata()) == [tf[j]]
    assert r[i, j] <= 1.0
    leg, box = _bboxes(fig, fig.legends[0], ax)
    assert not leg.overlaps(box)


def test_energy_map_max_of_torque_and_speed_ratio():
    m, tf, e, r, _ = _sweep(30, 20)
    speed = np.full_like(r, 0.5)
    speed[:, -3:] = 2.0  # the longest times are infeasible by speed
    feas = np.maximum(r, speed) <= 1
    fig = plots.build_energy_map(m, tf, e, feas, ratio=r, speed_ratio=speed)
    star = _by_gid(fig.axes[0], "optimum")
    assert star.get_ydata()[0] <= tf[-4]  # not in the speed-infeasible band


def test_energy_map_logarithmic_levels_over_decades():
    m, tf, _, r, feas = _sweep(20, 15)
    e = 1.0 + 500.0 / (np.linspace(1, 3, 15)[None, :] ** 6) * np.ones((20, 1))
    fig = plots.build_energy_map(m, tf, e, feas, ratio=r)
    levels = _contours(fig.axes[0])["energy"].levels
    assert levels[0] == pytest.approx(e.min()) and levels[-1] == pytest.approx(e.max())
    np.testing.assert_allclose(np.diff(np.log(levels)), np.log(levels[1] / levels[0]))  # geometric


def test_energy_map_without_ratio_hatches_the_infeasible_cells():
    m, tf, e, _, feas = _sweep(30, 20)
    cs = _contours(plots.build_energy_map(m, tf, e, feas).axes[0])
    assert list(cs["frontier"].levels) == [0.5] and cs["infeasible"].hatches == ["///"]


def test_energy_map_all_infeasible(tmp_path):
    m, tf, e, r, _ = _sweep(10, 8)
    e[0, 0] = np.nan
    fig = plots.build_energy_map(m, tf, e, np.zeros(e.shape, bool), ratio=r + 5)
    ax = fig.axes[0]
    assert not [a for a in ax.get_children() if a.get_gid() == "optimum"]
    assert "frontier" not in _contours(ax)
    assert "no feasible point on this grid" in _texts(fig)


GRIDS = [(1, 1), (1, 7), (9, 1), (2, 2), (2, 9), (30, 20)]


@pytest.mark.parametrize("M,T", GRIDS)
def test_sweep_figures_on_any_grid(tmp_path, M, T):
    m, tf, e, r, feas = _sweep(M, T)
    for name, write in (("map", lambda p: plots.plot_energy_map(p, m, tf, e, feas, ratio=r)),
                        ("surf", lambda p: plots.plot_energy_surface(p, m, tf, e, feas)),
                        ("curves", lambda p: plots.plot_energy_curves(p, m, tf, e, n_curves=6, feasible=feas)),
                        ("ratio", lambda p: plots.plot_ratio_map(p, m, tf, r))):
        folder = tmp_path / name
        folder.mkdir()
        _check(folder / "f.png", write(folder / "f.png"))


def test_energy_curves_draw_the_grid_columns():
    m, tf, e, _, feas = _sweep(30, 20)
    fig = plots.build_energy_curves(m, tf, e, n_curves=4, feasible=feas)
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_label().startswith("tf =")]
    cols = plots.stride(tf.size, 4)
    assert [ln.get_label() for ln in lines] == [f"tf = {tf[j]:.4g} s" for j in cols]
    for ln, j in zip(lines, cols):
        np.testing.assert_array_equal(ln.get_ydata(), np.where(feas[:, j], e[:, j], np.nan))
    # the infeasible part is marked, not dropped: a dotted line through every infeasible finite energy
    dotted = {ln.get_gid(): ln for ln in fig.axes[0].get_lines() if ln.get_linestyle() == ":"}
    assert dotted
    for j in cols:
        bad = ~feas[:, j] & np.isfinite(e[:, j])
        if bad.any():
            y = dotted[f"tf {j} infeasible"].get_ydata()
            np.testing.assert_array_equal(y[bad], e[bad, j])


def test_energy_surface_marks_min_feasible():
    m, tf, e, _, feas = _sweep(30, 20)
    fig = plots.build_energy_surface(m, tf, e, feas)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == [f"min feasible {e[feas].min():.4g} J", "infeasible"]


def test_ratio_map_colours_span_the_data_on_a_log_scale_centred_at_one():
    m = np.linspace(0, 1000, 40)
    tf = np.geomspace(0.06, 9.0, 50)
    r = _ratio_fn(*np.meshgrid(m, tf, indexing="ij"))  # about 0.2 ... 30: decades above 1
    fig = plots.build_ratio_map(m, tf, r)
    ax = fig.axes[0]
    mesh = _by_gid(ax, "log10 r")
    norm = mesh.norm
    assert norm.vcenter == 0.0
    assert norm.vmin == pytest.approx(np.log10(r.min())) and norm.vmax == pytest.approx(np.log10(r.max()))
    np.testing.assert_allclose(mesh.get_array().T, np.log10(r))
    # r in [1, 2], just past the frontier, gets a visible share of the colour scale: 0.10 on log r here; a
    # linear two-slope norm on r itself gave it 0.017 (the saturated band), and r in [0.5, 1] keeps > 0.1
    assert norm(np.log10(2.0)) - norm(0.0) > 0.08
    assert norm(0.0) - norm(np.log10(0.5)) > 0.1
    front = _contours(ax)["frontier"]
    assert list(front.levels) == [1.0]
    verts = np.concatenate([p.vertices for p in front.get_paths()])
    np.testing.assert_allclose(_ratio_fn(verts[:, 0], verts[:, 1]), 1.0, atol=_CONTOUR_TOL)
    assert "max ratio r" in fig.axes[1].get_ylabel()  # the colour bar
    assert not any("torque ratio r" in s or "max torque ratio" in s for s in _texts(fig))


def test_ratio_map_takes_the_max_of_torque_and_speed_ratios():
    m, tf, _, r, _ = _sweep(20, 15)
    speed = np.full_like(r, 0.3)
    speed[5, 5] = 7.0
    mesh = _by_gid(plots.build_ratio_map(m, tf, r, speed_ratio=speed).axes[0], "log10 r")
    np.testing.assert_allclose(mesh.get_array().T, np.log10(np.maximum(r, speed)))


@pytest.mark.parametrize("offset", [-5.0, +5.0])
def test_ratio_map_without_frontier_is_quiet(tmp_path, offset):
    m, tf, _, r, _ = _sweep(20, 15)
    r = np.abs(r) * 0.1 + (1.0 + offset if offset > 0 else 0.0)  # never crosses 1
    r[3, 4] = np.nan
    p = tmp_path / "ratio.png"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = plots.build_ratio_map(m, tf, r)
        assert "frontier" not in _contours(fig.axes[0])
        state = "r > 1 everywhere" if offset > 0 else "r < 1 everywhere"
        assert f"no r = 1 frontier on this grid ({state})" in _texts(fig)
        out = plots.plot_ratio_map(p, m, tf, r)
    _check(p, out)


def test_ratio_map_bad_shape(tmp_path):
    with pytest.raises(ValueError):
        plots.plot_ratio_map(tmp_path / "r.png", np.arange(3), np.arange(4), np.zeros((4, 3)))
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- #
# speed-up
# --------------------------------------------------------------------------- #
def test_speedup_draws_the_finite_points(tmp_path):
    pops = [16, 64, 256, 1024, 4096]
    thr = {"numpy loop": [100, 110, None, 115, float("nan")],
           "jax vmap (CPU)": [500, 1900, 7000, 20000, 40000],
           "all missing": [None] * 5}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = plots.build_speedup(pops, thr)
    ax = fig.axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert set(lines) == {"numpy loop", "jax vmap (CPU)"}
    np.testing.assert_array_equal(lines["numpy loop"].get_xdata(), [16, 64, 1024])
    np.testing.assert_array_equal(lines["numpy loop"].get_ydata(), [100, 110, 115])
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    p = tmp_path / "speed.png"
    _check(p, plots.plot_speedup(p, pops, thr))


def test_speedup_no_data():
    fig = plots.build_speedup([1, 2], {"a": [None, None]})
    assert fig.axes[0].get_lines() == [] and "no throughput data" in _texts(fig)


# --------------------------------------------------------------------------- #
# animation
# --------------------------------------------------------------------------- #
def _circle_chain(F, K=7):
    """A K-point chain whose links sweep round a circle (base fixed at (0, 0, 0.3))."""
    th = np.linspace(0, 2 * np.pi, F)
    s = np.linspace(0, 1, K)
    r = 0.8 * s
    x = r[None, :] * np.cos(th)[:, None]
    y = r[None, :] * np.sin(th)[:, None]
    z = 0.3 + 0.4 * s[None, :] * np.ones((F, 1))
    return np.stack([x, y, z], axis=-1)


def _tilted(F):
    """Tool frames tilted 30 deg about y, then turning about the world z with the chain."""
    th = np.linspace(0, 2 * np.pi, F)
    b = np.radians(30.0)
    Ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    Rz = np.stack([np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]) for a in th])
    return Rz @ Ry


@pytest.mark.parametrize("F,max_frames,expected", [(200, 12, 12), (5, 60, 5), (1, 60, 1)])
def test_animate_arm_frames_written(tmp_path, F, max_frames, expected):
    frames = _circle_chain(F)
    p = tmp_path / "arm.gif"
    out = plots.animate_arm(p, frames, frames[:, -1], fps=10, max_frames=max_frames,
                            title="circle", t=np.linspace(0, 2, F), tool_rotations=_tilted(F))
    _check(p, out, GIF)
    with Image.open(p) as im:
        assert im.n_frames == expected
        assert im.size == (560, 610)


def test_animation_frames_equal_a_full_redraw():
    """The GIF's frames (the still part drawn once, the moving artists drawn on it) against a full redraw of
    the figure at each frame: the same pixels but where the moving artists' fixed drawing order differs from
    the depth order (a few anti-aliased edge pixels); and the frames move."""
    F = 200
    anim = plots.build_arm_animation(_circle_chain(F), _circle_chain(F)[:, -1], max_frames=6, title="c",
                                     t=np.linspace(0, 2, F), tool_rotations=_tilted(F))
    fast = plots._render_frames(anim)
    full = []
    for k in range(anim.indices.size):
        anim.draw(k)
        anim.fig.canvas.draw()
        full.append(np.asarray(anim.fig.canvas.buffer_rgba())[..., :3].copy())
    assert len(fast) == len(full) == 6
    for a, b in zip(fast, full):
        assert a.shape == b.shape and np.mean(np.any(a != b, axis=2)) < 2e-3
    assert all(np.mean(np.any(fast[k] != fast[k + 1], axis=2)) > 5e-3 for k in range(5))


def test_arm_animation_axes_equal_base_and_time_stamp():
    F = 200
    P, t = _circle_chain(F), np.linspace(0, 2, F)
    anim = plots.build_arm_animation(P, P[:, -1], max_frames=12, title="circle", t=t)
    ax, fig = anim.ax, anim.fig
    assert anim.indices.size == 12 and anim.indices[0] == 0 and anim.indices[-1] == F - 1
    spans = [np.diff(lim)[0] for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    np.testing.assert_allclose(spans, spans[0])
    np.testing.assert_allclose(ax.get_box_aspect() / ax.get_box_aspect()[0], 1.0)
    lo = np.array([ax.get_xlim()[0], ax.get_ylim()[0], ax.get_zlim()[0]])
    assert np.all(P.reshape(-1, 3) >= lo) and np.all(P.reshape(-1, 3) <= lo + spans[0])
    assert ax.get_zlim()[0] <= 0.0  # the pedestal reaches the world's z = 0
    rim = np.stack(_by_gid(ax, "base").get_data_3d(), axis=1)  # the base plate's outline
    np.testing.assert_allclose(rim[:-1].mean(axis=0), P[0, 0], atol=1e-12)
    assert np.linalg.norm(rim - P[0, 0], axis=1).min() > 0.01
    title, stamp = [t for t in fig.texts if t.get_gid() == "title"][0], [t for t in fig.texts if t.get_gid() == "time"][0]
    assert title.get_text() == "circle"
    for k in (0, 5, 11):
        anim.draw(k)
        i = anim.indices[k]
        assert stamp.get_text() == f"t = {t[i]:.3f} s"
        x, y, z = _by_gid(ax, "arm").get_data_3d()
        np.testing.assert_array_equal(np.stack([x, y, z], axis=1), P[i])
        title_box, stamp_box, legend_box = _bboxes(fig, title, stamp, fig.legends[0])
        assert not title_box.overlaps(stamp_box) and not legend_box.overlaps(stamp_box)
    assert not any("sample" in s or "frame" in s for s in _texts(fig))


def test_arm_animation_draws_the_tool_frame():
    F = 40
    P, R = _circle_chain(F), _tilted(F)
    anim = plots.build_arm_animation(P, P[:, -1], max_frames=10, tool_rotations=R)
    for k in (0, 4, 9):
        anim.draw(k)
        i = anim.indices[k]
        for c, name in enumerate("xyz"):
            x, y, z = _by_gid(anim.ax, f"tool {name}").get_data_3d()
            seg = np.stack([x, y, z], axis=1)
            np.testing.assert_allclose(seg[0], P[i, -1])
            d = seg[1] - seg[0]
            np.testing.assert_allclose(d / np.linalg.norm(d), R[i][:, c], atol=1e-12)
    # tilted: the tool z axis is 30 deg off the world z
    assert np.degrees(np.arccos(R[0][2, 2])) == pytest.approx(30.0)
    without = plots.build_arm_animation(P)
    assert not [a for a in without.ax.get_children() if str(a.get_gid()).startswith("tool ")]


def test_arm_animation_rejects_bad_shapes():
    with pytest.raises(ValueError):
        plots.build_arm_animation(_circle_chain(5), tool_rotations=np.eye(3)[None])
    with pytest.raises(ValueError):
        plots.build_arm_animation(_circle_chain(5), t=np.arange(4.0))


# --------------------------------------------------------------------------- #
# atomic writing
# --------------------------------------------------------------------------- #
def test_failed_write_raises_and_leaves_nothing(tmp_path):
    missing = tmp_path / "no" / "such" / "dir"
    with pytest.raises(OSError):
        plots.plot_convergence(missing / "c.png", [1.0, 0.5], [2.0, 1.0])
    with pytest.raises(OSError):
        plots.animate_arm(missing / "a.gif", _circle_chain(4))
    assert list(tmp_path.iterdir()) == []


def test_failed_render_cleans_temp(tmp_path):
    with pytest.raises(ValueError):
        plots.plot_convergence(tmp_path / "c.notaformat", [1.0], [1.0])
    assert list(tmp_path.iterdir()) == []


def test_overwrite_existing_and_format_from_suffix(tmp_path):
    p = tmp_path / "c.png"
    p.write_bytes(b"old")
    _check(p, plots.plot_convergence(p, [3.0, 2.0], [4.0, 3.0]))
    s = tmp_path / "svg" / "c.svg"
    s.parent.mkdir()
    plots.plot_convergence(s, [3.0, 2.0], [4.0, 3.0])
    assert b"<svg" in s.read_bytes()[:400]


def test_preload_imports_what_the_figures_use_in_the_background():
    """``plots.preload`` (started by the command line once its config is read) imports matplotlib in a thread:
    in a fresh interpreter nothing of it is loaded before, every module the figures import is after, and a
    module that cannot be imported ends the thread quietly (the figure that needs it reports the error)."""
    import subprocess
    import sys

    code = ("import sys; from trajax.app import plots; assert 'matplotlib' not in sys.modules; "
            "plots.preload().join(); missing = [m for m in plots._PRELOAD if m not in sys.modules]; "
            "assert not missing, missing; plots._PRELOAD = ('no_such_module_here',); t = plots.preload(); "
            "t.join(); assert not t.is_alive(); print('ok')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and proc.stdout == "ok\n", proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr


def test_search_time_numbers_the_bisection_steps_as_the_run_counts_them():
    """The initial tf and a doubling up to step 0, the bisection's own steps 1..N (N: result.json's
    bisection_steps); a polished answer is starred beside them, not counted."""
    steps = [dict(s, phase="bisect") for s in _search_steps()]
    steps[:0] = [dict(tf=0.5, ratio=3.2, feasible=False, tf_lo=0.5, tf_hi=None, phase="initial"),
                 dict(tf=1.0, ratio=1.6, feasible=False, tf_lo=1.0, tf_hi=None, phase="double")]
    fig = plots.build_search_time(steps, {"tf": 1.55, "ratio": 1.0})
    ax1, _ = fig.axes
    np.testing.assert_array_equal(_by_gid(ax1, "tf").get_xdata(), np.arange(-1, 9))
    assert _by_gid(ax1, "polished").get_xdata()[0] > 8
    assert "best feasible tf = 1.55 s" in [ln.get_label() for ln in ax1.get_lines()]


def test_energy_map_draws_a_corner_optimum_inside_the_axes():
    m, tf = np.linspace(1.5, 2.1, 12), np.linspace(0.5, 1.5, 9)
    e = m[:, None] + 1.0 / tf[None, :]  # least at the smallest index_m and the longest tf: a corner
    fig = plots.build_energy_map(m, tf, e, np.ones(e.shape, bool))
    ax = fig.axes[0]
    star = _by_gid(ax, "optimum")
    (x,), (y,) = star.get_xdata(), star.get_ydata()
    assert (x, y) == (m[0], tf[-1])
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert x0 < x - 0.03 * (m[-1] - m[0]) and y + 0.03 * (tf[-1] - tf[0]) < y1  # room for the whole star


def test_exhaustive_title_names_the_run():
    fig = plots.build_exhaustive(np.linspace(1.5, 2.1, 50), np.linspace(3, 4, 50), 1.5, 3.0,
                                 title="r1: exhaustive search over index_m at tf = 1 s\nline (0.4, 0, 0.5) -> "
                                       "(0.15, 0, 0.5) m")
    assert "tf = 1 s" in fig.axes[0].get_title() and "line" in fig.axes[0].get_title()
