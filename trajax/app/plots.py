"""Figures for trajax: NumPy + matplotlib (no JAX computation).

Every figure has a public ``build_*`` function that returns the :class:`matplotlib.figure.Figure` (so tests
and notebooks can inspect what is drawn) and a ``plot_*`` function that builds it, writes it to ``path``
*atomically* through :func:`trajax.app.outputs.atomic_write_bytes` (the project's one atomic writer: the
image is rendered in memory, written to a hidden temporary file in the same folder and renamed onto
``path``), releases the figure and returns ``path`` as a :class:`pathlib.Path`.  The output folder must
already exist; if rendering or writing fails the exception propagates and no partial or temporary file is
left behind.  The format is taken from the suffix of ``path`` (``.png`` if it has none); animations are GIF.

Figures are built with the object-oriented :class:`matplotlib.figure.Figure` API on an Agg canvas, so
pyplot's global state and the interactive backend are never touched and no window can open.  100 dpi.

Units
-----
time ``t``, ``tf`` and bracket ends: s; torques ``tau``/``tau_max``: N m; joint speeds ``qd``/``qd_max``:
rad/s; energy: J (the default y label; any objective can be plotted by passing ``ylabel``); positions: m
(world frame); the max ratio ``r = max(max_i |tau_i| / tau_max_i, max_i |qd_i| / qd_max_i)``:
dimensionless (``r <= 1`` is feasible); throughput: trajectories / s.

Functions and the thesis figures they reproduce
-----------------------------------------------
``plot_torques_speeds``  joint torques and speeds with limits, n x 2 grid (Fig. 6.5 style)
``plot_convergence``     best / mean objective per generation (optimiser diagnostic)
``plot_search_time``     minimum-time bisection history (search diagnostic)
``plot_exhaustive``      objective over every ``index_m`` of an exhaustive sweep (Fig. 6.5c style)
``plot_energy_map``      filled-contour energy map over (index_m, tf) with the r = 1 frontier (Fig. 6.5a in 2-D)
``plot_energy_surface``  3-D energy surface over the (index_m, tf) grid (an extra view of the same data)
``plot_energy_curves``   energy vs index_m for a few tf values (Fig. 6.5c)
``plot_ratio_map``       max ratio r over (index_m, tf), log colours centred at r = 1, with the frontier (Fig. 6.8a)
``plot_speedup``         log-log throughput vs population size per method (Figs. 6.5d, 6.8b)
``animate_arm``          GIF of the arm following the straight route, base and tool frame drawn
"""

from __future__ import annotations

import importlib
import io
import math
import threading
import warnings
from pathlib import Path
from typing import Callable, Mapping, NamedTuple, Sequence

import numpy as np
from PIL import Image

from trajax.app.outputs import atomic_write_bytes


class _Lazy:
    """A matplotlib module (or one of its names) imported on first use: importing matplotlib takes about
    0.3 s, which a run would otherwise spend at start, before its search, although it draws only after it."""

    __slots__ = ("_module", "_name")

    def __init__(self, module: str, name: str | None = None):
        self._module, self._name = module, name

    def _target(self):
        obj = importlib.import_module(self._module)
        return obj if self._name is None else getattr(obj, self._name)

    def __getattr__(self, attr):
        return getattr(self._target(), attr)

    def __call__(self, *args, **kwargs):
        return self._target()(*args, **kwargs)


# What the figures import (``_Lazy`` above), in an order in which each module's own imports come first.
_PRELOAD = ("matplotlib", "matplotlib.figure", "matplotlib.backends.backend_agg", "matplotlib.lines",
            "matplotlib.patches", "matplotlib.cm", "matplotlib.colors")


def preload() -> threading.Thread:
    """Import matplotlib in a background thread (about 0.4 s of CPU), so that it overlaps a run's compiles
    and program loads, which release the interpreter's lock, instead of delaying the first figure. The first
    figure's own import waits for an import in progress (Python's per-module import locks) and finds the
    modules loaded; an import that fails here (a broken matplotlib) is left for that figure to report."""

    def run():
        for name in _PRELOAD:
            try:
                importlib.import_module(name)
            except Exception:  # reported by the figure that imports it
                return

    thread = threading.Thread(target=run, name="trajax-preload-matplotlib", daemon=True)
    thread.start()
    return thread


matplotlib = _Lazy("matplotlib")
cm = _Lazy("matplotlib.cm")
colors = _Lazy("matplotlib.colors")
FigureCanvasAgg = _Lazy("matplotlib.backends.backend_agg", "FigureCanvasAgg")
Figure = _Lazy("matplotlib.figure", "Figure")
Line2D = _Lazy("matplotlib.lines", "Line2D")
Patch = _Lazy("matplotlib.patches", "Patch")
MaxNLocator = _Lazy("matplotlib.ticker", "MaxNLocator")

__all__ = [
    "ArmAnimation",
    "animate_arm",
    "build_arm_animation",
    "build_convergence",
    "build_energy_curves",
    "build_energy_map",
    "build_energy_surface",
    "build_exhaustive",
    "build_ratio_map",
    "build_search_time",
    "build_speedup",
    "build_torques_speeds",
    "minmax_indices",
    "plot_convergence",
    "plot_energy_curves",
    "plot_energy_map",
    "plot_energy_surface",
    "plot_exhaustive",
    "plot_ratio_map",
    "plot_search_time",
    "plot_speedup",
    "plot_torques_speeds",
    "save_figure",
    "stride",
]

DPI = 100
#: Most points drawn for one curve (exhaustive sweeps are min/max-decimated to this).
MAX_POINTS = 5000
#: Most rows / columns of a sweep grid drawn as a surface or colour map.
MAX_GRID = 150
GREY = (0.62, 0.62, 0.62, 0.6)
#: Label of the max ratio wherever it is plotted.
R_LABEL = "max ratio r = max(torque ratio, speed ratio)"


# --------------------------------------------------------------------------- #
# helpers
# --------------------------------------------------------------------------- #
def _new_figure(figsize, layout=None) -> Figure:
    fig = Figure(figsize=figsize, dpi=DPI, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _tight(fig: Figure, **kw) -> None:
    # tight_layout can warn for 3-D axes / colour bars; the layout is still fine.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        fig.tight_layout(**kw)


def save_figure(fig: Figure, path) -> Path:
    """Render ``fig`` in the format of ``path``'s suffix (png if none) and write it atomically. The figure is
    left as it is, for the garbage collector (``Figure.clear`` took 0.2 s of the torques and speeds figure's
    0.8 s)."""
    path = Path(path)
    fmt = (path.suffix[1:] if path.suffix else "png").lower()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=DPI, format=fmt)
    atomic_write_bytes(path, buf.getvalue())
    return path


def _f(a) -> np.ndarray:
    """Float array with None / inf turned into NaN."""
    arr = np.array(a, dtype=float)
    arr[~np.isfinite(arr)] = np.nan
    return arr


def _nan_list(values) -> np.ndarray:
    return np.array([np.nan if v is None else float(v) for v in values], dtype=float)


def minmax_indices(y, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of ``y`` [N] keeping each bucket's min and max (decimation that keeps the envelope).

    ``y`` is NaN where missing (never selected unless a whole bucket is NaN, then the bucket is dropped).
    Returns sorted unique indices, at most ``max_points``; all of ``range(N)`` when N <= ``max_points``.
    """
    y = np.asarray(y, dtype=float).reshape(-1)
    n = y.size
    if n <= max_points:
        return np.arange(n)
    per = math.ceil(n / (max_points // 2))  # bucket length
    nb = math.ceil(n / per)
    pad = np.full(nb * per, np.nan)
    pad[:n] = y
    b = pad.reshape(nb, per)
    ok = np.isfinite(b).any(axis=1)
    lo = np.argmin(np.where(np.isfinite(b), b, np.inf), axis=1)
    hi = np.argmax(np.where(np.isfinite(b), b, -np.inf), axis=1)
    base = np.arange(nb) * per
    idx = np.concatenate([(base + lo)[ok], (base + hi)[ok]])
    return np.unique(idx)


def stride(n: int, max_n: int) -> np.ndarray:
    """Evenly spread indices into ``range(n)``, at most ``max_n``, first and last kept."""
    if n <= max_n:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, max_n)).astype(int))


def _grid(index_m, tf, *fields):
    """Validate a sweep grid and sort both axes ascending."""
    m = _f(index_m).reshape(-1)
    t = _f(tf).reshape(-1)
    out = []
    for name, z in fields:
        z = np.asarray(z)
        if z.shape != (m.size, t.size):
            raise ValueError(f"{name} has shape {z.shape}, expected {(m.size, t.size)} "
                             "(len(index_m), len(tf))")
        out.append(z)
    if m.size == 0 or t.size == 0:
        raise ValueError("empty sweep grid")
    im = np.argsort(m, kind="stable")
    it = np.argsort(t, kind="stable")
    return m[im], t[it], [z[np.ix_(im, it)] for z in out]


def _max_ratio(ratio, speed_ratio):
    """r = max(torque ratio, speed ratio) when ``speed_ratio`` is given (NaN where either is missing)."""
    if speed_ratio is None:
        return ratio
    a, b = _f(ratio), _f(speed_ratio)
    if a.shape != b.shape:
        raise ValueError(f"speed_ratio has shape {b.shape}, ratio has {a.shape}")
    return np.where(np.isfinite(a) & np.isfinite(b), np.maximum(a, b), np.nan)


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def _colormap(name: str):
    return matplotlib.colormaps[name]


def _nice_log_ticks(lo: float, hi: float) -> np.ndarray:
    """Colour-bar ticks for positive values in [lo, hi]: the 1-2-5 values inside (only the powers of ten when
    those are more than 9); over a narrow range (fewer than three of those) evenly spaced round values."""
    inside = lambda v: v[(v >= lo * (1 - 1e-12)) & (v <= hi * (1 + 1e-12))]
    e0, e1 = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    vals = inside(np.array([m * 10.0 ** e for e in range(e0, e1 + 1) for m in (1, 2, 5)]))
    if vals.size > 9:
        vals = vals[np.isclose(np.log10(vals) % 1, 0)]
    if vals.size < 3:
        vals = inside(MaxNLocator(nbins=5, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi))
    return vals if vals.size >= 2 else np.array([lo, hi])


def _grid_lines(ax, m, t, z, ylabel, feasible=None, n_curves=6, r1=False):
    """Fallback for tiny grids: draw the grid as lines along its longer axis."""
    along_m = m.size >= t.size
    x, xs = (m, "index_m") if along_m else (t, "tf (s)")
    other = t if along_m else m
    z2 = z if along_m else z.T
    f2 = None if feasible is None else (feasible if along_m else feasible.T)
    sel = stride(other.size, n_curves)
    cmap = _colormap("viridis")
    for k, j in enumerate(sel):
        c = cmap(0.0 if sel.size == 1 else 0.9 * k / (sel.size - 1))
        y = z2[:, j].astype(float).copy()
        lab = f"tf = {_fmt(other[j])} s" if along_m else f"index_m = {_fmt(other[j])}"
        if f2 is not None:
            bad = ~f2[:, j]
            yb = np.where(bad, y, np.nan)
            y = np.where(bad, np.nan, y)
            if np.isfinite(yb).any():
                ax.plot(x, yb, "x", color=GREY[:3], ms=7)
        ax.plot(x, y, "o-", color=c, ms=5, label=lab)
    if f2 is not None and (~f2).any():
        ax.plot([], [], "x", color=GREY[:3], label="infeasible")
    if r1:
        ax.axhline(1.0, color="k", lw=2.5, ls="-", label="r = 1 (minimum-time frontier)")
    ax.set_xlabel(xs)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


# --------------------------------------------------------------------------- #
# 1. torques and speeds
# --------------------------------------------------------------------------- #
def build_torques_speeds(t, tau, qd, tau_max, qd_max, title: str = "", torque_label: str = "joint torque") -> Figure:
    """Joint torques (N m, left) and speeds (rad/s, right) vs time (s) with limits.

    ``torque_label``: the torque column's heading ("drive torque τ_d" when the robot has drives: the limits
    then apply to τ_d, ``trajax.drives``).

    ``t`` [N], ``tau`` [N, n], ``qd`` [N, n], ``tau_max`` [n], ``qd_max`` [n] (n = 6 for the thesis arms).
    One row per joint; the dashed red lines are the +/- limits; each panel's peak |value| / limit is written
    above it, and the legend sits below the grid, outside every axes, so neither can hide a curve that runs
    along its limit.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    tau = np.atleast_2d(np.asarray(tau, dtype=float))
    qd = np.atleast_2d(np.asarray(qd, dtype=float))
    n = tau.shape[1]
    tau_max = np.broadcast_to(np.asarray(tau_max, dtype=float), (n,))
    qd_max = np.broadcast_to(np.asarray(qd_max, dtype=float), (n,))
    if tau.shape != (t.size, n) or qd.shape != (t.size, n):
        raise ValueError(f"tau {tau.shape} and qd {qd.shape} must both be (len(t)={t.size}, n)")

    # A fixed layout in inches (matplotlib's constrained layout measured every text twice: 1.5 of the 2.5 s
    # this figure took to save). Room on the left of each column for 6-character tick labels and the
    # two-line joint label; above each panel for its peak line; below the grid for the time axis and legend.
    width, height = 10.0, 1.75 * n + 1.2
    left, right, column_gap, row_gap = 0.85, 0.12, 0.95, 0.28
    top, bottom = (0.55 if title else 0.3), 0.7
    panel_w = (width - left - right - column_gap) / 2
    panel_h = (height - top - bottom - (n - 1) * row_gap) / n
    fig = _new_figure((width, height))
    grid = fig.add_gridspec(n, 2, left=left / width, right=1 - right / width, bottom=bottom / height,
                            top=1 - top / height, wspace=column_gap / panel_w, hspace=row_gap / panel_h)
    axes = grid.subplots(sharex=True, squeeze=False)
    cols = [(tau, tau_max, "torque (N m)", "C0", "torque"), (qd, qd_max, "speed (rad/s)", "C2", "speed")]
    for i in range(n):
        for c, (val, lim, unit, colour, name) in enumerate(cols):
            ax = axes[i, c]
            y = val[:, i]
            ax.plot(t, y, color=colour, lw=1.4, label=name, gid=f"{name} {i + 1}")
            L = abs(float(lim[i]))
            peak = float(np.nanmax(np.abs(y))) if np.isfinite(y).any() else float("nan")
            if np.isfinite(L) and L > 0:
                ax.axhline(L, color="r", ls="--", lw=1.1, label="±limit", gid="+limit")
                ax.axhline(-L, color="r", ls="--", lw=1.1, label="_-limit", gid="-limit")
                top = 1.12 * max(L, peak if np.isfinite(peak) else 0.0)
                ax.set_ylim(-top, top)
                ratio = peak / L
                txt, bad = f"peak {ratio:.2f} of limit", ratio > 1.0
            else:
                txt, bad = f"peak {peak:.3g} (no limit)", False
            # y given: the titles sit at the axes' top (ticks and labels are below it), and matplotlib does not
            # measure every tick label to place them (0.1 s of the figure)
            ax.set_title(txt, loc="right", fontsize=8, color="r" if bad else "k", pad=2, y=1.0)
            if i == 0:
                ax.set_title(torque_label if c == 0 else "joint speed", loc="left", fontsize=10, pad=2, y=1.0)
            ax.set_ylabel(f"joint {i + 1}\n{unit}", fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.tick_params(labelsize=8)
            if i == n - 1:
                ax.set_xlabel("time (s)")
    handles = [Line2D([], [], color="C0", lw=1.4, label="torque"),
               Line2D([], [], color="C2", lw=1.4, label="speed"),
               Line2D([], [], color="r", ls="--", lw=1.1, label="±limit")]
    fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=3, fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, y=1 - 0.06 / height, va="top", gid="title")
    return fig


def plot_torques_speeds(path, t, tau, qd, tau_max, qd_max, title: str = "", torque_label: str = "joint torque") -> Path:
    """:func:`build_torques_speeds`, saved atomically to ``path``."""
    return save_figure(build_torques_speeds(t, tau, qd, tau_max, qd_max, title=title, torque_label=torque_label),
                       path)


def mark_cycle(fig: Figure, spans) -> None:
    """A cycle's moves and dwells on every time axis of ``fig``: each dwell shaded grey, each boundary a
    dotted line, and the move numbers written inside the top row. ``spans``: (move number, start, end of the
    motion, end of the dwell) s per move."""
    axes = fig.axes
    top_row = [ax for ax in axes if ax.get_subplotspec().is_first_row()]
    for ax in axes:
        for k, (number, t0, t1, t2) in enumerate(spans):
            if t2 > t1:
                ax.axvspan(t1, t2, color="0.85", lw=0, zorder=0, gid=f"dwell {number}",
                           label="dwell" if k == 0 else "_dwell")
            if k:
                ax.axvline(t0, color="0.4", lw=0.8, ls=":", gid="move boundary")
    for ax in top_row:
        for number, t0, t1, _ in spans:
            ax.text(0.5 * (t0 + t1), 0.95, f"move {number}", transform=ax.get_xaxis_transform(), ha="center",
                    va="top", fontsize=7, color="0.2", gid=f"move {number}",
                    bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1})
    if any(t2 > t1 for _, _, t1, t2 in spans):
        for legend in list(fig.legends):
            legend.remove()
        handles = [Line2D([], [], color="C0", lw=1.4, label="torque"),
                   Line2D([], [], color="C2", lw=1.4, label="speed"),
                   Line2D([], [], color="r", ls="--", lw=1.1, label="±limit"),
                   Patch(color="0.85", label="dwell (end configuration held)")]
        fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=4, fontsize=8,
                   frameon=False)


# --------------------------------------------------------------------------- #
# 2. convergence
# --------------------------------------------------------------------------- #
def build_convergence(best, mean, ylabel: str = "energy (J)", title: str = "") -> Figure:
    """Best and mean objective per generation, ``best`` / ``mean`` [G] (G >= 1).

    ``mean`` may be ``None``; non-finite values (e.g. infeasible penalties) are gaps.
    """
    best = _f(best).reshape(-1)
    if best.size == 0:
        raise ValueError("need at least one generation")
    mean = None if mean is None else _f(mean).reshape(-1)
    if mean is not None and mean.size != best.size:
        raise ValueError(f"best has {best.size} generations but mean has {mean.size}")
    g = np.arange(1, best.size + 1)
    mk = "o" if best.size <= 60 else None

    fig = _new_figure((7, 4.2))
    ax = fig.add_subplot()
    if mean is not None:
        ax.plot(g, mean, color="C1", lw=1.4, marker=mk, ms=4, alpha=0.85, label="population mean")
    ax.plot(g, best, color="C0", lw=1.8, marker=mk, ms=4, label="best")
    if np.isfinite(best).any():
        k = int(np.nanargmin(best))
        ax.annotate(f"best {_fmt(best[k])}", (g[k], best[k]), xytext=(0, 10),
                    textcoords="offset points", ha="center", fontsize=8)
    if best.size == 1:
        ax.set_xlim(0.5, 1.5)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("generation")
    ax.set_ylabel(ylabel)
    ax.set_title(title or "convergence")
    ax.grid(True, alpha=0.3)
    ax.legend()
    _tight(fig)
    return fig


def plot_convergence(path, best, mean, ylabel: str = "energy (J)", title: str = "") -> Path:
    """:func:`build_convergence`, saved atomically to ``path``."""
    return save_figure(build_convergence(best, mean, ylabel=ylabel, title=title), path)

# --------------------------------------------------------------------------- #
# 3. minimum-time search
# --------------------------------------------------------------------------- #
def _step_numbers(steps) -> np.ndarray:
    """The bisection step of each GA call: 1..N for the bisection's own steps (phase "bisect"), and the calls
    before them (the initial tf, its doublings) numbered up to 0, so that the last step's number is the
    bisection's step count (a step without a phase counts as a bisection step)."""
    phases = [s.get("phase", "bisect") for s in steps]
    before = sum(p != "bisect" for p in phases)
    return np.arange(len(steps)) - before + 1


def build_search_time(steps: Sequence[Mapping], answer: Mapping | None = None) -> Figure:
    """Bisection history of the minimum-time search.

    ``steps``: list of dicts with keys ``tf`` (s, time tried), ``ratio`` (best max ratio r found at that tf,
    r = max(torque ratio, speed ratio)), ``feasible`` (bool), ``tf_lo``, ``tf_hi`` (s, bracket after the
    step; None/inf where not yet known) and ``phase`` ("initial", "double" or "bisect": the steps are numbered
    1..N, the calls before them up to 0). ``answer``: a point that is not a step (the polished answer, keys
    ``tf``, ``ratio``), starred after the last step. Top panel: tf per step inside the shaded bracket; bottom:
    r with the r = 1 line.
    """
    steps = list(steps)
    k = _step_numbers(steps)
    tf = _nan_list(s.get("tf") for s in steps)
    r = _nan_list(s.get("ratio") for s in steps)
    lo = _nan_list(s.get("tf_lo") for s in steps)
    hi = _nan_list(s.get("tf_hi") for s in steps)
    for a in (tf, r, lo, hi):
        a[~np.isfinite(a)] = np.nan
    feas = np.array([bool(s.get("feasible")) for s in steps], dtype=bool)

    fig = _new_figure((7.5, 6))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    if not steps:
        for ax in (ax1, ax2):
            ax.text(0.5, 0.5, "no search steps", transform=ax.transAxes, ha="center")
    else:
        ok = np.isfinite(lo) & np.isfinite(hi)
        if ok.any():
            ax1.fill_between(k, lo, hi, where=ok, step=None, color="C0", alpha=0.18,
                             interpolate=False, label="bracket [tf_lo, tf_hi]")
            ax1.plot(k, lo, color="C0", lw=0.8, alpha=0.6)
            ax1.plot(k, hi, color="C0", lw=0.8, alpha=0.6)
        ax1.plot(k, tf, color="0.4", lw=1.0, zorder=2, gid="tf")
        ax2.plot(k, r, color="0.4", lw=1.0, zorder=2, gid="ratio")
        for ax, y in ((ax1, tf), (ax2, r)):
            ax.plot(k[feas], y[feas], "o", color="tab:green", ms=7, zorder=3, label="feasible")
            ax.plot(k[~feas], y[~feas], "x", color="tab:red", ms=8, mew=2, zorder=3,
                    label="infeasible")
        if answer is not None:
            for ax, y in ((ax1, answer["tf"]), (ax2, answer["ratio"])):
                ax.plot([k[-1] + 0.5], [y], "*", color="tab:green", mec="k", ms=12, zorder=4, gid="polished",
                        label="polished answer", clip_on=False)
            tf = np.append(tf, answer["tf"])
            feas = np.append(feas, True)
        if feas.any() and np.isfinite(tf[feas]).any():
            best = float(np.nanmin(tf[feas]))
            ax1.axhline(best, color="tab:green", ls=":", lw=1.2, label=f"best feasible tf = {_fmt(best)} s")
        ax2.axhline(1.0, color="k", ls="--", lw=1.5, label="r = 1", gid="r=1")
        pos = r[np.isfinite(r) & (r > 0)]
        if pos.size and pos.max() > 50 * pos.min():  # ratios spanning decades
            ax2.set_yscale("log")
    ax1.set_ylabel("tf (s)")
    ax1.set_title("minimum-time search (bisection on tf)")
    ax2.set_ylabel("best max ratio r")
    ax2.set_title("r = max(torque ratio, speed ratio) of the best candidate at each tf", fontsize=9)
    doubled = any(st.get("phase") == "double" for st in steps)
    ax2.set_xlabel("bisection step" + (" (0 and below: the initial tf and its doublings)" if doubled else
                                       " (0: the initial tf)" if steps else ""))
    ax2.xaxis.set_major_locator(MaxNLocator(integer=True))
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        if steps:
            ax.legend(fontsize=8)
    _tight(fig)
    return fig


def plot_search_time(path, steps: Sequence[Mapping], answer: Mapping | None = None) -> Path:
    """:func:`build_search_time`, saved atomically to ``path``."""
    return save_figure(build_search_time(steps, answer), path)


# --------------------------------------------------------------------------- #
# 4. exhaustive sweep
# --------------------------------------------------------------------------- #
def build_exhaustive(index_m, values, best_index_m, best_value,
                    ylabel: str = "energy (J)", title: str = "") -> Figure:
    """Objective vs ``index_m`` for an exhaustive sweep, minimum marked.

    ``index_m``, ``values`` [N] (N may be ~10^6: min/max decimated to <= 5000
    points so the envelope is kept).  Non-finite values (infeasible) are not drawn.
    """
    x = _f(index_m).reshape(-1)
    y = _f(values).reshape(-1)
    if x.size != y.size:
        raise ValueError(f"index_m has {x.size} points but values has {y.size}")
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    idx = minmax_indices(y, MAX_POINTS)
    n_bad = int(np.count_nonzero(~np.isfinite(y)))

    fig = _new_figure((8, 4.5))
    ax = fig.add_subplot()
    lab = f"{y.size:,} candidates" + (f" (min/max-decimated to {idx.size:,} points)" if idx.size < y.size else "")
    if n_bad:
        lab += f", {n_bad:,} non-finite hidden"
    ax.plot(x[idx], y[idx], color="C0", lw=0.7, marker="." if idx.size <= 300 else None, label=lab)
    bx = None if best_index_m is None else float(best_index_m)
    by = None if best_value is None else float(best_value)
    if bx is not None and by is not None and np.isfinite(bx) and np.isfinite(by):
        ax.plot([bx], [by], "*", color="r", ms=16, mec="k", zorder=5,
                label=f"minimum {_fmt(by)} at index_m = {int(round(bx)) if bx == round(bx) else _fmt(bx)}")
        ax.axvline(bx, color="r", lw=0.8, ls=":")
    ax.set_xlabel("index_m")
    ax.set_ylabel(ylabel)
    ax.set_title(title or "exhaustive search over index_m", fontsize=10 if title else None)
    ax.grid(True, alpha=0.3)
    ylo, yhi = ax.get_ylim()
    ax.set_ylim(ylo, yhi + 0.2 * (yhi - ylo))  # headroom for the legend
    ax.legend(fontsize=8, loc="upper right")
    _tight(fig)
    return fig


def plot_exhaustive(path, index_m, values, best_index_m, best_value, ylabel: str = "energy (J)",
                    title: str = "") -> Path:
    """:func:`build_exhaustive`, saved atomically to ``path``."""
    return save_figure(build_exhaustive(index_m, values, best_index_m, best_value, ylabel=ylabel, title=title), path)

# --------------------------------------------------------------------------- #
# 5. sweep plots
# --------------------------------------------------------------------------- #
def _energy_lines(m, t, e, fe) -> Figure:
    """The energy of a grid too thin for a map or a surface, as curves (one per index_m or tf)."""
    fig = _new_figure((7.5, 4.8))
    ax = fig.add_subplot()
    _grid_lines(ax, m, t, e, "energy (J)", feasible=fe)
    ax.set_title("energy over the sweep grid")
    _tight(fig)
    return fig


def build_energy_map(index_m, tf, energy, feasible, ratio=None, speed_ratio=None) -> Figure:
    """Filled-contour map of the energy (J) over (index_m, tf (s)) with the r = 1 frontier.

    ``index_m`` [M], ``tf`` [T], ``energy`` [M, T], ``feasible`` [M, T] bool; optional ``ratio`` [M, T],
    the max ratio r (or the torque ratio, with ``speed_ratio`` [M, T] beside it: r is then their maximum).
    The contour levels span the finite energies (logarithmic when they span more than a decade). The side
    where r > 1 is hatched and bounded by the r = 1 contour (the minimum-time frontier); without ``ratio``
    the infeasible cells are hatched and bounded by the feasibility boundary. The feasible cell of least
    energy is marked with a star (on a margin added to the axes where it lies on the grid's edge). Cells with
    no finite energy, and that margin, are grey. Grids with M or T < 2 are drawn as
    lines.
    """
    fields = [("energy", energy), ("feasible", feasible)]
    if ratio is not None:
        fields.append(("ratio", ratio))
        if speed_ratio is not None:
            fields.append(("speed_ratio", speed_ratio))
    m, t, zs = _grid(index_m, tf, *fields)
    e = _f(zs[0])
    fe = zs[1].astype(bool) & np.isfinite(e)
    r = None if ratio is None else _f(_max_ratio(zs[2], zs[3] if speed_ratio is not None else None))

    if min(m.size, t.size) < 2:
        return _energy_lines(m, t, e, fe)

    best = None
    if fe.any():
        i, j = np.unravel_index(np.argmin(np.where(fe, e, np.inf)), e.shape)
        best = (float(m[i]), float(t[j]), float(e[i, j]))
    im, it = stride(m.size, MAX_GRID * 4), stride(t.size, MAX_GRID * 4)
    m, t, e, fe = m[im], t[it], e[np.ix_(im, it)], fe[np.ix_(im, it)]
    if r is not None:
        r = r[np.ix_(im, it)]

    fig = _new_figure((8.5, 6.0), layout="constrained")
    ax = fig.add_subplot()
    ax.set_facecolor("0.8")  # no finite energy: grey
    fin = e[np.isfinite(e)]
    handles = []
    if fin.size:
        emin, emax = float(fin.min()), float(fin.max())
        if emax <= emin:
            emax = emin + max(abs(emin) * 1e-6, 1e-12)
        log = emin > 0 and emax / emin > 10.0
        if log:
            levels, norm = np.geomspace(emin, emax, 17), colors.LogNorm(emin, emax)
            ticks = _nice_log_ticks(emin, emax)
        else:
            levels, norm = np.linspace(emin, emax, 17), colors.Normalize(emin, emax)
            ticks = MaxNLocator(7).tick_values(emin, emax)
            ticks = ticks[(ticks >= emin) & (ticks <= emax)]
        filled = ax.contourf(m, t, np.ma.masked_invalid(e.T), levels=levels, norm=norm, cmap="viridis")
        filled.set_gid("energy")
        cbar = fig.colorbar(filled, ax=ax, label="energy (J)" + (", logarithmic levels" if log else ""))
        if ticks.size >= 2:
            cbar.set_ticks(ticks)
            cbar.set_ticklabels([f"{v:.3g}" for v in ticks])
    else:
        ax.text(0.5, 0.5, "no finite energy on this grid", transform=ax.transAxes, ha="center")

    # infeasible side: hatched, bounded by the frontier
    with matplotlib.rc_context({"hatch.color": "0.1", "hatch.linewidth": 0.7}):
        if r is not None:
            rf = r[np.isfinite(r)]
            if rf.size and rf.max() > 1.0:
                hat = ax.contourf(m, t, np.ma.masked_invalid(r.T), levels=[1.0, max(float(rf.max()), 1.0) * 2],
                                  colors="none", hatches=["///"])
                hat.set_gid("infeasible")
                handles.append(Patch(facecolor="none", edgecolor="0.1", hatch="///", label="infeasible (r > 1)"))
            if rf.size and rf.min() < 1.0 < rf.max():
                front = ax.contour(m, t, np.ma.masked_invalid(r.T), levels=[1.0], colors="k", linewidths=2.5)
                front.set_gid("frontier")
                handles.append(Line2D([], [], color="k", lw=2.5, label="r = 1 (minimum-time frontier)"))
        else:
            bad = (~fe).astype(float)
            if bad.any():
                hat = ax.contourf(m, t, bad.T, levels=[0.5, 1.5], colors="none", hatches=["///"])
                hat.set_gid("infeasible")
                handles.append(Patch(facecolor="none", edgecolor="0.1", hatch="///", label="infeasible"))
                if not bad.all():
                    front = ax.contour(m, t, bad.T, levels=[0.5], colors="k", linewidths=2.5)
                    front.set_gid("frontier")
                    handles.append(Line2D([], [], color="k", lw=2.5, label="feasibility boundary"))
    if best is not None:
        bm, bt, be = best
        # a star on the grid's edge (the optimum is often at a corner: the longest tf, an index_m bound) gets
        # a margin of the axes so that it is drawn whole, inside the axes, away from the title and colorbar
        pad_m, pad_t = 0.04 * (m[-1] - m[0]), 0.04 * (t[-1] - t[0])
        ax.set_xlim(m[0] - (pad_m if bm <= m[0] else 0.0), m[-1] + (pad_m if bm >= m[-1] else 0.0))
        ax.set_ylim(t[0] - (pad_t if bt <= t[0] else 0.0), t[-1] + (pad_t if bt >= t[-1] else 0.0))
        ax.plot([bm], [bt], "*", color="r", ms=18, mec="k", zorder=5, clip_on=True, gid="optimum")
        handles.append(Line2D([], [], color="r", marker="*", ms=12, mec="k", ls="",
                              label=f"minimum feasible energy {_fmt(be)} J at index_m = {_fmt(bm)}, tf = {_fmt(bt)} s"))
    else:
        handles.append(Line2D([], [], ls="", label="no feasible point on this grid"))
    ax.set_xlabel("index_m")
    ax.set_ylabel("tf (s)")
    ax.set_title("energy over (index_m, tf)")
    fig.legend(handles=handles, loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    return fig


def plot_energy_map(path, index_m, tf, energy, feasible, ratio=None, speed_ratio=None) -> Path:
    """:func:`build_energy_map`, saved atomically to ``path``."""
    return save_figure(build_energy_map(index_m, tf, energy, feasible, ratio=ratio, speed_ratio=speed_ratio), path)


def build_energy_surface(index_m, tf, energy, feasible) -> Figure:
    """3-D surface of energy (J) over the (index_m, tf (s)) grid; infeasible in grey.

    ``index_m`` [M], ``tf`` [T], ``energy`` [M, T], ``feasible`` [M, T] bool.
    Grids with M or T < 3 are drawn as lines instead.
    """
    m, t, (e, fe) = _grid(index_m, tf, ("energy", energy), ("feasible", feasible))
    e = _f(e)
    fe = fe.astype(bool) & np.isfinite(e)

    if min(m.size, t.size) < 3:
        return _energy_lines(m, t, e, fe)

    im, it = stride(m.size, MAX_GRID), stride(t.size, MAX_GRID)
    m, t, e, fe = m[im], t[it], e[np.ix_(im, it)], fe[np.ix_(im, it)]
    X, Y = np.meshgrid(m, t, indexing="ij")
    good = e[fe]
    if good.size:
        vmin, vmax = float(good.min()), float(good.max())
    elif np.isfinite(e).any():
        vmin, vmax = float(np.nanmin(e)), float(np.nanmax(e))
    else:
        vmin, vmax = 0.0, 1.0
    if vmax <= vmin:
        vmax = vmin + 1.0
    Z = np.where(np.isfinite(e), e, vmax)  # non-finite drawn (grey) at the top
    norm = colors.Normalize(vmin, vmax)
    cmap = _colormap("viridis")
    fc = cmap(norm(Z))
    fc[~fe] = GREY

    fig = _new_figure((8.5, 6.2))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(X, Y, Z, facecolors=fc, rcount=m.size, ccount=t.size,
                    linewidth=0.15, edgecolor=(0, 0, 0, 0.15), shade=False, antialiased=False)
    if good.size:
        k = np.unravel_index(np.argmin(np.where(fe, e, np.inf)), e.shape)
        ax.scatter([X[k]], [Y[k]], [Z[k]], color="r", s=50, marker="*", depthshade=False,
                   label=f"min feasible {_fmt(Z[k])} J")
    sm = cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, shrink=0.6, pad=0.1, label="energy (J)")
    ax.set_xlabel("index_m")
    ax.set_ylabel("tf (s)")
    ax.set_zlabel("energy (J)")
    ax.set_title("energy over (index_m, tf)")
    handles = [Patch(color=GREY, label="infeasible")]
    if good.size:
        handles.insert(0, Line2D([], [], color="r", marker="*", ls="", ms=9,
                                 label=f"min feasible {_fmt(float(good.min()))} J"))
    ax.legend(handles=handles, loc="upper left", fontsize=8)
    _tight(fig)
    return fig


def plot_energy_surface(path, index_m, tf, energy, feasible) -> Path:
    """:func:`build_energy_surface`, saved atomically to ``path`` (an extra view; see :func:`plot_energy_map`)."""
    return save_figure(build_energy_surface(index_m, tf, energy, feasible), path)

def build_energy_curves(index_m, tf, energy, n_curves: int = 6, feasible=None) -> Figure:
    """Energy (J) vs index_m for ~``n_curves`` tf values spread over the grid.

    ``energy`` [M, T]; optional ``feasible`` [M, T]: the infeasible part of each curve is drawn dotted with its
    points crossed (non-finite energies are not drawn).
    """
    fields = [("energy", energy)] + ([("feasible", feasible)] if feasible is not None else [])
    m, t, zs = _grid(index_m, tf, *fields)
    e_all = _f(zs[0])
    ok = zs[1].astype(bool) if feasible is not None else np.ones(e_all.shape, bool)
    e = np.where(ok, e_all, np.nan)
    sel = stride(t.size, max(1, int(n_curves)))
    cmap = _colormap("viridis")

    fig = _new_figure((8, 4.8))
    ax = fig.add_subplot()
    any_bad = False
    for k, j in enumerate(sel):
        y = e[:, j]
        idx = minmax_indices(y, MAX_POINTS)
        c = cmap(0.0 if sel.size == 1 else 0.9 * k / (sel.size - 1))
        ax.plot(m[idx], y[idx], color=c, lw=1.4, marker="o" if idx.size <= 40 else None, ms=4,
                label=f"tf = {_fmt(t[j])} s", gid=f"tf {j}")
        # the infeasible part of the curve (a limit exceeded) drawn thin and dotted, its points crossed
        yb = np.where(ok[:, j], np.nan, e_all[:, j])
        if np.isfinite(yb).any():
            any_bad = True
            # the neighbouring feasible point joins the dotted part to the solid one
            bad = ~ok[:, j]
            near = bad.copy()
            near[1:] |= bad[:-1]
            near[:-1] |= bad[1:]
            yd = np.where(near, e_all[:, j], np.nan)
            ib = minmax_indices(yd, MAX_POINTS)
            ax.plot(m[ib], yd[ib], color=c, lw=1.0, ls=":", gid=f"tf {j} infeasible")
            ax.plot(m[ib], np.where(ok[ib, j], np.nan, yd[ib]), "x", color=c, ms=4, mew=1.2)
    if any_bad:
        ax.plot([], [], ls=":", marker="x", color="0.3", label="infeasible (a limit exceeded)")
    ax.set_xlabel("index_m")
    ax.set_ylabel("energy (J)")
    ax.set_title("energy vs index_m for several final times")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2 if sel.size > 6 else 1)
    _tight(fig)
    return fig


def plot_energy_curves(path, index_m, tf, energy, n_curves: int = 6, feasible=None) -> Path:
    """:func:`build_energy_curves`, saved atomically to ``path``."""
    return save_figure(build_energy_curves(index_m, tf, energy, n_curves=n_curves, feasible=feasible), path)

def build_ratio_map(index_m, tf, ratio, speed_ratio=None) -> Figure:
    """Colour map of the max ratio r over (index_m, tf (s)) with the r = 1 contour.

    ``ratio`` [M, T], dimensionless: r itself, or the torque ratio with ``speed_ratio`` [M, T] beside it (r is
    then their maximum); r <= 1 is feasible.  Colours are log10(r) on a diverging scale centred at r = 1 and
    spanning the data's range on each side, so the frontier region is resolved even when r spans decades.
    The frontier is drawn only where r crosses 1 on the grid.  Grids with M or T < 3 are drawn as lines.
    """
    fields = [("ratio", ratio)] + ([("speed_ratio", speed_ratio)] if speed_ratio is not None else [])
    m, t, zs = _grid(index_m, tf, *fields)
    r = _f(_max_ratio(zs[0], zs[1] if speed_ratio is not None else None))

    if min(m.size, t.size) < 3:
        fig = _new_figure((7.5, 4.8))
        ax = fig.add_subplot()
        _grid_lines(ax, m, t, r, "max ratio r", r1=True)
        ax.set_title("max ratio r = max(torque ratio, speed ratio) over the sweep grid", fontsize=10)
        _tight(fig)
        return fig

    im, it = stride(m.size, MAX_GRID * 4), stride(t.size, MAX_GRID * 4)
    m, t, r = m[im], t[it], r[np.ix_(im, it)]
    fin = r[np.isfinite(r)]
    pos = fin[fin > 0]
    lo = float(pos.min()) if pos.size else 0.5
    hi = float(pos.max()) if pos.size else 2.0
    lr = np.log10(np.where(np.isfinite(r) & (r > 0), r, np.nan))
    # limits from the very array drawn: a data value a rounding below vmin breaks the colour bar's scale
    llo, lhi = (float(np.nanmin(lr)), float(np.nanmax(lr))) if pos.size else (math.log10(lo), math.log10(hi))
    vmin, vmax = min(llo, -1e-3), max(lhi, 1e-3)
    norm = colors.TwoSlopeNorm(vcenter=0.0, vmin=vmin, vmax=vmax)

    fig = _new_figure((8, 5.2))
    ax = fig.add_subplot()
    ax.set_facecolor("0.8")  # non-finite cells show as grey
    mesh = ax.pcolormesh(m, t, np.ma.masked_invalid(lr.T), shading="nearest", cmap="RdYlGn_r", norm=norm)
    mesh.set_gid("log10 r")
    cbar = fig.colorbar(mesh, ax=ax, label=R_LABEL + " (log scale)")
    ticks = _nice_log_ticks(10.0 ** vmin, 10.0 ** vmax)
    cbar.set_ticks(np.log10(ticks))
    cbar.set_ticklabels([f"{v:.3g}" for v in ticks])
    handles = []
    if fin.size and float(fin.min()) < 1.0 < float(fin.max()):
        front = ax.contour(m, t, np.ma.masked_invalid(r.T), levels=[1.0], colors="k", linewidths=3)
        front.set_gid("frontier")
        handles.append(Line2D([], [], color="k", lw=3, label="r = 1 (minimum-time frontier)"))
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=9)
    else:
        if not fin.size:
            state = "no finite r"
        else:
            state = "r < 1 everywhere" if hi < 1 else "r > 1 everywhere" if lo > 1 else "r touches 1"
        ax.text(0.01, 0.99, f"no r = 1 frontier on this grid ({state})",
                transform=ax.transAxes, ha="left", va="top", fontsize=8,
                bbox=dict(fc="white", ec="0.7", alpha=0.85))
    ax.set_xlabel("index_m")
    ax.set_ylabel("tf (s)")
    ax.set_title("max ratio r over (index_m, tf)")
    _tight(fig)
    return fig


def plot_ratio_map(path, index_m, tf, ratio, speed_ratio=None) -> Path:
    """:func:`build_ratio_map`, saved atomically to ``path``."""
    return save_figure(build_ratio_map(index_m, tf, ratio, speed_ratio=speed_ratio), path)


# --------------------------------------------------------------------------- #
# 6. speed-up
# --------------------------------------------------------------------------- #
def build_speedup(populations, throughput: Mapping[str, Sequence[float]],
                 ylabel: str = "trajectories / s") -> Figure:
    """Log-log throughput vs population size, one line per method.

    ``populations`` [K]; ``throughput[name]`` [K] with None / NaN for missing runs.
    """
    p = _nan_list(np.asarray(populations, dtype=object).reshape(-1))
    fig = _new_figure((7, 4.8))
    ax = fig.add_subplot()
    any_data = False
    for i, (name, vals) in enumerate(throughput.items()):
        y = _nan_list(vals)
        if y.size != p.size:
            raise ValueError(f"throughput[{name!r}] has {y.size} values, expected {p.size}")
        ok = np.isfinite(y) & np.isfinite(p) & (y > 0) & (p > 0)
        if not ok.any():
            continue
        any_data = True
        ax.plot(p[ok], y[ok], marker="os^Dvp*h"[i % 8], lw=1.6, ms=6, label=str(name))
    if any_data:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.legend()
    else:
        ax.text(0.5, 0.5, "no throughput data", transform=ax.transAxes, ha="center")
    ax.set_xlabel("population size (trajectories per batch)")
    ax.set_ylabel(ylabel)
    ax.set_title("throughput vs population size")
    ax.grid(True, which="both", alpha=0.3)
    _tight(fig)
    return fig


def plot_speedup(path, populations, throughput: Mapping[str, Sequence[float]],
                 ylabel: str = "trajectories / s") -> Path:
    """:func:`build_speedup`, saved atomically to ``path``."""
    return save_figure(build_speedup(populations, throughput, ylabel=ylabel), path)

# --------------------------------------------------------------------------- #
# 7. animation
# --------------------------------------------------------------------------- #
class ArmAnimation(NamedTuple):
    """A built arm animation: the figure, its 3-D axes and how to draw each frame."""

    fig: Figure
    ax: object  # mpl_toolkits.mplot3d.Axes3D
    indices: np.ndarray  # [n_frames] int, the sample of ``frames_xyz`` shown in each frame
    draw: Callable[[int], None]  # draw(k): set every moving artist to frame k (0 <= k < n_frames)
    moving: tuple = ()  # the artists draw(k) changes (the arm, its trace, the tool and its frame, the stamp)


def _disc(centre, radius, n=24):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([centre[0] + radius * np.cos(th), centre[1] + radius * np.sin(th),
                     np.full(n, centre[2])], axis=1)


GIF_DELAYS_S = (0.02, 0.1)  # frame delays GIF players honour (centiseconds; browsers slow delays under 20 ms)


def gif_frame_times(t, max_frames: int = 60, min_frames: int = 12) -> tuple[np.ndarray, float, float]:
    """Frame times for a GIF of a motion sampled at t [N] s: (times [F] s evenly from t[0] to t[-1], the
    frame delay in s, the playback speed).

    Real time where the GIF format allows it: the delay is the shortest whole number of centiseconds in
    ``GIF_DELAYS_S`` that fits the motion in ``max_frames``. A motion too short for ``min_frames`` at 20 ms
    plays slower (speed < 1), one too long for ``max_frames`` at 100 ms faster (speed > 1); speed is the
    motion's duration over the GIF's (its frames minus one times the delay).
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    duration = float(t[-1] - t[0])
    lo, hi = GIF_DELAYS_S
    if duration <= 0 or max_frames < 2:
        return t[-1:].copy(), hi, 1.0
    delay = min(hi, max(lo, math.ceil(round(duration / (max_frames - 1) / 0.01, 9)) * 0.01))
    count = int(min(max_frames, max(min_frames, round(duration / delay) + 1)))
    return t[0] + duration * np.linspace(0.0, 1.0, count), delay, duration / ((count - 1) * delay)


def speed_label(speed: float) -> str:
    """'real time' within 1 %, else e.g. '0.25x real time (slow motion)' or '2.5x real time'."""
    if abs(speed - 1.0) < 0.01:
        return "real time"
    return f"{speed:.2g}x real time" + (" (slow motion)" if speed < 1 else "")


def build_arm_animation(frames_xyz, tool_path=None, max_frames: int = 60, title: str = "",
                        t=None, tool_rotations=None, speed: float | None = None) -> ArmAnimation:
    """The arm animation before rendering: ``frames_xyz`` [F, K, 3] chain points (base ... tool) in m.

    Frames are decimated evenly to at most ``max_frames`` (first and last kept).  The axes are equal
    (same span on x, y and z and a cubic box).  The base (the first chain point) is drawn as a grey plate
    on a pedestal down to the world's z = 0; ``tool_path`` [M, 3] m (optional): the whole path the tool
    follows, drawn thin; the tool trace so far is drawn over it.  Optional ``tool_rotations`` [F, 3, 3]: the
    tool frame's orientation in the world (columns x, y, z), drawn as red, green and blue axes at the tool
    point so a tilted orientation is visible.  Optional ``t`` [F] (s): the time stamp at the bottom left
    (the title is at the top, so they cannot overlap); ``speed``: the playback speed, printed under it
    (``speed_label``).
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # matplotlib at plot time (``_Lazy``)

    P = np.asarray(frames_xyz, dtype=float)
    if P.ndim != 3 or P.shape[2] != 3 or P.shape[0] < 1 or P.shape[1] < 1:
        raise ValueError(f"frames_xyz must be [F, K, 3], got {P.shape}")
    path_xyz = np.zeros((0, 3)) if tool_path is None else np.asarray(tool_path, dtype=float).reshape(-1, 3)
    F = P.shape[0]
    tt = None if t is None else np.asarray(t, dtype=float).reshape(-1)
    if tt is not None and tt.size != F:
        raise ValueError(f"t has {tt.size} samples, frames_xyz has {F}")
    R = None if tool_rotations is None else np.asarray(tool_rotations, dtype=float)
    if R is not None and R.shape != (F, 3, 3):
        raise ValueError(f"tool_rotations must be [F={F}, 3, 3], got {R.shape}")
    sel = stride(F, max(1, int(max_frames)))
    if max_frames == 1:
        sel = np.array([F - 1])

    base = P[0, 0]
    floor = np.array([base[0], base[1], 0.0])
    allp = np.concatenate([P.reshape(-1, 3), path_xyz, floor[None]])
    allp = allp[np.isfinite(allp).all(axis=1)]
    lo, hi = (allp.min(0), allp.max(0)) if allp.size else (np.zeros(3) - 1, np.zeros(3) + 1)
    centre = (lo + hi) / 2
    half = max(float((hi - lo).max()) / 2 * 1.1, 0.05)
    axis_len = 0.22 * half  # tool-frame axes

    fig = _new_figure((5.6, 6.1))
    ax = fig.add_subplot(projection="3d")
    for setlim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setlim(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    fig.suptitle(title or "arm motion", fontsize=10, y=0.985, gid="title")

    # base: a plate at the base frame, a pedestal and a foot plate at z = 0
    rb = 0.12 * half
    rim = _disc(base, rb)
    plate = Poly3DCollection([rim], facecolor="0.55", edgecolor="none", alpha=0.9)
    plate.set_gid("base plate")
    ax.add_collection3d(plate)
    rim = np.concatenate([rim, rim[:1]])
    ax.plot(rim[:, 0], rim[:, 1], rim[:, 2], color="0.25", lw=1.0, gid="base")
    if abs(base[2]) > 1e-9:
        ax.plot(*np.stack([floor, base]).T, color="0.45", lw=6, solid_capstyle="butt", gid="pedestal")
        foot = Poly3DCollection([_disc(floor, 1.4 * rb)], facecolor="0.75", edgecolor="0.4", alpha=0.8)
        ax.add_collection3d(foot)

    if len(path_xyz):
        ax.plot(*path_xyz.T, color="tab:blue", lw=1.0, alpha=0.45, label="tool path", gid="tool path")
    (trace,) = ax.plot([], [], [], color="tab:orange", lw=1.5, label="tool trace", gid="trace")
    (arm,) = ax.plot([], [], [], "-o", color="tab:blue", lw=3, ms=5, mfc="k", label="arm", gid="arm")
    (tool,) = ax.plot([], [], [], "o", color="tab:orange", ms=7, mec="k", gid="tool")
    frame_lines = []
    if R is not None:
        for k, (colour, name) in enumerate(zip(("r", "g", "b"), "xyz")):
            (ln,) = ax.plot([], [], [], color=colour, lw=2.5, label=f"tool {name}", gid=f"tool {name}")
            frame_lines.append(ln)
    handles = [Patch(facecolor="0.55", edgecolor="0.25", label="base")] + [
        h for h in ax.get_lines() if not h.get_label().startswith("_") and h.get_gid() not in ("tool", "pedestal", "base")]
    fig.legend(handles=handles, loc="lower right", fontsize=7, ncol=2, frameon=False)
    stamp = fig.text(0.03, 0.055, "", ha="left", va="bottom", fontsize=9, family="monospace", gid="time")
    if speed is not None:
        fig.text(0.03, 0.02, f"playback: {speed_label(speed)}", ha="left", va="bottom", fontsize=8,
                 gid="speed")
    fig.subplots_adjust(left=0.0, right=0.97, bottom=0.13, top=0.93)

    def draw(k: int) -> None:
        i = int(sel[k])
        pts = P[i]
        arm.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        tr = P[: i + 1, -1]
        trace.set_data_3d(tr[:, 0], tr[:, 1], tr[:, 2])
        tool.set_data_3d(pts[-1:, 0], pts[-1:, 1], pts[-1:, 2])
        for c, ln in enumerate(frame_lines):
            seg = np.stack([pts[-1], pts[-1] + axis_len * R[i][:, c]])
            ln.set_data_3d(seg[:, 0], seg[:, 1], seg[:, 2])
        if tt is not None:
            stamp.set_text(f"t = {tt[i]:.3f} s")

    draw(0)
    moving = (trace, arm, tool, *frame_lines, stamp)
    return ArmAnimation(fig=fig, ax=ax, indices=sel, draw=draw, moving=moving)


def _render_frames(anim: ArmAnimation) -> list[np.ndarray]:
    """Each frame's RGB pixels [H, W, 3] uint8. The still part (axes, panes, base, route, legend) is drawn
    once, with the moving artists empty; each frame restores it and draws only the moving artists on top
    (in a fixed order, not sorted by depth; the view never changes, so the projection stays valid)."""
    fig, canvas = anim.fig, anim.fig.canvas
    lines = [a for a in anim.moving if hasattr(a, "set_data_3d")]
    texts = [a for a in anim.moving if not hasattr(a, "set_data_3d")]
    for ln in lines:
        ln.set_data_3d([], [], [])
    for tx in texts:
        tx.set_text("")
    canvas.draw()
    still = canvas.copy_from_bbox(fig.bbox)
    frames = []
    for k in range(anim.indices.size):
        anim.draw(k)
        canvas.restore_region(still)
        for ln in lines:
            anim.ax.draw_artist(ln)
        for tx in texts:
            fig.draw_artist(tx)
        frames.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    return frames


def animate_arm(path, frames_xyz, tool_path=None, fps: float = 20, max_frames: int = 60,
                title: str = "", t=None, tool_rotations=None, speed: float | None = None) -> Path:
    """GIF of the arm (:func:`build_arm_animation`) at ``fps`` frames per second (the delay is rounded to
    whole centiseconds, the GIF's unit), written atomically to ``path``; returns ``path``. For real-time
    playback take the frames at :func:`gif_frame_times` and ``fps = 1 / delay``."""
    anim = build_arm_animation(frames_xyz, tool_path, max_frames=max_frames, title=title, t=t,
                               tool_rotations=tool_rotations, speed=speed)
    fig = anim.fig
    try:
        frames = _render_frames(anim)
        # one palette for every frame, from the first and the last (the last holds the whole trace): the
        # plot's flat colours, without an adaptive palette per frame (12x faster to encode)
        palette = Image.fromarray(np.concatenate([frames[0], frames[-1]])).quantize(
            colors=256, method=Image.Quantize.MEDIANCUT)
        images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
        buf = io.BytesIO()
        images[0].save(buf, format="GIF", save_all=True, append_images=images[1:],
                       duration=10 * max(1, int(round(100 / fps))), loop=0)
        atomic_write_bytes(Path(path), buf.getvalue())
    finally:
        fig.clear()
    return Path(path)


# --------------------------------------------------------------------------- #
# 7. work cycles
# --------------------------------------------------------------------------- #
def build_cycle_energy(cycle_time, energy, min_cycle_time: float, title: str = "") -> Figure:
    """The energy-cycle-time trade-off: least cycle energy E*(T) (J) against the cycle time T (s), with the
    minimum cycle time marked (no feasible cycle to its left, hatched). ``cycle_time`` [J], ``energy`` [J]."""
    t, e = _f(cycle_time).reshape(-1), _f(energy).reshape(-1)
    if t.shape != e.shape:
        raise ValueError(f"cycle_time {t.shape} and energy {e.shape} must have the same shape")
    fig = _new_figure((8, 4.8))
    ax = fig.add_subplot()
    ax.plot(t, e, color="C0", lw=1.6, gid="E*(T)", label="least energy E*(T)")
    ax.axvline(min_cycle_time, color="k", lw=2.0, gid="min cycle time",
               label=f"minimum cycle time {_fmt(min_cycle_time)} s")
    lo = min(float(t.min()) if t.size else min_cycle_time, min_cycle_time)
    ax.axvspan(lo - 0.05 * max(min_cycle_time, 1e-9), min_cycle_time, facecolor="none", edgecolor="0.5",
               hatch="///", lw=0, label="infeasible")
    ax.set_xlabel("cycle time T (s)")
    ax.set_ylabel("energy (J)")
    ax.set_title(title or "least cycle energy against the cycle time")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    _tight(fig)
    return fig


def plot_cycle_energy(path, cycle_time, energy, min_cycle_time: float, title: str = "") -> Path:
    """:func:`build_cycle_energy`, saved atomically to ``path``."""
    return save_figure(build_cycle_energy(cycle_time, energy, min_cycle_time, title=title), path)


# Energy breakdown bar of power.png: (key of the breakdown, label, colour); the drawn energy goes to these.
POWER_BAR = (("delta_pe", "ΔPE", "C0"), ("friction", "friction", "C1"), ("copper", "copper (R i²)", "C3"),
             ("regenerated", "regenerated", "C2"), ("resistor", "brake resistor", "C7"))
# Without a drive model the power is the mechanical tau . qd: what P < 0 returns has no resistor to go to.
POWER_BAR_RIGID = (("delta_pe", "ΔPE", "C0"), ("returned", "negative work (P < 0)", "C7"))
ROUND_OFF = 1e-9  # a bar below this fraction of the largest one is round-off of a zero (e.g. 3e-16 J): not drawn


def build_power(t, power, breakdown: Mapping[str, float], title: str = "", drives: bool = True) -> Figure:
    """Power (W) against time (s) and the energy breakdown as bars.

    ``t``, ``power`` [N]; ``breakdown``: J, keys of ``trajax.drives.EnergyBreakdown`` (electrical, thesis,
    drawn, returned, delta_pe, friction, copper, regenerated, resistor, ...). ``drives``: the robot has a
    drive model, so ``power`` is the bus power; else it is the mechanical power tau . qd and E_elec is not
    shown. Left: the power, the part drawn shaded, and P < 0 shaded only where it occurs (named after where
    that energy goes: regenerated, burnt in the brake resistor, or negative work). Right: a bar of the energy
    drawn and, beside it, the stack of what it pays for (ΔPE, friction, copper) and what came back, each
    labelled with its value; bars of round-off size (below ROUND_OFF of the largest) are left out.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    p = np.asarray(power, dtype=float).reshape(-1)
    if p.shape != t.shape:
        raise ValueError(f"power {p.shape} must have the shape of t {t.shape}")
    value = lambda key: float(breakdown.get(key, 0.0))
    fig = _new_figure((10, 4.2), layout="constrained")
    ax, bar = fig.subplots(1, 2, gridspec_kw={"width_ratios": [3, 1.2]})
    name = "bus power P" if drives else "mechanical power P = τ·q̇"
    ax.plot(t, p, color="k", lw=1.3, label=name, gid="bus power")
    scale_p = float(np.nanmax(np.abs(p))) if p.size and np.isfinite(p).any() else 0.0
    tiny_p = ROUND_OFF * scale_p
    if np.any(p > tiny_p):
        ax.fill_between(t, p, 0.0, where=p > tiny_p, color="C0", alpha=0.25, lw=0, label="drawn (P > 0)",
                        gid="drawn")
    if np.any(p < -tiny_p):
        if not drives:
            label, colour = "negative work (P < 0)", "C7"
        elif value("regenerated") > ROUND_OFF * max(value("returned"), 1e-300):
            label, colour = "regeneration (P < 0)", "C2"
        else:
            label, colour = "braking, burnt in the brake resistor (P < 0)", "C7"
        ax.fill_between(t, p, 0.0, where=p < -tiny_p, color=colour, alpha=0.45, lw=0, label=label,
                        gid="regeneration" if colour == "C2" else "returned")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("bus power (W)" if drives else "mechanical power (W)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    parts = [(key, label, colour, value(key)) for key, label, colour in (POWER_BAR if drives else POWER_BAR_RIGID)]
    drawn = value("drawn")
    scale = max([abs(drawn)] + [abs(v) for *_, v in parts if np.isfinite(v)] + [0.0])
    if np.isfinite(drawn) and abs(drawn) > ROUND_OFF * scale:
        bar.bar(0, drawn, color="0.35", width=0.6, label=f"drawn {drawn:.3g} J", gid="drawn")
    bottom_pos, bottom_neg = 0.0, 0.0
    for key, label, colour, v in parts:
        if not np.isfinite(v) or abs(v) <= ROUND_OFF * scale:
            continue
        bottom = bottom_pos if v >= 0 else bottom_neg
        bar.bar(1, v, bottom=bottom, color=colour, width=0.6, label=f"{label} {v:.3g} J", gid=key)
        if v >= 0:
            bottom_pos += v
        else:
            bottom_neg += v
    bar.axhline(0.0, color="0.5", lw=0.8)
    bar.set_xticks([0, 1], ["drawn", "where it goes"], fontsize=8)
    bar.set_xlim(-0.6, 1.6)
    bar.set_ylabel("energy (J)")
    th = value("thesis")
    objective = f"thesis objective Σ∫|τ||q̇|dt (eq. 5.2): {th:.4g} J"
    if drives:
        bar.set_title(f"electrical energy at the bus: {value('electrical'):.4g} J\n{objective}", fontsize=8)
    else:
        bar.set_title(f"no drive model (no electrical energy)\n{objective}", fontsize=8)
    bar.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), frameon=False)
    if title:
        fig.suptitle(title, gid="title")
    return fig


def plot_power(path, t, power, breakdown: Mapping[str, float], title: str = "", drives: bool = True) -> Path:
    """:func:`build_power`, saved atomically to ``path``."""
    return save_figure(build_power(t, power, breakdown, title=title, drives=drives), path)
