"""One device, two devices and two processes give bitwise-identical sweeps (and two devices the same GA run); the sharding helper's contract.

Two host devices come from ``trajax.app.devices.configure_host_devices(2)`` (what ``--host-devices 2`` calls) in a
subprocess, before its first JAX computation; two
processes are two ``python -m trajax.run --distributed`` runs on loopback. Both use the tiny sweep of
``conftest`` (the grid of ``test_sweep``) and compare with the same sweep on one device in this process.
"""

from __future__ import annotations

import functools
import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np
import pytest

from trajax.evaluators.direct import batch_summary
from trajax.evaluators.sharding import padded_size, shard_batched

ROOT = Path(__file__).resolve().parents[1]
SUBPROCESS_TIMEOUT_S = 420
DENSE_HALF = 2048  # trajectories per device of the dense-grid kernel's check (tests/test_dense_grid.py's COUNT)
N_SHARED = 201  # samples of the dense-grid and sorted checks: their one-device programs are other tests' too
DIRECT_SAMPLES = 201  # the direct evaluator's check: tests/test_evaluate.py's program (16 trajectories, N_FAST)
SUMMARY_FIELDS = ("energy", "work", "max_torque_ratio", "max_speed_ratio", "max_torque_joint", "feasible", "ok")


def _env(**extra) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def one_device(tmp_path_factory, tiny_sweep):
    folder = tmp_path_factory.mktemp("one_device")
    config = tiny_sweep.write_config(folder)
    tiny_sweep.run_mode(config, folder / "out")
    return config, tiny_sweep.load_npz(folder / "out" / "sweep.npz")


def test_one_device_is_free():
    """One device: fn is called directly on the caller's arrays (no padding, copy or extra compile); inside a
    caller's jit it is fenced by optimisation barriers (the GA's two-device test depends on that)."""
    seen = []

    def f(scale, x):
        seen.append(type(x))
        return x * scale

    g = shard_batched(f, 2.0, devices=[object()])
    x = np.arange(3.0)
    assert np.array_equal(g(x), 2 * x) and seen == [np.ndarray]
    assert g.fn is f and g.replicated == (2.0,)
    h = shard_batched(functools.partial(batch_summary, 1, 2, samples=51), devices=[object()])
    assert h.fn.func is batch_summary and h.fn.keywords == {"samples": 51} and h.replicated == (1, 2)
    jaxpr = str(jax.make_jaxpr(g)(x))
    assert "optimization_barrier" in jaxpr


def test_padded_size():
    assert [padded_size(b, 2) for b in (1, 2, 3, 8, 9)] == [2, 2, 4, 8, 10]
    assert padded_size(5, 1) == 5


_TWO_DEVICES = textwrap.dedent("""
    import sys
    from trajax.app.devices import configure_host_devices
    assert configure_host_devices(2) == 2
    import trajax
    trajax.configure()  # float64, as a user does
    import jax, jax.numpy as jnp, numpy as np
    from trajax.evaluators.sharding import shard_batched
    assert len(jax.local_devices()) == 2, jax.local_devices()
    # padding: 7 -> 8, dropped again; a replicated argument is not a compile-time constant
    f = lambda scale, x, y: (jnp.sin(x) * y * scale, x > 0.5)
    x = jnp.linspace(0.0, 1.0, 7); y = jnp.arange(7.0)
    got = shard_batched(f, jnp.asarray(3.0))(x, y)
    want = f(jnp.asarray(3.0), x, y)
    assert got[0].shape == (7,) and np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
    # spmd=False: each device's block by the one-device program, the same padding and order
    got = shard_batched(f, jnp.asarray(3.0), spmd=False)(x, y)
    assert got[0].shape == (7,) and np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
    # the GA inside its compiled while loop, its population sharded over the two devices
    import json
    from trajax.optimisers.ga import GAConfig
    from trajax.optimisers.trajectory_ga import ga_search
    from trajax.parsers import builtin_robot
    from trajax.joint_path import closed_form_path
    from trajax.route import thesis_route
    res = ga_search(builtin_robot(), closed_form_path(builtin_robot(), thesis_route(3)), jax.random.PRNGKey(7),
                    jnp.asarray(1.0), jnp.asarray(200, jnp.int32), objective="energy", ga_cfg=GAConfig(),
                    samples=101, profile="octic", evaluator="path")
    print("GA " + json.dumps({"index_m": float(res.best_index_m).hex(), "energy": float(res.best_objective).hex(),
                              "generations": int(res.generations),
                              "history": [float(x).hex() for x in res.history_best]}))
    # the dense-grid energy kernel over the two devices, a block-aligned half each (an exhaustive search's chunk)
    from trajax.evaluators.population import make_grid_evaluator
    path3 = closed_form_path(builtin_robot(), thesis_route(3))
    m = 1.6 + 1e-6 * np.arange(2 * DENSE_HALF); tf = np.full(2 * DENSE_HALF, 0.7)
    out = make_grid_evaluator(builtin_robot(), path3, samples=N_SHARED)(jnp.asarray(m), jnp.asarray(tf))
    print("DENSE " + json.dumps({"energy": [float(x).hex() for x in np.asarray(out.energy)],
                                 "feasible": np.asarray(out.feasible).tolist()}))
    # the population evaluator's default on a random population of SORTED_MIN: sorted before it is split
    import hashlib
    import trajax.evaluators.population as population
    from trajax.evaluators.path_tables import SORTED_MIN
    sorts, sort = [], population._sort_by_shape
    population._sort_by_shape = lambda *a, **k: sorts.append(1) or sort(*a, **k)
    rng = np.random.default_rng(3)
    m, tf = rng.uniform(35 / 24, 35 / 16, SORTED_MIN), rng.uniform(0.4, 1.5, SORTED_MIN)
    out = population.make_population_evaluator(builtin_robot(), path3, samples=N_SHARED, evaluator="path")(
        jnp.asarray(m), jnp.asarray(tf))
    assert sorts == [1], sorts
    print("SORTED " + json.dumps({f: hashlib.sha256(np.asarray(getattr(out, f)).tobytes()).hexdigest()
                                  for f in SUMMARY_FIELDS}))
    # the direct evaluator over the two devices (tests/test_evaluate.py's population of 16, N_FAST samples)
    path2 = closed_form_path(builtin_robot(), thesis_route(2))
    rng = np.random.default_rng(11)
    m, tf = rng.uniform(35 / 24, 35 / 16, 16), rng.uniform(0.4, 1.5, 16)
    direct = population.make_population_evaluator(builtin_robot(), path2, samples=DIRECT_SAMPLES,
                                                  evaluator="direct")
    out = direct(jnp.asarray(m), jnp.asarray(tf))  # each device's half by the one-device program
    print("DIRECT " + json.dumps({f: hashlib.sha256(np.asarray(getattr(out, f)).tobytes()).hexdigest()
                                  for f in SUMMARY_FIELDS}))
    out = jax.jit(direct)(jnp.asarray(m), jnp.asarray(tf))  # traced by a caller's program: the vmap, one device
    print("TRACED " + json.dumps({f: hashlib.sha256(np.asarray(getattr(out, f)).tobytes()).hexdigest()
                                  for f in SUMMARY_FIELDS}))
    from trajax.run import main
    sys.exit(main([sys.argv[1], "--out", sys.argv[2]]))
""").replace("DENSE_HALF", str(DENSE_HALF)).replace("DIRECT_SAMPLES", str(DIRECT_SAMPLES)).replace(
    "SUMMARY_FIELDS", repr(SUMMARY_FIELDS)).replace("N_SHARED", str(N_SHARED))


def test_two_devices_bitwise_equal_one_device(one_device, tiny_sweep, tmp_path, direct_summary):
    config, want = one_device
    out = tmp_path / "out2"
    proc = subprocess.run([sys.executable, "-c", _TWO_DEVICES, str(config), str(out)], capture_output=True,
                          text=True, timeout=SUBPROCESS_TIMEOUT_S,
                          env=_env(), cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "cpu x2" in proc.stdout
    got = tiny_sweep.load_npz(out / "sweep.npz")
    for k in tiny_sweep.ARRAYS:
        assert np.array_equal(got[k], want[k]), k
    # the GA on two devices against the same search on one, in this process (tests/test_optimise.py's settings)
    import json

    import jax.numpy as jnp

    from trajax.joint_path import closed_form_path
    from trajax.optimisers.ga import GAConfig
    from trajax.optimisers.trajectory_ga import ga_search
    from trajax.parsers import builtin_robot
    from trajax.route import thesis_route

    two = json.loads(next(line for line in proc.stdout.splitlines() if line.startswith("GA "))[3:])
    robot = builtin_robot()
    one = ga_search(robot, closed_form_path(robot, thesis_route(3)), jax.random.PRNGKey(7), jnp.asarray(1.0),
                    jnp.asarray(200, jnp.int32), objective="energy", ga_cfg=GAConfig(), samples=101,
                    profile="octic", evaluator="path")
    assert two["index_m"] == float(one.best_index_m).hex()
    assert two["energy"] == float(one.best_objective).hex()
    assert two["generations"] == int(one.generations)
    assert two["history"] == [float(x).hex() for x in one.history_best]
    # the dense-grid kernel: each device's half as one call on one device
    from trajax.evaluators.dense_grid import grid_energy
    from trajax.evaluators.path_tables import build_tables

    dense = json.loads(next(line for line in proc.stdout.splitlines() if line.startswith("DENSE "))[6:])
    tables = build_tables(robot, closed_form_path(robot, thesis_route(3)))
    m = jnp.asarray(1.6 + 1e-6 * np.arange(2 * DENSE_HALF))
    halves = [grid_energy(tables, robot, m[k * DENSE_HALF:(k + 1) * DENSE_HALF], jnp.full(DENSE_HALF, 0.7),
                          samples=N_SHARED) for k in range(2)]
    assert dense["energy"] == [float(x).hex() for h in halves for x in np.asarray(h.energy)]
    assert dense["feasible"] == [bool(x) for h in halves for x in np.asarray(h.feasible)]
    # the population sorted before it is split over the two devices (between blocks): the values of the
    # sorted kernel on one device ("auto" at SORTED_MIN), in the caller's order
    import hashlib

    from trajax.evaluators.path_tables import SORTED_MIN, path_summary

    rng = np.random.default_rng(3)
    m, tf = rng.uniform(35 / 24, 35 / 16, SORTED_MIN), rng.uniform(0.4, 1.5, SORTED_MIN)
    want = path_summary(tables, robot, jnp.asarray(m), jnp.asarray(tf), samples=N_SHARED, kernel="auto")
    got = json.loads(next(line for line in proc.stdout.splitlines() if line.startswith("SORTED "))[7:])
    assert got == {f: hashlib.sha256(np.asarray(getattr(want, f)).tobytes()).hexdigest() for f in SUMMARY_FIELDS}
    # the direct evaluator, whose two devices run the one-device program on their halves (XLA's SPMD pipeline
    # would compile it otherwise, trajax.evaluators.sharding): one device's bits, called and traced
    rng = np.random.default_rng(11)
    m, tf = rng.uniform(35 / 24, 35 / 16, 16), rng.uniform(0.4, 1.5, 16)
    path2 = closed_form_path(robot, thesis_route(2))
    one = direct_summary(robot, path2, m, tf, samples=DIRECT_SAMPLES)
    want = {f: hashlib.sha256(np.asarray(getattr(one, f)).tobytes()).hexdigest() for f in SUMMARY_FIELDS}
    got = json.loads(next(line for line in proc.stdout.splitlines() if line.startswith("DIRECT "))[7:])
    assert got == want
    # traced: the vmap (direct.vmapped_summary) on one device, as one device's traced call inlines it
    from trajax.evaluators.population import make_population_evaluator

    direct = make_population_evaluator(robot, path2, samples=DIRECT_SAMPLES, evaluator="direct")
    one = jax.jit(direct)(jnp.asarray(m), jnp.asarray(tf))
    want = {f: hashlib.sha256(np.asarray(getattr(one, f)).tobytes()).hexdigest() for f in SUMMARY_FIELDS}
    got = json.loads(next(line for line in proc.stdout.splitlines() if line.startswith("TRACED "))[7:])
    assert got == want


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_equal_one_process(one_device, tiny_sweep, tmp_path):
    config, want = one_device
    out = tmp_path / "out_mp"
    port = _free_port()
    procs = [subprocess.Popen([sys.executable, "-m", "trajax.run", str(config), "--out", str(out),
                               "--distributed", "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2",
                               "--process-id", str(pid)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=ROOT)
             for pid in (0, 1)]
    logs = []
    try:
        for p in procs:
            stdout, stderr = p.communicate(timeout=SUBPROCESS_TIMEOUT_S)
            logs.append((p.returncode, stdout, stderr))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    for rc, stdout, stderr in logs:
        assert rc == 0, stderr[-3000:]
    assert "process 1/2 wrote flat points [8, 20)" in logs[1][1]
    assert "2 process(es)" in logs[0][1]
    got = tiny_sweep.load_npz(out / "sweep.npz")
    for k in tiny_sweep.ARRAYS:
        assert np.array_equal(got[k], want[k]), k
    assert not (out / ".sweep_chunks").exists()


def test_initialize_after_backend_start_is_a_clear_error():
    """jax.distributed.initialize() must precede the first JAX computation; loading a config is one (its
    arrays), hence the flag is handled before the config loads. Here the backend has started: a one-line ConfigError."""
    from trajax.app.distributed import initialize
    from trajax.app.errors import ConfigError

    import jax

    jax.devices()  # the backend is started (as loading any config does)
    with pytest.raises(ConfigError, match="python -m trajax.run"):
        initialize("127.0.0.1:1", 2, 0)


def test_host_device_count_sources(monkeypatch):
    """--host-devices, else TRAJAX_HOST_DEVICES, else the usable cores; XLA_FLAGS's own count wins over the
    default; a count below 1 or not a number is one line naming its source."""
    from trajax.app.devices import ENV, requested_count, usable_cores

    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.delenv(ENV, raising=False)
    assert requested_count() == usable_cores() >= 1
    assert requested_count(3) == 3
    monkeypatch.setenv(ENV, "2")
    assert requested_count() == 2 and requested_count(1) == 1
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=4")
    assert requested_count() is None and requested_count(2) == 2
    monkeypatch.delenv("XLA_FLAGS")
    for value, source in (("0", ENV), ("two", ENV)):
        monkeypatch.setenv(ENV, value)
        with pytest.raises(ValueError, match=f"^{source} must be a whole number >= 1"):
            requested_count()
    with pytest.raises(ValueError, match="^--host-devices must be"):
        requested_count(0)
