"""The kinds of run behind ``[objective] kind``: each module exposes ``run(cfg, files, opts) -> result``.

``cfg`` is the validated ``RunConfig`` (every table already checked, so a bad config never reaches a mode),
``files`` the run's ``OutputDir`` (files are staged and moved into the output folder only when the whole run
succeeded), ``opts`` the command line's ``RunOptions``. A result is a typed record with ``to_json()`` (the
content of result.json) and ``writes_result`` (False only for a distributed sweep's worker processes).
"""

from __future__ import annotations

import importlib
import time
from pathlib import Path

from trajax.app.modes.common import InfeasibleMove, RunOptions, base_result
from trajax.app.outputs import OutputDir, write_json
from trajax.app.progress import ACTIVITY, stage


class InfeasibleMoveRun:
    """The result of a search whose move leaves a joint's position limits: no search, ``feasible: false``."""

    writes_result = True

    def __init__(self, cfg, limits: dict):
        self.cfg, self.limits = cfg, limits

    def to_json(self) -> dict:
        return {**base_result(self.cfg), "feasible": False, "position_limits": self.limits,
                "note": self.limits["note"]}

_MODULES = {
    "evaluate": "trajax.app.modes.evaluate",
    "energy": "trajax.app.modes.optimise",
    "time": "trajax.app.modes.optimise",
    "exhaustive": "trajax.app.modes.exhaustive",
    "sweep": "trajax.app.modes.sweep",
    "cycle": "trajax.app.modes.cycle",  # any kind over [[moves]]
    "optimal": "trajax.app.modes.optimal",  # energy or time with profile = "optimal"
}


def get_mode(kind: str):
    """The module implementing ``kind``."""
    return importlib.import_module(_MODULES[kind])


def mode_name(cfg) -> str:
    """Which module runs ``cfg``: "cycle" over [[moves]], "optimal" for profile = "optimal", else the kind."""
    if getattr(cfg, "moves", None):
        return "cycle"
    return "optimal" if cfg.trajectory.profile == "optimal" else cfg.kind


def run(cfg, out: Path, opts: RunOptions | None = None, started: float | None = None):
    """Run ``cfg`` into ``out``: the mode, then result.json (with the whole run's ``wall_s`` since ``started``,
    default now), then every file moved into ``out`` at once. On any failure nothing new is left in ``out``."""
    started = time.perf_counter() if started is None else started
    opts = opts or RunOptions()
    files = OutputDir(out)
    cycle = bool(getattr(cfg, "moves", None))
    stage(f"{cfg.kind}: {cfg.name} on {cfg.robot.name}" + (f", a cycle of {len(cfg.moves)} moves" if cycle else ""))
    try:
        try:
            result = get_mode(mode_name(cfg)).run(cfg, files, opts)
        except InfeasibleMove as exc:  # an answer found before any search: the path leaves a joint's limits
            result = InfeasibleMoveRun(cfg, exc.limits)
            print(f"trajax {cfg.kind}: {cfg.name}: INFEASIBLE: {exc.limits['note']}")
        if getattr(result, "writes_result", True):
            stage(f"writing result.json and moving the files into {out}")
            files.path(OutputDir.RESULT)
            doc = result.to_json()
            wall = time.perf_counter() - started
            doc["wall_s"] = wall
            doc["files"] = list(files.names)
            write_json(files.path(OutputDir.RESULT), doc)
            files.commit()
            ACTIVITY.close()  # the summary's last lines follow
            print(f"  {'wall time':<16}  {wall:.2f} s (whole run: config, compile, search, files"
                  f"{', animation' if opts.animation and 'animation.gif' in files.names else ''})")
            print(f"  {'output':<16}  {out}")
        else:
            files.commit()
    except BaseException:
        files.discard()
        raise
    return result
