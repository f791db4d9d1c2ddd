"""Figures of a time scaling: the path speed s_dot(s) and acceleration s_ddot(s) of the best timing beside the
octic's (``path_speed.png``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from trajax.app.plots import _new_figure, _tight, save_figure
from trajax.profiles import octic
from trajax.scaling import JerkGridScaling


def build_path_speed(scaling, length: float, octic_point=None, title: str = "", unit: str = "m"):
    """Two panels over the path parameter s: s_dot and s_ddot of ``scaling`` (a GridScaling: s_ddot constant
    per interval, drawn as steps; a JerkGridScaling: s_ddot continuous, drawn through its nodes) and, where ``octic_point`` = (index_m, tf) is given, of that octic. ``unit``:
    the path parameter's ("m" along a Cartesian line, "" for a joint-space line, s in [0, 1])."""
    s = np.asarray(scaling.s)
    sd = np.sqrt(np.asarray(scaling.b))
    fig = _new_figure((7.5, 6))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(s, sd, color="C0", label=f"best timing (T = {float(scaling.duration):.4f} s)")
    if isinstance(scaling, JerkGridScaling):
        ax2.plot(s, np.asarray(scaling.a), color="C0", label="best timing (joint-jerk limits)")
    else:
        ax2.stairs(np.asarray(scaling.acceleration), s, color="C0", label="best timing")
    if octic_point is not None:
        m, tf = octic_point
        u = np.linspace(0.0, 1.0, 1001)
        prof = octic(u, m)
        so = length * np.asarray(prof.sigma)
        ax1.plot(so, length * np.asarray(prof.dsigma) / tf, "--", color="C1",
                 label=f"octic index_m = {m:.4f} (T = {tf:.4f} s)")
        ax2.plot(so, length * np.asarray(prof.ddsigma) / tf**2, "--", color="C1", label="octic")
    u = unit or "1"
    ax1.set_ylabel(f"path speed ds/dt ({u}/s)")
    ax2.set_ylabel(f"path acceleration d²s/dt² ({u}/s²)")
    ax2.set_xlabel(f"path parameter s ({u})" if unit else "path parameter s")
    ax2.axhline(0.0, color="0.6", lw=0.8)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    if title:
        ax1.set_title(title, fontsize=10)
    _tight(fig)
    return fig


def plot_path_speed(path, scaling, length: float, octic_point=None, title: str = "", unit: str = "m") -> Path:
    """:func:`build_path_speed`, saved atomically to ``path``."""
    return save_figure(build_path_speed(scaling, length, octic_point, title, unit), path)
