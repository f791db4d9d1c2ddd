"""Shared test fixtures: float64 everywhere (the project's default precision), the thesis robot and its three
routes' joint paths and path-dynamics tables built once per session, one padded population shape for the
direct evaluator, the shipped reference values, a public compile counter and the tiny sweep.

Compiled programs are shared across modules because every jitted library entry point (``evaluate_jit``,
``batch_summary``, ``path_summary``, ``tf_min``, ``build_tables``, ``ga_search``) is keyed by its static
arguments and its input shapes: the fixtures below call them with a few fixed shapes (``BATCH`` rows, the
sample counts ``N_REFERENCE`` and ``N_FAST``), so each program compiles once per session, whichever module
needs it first.
"""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path
from typing import Iterator

import jax

import trajax

# As a user does (README): float64 and the library's XLA options, before the first JAX computation. The
# GA pins (tests/data/ga_pins.json) are bit for bit under these options; the command-line subprocesses the
# tests start inherit XLA_FLAGS and call trajax.configure() themselves.
trajax.configure()
# One persistent compilation cache for the whole test run, in a fresh temporary folder (never the user's):
# the pytest workers and the command-line subprocesses the tests start read the programs another one already
# compiled, as a user's second run does. The first process to import this file creates the folder; the
# workers (pytest-xdist) and subprocesses inherit it through the environment. tests/test_cache.py checks the
# cache itself in subprocesses with their own folders.
if not os.environ.get("TRAJAX_TEST_CACHE_DIR"):
    import tempfile

    os.environ["TRAJAX_TEST_CACHE_DIR"] = tempfile.mkdtemp(prefix="trajax-test-cache-")
    _OWN_CACHE = True
else:
    _OWN_CACHE = False
os.environ["TRAJAX_CACHE_DIR"] = os.environ["TRAJAX_TEST_CACHE_DIR"]
# The command-line subprocesses run on one host device, as this process does, so that they reuse its compiled
# (unsharded) programs; tests/test_parallel.py runs the command line on two.
os.environ["TRAJAX_HOST_DEVICES"] = "1"
# No stage lines on stderr (trajax.app.progress) unless a test asks for them: the error tests read stderr's
# one line.
os.environ.setdefault("TRAJAX_PROGRESS_AFTER_S", "inf")
os.environ.pop("TRAJAX_NO_CACHE", None)
from trajax.app.cache import enable_compilation_cache  # noqa: E402

enable_compilation_cache()


def pytest_unconfigure(config):
    """The process that made the test cache folder removes it at the end."""
    if _OWN_CACHE and not hasattr(config, "workerinput"):
        import shutil

        shutil.rmtree(os.environ["TRAJAX_TEST_CACHE_DIR"], ignore_errors=True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

DATA = Path(__file__).resolve().parent / "data"
BATCH = 16  # the one population shape of ``direct_summary`` (a longer batch is cut into chunks of it)
N_REFERENCE = 1001  # the reference values' sample count (values.md)
N_FAST = 201  # sample count of the tests whose property does not depend on the discretisation
ROUTES = (1, 2, 3)


# --------------------------------------------------------------------------------------------------------
# The thesis robot, its routes' joint paths and tables
# --------------------------------------------------------------------------------------------------------

@pytest.fixture(scope="session")
def robot():
    from trajax.parsers import builtin_robot

    return builtin_robot("thesis")


@pytest.fixture(scope="session")
def paths(robot):
    """{route number: closed-form joint path, branch (+1, +1, +1)} for the thesis's three routes."""
    from trajax.joint_path import closed_form_path
    from trajax.route import thesis_route

    return {n: closed_form_path(robot, thesis_route(n)) for n in ROUTES}


@pytest.fixture(scope="session")
def tables(robot, paths):
    """{route number: path-dynamics tables on DEFAULT_GRID nodes}, built once per session."""
    from trajax.evaluators.path_tables import DEFAULT_GRID, build_tables

    return {n: build_tables(robot, paths[n], grid=DEFAULT_GRID) for n in ROUTES}


@pytest.fixture(scope="session")
def path_evaluator(robot, tables):
    """path_evaluator(route, samples=N_FAST, profile="octic") -> PathEvaluator on the shared tables."""
    from trajax.evaluators.path_tables import PathEvaluator

    def make(route: int, samples: int = N_FAST, profile: str = "octic"):
        return PathEvaluator(tables[route], robot, samples, profile)

    return make


EXACT_BITS = 12  # genome grid of the tests' exact optima; the refinement between neighbours does not depend on it
EXACT_CHUNK = 1025  # = the refinement's batch (exact._ZOOM_POINTS), so the scan and the refinement share a shape


@pytest.fixture(scope="session")
def exact_optimum(path_evaluator):
    """exact_optimum(kind, route, tf=1.0) -> ExactResult ("time" or "energy" at tf) at N_FAST samples on
    EXACT_BITS genomes, computed once per session (test_exact checks them, test_polish aims at them)."""
    from trajax.exact import exact_min_energy, exact_min_time

    cache = {}

    def get(kind: str, route: int, tf: float = 1.0):
        key = (kind, route, tf if kind == "energy" else None)
        if key not in cache:
            ev = path_evaluator(route, N_FAST)
            cache[key] = (exact_min_time(ev, bits=EXACT_BITS, chunk=EXACT_CHUNK) if kind == "time"
                          else exact_min_energy(ev, tf, bits=EXACT_BITS, chunk=EXACT_CHUNK))
        return cache[key]

    return get


def _direct_summary(robot, path, shape, tf, samples: int, profile: str = "octic"):
    """``batch_summary`` over any number K of (shape, tf) pairs, in padded chunks of BATCH rows, so that each
    (samples, profile) compiles once per session. Returns a Summary of [K] numpy arrays."""
    from trajax.batching import map_chunks
    from trajax.evaluators.common import Summary
    from trajax.evaluators.direct import batch_summary

    shape = np.atleast_1d(np.asarray(shape, np.float64))
    tf = np.broadcast_to(np.asarray(tf, np.float64), shape.shape).copy()
    fn = lambda m, t: tuple(batch_summary(robot, path, m, t, samples=samples, profile=profile))
    leaves = map_chunks(fn, (shape, tf), BATCH)  # tree_leaves of a tuple: the Summary's field order
    return Summary(*leaves)


@pytest.fixture(scope="session")
def direct_summary():
    """direct_summary(robot, path, shape [K], tf [K] or (), samples, profile="octic") -> Summary of [K]
    numpy arrays, by the direct evaluator (RNEA at every sample) in padded chunks of BATCH rows."""
    return _direct_summary


# --------------------------------------------------------------------------------------------------------
# Reference values shipped in tests/data (copied from the project's shared reference; see data/README.md)
# --------------------------------------------------------------------------------------------------------

def _parse_values_md(text: str) -> dict:
    rows = re.findall(r"^\| (\d): .*?\| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \((\d)\) \| ([\d.]+) \((\d)\) \|$",
                      text, flags=re.M)
    routes = {int(r[0]): dict(index_m=float(r[1]), tf=float(r[2]), energy=float(r[3]), torque=float(r[4]),
                              tj=int(r[5]), speed=float(r[6]), sj=int(r[7])) for r in rows}
    work = re.search(r"signed work .*? = −([\d.]+) J", text)
    starts = dict(re.findall(r"^- route (\d): \(([^)]*)\)$", text, flags=re.M))
    start_q = {int(k): tuple(float(x.replace("−", "-")) for x in v.split(",")) for k, v in starts.items()}
    crossings = re.search(r"twice, near s/L = ([\d.]+) and ([\d.]+)", text)
    theta6 = re.search(r"θ6 runs from about ([\d.]+) to ([\d.]+) rad", text)
    parsed = dict(routes=routes, route1_work=-float(work.group(1)) if work else None, start_q=start_q,
                  route2_crossings=tuple(map(float, crossings.groups())) if crossings else None,
                  route2_theta6=tuple(map(float, theta6.groups())) if theta6 else None)
    return parsed


@pytest.fixture(scope="session")
def reference():
    """The numbers of tests/data/values.md. Missing or unparsable data is an error, never a skip."""
    path = DATA / "values.md"
    ref = _parse_values_md(path.read_text(encoding="utf-8"))  # FileNotFoundError if it is missing
    assert sorted(ref["routes"]) == list(ROUTES) and sorted(ref["start_q"]) == list(ROUTES), \
        f"{path}: the reference table changed layout; parsed {ref}"
    assert all(len(q) == 6 for q in ref["start_q"].values())
    for key in ("route1_work", "route2_crossings", "route2_theta6"):
        assert ref[key] is not None, f"{path}: could not parse {key}"
    return ref


# --------------------------------------------------------------------------------------------------------
# A public compile counter (instead of JAX's private ``_cache_size``)
# --------------------------------------------------------------------------------------------------------

BACKEND_COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"


class CompileCount:
    """Counts XLA backend compilations (every jitted program, in this process) while its context is open."""

    def __init__(self):
        self.count = 0

    def _listener(self, event: str, duration_secs: float, **kwargs) -> None:
        if event == BACKEND_COMPILE_EVENT:
            self.count += 1


@contextlib.contextmanager
def _count_compiles() -> Iterator[CompileCount]:
    counter = CompileCount()
    jax.monitoring.register_event_duration_secs_listener(counter._listener)
    try:
        yield counter
    finally:
        jax.monitoring.unregister_event_duration_listener(counter._listener)


@pytest.fixture(scope="session")
def count_compiles():
    """``with count_compiles() as c: ...; assert c.count == 0``: XLA compilations in the block, counted by
    jax.monitoring's backend-compile event (public API). Make the block's inputs before it opens: creating
    an array from a Python list or a shape-changing jnp call compiles a small program too."""
    return _count_compiles


# --------------------------------------------------------------------------------------------------------
# The tiny sweep (route 1, 51 samples, 5 x 4 = 20 points, chunk 8): shared by the device/process tests
# --------------------------------------------------------------------------------------------------------

TINY_SWEEP = """\
[route]
start = [0.4, 0.0, 0.5]
end = [0.15, 0.0, 0.5]

[trajectory]
samples = 51

[objective]
kind = "sweep"

[sweep]
index_m = {{ start = 1.458333333333333, stop = 2.1875, num = 5 }}
tf = {{ start = {tf0}, stop = 1.5, num = 4 }}
chunk = 8
"""


class TinySweep:
    """Write, run and read the tiny sweep config."""

    ARRAYS = ("index_m", "tf", "energy_J", "torque_ratio", "torque_joint", "speed_ratio", "speed_joint",
              "feasible", "ok", "config", "hash")

    @staticmethod
    def write_config(folder: Path, name: str = "tiny", tf0: float = 0.3) -> Path:
        path = Path(folder) / f"{name}.toml"
        path.write_text(TINY_SWEEP.format(tf0=tf0))
        return path

    @staticmethod
    def load_npz(path: Path) -> dict:
        with np.load(path) as z:
            return {k: z[k] for k in z.files}

    @staticmethod
    def run_mode(config: Path, out: Path, *flags, on_chunk=None) -> dict:
        """Run the sweep in this process (``on_chunk(c)``: called after each chunk); returns result.json."""
        from trajax.app.cli import build_parser
        from trajax.app.config import load_config
        from trajax.app.modes import RunOptions, run

        args = build_parser().parse_args([str(config), "--out", str(out), *flags])
        args.on_chunk = on_chunk
        return run(load_config(config), out, RunOptions.from_args(args)).to_json()


@pytest.fixture(scope="session")
def tiny_sweep():
    return TinySweep


# The modules whose tests take longest (subprocesses, the UR5's numerical IK) run first, so that the two
# workers finish together instead of one waiting on a long test at the end (the order within a module, and so
# its module-scoped fixtures, is kept).
SLOW_FIRST = ("test_cli_urdf.py", "test_parallel.py", "test_cache.py", "test_run.py", "test_bench.py",
              "test_cli_optimise.py", "test_joint_path.py", "test_ga.py")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(SLOW_FIRST)))
