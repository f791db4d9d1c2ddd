"""trajax.app.cache: the persistent compilation cache writes on a first run and is read on a second.

Each run is a fresh Python process (the cache is configured once per process, before its first compile).
The child counts JAX's cache-hit and cache-miss events through the public ``jax.monitoring`` listener API.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from trajax.app import cache

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys
import jax, jax.numpy as jnp, jax.monitoring
from trajax.app.cache import enable_compilation_cache

events = {"hits": 0, "misses": 0}
def listen(name, **kw):
    if name == "/jax/compilation_cache/cache_hits":
        events["hits"] += 1
    elif name == "/jax/compilation_cache/cache_misses":
        events["misses"] += 1
jax.monitoring.register_event_listener(listen)

folder = enable_compilation_cache()

@jax.jit
def f(x):
    return jnp.sin(x) * 2.0 + x ** 3   # a distinct program, tiny: compiles in milliseconds

value = float(f(jnp.arange(5.0)).sum())
print(json.dumps({"folder": None if folder is None else str(folder), "value": value, **events}))
"""


def _run(env_extra: dict, tmp_path: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in (cache.ENV_DIR, cache.ENV_OFF, "JAX_COMPILATION_CACHE_DIR")}
    env.update(PYTHONPATH=str(ROOT), XDG_CACHE_HOME=str(tmp_path / "xdg"), JAX_PLATFORMS="cpu", **env_extra)
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.is_file()) if folder.exists() else []


def test_second_process_reads_what_the_first_wrote(tmp_path):
    folder = tmp_path / "jaxcache"
    first = _run({cache.ENV_DIR: str(folder)}, tmp_path)
    assert first["folder"] == str(folder.resolve())
    written = _files(folder)
    assert written, "the first run wrote no cache entries"
    assert first["misses"] >= 1 and first["hits"] == 0

    second = _run({cache.ENV_DIR: str(folder)}, tmp_path)
    assert second["hits"] >= 1, "the second run did not read the cache"
    assert second["misses"] == 0
    assert _files(folder) == written, "the second run compiled and wrote again"
    assert second["value"] == first["value"]
    assert not (tmp_path / "xdg").exists(), "TRAJAX_CACHE_DIR must override XDG_CACHE_HOME"


def test_no_cache_env_spellings(monkeypatch):
    for value in ("1", "true", "YES", " on "):
        monkeypatch.setenv(cache.ENV_OFF, value)
        assert cache.cache_disabled_by_env(), value
    for value in ("", "0", "no", "off"):
        monkeypatch.setenv(cache.ENV_OFF, value)
        assert not cache.cache_disabled_by_env(), value


def test_no_cache_env_writes_nothing(tmp_path):
    """One subprocess (the spellings: test_no_cache_env_spellings)."""
    folder = tmp_path / "jaxcache"
    res = _run({cache.ENV_DIR: str(folder), cache.ENV_OFF: "YES"}, tmp_path)
    assert res["folder"] is None
    assert res["hits"] == 0
    assert not folder.exists() and not (tmp_path / "xdg").exists()


def test_default_folder_is_under_xdg_cache_home(tmp_path):
    res = _run({}, tmp_path)
    expected = (tmp_path / "xdg" / "trajax" / "jax").resolve()
    assert res["folder"] == str(expected)
    assert _files(expected)


def test_folder_resolution(monkeypatch, tmp_path):
    monkeypatch.delenv(cache.ENV_DIR, raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    assert cache.cache_dir() == tmp_path / ".cache" / "trajax" / "jax"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert cache.cache_dir() == tmp_path / "x" / "trajax" / "jax"
    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path / "mine"))
    assert cache.cache_dir() == tmp_path / "mine"


def test_disabled_argument_changes_nothing(monkeypatch, tmp_path):
    import jax
    before = jax.config.jax_compilation_cache_dir
    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path / "c"))
    assert cache.enable_compilation_cache(disabled=True) is None
    assert jax.config.jax_compilation_cache_dir == before
    assert not (tmp_path / "c").exists()


# ----------------------------------------------------------------------------------------------------------
# trajax.aot: whole compiled programs keyed before tracing (the executables subfolder)
# ----------------------------------------------------------------------------------------------------------

TINY = """
[robot]
model = "thesis"
[route]
kind = "joint"
q_start_deg = [0.0, -30.0, 20.0, 0.0, 40.0, 0.0]
q_end_deg = [40.0, -10.0, 50.0, 20.0, 60.0, 30.0]
[trajectory]
samples = 51
index_m = 1.8
tf = 1.0
[objective]
kind = "evaluate"
"""
TIMINGS = ("wall_s", "search_s")  # evaluate mode's timings: the only keys that differ between runs


def _cli(cfg: Path, out: Path, env_extra: dict, tmp_path: Path) -> str:
    env = {k: v for k, v in os.environ.items() if k not in (cache.ENV_DIR, cache.ENV_OFF, "JAX_COMPILATION_CACHE_DIR")}
    env.update(PYTHONPATH=str(ROOT), XDG_CACHE_HOME=str(tmp_path / "xdg"), JAX_PLATFORMS="cpu", **env_extra)
    proc = subprocess.run([sys.executable, "-m", "trajax.run", str(cfg), "--no-animation", "--no-viewer", "--out",
                           str(out)],
                          env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stderr


def _answer(out: Path) -> tuple[bytes, dict]:
    doc = json.loads((out / "result.json").read_text())
    for key in TIMINGS:
        doc.pop(key)
    return (out / "trajectory.csv").read_bytes(), doc


def _snapshot(folder: Path) -> dict:
    return {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in _files(folder)}


def test_warm_and_cold_runs_are_bit_identical(tmp_path):
    """The same config run twice with a fresh cache folder (cold: compiles and stores every program; warm:
    loads them, writing nothing): trajectory.csv and result.json (but for its timings) byte for byte the
    same. A joint-space move: no IK in the programs, the cheapest to compile. (That a stored program computes
    plain jit's bits: test_executable_key_separates_what_changes_the_program and the two-device test below;
    that --no-cache writes nothing: test_no_cache_env_writes_nothing.)"""
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    folder = tmp_path / "jaxcache"
    _cli(cfg, tmp_path / "cold", {cache.ENV_DIR: str(folder)}, tmp_path)
    names = {p.name.split("-")[0] for p in _files(folder / cache.EXECUTABLES)}
    assert {"sample_path", "states_at", "evaluate_dynamics", "trajectory_breakdown"} <= names, names
    written = _snapshot(folder)
    _cli(cfg, tmp_path / "warm", {cache.ENV_DIR: str(folder)}, tmp_path)
    assert _snapshot(folder) == written, "the warm run compiled and wrote again"
    cold, warm = (_answer(tmp_path / d) for d in ("cold", "warm"))
    assert warm == cold


@pytest.fixture
def aot_folder(tmp_path):
    """trajax.aot on in a fresh folder for one test (the session's folder restored afterwards)."""
    from trajax import aot

    before = aot.cache_dir()
    aot.set_cache_dir(tmp_path / "exe")
    aot.stats.clear()
    yield tmp_path / "exe"
    aot.set_cache_dir(before)


def _tiny_fn():
    """A fresh persistent_jit function (its programs compile in milliseconds)."""
    import jax.numpy as jnp

    from trajax.aot import persistent_jit

    @persistent_jit(static_argnames=("k",))
    def f(x, y, *, k=2):
        return jnp.sin(x) * k + y ** 3

    return f


def _bits(a) -> bytes:
    return np.asarray(a).tobytes()


def test_executable_key_separates_what_changes_the_program(aot_folder):
    """A new static value, shape, dtype, weak type or jax.config value stores a program of its own; the same
    arguments again reuse it; every result is the plain jit's, bit for bit."""
    import jax
    import jax.numpy as jnp

    from trajax import aot

    f = _tiny_fn()
    x = jnp.linspace(0.0, 1.0, 5)
    variants = [((x, 1.0), {"k": 2}), ((x, 1.0), {"k": 3}), ((x, jnp.asarray(1.0)), {"k": 2}),
                ((x[:4], 1.0), {"k": 2}), ((x.astype(jnp.float32), 1.0), {"k": 2}), ((x, 1), {"k": 2})]
    for i, (args, kw) in enumerate(variants, 1):
        assert _bits(f(*args, **kw)) == _bits(f._jit(*args, **kw))
        assert len(_files(aot_folder)) == i, f"variant {i} did not store a program of its own"
    for args, kw in variants:  # the same arguments again: this process's programs, nothing new
        f(*args, **kw)
    assert len(_files(aot_folder)) == len(variants) and aot.stats["compiled"] == len(variants)
    assert aot.stats["memory"] == len(variants)
    with jax.default_matmul_precision("highest"):
        f(x, 1.0, k=2)
    assert len(_files(aot_folder)) == len(variants) + 1


def test_a_new_process_loads_what_one_stored(aot_folder):
    """A second function object of the same name and source (a new process, as far as trajax.aot can tell)
    loads the stored program instead of compiling, and gives the same bits."""
    import jax.numpy as jnp

    from trajax import aot

    x = jnp.linspace(-1.0, 2.0, 7)
    first = _tiny_fn()(x, 0.5, k=3)
    assert aot.stats["compiled"] == 1 and aot.stats["loaded"] == 0
    again = _tiny_fn()(x, 0.5, k=3)
    assert aot.stats["compiled"] == 1 and aot.stats["loaded"] == 1
    assert _bits(again) == _bits(first)


def test_what_cannot_be_keyed_takes_the_plain_jit_path(aot_folder):
    """A callable static argument, a static argument passed by position and a call inside another jit run
    the plain jit path: nothing stored, the right answer; a wrapper or a closure, whose name and code the key
    could not tell apart from another's, is refused."""
    import functools

    import jax
    import jax.numpy as jnp

    from trajax import aot
    from trajax.aot import persistent_jit

    @persistent_jit(static_argnames=("g",))
    def apply(x, g):
        return g(x) + 1.0

    x = jnp.arange(3.0)
    assert _bits(apply(x, g=jnp.cos)) == _bits(jnp.cos(x) + 1.0)  # a callable: not keyable
    assert _bits(apply(x, jnp.cos)) == _bits(jnp.cos(x) + 1.0)  # static by position
    f = _tiny_fn()
    inner = jax.jit(functools.partial(f, k=2))(x, 1.0)  # tracers inside another jit
    assert _bits(inner) == _bits(f._jit(x, 1.0, k=2))
    assert _files(aot_folder) == [] and aot.stats["uncacheable"] >= 2
    for wrapper in (functools.partial(jnp.sin), jax.jacfwd(jnp.sin)):  # names and code not their own
        with pytest.raises(TypeError, match="not a plain function"):
            persistent_jit(wrapper)
    scaled = lambda k: (lambda v: v * k)  # two closures of one code: the key could not tell them apart
    with pytest.raises(TypeError, match="closure"):
        persistent_jit(scaled(2.0))


def test_a_traced_call_with_closed_over_arguments_runs_in_the_callers_program(aot_folder):
    """A function with compiler options called inside another jit, eval_shape or vmap with concrete
    arguments it closes over (no tracer among them) is part of the caller's program: the plain nested jit,
    with the cache folder and without it (JAX takes compiler options at the top level only: before, this
    raised), nothing stored, and the top-level call's values to rounding."""
    import jax
    import jax.numpy as jnp

    from trajax import aot
    from trajax.aot import persistent_jit
    from trajax.xla_options import ELEMENTAL, tracing

    @persistent_jit(static_argnames=("k",), compiler_options=ELEMENTAL or {"xla_llvm_disable_expensive_passes": True})
    def f(x, y, *, k=2):
        return jnp.sin(x) * k + y ** 3

    x = jnp.linspace(0.0, 1.0, 5)
    assert not tracing() and tracing(jnp.zeros(1)) is False
    for folder in (aot_folder, None):
        aot.set_cache_dir(folder)
        inside = jax.jit(lambda: f(x, 0.5, k=3))()
        np.testing.assert_allclose(inside, jnp.sin(x) * 3 + 0.125, rtol=1e-15, atol=1e-15)
        assert jax.eval_shape(lambda: f(x, 0.5, k=3)).shape == (5,)
        np.testing.assert_allclose(jax.vmap(lambda y: f(x, y))(jnp.ones(2)), jnp.stack([jnp.sin(x) * 2 + 1] * 2),
                                   rtol=1e-15, atol=1e-15)
        seen = []
        jax.jit(lambda: seen.append(tracing()) or x)()
        assert seen == [True]
    assert _files(aot_folder) == [] and aot.stats["compiled"] == 0 and aot.stats["uncacheable"] >= 3


LAPACK_CHILD = r"""
import sys
import numpy as np
import trajax

trajax.configure()  # float64, as a user does
import jax.numpy as jnp
from trajax import aot

aot.set_cache_dir(sys.argv[1])


@aot.persistent_jit
def solve(a, b):
    return jnp.linalg.solve(a, b), jnp.linalg.svd(a, compute_uv=False)


a = jnp.asarray(np.arange(9.0).reshape(3, 3) + 4.0 * np.eye(3))
x, s = solve(a, jnp.arange(3.0))
print(aot.stats["compiled"], aot.stats["loaded"], np.asarray(x).tobytes().hex(), np.asarray(s).tobytes().hex())
"""


def test_a_stored_program_with_lapack_calls_runs_first_in_a_new_process(tmp_path):
    """A program whose linear algebra is LAPACK's (solve, svd), stored by one process and loaded and run by a
    new one before it has lowered anything (JAX loads the LAPACK routines when it first lowers such an
    operation: without ``trajax.aot``'s preparation the second process called a null routine and died of a
    segmentation fault); the same bits as the process that compiled it, and numpy's solve to rounding."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu")
    runs = [subprocess.run([sys.executable, "-c", LAPACK_CHILD, str(tmp_path / "exe")], env=env,
                           capture_output=True, text=True, timeout=300) for _ in range(2)]
    for run in runs:
        assert run.returncode == 0, (run.returncode, run.stderr[-2000:])
    first, second = (run.stdout.split() for run in runs)
    assert first[:2] == ["1", "0"] and second[:2] == ["0", "1"], (first, second)
    assert second[2:] == first[2:]
    a = np.arange(9.0).reshape(3, 3) + 4.0 * np.eye(3)
    np.testing.assert_allclose(np.frombuffer(bytes.fromhex(first[2])), np.linalg.solve(a, np.arange(3.0)),
                               rtol=1e-14)


def test_a_damaged_entry_falls_back_and_is_rewritten(aot_folder, caplog):
    """A cache is an optimisation: an entry that fails its check is a miss (the program is compiled again and
    stored whole), with one warning on the library's logger (it prints nothing itself)."""
    import jax.numpy as jnp

    from trajax import aot

    x = jnp.linspace(0.0, 3.0, 6)
    want = _bits(_tiny_fn()(x, 2.0, k=2))
    (entry,) = _files(aot_folder)
    entry.write_bytes(b"not an executable")
    with caplog.at_level("WARNING", logger="trajax.aot"):
        assert _bits(_tiny_fn()(x, 2.0, k=2)) == want
    assert aot.stats["corrupt"] == 1 and aot.stats["compiled"] == 2
    assert [r.levelname for r in caplog.records] == ["WARNING"] and entry.name in caplog.records[0].getMessage()
    assert _bits(_tiny_fn()(x, 2.0, k=2)) == want and aot.stats["loaded"] == 1  # rewritten whole


def test_a_sealed_entry_reads_back_only_whole_and_under_its_own_key():
    """``unseal`` gives the payload back only when nothing changed: a flipped bit anywhere (magic, key,
    checksum, payload), a truncated or emptied entry, or an entry sealed under another key is None."""
    from trajax.aot import seal, unseal

    key, other = "ab" * 32, "cd" * 32
    payload = bytes(range(256)) * 40
    data = seal(key, payload)
    assert unseal(data, key) == payload and unseal(seal(key, b""), key) == b""
    assert unseal(data, other) is None and unseal(seal(other, payload), key) is None
    for i in [0, 5, 12, 13, 40, 76, 77, 100, 108, 109, len(data) // 2, len(data) - 1]:
        for bit in (0x01, 0x80):
            flipped = bytearray(data)
            flipped[i] ^= bit
            assert unseal(bytes(flipped), key) is None, (i, bit)
    for cut in (0, 1, 108, 109, len(data) - 1):
        assert unseal(data[:cut], key) is None, cut
    assert unseal(data + b"\0", key) is None


ENERGY_201 = """
[robot]
model = "thesis"
[route]
start = [0.4, 0.0, 0.5]
end = [0.15, 0.0, 0.5]
[trajectory]
samples = 201
tf = 1.0
[objective]
kind = "energy"
best_timing = false
[ga]
population = 20
max_generations = 5
[polish]
steps = 2
"""


def _flip_bits(folder: Path, every: int = 1000) -> dict:
    """Flip one bit per ``every`` bytes of every cache entry under ``folder``; {kind: entries damaged}."""
    kinds: dict = {}
    for p in _files(folder):
        kind = p.suffix if p.suffix in (".jaxval", ".jaxexe") else "jax" if p.name.endswith("-cache") else None
        if kind is None:
            continue
        b = bytearray(p.read_bytes())
        for i in range(every // 2, len(b), every):
            b[i] ^= 0x10
        p.write_bytes(bytes(b))
        kinds[kind] = kinds.get(kind, 0) + 1
    return kinds


def test_bit_flips_in_every_kind_of_entry_give_the_no_cache_answer(tmp_path):
    """Route 1, 201 samples, kind = "energy": one bit flipped per 1,000 bytes of every entry (the stored path
    tables, the executables, JAX's own entries), then the same config again with that cache: exit 0 with the
    bytes of ``--no-cache`` (trajectory.csv, result.json but for its timings), one warning line per damaged
    entry of trajax's and the entries rewritten whole (a third run reads them without a warning)."""
    cfg = tmp_path / "e.toml"
    cfg.write_text(ENERGY_201)
    folder = tmp_path / "jaxcache"
    env = {cache.ENV_DIR: str(folder)}
    _cli(cfg, tmp_path / "nocache", {cache.ENV_OFF: "1"}, tmp_path)
    _cli(cfg, tmp_path / "cold", env, tmp_path)
    kinds = _flip_bits(folder)
    assert kinds.get(".jaxval", 0) >= 1 and kinds.get(".jaxexe", 0) >= 5 and kinds.get("jax", 0) >= 1, kinds
    stderr = _cli(cfg, tmp_path / "damaged", env, tmp_path)
    damaged = [ln for ln in stderr.splitlines() if "failed its integrity check" in ln]
    assert len(damaged) >= kinds[".jaxval"] + 5 and all(ln.startswith("trajax: warning: ") for ln in damaged)
    assert any(".jaxval" in ln for ln in damaged) and "Traceback" not in stderr
    want = _energy_answer(tmp_path / "nocache")
    assert _energy_answer(tmp_path / "damaged") == want
    assert "integrity" not in _cli(cfg, tmp_path / "again", env, tmp_path)
    assert _energy_answer(tmp_path / "again") == want


def _energy_answer(out: Path) -> tuple[bytes, dict]:
    doc = json.loads((out / "result.json").read_text())
    for key in ("wall_s", "search_s", "compile_s"):
        doc.pop(key, None)
    doc["polish"].pop("wall_s", None)
    return (out / "trajectory.csv").read_bytes(), doc


def test_a_claimed_entry_is_waited_for_and_a_stale_claim_taken_over(aot_folder, tmp_path, monkeypatch):
    """Two processes missing one entry compile it once: while another live process holds the entry's claim,
    a caller waits and loads what it stores; a claim whose process is gone is taken over (compiled here)."""
    import platform
    import shutil
    import threading
    import time

    import jax.numpy as jnp

    from trajax import aot

    monkeypatch.setattr(aot, "CLAIM_WAIT_S", 10.0)  # a claim not taken over would be waited out, then kept
    x = jnp.linspace(0.0, 1.0, 5)
    aot.set_cache_dir(tmp_path / "other")  # the entry, as the other process would store it
    want = _bits(_tiny_fn()(x, 1.0, k=2))
    (stored,) = _files(tmp_path / "other")
    entry = aot_folder / stored.relative_to(tmp_path / "other")
    lock = aot_folder / ".locks" / (entry.name + ".lock")
    lock.parent.mkdir(parents=True)
    lock.write_text(f"{platform.node()} {os.getpid()}")  # a live process's claim

    def other_process_finishes():
        time.sleep(0.5)
        entry.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(stored, entry.with_suffix(".tmp"))
        os.replace(entry.with_suffix(".tmp"), entry)
        lock.unlink()

    aot.set_cache_dir(aot_folder)
    aot.stats.clear()
    worker = threading.Thread(target=other_process_finishes)
    worker.start()
    got = _bits(_tiny_fn()(x, 1.0, k=2))
    worker.join()
    assert got == want and aot.stats["loaded"] == 1 and aot.stats["compiled"] == 0
    # a claim left by a process that has exited: not waited for
    entry.unlink()
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    lock.write_text(f"{platform.node()} {gone.pid}")
    assert _bits(_tiny_fn()(x, 1.0, k=2)) == want
    assert aot.stats["compiled"] == 1 and entry.exists() and not lock.exists()  # taken over and released


TWO_DEVICES = r"""
import json, sys
import jax, jax.numpy as jnp, numpy as np
from jax.sharding import NamedSharding, PartitionSpec
import trajax
from trajax import aot

trajax.configure()

aot.set_cache_dir(sys.argv[1])

@aot.persistent_jit
def f(x):
    return jnp.sin(x) * 2.0 + x ** 3

x = jnp.linspace(0.0, 1.0, 8)
split = jax.device_put(x, NamedSharding(jax.make_mesh((2,), ("d",)), PartitionSpec("d")))
bits = lambda a: np.asarray(a).tobytes().hex()
print(json.dumps({"one": bits(f(x)), "two": bits(f(split)), "plain": bits(f._jit(x)),
                  "plain_two": bits(f._jit(split)), "stats": dict(aot.stats)}))
"""


def test_two_devices_load_one_and_two_device_programs(tmp_path):
    """With two devices, a one-device program and a program over both are stored and loaded on the devices
    they were compiled for, with the plain jit's bits."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu",
           "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    runs = []
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", TWO_DEVICES, str(tmp_path / "exe")], env=env,
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    first, second = runs
    assert first["stats"].get("compiled") == 2 and second["stats"].get("loaded") == 2
    assert "fallback" not in second["stats"] and "compiled" not in second["stats"]
    for r in runs:
        assert r["one"] == r["plain"] and r["two"] == r["plain_two"]
    assert second["one"] == first["one"] and second["two"] == first["two"]


def test_compiles_in_two_threads_share_one_period_without_jax_cache():
    """``_without_jax_cache`` from two threads whose periods overlap (A enters, B enters, A leaves, B leaves):
    JAX's cache stays off until the last one leaves, and then the setting from before is restored (each
    thread restoring what it found would turn it on while B compiles, and then leave it off)."""
    import threading

    import jax

    from trajax import aot

    key = "jax_enable_compilation_cache"
    before = jax.config.values[key]
    seen = {}
    a_in, b_in, a_out = threading.Event(), threading.Event(), threading.Event()

    def thread_a():
        with aot._without_jax_cache():
            a_in.set()
            b_in.wait(10)
        a_out.set()

    def thread_b():
        a_in.wait(10)
        with aot._without_jax_cache():
            b_in.set()
            a_out.wait(10)
            seen["after_a_left"] = jax.config.values[key]

    jax.config.update(key, True)
    try:
        threads = [threading.Thread(target=thread_a), threading.Thread(target=thread_b)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(20)
        assert a_out.is_set() and "after_a_left" in seen
        assert seen["after_a_left"] is False and jax.config.values[key] is True
    finally:
        jax.config.update(key, before)


def test_path_tables_are_read_back_bit_for_bit_and_keyed_by_value(aot_folder):
    """``build_tables`` under ``persistent_value``: a second call reads the stored tables (the same bits,
    dtypes and placement as computed); another mass, another route or a traced call computes anew; so does
    another tree structure with the same leaves (a small function: the IK branch, static in a path, is part
    of that structure, and a new branch would compile new table programs)."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    from trajax import aot
    from trajax.evaluators.path_tables import build_tables
    from trajax.joint_path import closed_form_path
    from trajax.parsers import builtin_robot
    from trajax.route import thesis_route

    robot = builtin_robot()
    path = closed_form_path(robot, thesis_route(1))
    first = build_tables(robot, path, grid=65)
    assert aot.stats["values_loaded"] == 0 and len(list(aot_folder.rglob("*.jaxval"))) == 1
    again = build_tables(robot, path, grid=65)
    assert aot.stats["values_loaded"] == 1
    assert jax.tree_util.tree_structure(again) == jax.tree_util.tree_structure(first)
    for a, b in zip(jax.tree_util.tree_leaves(first), jax.tree_util.tree_leaves(again)):
        assert (a.dtype, a.shape, a.weak_type, a.committed, a.sharding) == (b.dtype, b.shape, b.weak_type,
                                                                          b.committed, b.sharding)
        assert np.asarray(a).tobytes() == np.asarray(b).tobytes()
    heavier = dataclasses.replace(robot, mass=robot.mass.at[2].multiply(1.0 + 1e-15))
    build_tables(heavier, closed_form_path(heavier, thesis_route(1)), grid=65)
    build_tables(robot, closed_form_path(robot, thesis_route(2)), grid=65)
    jax.make_jaxpr(lambda r: build_tables(r, path, grid=65).coeffs)(robot)
    assert aot.stats["values_loaded"] == 1 and len(list(aot_folder.rglob("*.jaxval"))) == 3
    assert not np.array_equal(np.asarray(first.nodes), np.asarray(build_tables(heavier, closed_form_path(
        heavier, thesis_route(1)), grid=65).nodes)) and aot.stats["values_loaded"] == 2

    @aot.persistent_value
    def doubled(tree):
        return jax.tree_util.tree_map(lambda a: 2 * a, tree)

    one = jnp.ones(3)
    assert list(doubled({"a": one})) == ["a"] and list(doubled({"b": one})) == ["b"]
    assert aot.stats["values_loaded"] == 2 and list(doubled({"b": one})) == ["b"]
    assert aot.stats["values_loaded"] == 3
