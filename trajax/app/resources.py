"""The memory a run will need, estimated before anything is compiled, against the memory it may use.

A run whose estimate exceeds its budget is refused (``ConfigError``, exit status 2) with one line naming the
config key that sets the size and the estimate, instead of growing until the kernel kills it (or the host).

The estimate (bytes), from the config alone:

    BASE + samples * ANSWER_BYTES_PER_SAMPLE * answers + in_flight * samples * per_sample[evaluator] + outputs

- ``BASE`` = 0.5 GB: the interpreter, JAX, the compiled programs, the path tables (a few MB; 0.43 GB peak RSS
  measured for a whole run at 201 samples);
- the answer's trajectory (evaluate, energy, time; each move of a cycle): its states, torques and energy
  terms by the direct evaluator, trajectory.csv and the figures, ``ANSWER_BYTES_PER_SAMPLE`` = 2.5 kB a sample
  (measured: 1.55 kB a sample of peak RSS for kind = "evaluate" between 20,001 and 200,001 samples);
- the trajectories evaluated at once (``in_flight``): the GA's population (energy, time; a cycle's GA per
  move), the sweep's effective chunk, the exhaustive search's chunk, a cycle's energy-table chunk; each
  costs ``per_sample[evaluator]`` bytes a sample: 1,600 B for the direct evaluator (RNEA intermediates;
  1.5 kB measured), 128 B for the path evaluator (47 B measured in the GA, population 100, 2,001 to 20,001
  samples: a margin of 2.7x), 16 B for its window kernel over a sweep's sorted chunk (3 B measured: the
  route-1 sweep of 12,000 points at 1,001 samples against 1,200), and 1 kB a trajectory whatever the
  samples for the dense-grid kernel of an exhaustive search;
- the outputs held in memory: a sweep's or an exhaustive search's arrays, 12 numbers a grid point.

The budget: ``$TRAJAX_MEMORY_LIMIT`` when set (bytes, or with a suffix K, M, G, T: ``16G``), else the memory
the operating system reports available (Linux ``MemAvailable``), else ``DEFAULT_LIMIT`` = 16 GB. The estimate
is an engineering bound, not a promise: it errs high, so a run it admits fits with room to spare.
"""

from __future__ import annotations

import os
import re

from trajax.app.errors import ConfigError
from trajax.app.sweep_store import effective_chunk
from trajax.evaluators.population import resolve_evaluator
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN

ENV_LIMIT = "TRAJAX_MEMORY_LIMIT"
DEFAULT_LIMIT = 16 * 10**9
BASE = 5 * 10**8
ANSWER_BYTES_PER_SAMPLE = 2500
PER_SAMPLE = {"direct": 1600, "path": 128}
WINDOW_PER_SAMPLE = 16  # the path evaluator's window kernel over a sorted sweep chunk (3 B measured)
DENSE_POINT_BYTES = 1024  # the dense-grid kernel of an exhaustive search: a few numbers a trajectory
DENSE_CHUNK = 65536  # trajax.evaluators.dense_grid.DENSE_CHUNK_PER_DEVICE (one device)
SEARCH_CHUNK = 4096  # trajax.exact.CHUNK_PER_DEVICE (one device)
GRID_POINT_BYTES = 12 * 8
_UNITS = {"": 1, "K": 10**3, "M": 10**6, "G": 10**9, "T": 10**12}


def _parse_size(text: str) -> int:
    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([KMGT]?)B?\s*", text, flags=re.I)
    if not m:
        raise ConfigError(f"{ENV_LIMIT}: expected a size in bytes (e.g. 8000000000 or 8G), got {text!r}")
    return int(float(m.group(1)) * _UNITS[m.group(2).upper()])


def _available() -> int | None:
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return None


def memory_budget() -> tuple[int, str]:
    """(bytes a run may use, where that number comes from)."""
    text = os.environ.get(ENV_LIMIT, "").strip()
    if text:
        return _parse_size(text), ENV_LIMIT
    avail = _available()
    if avail is not None:
        return avail, "available memory"
    return DEFAULT_LIMIT, "default limit"


def estimate(cfg) -> tuple[int, str]:
    """(estimated peak bytes of ``cfg``'s run, the config key whose size dominates it)."""
    traj = cfg.trajectory
    samples = traj.samples
    kind = cfg.kind
    # a cycle evaluates its moves on their stacked path tables (trajax.cycle), whatever [trajectory] evaluator
    evaluator = "path" if cfg.moves else resolve_evaluator(traj.evaluator, kind)
    per = PER_SAMPLE[evaluator]
    moves = len(cfg.moves) if cfg.moves else 1
    terms = {"trajectory.samples": samples * ANSWER_BYTES_PER_SAMPLE * moves}
    if kind in ("energy", "time") and cfg.ga is not None:
        ga = cfg.ga.config
        terms["ga.population"] = ga.population * moves * samples * per
        # the GA state's per-generation history (best, mean ...: a few [max_generations] float64 arrays)
        terms["ga.max_generations"] = ga.max_generations * moves * 64
        if kind == "time" and not cfg.moves:  # GA + bisection as one program: a history row per step
            terms["objective.max_steps"] = cfg.objective.max_steps * (ga.max_generations + 16) * 64
    if cfg.moves:
        cyc = cfg.cycle  # None for profile = "optimal": no octic energy tables
        if cyc is None:
            pass
        elif kind == "sweep" or (kind == "energy" and cyc.method == "exact"):  # the exact split's energy tables
            chunk = min(16384, (cyc.t_steps + 1) * cyc.index_m_num)  # trajax.cycle.cycle_energy_tables
            key = "sweep.t_steps" if kind == "sweep" else "objective.t_steps"  # where the cycle's grid is given
            terms[key] = chunk * samples * per + moves * (cyc.t_steps + 1) * cyc.index_m_num * 8
    elif kind == "sweep":
        spec = cfg.objective
        chunk = effective_chunk(spec.chunk, spec.n_points, samples, evaluator)
        terms["sweep.chunk"] = chunk * samples * (per if evaluator == "direct" else WINDOW_PER_SAMPLE)
        terms["sweep.index_m"] = spec.n_points * GRID_POINT_BYTES
    elif kind == "exhaustive":
        spec = cfg.objective
        n_points = int((INDEX_M_MAX - INDEX_M_MIN) / spec.step) + 1
        dense = evaluator == "path" and not cfg.robot.has_drives and traj.profile == "octic"
        chunk = min(spec.chunk or (DENSE_CHUNK if dense else SEARCH_CHUNK), n_points)
        terms["objective.chunk"] = chunk * (DENSE_POINT_BYTES if dense else samples * per)
        terms["objective.step"] = n_points * GRID_POINT_BYTES
    total = BASE + sum(terms.values())
    return total, max(terms, key=terms.get)


def _gb(n: int) -> str:
    return f"{n / 1e9:.3g} GB"


def check_memory(cfg) -> int:
    """Refuse (ConfigError) a run whose estimate exceeds the budget; returns the estimate (bytes)."""
    need, key = estimate(cfg)
    budget, source = memory_budget()
    if need > budget:
        raise ConfigError(f"{key}: the run needs about {_gb(need)} of memory, more than the {_gb(budget)} of "
                          f"{source} (reduce {key}, or set {ENV_LIMIT} if the estimate is too cautious)")
    return need
