"""trajax.precision: importing trajax leaves its host process alone; ``trajax.configure()`` switches on float64
and the library's XLA options; without x64 the library refuses instead of computing in float32; the private
JAX queries each have a working public fallback."""
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest

import trajax
from trajax import xla_options
from trajax.errors import TrajaxError

ROOT = Path(__file__).resolve().parents[1]

IMPORT_CHILD = r"""
import json, os
import jax
before_env, before_cfg = dict(os.environ), dict(jax.config.values)
import trajax, trajax.ga, trajax.cycle, trajax.run
from trajax.xla_options import backends_started
changed_env = sorted(k for k in set(before_env) | set(os.environ) if before_env.get(k) != os.environ.get(k))
changed_cfg = sorted(k for k in before_cfg if before_cfg[k] != jax.config.values[k])
started = backends_started()
did = trajax.configure()
again = trajax.configure()
print(json.dumps({"env": changed_env, "cfg": changed_cfg, "started": started, "ga": trajax.ga is trajax.optimisers.ga,
                  "did": did, "again": again, "x64": bool(jax.config.jax_enable_x64),
                  "flags": os.environ.get("XLA_FLAGS", "")}))
"""


def _child(code: str, **env_extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", xla_options.ENV_KEEP)}
    env.update(PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu", **env_extra)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_changes_nothing_and_configure_switches_on_what_it_says():
    """In a fresh process: importing trajax (its GA module by its public name, the cycles, the command line)
    changes no environment variable, no jax.config value and starts no backend; ``configure()`` then turns
    on x64 and, on the measured jaxlib, the elemental emitters in XLA_FLAGS; a second call does nothing."""
    got = _child(IMPORT_CHILD)
    assert got["env"] == [] and got["cfg"] == [] and got["started"] is False and got["ga"] is True
    assert got["x64"] is True and got["did"]["x64"] is True and got["again"] == {"x64": False, "xla_flags": False}
    if xla_options._KNOWN:
        assert got["did"]["xla_flags"] is True and got["flags"] == "--xla_cpu_use_fusion_emitters=false"
    else:
        assert got["did"]["xla_flags"] is False and got["flags"] == ""
    kept = _child(IMPORT_CHILD, **{xla_options.ENV_KEEP: "1"})  # the documented opt-out
    assert kept["did"]["xla_flags"] is False and kept["flags"] == ""


@pytest.fixture
def x64_off():
    jax.config.update("jax_enable_x64", False)
    try:
        yield
    finally:
        jax.config.update("jax_enable_x64", True)


def test_without_x64_the_library_refuses_instead_of_computing_in_float32(robot, paths, x64_off):
    """Robot loading, joint-path building and the evaluator factories raise TrajaxError naming the fix."""
    calls = {"builtin_robot": lambda: trajax.builtin_robot(),
             "robot_from_urdf_string": lambda: trajax.robot_from_urdf_string(trajax.robot_to_urdf(robot)),
             "closed_form_path": lambda: trajax.closed_form_path(robot, trajax.thesis_route(1)),
             "joint_line_path": lambda: trajax.joint_line_path(robot, [0.0] * 6, [0.1] * 6),
             "make_population_evaluator": lambda: trajax.make_population_evaluator(robot, paths[1], samples=11),
             "make_path_evaluator": lambda: trajax.make_path_evaluator(robot, paths[1], samples=11),
             "build_tables": lambda: trajax.build_tables(robot, paths[1])}
    for name, call in calls.items():
        with pytest.raises(TrajaxError, match=r"jax_enable_x64 is off: call trajax\.configure\(\)"):
            call()


def test_backend_query_fallback_leaves_xla_flags_alone(monkeypatch):
    """Without JAX's private backend query (another JAX), nobody can tell whether XLA still reads XLA_FLAGS:
    ``use_elemental_by_default`` changes nothing and says so."""
    assert xla_options.backends_started() is True  # this session has computed already
    monkeypatch.setattr(xla_options, "_BACKENDS_STARTED", None)
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.delenv(xla_options.ENV_KEEP, raising=False)
    assert xla_options.backends_started() is None
    assert xla_options.use_elemental_by_default() is False and "XLA_FLAGS" not in os.environ


def test_trace_query_fallback_decides_by_the_arguments(monkeypatch):
    """Without JAX's private trace query, ``tracing`` tells a traced call by the tracers among its arguments."""
    monkeypatch.setattr(xla_options, "_trace_state_clean", None)
    seen = []
    jax.jit(lambda x: seen.append((xla_options.tracing((x,)), xla_options.tracing())) or x)(jnp.ones(2))
    assert seen == [(True, False)]  # no arguments to look at: not traced, as far as it can tell
    assert xla_options.tracing((jnp.ones(2),)) is False


LAPACK_FALLBACK_CHILD = r"""
import sys
import numpy as np
import trajax
trajax.configure()
import jax.numpy as jnp
from trajax import aot

aot._private_lapack_init = lambda: None  # another JAX: only the public fallback is left
if sys.argv[2] == "broken":
    aot._lower_a_solve = lambda: None
aot.set_cache_dir(sys.argv[1])


@aot.persistent_jit
def solve(a, b):
    return jnp.linalg.solve(a, b)


a = jnp.asarray(np.arange(9.0).reshape(3, 3) + 4.0 * np.eye(3))
x = solve(a, jnp.arange(3.0))
print(aot.stats["compiled"], aot.stats["loaded"], np.asarray(x).tobytes().hex())
"""


def test_lapack_fallback_lets_a_stored_lapack_program_run_in_a_new_process(tmp_path):
    """Without JAX's private ``initialize_lapack``, lowering a 1 x 1 solve loads LAPACK before a stored
    program that calls it runs first in a new process (test_cache's LAPACK test, through the fallback)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu")
    run = lambda mode: subprocess.run([sys.executable, "-c", LAPACK_FALLBACK_CHILD, str(tmp_path / "exe"), mode],
                                      env=env, capture_output=True, text=True, timeout=300)
    first, second = run("fallback"), run("fallback")
    assert first.returncode == 0 and second.returncode == 0, (first.stderr[-2000:], second.stderr[-2000:])
    a, b = first.stdout.split(), second.stdout.split()
    assert a[:2] == ["1", "0"] and b[:2] == ["0", "1"] and a[2] == b[2], (a, b)
    broken = run("broken")  # neither way to load LAPACK: the loaded program calls a null routine
    assert broken.returncode != 0
