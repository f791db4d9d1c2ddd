"""Whole compiled programs on disk, found before tracing: ``persistent_jit`` is ``jax.jit`` whose compiled
executable a later process loads without tracing or lowering the function again (warm starts).

JAX's persistent compilation cache (``jax_compilation_cache_dir``) saves XLA's compile, but a process still
traces the Python function and lowers it to find the cache entry: for the nested derivatives of the path
tables and the GA that is seconds per run. ``persistent_jit`` keys a program by what it is made of, known
before tracing, and stores the executable (``jax.experimental.serialize_executable``) under that key:

- the function (module, qualified name and its compiled code) and the source of every module of the
  ``trajax`` library (all of ``trajax/**.py`` except the application, ``trajax/app``);
- the arguments: the pytree structure (node types and their static data), each leaf's shape, dtype, weak
  type, sharding and whether it is committed to a device; the static arguments' values;
- the platform: jax, jaxlib, numpy, ml_dtypes and Python versions, the backend and its version, the devices
  (kind, id, process), the CPU (model and feature flags), ``XLA_FLAGS`` and every ``jax.config`` value (x64,
  matmul precision, ...).

Anything it cannot key exactly runs the plain ``jax.jit`` path instead: a tracer among the arguments (a call
inside another jit), a static argument or pytree node of a type outside builtins, numpy, jax and the
``trajax`` library (a callable, an application object), a run over several processes (``jax.distributed``).
Two processes missing one entry at once compile it once: the first claims it (a lock file), the others wait
for its entry and load it. An executable is loaded onto the devices it was compiled for. One that calls LAPACK
(a linear solve, an SVD) has JAX's LAPACK routines loaded first: a process that has lowered no such operation
has not loaded them yet. A miss compiles the program (without JAX's persistent cache: an executable read back
from that cache does not serialise whole) and stores it; a failure to store, to read or to load an entry, or
to call what was loaded, falls back to ``jax.jit`` (silently, but for an entry that fails its integrity
check: logged, below). A cache is an optimisation, never a reason to fail.

The executable is the one ``jax.jit`` compiles for the same arguments (the same lowered program and
compile options), so results are bit-identical with the cache on, off or cold.

``persistent_value`` stores a function's *result* instead, keyed like a program plus the exact bytes of every
argument leaf (for pure functions of concrete arrays whose result is costly to compute but cheap to read: the
path tables). The result is the one the function computed in the process that stored it, under the same
library source, platform and configuration, so it is the same bits a call would give.

Integrity: every entry on disk (an executable or a value) is sealed: a header holding the entry's full key
digest (sha256 of the platform fingerprint and the key) and a BLAKE2b-256 checksum of that digest and the
payload, verified on every read before anything is unpickled. An entry that fails (a flipped bit, a
truncated or emptied file, an entry of another key under this name) is a miss: the program or value is
computed again and the entry overwritten; the failure is logged once per entry on the ``trajax.aot`` logger
(``logging.WARNING``; the library installs no handler and never prints: the command line shows it as one
``trajax: warning:`` line on stderr). A stored value can therefore never change an answer.

Where programs are made (the rule for the whole library). The geometry and model modules (``robot``,
``urdf``, ``route``, ``waypoints``, ``profiles``, ``kinematics``, ``joint_path``, ``dynamics``, ``drives``)
define pure, traceable functions and decide nothing about compilation: no ``jax.jit``, ``persistent_jit`` or
XLA option (``trajax.xla_options``) there. Programs are made at a few boundaries, each a module-level
``persistent_jit`` (or ``trajax.xla_options.jit``) of a plain function with its options beside it:
``trajax.compiled`` (the geometry's programs and the host-level calls that run them), the evaluators
(``trajax.evaluators``), the optimisers and exact methods (``trajax.optimisers``, ``trajax.exact``), the work
cycles (``trajax.cycle``) and the viewer (``trajax.app.viewer``). A program is made once, at import, never
in a loop (each new ``jax.jit`` object traces and compiles again); only a search handed an arbitrary
evaluator compiles a program of its own for it, once per search (``trajax.exact.exhaustive_search``, where
no stored program fits). It wraps a module-level ``def``: the key is that function's name and code, so a
closure (whose cells' values are not in its code; cells holding modules aside) is refused, as are wrappers
(a partial, ``jax.jacfwd``) that share their name and code with other functions.

Off by default: ``set_cache_dir(folder)`` turns it on for the process (the command line does, in
``trajax.app.cache``; ``None`` turns it off). Entries are trusted code, like JAX's cache: the folder must
not be writable by other users. Each library version gets its own subfolder; the oldest beyond
``KEEP_VERSIONS`` are removed when a new one is made.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import enum
import functools
import hashlib
import hmac
import inspect
import logging
import marshal
import os
import pickle
import platform
import shutil
import sys
import tempfile
import threading
import time
import types
from pathlib import Path
from typing import Any

import jax
import jaxlib
import ml_dtypes
import numpy as np
from jax.experimental.compilation_cache import compilation_cache

from trajax.xla_options import jit as xla_jit
from trajax.xla_options import tracing

try:  # an executable's serialisation: without it (another JAX) every program takes the plain jit path
    from jax.experimental.serialize_executable import deserialize_and_load, serialize
except ImportError:  # pragma: no cover - another JAX
    deserialize_and_load = serialize = None

FORMAT = 4  # of the entries on disk: a new value orphans the old ones (4: sealed entries)
KEEP_VERSIONS = 8  # library versions (source fingerprints) kept side by side
SUFFIX = ".jaxexe"
VALUE_SUFFIX = ".jaxval"  # a stored result (``persistent_value``)

_STATE: dict = {"folder": None, "fingerprint": None, "source": None}

logger = logging.getLogger(__name__)  # an entry that fails its checks (WARNING); shown by the application
logger.addHandler(logging.NullHandler())  # the library prints nothing of its own (no "last resort" output)

# A sealed entry: MAGIC, the key digest (64 ASCII hex digits), the checksum (32 bytes), the payload.
_MAGIC = b"trajax-aot\0" + bytes([FORMAT])
_KEY_LEN, _SUM_LEN = 64, 32

# What this process did, for the benchmark and the tests: "loaded" (from disk; "load_s" seconds), "compiled"
# (traced, lowered, compiled and stored; "compile_s" seconds), "memory" (reused in this process), "uncacheable"
# (plain jit: a tracer or an unkeyable argument), "fallback" (an entry could not be written, read, loaded or
# called: plain jit), "corrupt" (an entry that failed its checksum or key check: a miss, overwritten)
stats: collections.Counter = collections.Counter()


def set_cache_dir(folder: str | os.PathLike | None) -> None:
    """Store and load executables under ``folder`` (created when first written); None: off."""
    _STATE["folder"] = None if folder is None else Path(folder)
    _STATE["fingerprint"] = None


def cache_dir() -> Path | None:
    """The folder in use, or None when the executable cache is off."""
    return _STATE["folder"]


class _Uncacheable(Exception):
    """An argument the key cannot describe exactly: the call takes the plain jit path."""


def persistent_jit(fun=None, *, static_argnames: tuple[str, ...] = (), compiler_options: dict | None = None):
    """``jax.jit(fun, static_argnames=..., compiler_options=...)`` whose executables are stored in and loaded
    from ``cache_dir()`` (when set). Static arguments are keyed when passed by keyword (a call passing one by
    position takes the plain jit path). Every attribute of the jitted function (``lower``, ``trace``, ...) is
    available on the result; ``precompile`` gives the program ready to run, timed."""
    if fun is None:
        return functools.partial(persistent_jit, static_argnames=static_argnames, compiler_options=compiler_options)
    return PersistentJit(fun, tuple(static_argnames), compiler_options)


class PersistentJit:
    """See ``persistent_jit``."""

    def __init__(self, fun, static_argnames: tuple[str, ...], compiler_options: dict | None = None):
        self._name, self._code = _function_key(fun, "persistent_jit")
        # (called inside another jit, where JAX takes no compiler options, the plain jit of fun)
        self._jit = xla_jit(fun, static_argnames=static_argnames, compiler_options=compiler_options)
        self._options = tuple(sorted((compiler_options or {}).items()))
        self._static = frozenset(static_argnames)
        positional = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
        params = list(inspect.signature(fun).parameters.values())
        # more positional arguments than this passes a static one by position: plain jit
        self._max_args = min((i for i, p in enumerate(params) if p.name in self._static and p.kind in positional),
                             default=sys.maxsize)
        self._memory: dict = {}  # in-process key -> (Compiled, its entry), or None (the plain jit path)
        functools.update_wrapper(self, fun)

    def __getattr__(self, name):
        return getattr(self._jit, name)

    def clear_cache(self) -> None:
        """Forget this function's programs in this process (the jitted function's and the loaded ones)."""
        self._memory.clear()
        self._jit.clear_cache()

    def __call__(self, *args, **kwargs):
        folder = _STATE["folder"]
        if folder is None or len(args) > self._max_args:
            return self._jit(*args, **kwargs)
        if tracing():  # inside a caller's trace (its arguments tracers or not): part of the caller's program
            stats["uncacheable"] += 1
            return self._jit(*args, **kwargs)
        static, dynamic = _split_static(kwargs, self._static)
        try:
            key = self._key(args, dynamic, static)
        except Exception:  # _Uncacheable, or an argument the key cannot describe (plain jit judges it)
            stats["uncacheable"] += 1
            return self._jit(*args, **kwargs)
        entry = self._memory.get(key, _MISSING)
        if entry is _MISSING:
            entry = self._memory[key] = self._obtain(folder, key, args, kwargs)
        else:
            stats["memory"] += 1
        if entry is None:
            return self._jit(*args, **kwargs)
        compiled, path = entry
        try:
            return compiled(*args, **dynamic)
        except Exception:  # whatever went wrong, plain jit gives the answer (or raises the real error)
            stats["fallback"] += 1
            self._memory[key] = None
            with contextlib.suppress(OSError):
                path.unlink()  # a program that cannot run here is not offered to the next process either
            return self._jit(*args, **kwargs)

    def precompile(self, *args, **kwargs):
        """(run() -> the result of ``self(*args, **kwargs)``, seconds): the program loaded from the cache, or
        compiled (and stored), before it runs, so that a caller can time its search apart from its
        compilation. Without the cache (or for arguments it cannot key) it is ``jax.jit``'s AOT compile."""
        t0 = time.perf_counter()
        folder = _STATE["folder"]
        static, dynamic = _split_static(kwargs, self._static)
        entry = None
        if folder is not None and len(args) <= self._max_args:
            try:
                key = self._key(args, dynamic, static)
            except Exception:
                key = None
            if key is not None:
                entry = self._memory.get(key, _MISSING)
                if entry is _MISSING:
                    entry = self._memory[key] = self._obtain(folder, key, args, kwargs)
        if entry is None:
            compiled = self._jit.lower(*args, **kwargs).compile()
            return (lambda: compiled(*args, **dynamic)), time.perf_counter() - t0
        compiled, _ = entry
        return (lambda: compiled(*args, **dynamic)), time.perf_counter() - t0

    # ------------------------------------------------------------------------------------------------
    def _key(self, args, dynamic: dict, static: dict) -> tuple:
        leaves, tree = jax.tree_util.tree_flatten((args, dynamic))
        return (self._name, self._code, _tree_key(tree), tuple(_leaf_key(x) for x in leaves),
                tuple(sorted((k, _canon(v)) for k, v in static.items())), _config_key(),
                tuple((k, _canon(v)) for k, v in self._options))

    def _obtain(self, folder: Path, key: tuple, args, kwargs):
        """(Compiled, its entry's path) of ``key``: loaded from disk, else compiled and stored; None: plain
        jit."""
        try:
            if jax.process_count() > 1:  # a program over several processes' devices: plain jit
                return None
            path, digest = _entry_path(folder, self._name, key)
        except Exception:
            stats["fallback"] += 1
            return None
        t0 = time.perf_counter()
        loaded = _load(path, digest)
        claim = None if loaded is not None else _claim(path)
        if loaded is None and claim is None:  # another live process is compiling this entry: wait for it
            loaded = _wait_for(path, digest)
            if loaded is None:
                claim = _claim(path)
        if loaded is not None:
            stats["loaded"] += 1
            stats["load_s"] += time.perf_counter() - t0
            return loaded, path
        try:
            try:
                lowered = self._jit.lower(*args, **kwargs)
                with _without_jax_cache():
                    compiled = lowered.compile()
            except Exception:  # let plain jit raise the real error, if there is one
                stats["fallback"] += 1
                return None
            _store(path, digest, compiled)
        finally:
            if claim is not None:
                with contextlib.suppress(OSError):
                    claim.unlink()
        stats["compiled"] += 1
        stats["compile_s"] += time.perf_counter() - t0
        return compiled, path


def persistent_value(fun=None, *, static_argnames: tuple[str, ...] = ()):
    """``fun`` whose results are stored in and read from ``cache_dir()`` (when set), keyed by the function,
    the library source, the platform and configuration (as ``persistent_jit``'s programs) and the exact
    values of its arguments: every leaf's shape, dtype, weak type, sharding, whether it is committed, and a
    hash of its bytes; static arguments (by keyword) by value. For pure functions of concrete arrays whose
    result (a pytree of arrays on the default device) costs far more to compute than to read. A traced
    argument, one it cannot key, or a result it cannot store exactly (an array committed to a device or
    sharded) computes as usual; so does anything that goes wrong reading or writing an entry."""
    if fun is None:
        return functools.partial(persistent_value, static_argnames=static_argnames)
    return PersistentValue(fun, tuple(static_argnames))


class PersistentValue:
    """See ``persistent_value``."""

    def __init__(self, fun, static_argnames: tuple[str, ...]):
        self._name, self._code = _function_key(fun, "persistent_value")
        self._fun = fun
        self._static = frozenset(static_argnames)
        functools.update_wrapper(self, fun)

    def __call__(self, *args, **kwargs):
        folder = _STATE["folder"]
        if folder is None or tracing((args, kwargs)) or jax.process_count() > 1:
            return self._fun(*args, **kwargs)
        try:
            path, digest = _entry_path(folder, self._name, self._key(args, kwargs), VALUE_SUFFIX)
        except Exception:  # _Uncacheable, or an argument without bytes to hash
            stats["uncacheable"] += 1
            return self._fun(*args, **kwargs)
        out = _load_value(path, digest)
        if out is not None:
            stats["values_loaded"] += 1
            return out
        out = self._fun(*args, **kwargs)
        _store_value(path, digest, out)
        return out

    def _key(self, args, kwargs) -> tuple:
        static, dynamic = _split_static(kwargs, self._static)
        leaves, tree = jax.tree_util.tree_flatten((args, dynamic))
        return ("value", self._name, self._code, _tree_key(tree),
                tuple(_leaf_key(x) + (_value_digest(x),) for x in leaves),
                tuple(sorted((k, _canon(v)) for k, v in static.items())), _config_key())


def _value_digest(x) -> str:
    a = np.asarray(x)
    return hashlib.sha256(a.dtype.str.encode() + repr(a.shape).encode() + a.tobytes()).hexdigest()


def _storable(x) -> bool:
    """A result leaf that reads back as the same array: uncommitted, on the default device alone."""
    return (isinstance(x, jax.Array) and not x.committed and isinstance(x.sharding, jax.sharding.SingleDeviceSharding)
            and x.sharding.device_set == {jax.devices()[0]})


def _store_value(path: Path, digest: str, out) -> None:
    try:
        leaves, _ = jax.tree_util.tree_flatten(out)
        if not all(_storable(x) for x in leaves):
            stats["fallback"] += 1
            return
        host = jax.tree_util.tree_map(np.asarray, out)
        _write_entry(path, digest, pickle.dumps((FORMAT, host, [(x.dtype.str, x.shape, x.weak_type) for x in leaves]),
                                                protocol=pickle.HIGHEST_PROTOCOL))
    except Exception:
        stats["fallback"] += 1


def _load_value(path: Path, digest: str):
    """The result stored at ``path`` as arrays on the default device, or None (absent, unreadable, failing
    its seal, or not the arrays it recorded)."""
    data = _read_sealed(path, digest)
    if data is None:
        return None
    try:
        fmt, host, described = pickle.loads(data)
        if fmt != FORMAT:
            return None
        out = jax.tree_util.tree_map(jax.device_put, host)  # a transfer (jnp.asarray compiles a copy per shape)
        leaves = jax.tree_util.tree_leaves(out)
        if [(x.dtype.str, x.shape, x.weak_type) for x in leaves] != described:
            return None
    except Exception:
        stats["fallback"] += 1
        return None
    with contextlib.suppress(OSError):
        os.utime(path.parent)
    return out


def _function_key(fun, decorator: str) -> tuple[str, str]:
    """(module.qualname, hash of its own code) of a plain function: its code includes its line numbers,
    constants and nested functions, so two lambdas or redefinitions of one name are told apart, and a
    function outside the library is keyed by its code too."""
    if not inspect.isfunction(fun) or hasattr(fun, "__wrapped__"):
        # a wrapper (functools.wraps, jax.jacfwd, a partial) would share its name, even its code, with
        # other functions: decorate a def that calls it
        raise TypeError(f"{decorator}: {fun!r} is not a plain function")
    if not all(_module_cell(c) for c in fun.__closure__ or ()):
        # two closures of one def share their code whatever their cells hold: the key would not tell them apart
        # (a cell holding a module, a local ``import jax.numpy as jnp``, is the same for all of them)
        raise TypeError(f"{decorator}: {fun.__qualname__} is a closure (over {', '.join(fun.__code__.co_freevars)});"
                        " wrap a module-level function")
    return f"{fun.__module__}.{fun.__qualname__}", hashlib.sha256(marshal.dumps(fun.__code__)).hexdigest()


def _module_cell(cell) -> bool:
    try:
        return isinstance(cell.cell_contents, types.ModuleType)
    except ValueError:  # an empty cell: its value is not known yet
        return False


def _split_static(kwargs: dict, static_names: frozenset) -> tuple[dict, dict]:
    """(static, dynamic) keyword arguments."""
    return ({k: v for k, v in kwargs.items() if k in static_names},
            {k: v for k, v in kwargs.items() if k not in static_names})


_MISSING = object()
# jax.config values that do not shape a program: the CPU device count (the devices themselves are in the
# fingerprint), so that a process that set it (the command line) and one that did not (a test session on
# the default device) share programs
_CONFIG_NOT_KEYED = frozenset({"jax_num_cpu_devices"})


def _config_key() -> tuple:
    return tuple((k, v) for k, v in jax.config.values.items() if k not in _CONFIG_NOT_KEYED)


# ----------------------------------------------------------------------------------------------------------
# The key
# ----------------------------------------------------------------------------------------------------------

_SAFE_MODULES = ("builtins", "collections", "numpy", "jax", "jaxlib", "ml_dtypes", "trajax")


def _type_name(t: type) -> str:
    mod = t.__module__ or ""
    root = mod.split(".")[0]
    if root not in _SAFE_MODULES or mod == "trajax.app" or mod.startswith("trajax.app."):
        raise _Uncacheable(f"{mod}.{t.__qualname__}")
    return f"{mod}.{t.__qualname__}"


def _canon(x) -> Any:
    """A hashable description of a static value that is equal exactly when the value is (stricter is safe:
    a miss; looser would load a wrong program, so anything not understood is uncacheable)."""
    if x is None or isinstance(x, (bool, int, float, complex, str, bytes)):
        return (type(x).__name__, repr(x))
    if hasattr(type(x), "__aot_key__"):  # a type that says what of it matters to a program
        return (_type_name(type(x)), _canon(x.__aot_key__()))
    if isinstance(x, enum.Enum):
        return (_type_name(type(x)), x.name)
    if isinstance(x, (tuple, list)):
        return (_type_name(type(x)), tuple(_canon(v) for v in x))
    if isinstance(x, dict):
        return ("dict", tuple(sorted((_canon(k), _canon(v)) for k, v in x.items())))
    if isinstance(x, (np.ndarray, np.generic)):
        a = np.asarray(x)
        return ("ndarray", a.dtype.str, a.shape, hashlib.sha256(a.tobytes()).hexdigest())
    if isinstance(x, np.dtype):
        return ("dtype", x.str)
    if isinstance(x, type):
        return ("type", _type_name(x))
    if dataclasses.is_dataclass(x):
        return (_type_name(type(x)), tuple((f.name, _canon(getattr(x, f.name))) for f in dataclasses.fields(x)))
    raise _Uncacheable(type(x).__qualname__)


_TREE_KEYS: dict = {}  # PyTreeDef -> _tree_key: trees equal for jit (which shares a program between them) share one


def _tree_key(tree) -> Any:
    key = _TREE_KEYS.get(tree)
    if key is None:
        key = _TREE_KEYS[tree] = _tree_key_of(tree)
    return key


def _tree_key_of(tree) -> Any:
    data = tree.node_data()
    if data is None:
        return "*"
    node, aux = data
    return (_type_name(node), _canon(aux), tuple(_tree_key_of(c) for c in tree.children()))


def _leaf_key(x) -> tuple:
    if isinstance(x, jax.core.Tracer):
        raise _Uncacheable("tracer")
    if isinstance(x, jax.Array):  # the sharding and dtype objects: hashable, and their repr is exact
        return ("array", x.shape, x.dtype, x.weak_type, x.committed, x.sharding)
    if isinstance(x, (np.ndarray, np.generic)):
        return ("ndarray", x.shape, x.dtype.str)
    if type(x) in (bool, int, float, complex):
        return ("scalar", type(x).__name__)
    raise _Uncacheable(type(x).__qualname__)


def _library_source() -> str:
    """sha256 of the trajax library's Python files (trajax/**.py without trajax/app), by relative path."""
    if _STATE["source"] is None:
        root = Path(__file__).resolve().parent
        h = hashlib.sha256()
        for p in sorted(root.rglob("*.py")):
            rel = p.relative_to(root).as_posix()
            if rel.startswith("app/"):
                continue
            h.update(rel.encode() + b"\0" + p.read_bytes() + b"\0")
        _STATE["source"] = h.hexdigest()
    return _STATE["source"]


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            lines = [ln for ln in f.read(65536).splitlines() if ln.startswith(("model name", "flags", "Features"))]
        return "|".join(dict.fromkeys(lines))  # the first processor's lines, each once
    except OSError:
        return platform.processor()


def _fingerprint() -> str:
    """The platform part of every key (computed once per process and folder)."""
    if _STATE["fingerprint"] is None:
        backend = jax.devices()[0].client
        parts = (FORMAT, jax.__version__, jaxlib.__version__, np.__version__, ml_dtypes.__version__,
                 sys.version, platform.machine(), _cpu(), backend.platform, backend.platform_version,
                 tuple((d.device_kind, d.id, d.process_index) for d in jax.devices()),
                 os.environ.get("XLA_FLAGS", ""), _library_source())
        _STATE["fingerprint"] = hashlib.sha256(repr(parts).encode()).hexdigest()
    return _STATE["fingerprint"]


def _entry_path(folder: Path, name: str, key: tuple, suffix: str = SUFFIX) -> tuple[Path, str]:
    """(the entry's path, its full key digest: 64 hex digits, sealed into the entry)."""
    fp = _fingerprint()
    digest = hashlib.sha256(repr((fp, key)).encode()).hexdigest()
    return (folder / f"v{FORMAT}-{fp[:16]}" / f"{name.rsplit('.', 1)[-1].lstrip('_')}-{digest[:40]}{suffix}",
            digest)


# ----------------------------------------------------------------------------------------------------------
# Entries on disk
# ----------------------------------------------------------------------------------------------------------

# Two processes that miss the same entry at once (two runs started together, the test suite's workers) would
# both compile it. The first claims it with a lock file (``<folder>/.locks/<entry>.lock``, holding its host
# and pid); the others wait for the entry, at most CLAIM_WAIT_S, and load it. A claim whose process is gone
# (same host), or older than CLAIM_WAIT_S, is stale: it is taken over.
CLAIM_WAIT_S = 600.0
_CLAIM_POLL_S = 0.05


def _claim_path(path: Path) -> Path:
    return path.parent.parent / ".locks" / (path.name + ".lock")


def _claim(path: Path) -> Path | None:
    """Claim the right to compile ``path``'s entry: the lock file's path, or None while a live process holds
    it. A lock that cannot be made at all (a read-only folder) is no reason to wait: the claim is given."""
    lock = _claim_path(path)
    for attempt in range(2):
        try:
            lock.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
        except FileExistsError:
            if attempt == 0 and _claim_is_stale(lock):
                with contextlib.suppress(OSError):
                    lock.unlink()
                continue
            return None
        except OSError:
            return _NO_LOCK
        with os.fdopen(fd, "w") as f:
            f.write(f"{platform.node()} {os.getpid()}")
        return lock
    return None


class _NoLock:
    """The claim given without a lock file (``unlink`` does nothing)."""

    def unlink(self) -> None:
        pass


_NO_LOCK = _NoLock()


def _claim_is_stale(lock: Path) -> bool:
    try:
        text = lock.read_text()
        age = time.time() - lock.stat().st_mtime
    except OSError:
        return False  # released meanwhile: not stale, just gone (the caller's next try sees it)
    if age > CLAIM_WAIT_S:
        return True
    host, _, pid = text.partition(" ")
    if host == platform.node() and pid.isdigit():
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            return True
        except OSError:
            return False
    return False


def _wait_for(path: Path, digest: str):
    """The entry another process is compiling, once it is stored; None when its claim ends without one, goes
    stale or lasts longer than CLAIM_WAIT_S."""
    lock = _claim_path(path)
    deadline = time.monotonic() + CLAIM_WAIT_S
    while time.monotonic() < deadline:
        if path.exists():
            return _load(path, digest)
        if not lock.exists() or _claim_is_stale(lock):
            return _load(path, digest)
        time.sleep(_CLAIM_POLL_S)
    return None


def _load(path: Path, digest: str):
    """The Compiled stored at ``path``, or None (absent, unreadable, failing its seal, or not loadable
    here)."""
    data = _read_sealed(path, digest)
    if data is None:
        return None
    try:
        fmt, blob, in_tree, out_tree, device_ids, lapack = pickle.loads(data)
        if fmt != FORMAT:
            return None
        if lapack:
            _initialize_lapack()
        by_id = {d.id: d for d in jax.devices()}
        # on the devices it was compiled for (by default it would be loaded on all of them: a one-device
        # program on two devices expects two shards of every argument)
        compiled = deserialize_and_load(blob, in_tree, out_tree, execution_devices=[by_id[i] for i in device_ids])
    except Exception:
        stats["fallback"] += 1
        return None
    with contextlib.suppress(OSError):
        os.utime(path.parent)  # this version is in use (the pruning keeps the most recently used)
    return compiled


# JAX registers the CPU LAPACK kernels' targets at import but loads the LAPACK routines themselves only when it
# first lowers a linear-algebra operation, so an executable with a LAPACK call (jnp.linalg.solve, svd) loaded
# into a process that has lowered none would call a null routine (a segmentation fault). An entry records
# whether its program calls LAPACK (its optimised HLO's custom-call targets), and loading it loads LAPACK.
def _calls_lapack(compiled) -> bool:
    return "lapack_" in compiled.as_text()


def _initialize_lapack() -> None:
    """Load JAX's CPU LAPACK routines: JAX's private ``initialize_lapack`` when it has one, else (public) by
    lowering a 1 x 1 linear solve, which loads them as any lowering of a LAPACK operation does."""
    init = _private_lapack_init()
    if init is not None:
        try:
            init()
            return
        except Exception:
            pass
    _lower_a_solve()


def _private_lapack_init():
    try:
        from jax._src.lax import linalg

        return linalg.initialize_lapack
    except Exception:  # ImportError, AttributeError: another JAX
        return None


def _lower_a_solve() -> None:
    eye = jax.ShapeDtypeStruct((1, 1), np.float32)
    jax.jit(jax.numpy.linalg.solve).lower(eye, eye)


def _store(path: Path, digest: str, compiled) -> None:
    try:
        blob, in_tree, out_tree = serialize(compiled)
        device_ids = [d.id for d in compiled.runtime_executable().local_devices()]
        _write_entry(path, digest, pickle.dumps((FORMAT, blob, in_tree, out_tree, device_ids, _calls_lapack(compiled)),
                                                protocol=pickle.HIGHEST_PROTOCOL))
    except Exception:
        stats["fallback"] += 1


def _checksum(digest: bytes, payload: bytes) -> bytes:
    return hashlib.blake2b(digest + payload, digest_size=_SUM_LEN).digest()


def seal(digest: str, payload: bytes) -> bytes:
    """The bytes on disk of ``payload`` stored under the key digest ``digest`` (64 hex digits)."""
    key = digest.encode("ascii")
    if len(key) != _KEY_LEN:
        raise ValueError(f"a key digest has {_KEY_LEN} hex digits, got {len(key)}")
    return _MAGIC + key + _checksum(key, payload) + payload


def unseal(data: bytes, digest: str) -> bytes | None:
    """The payload of sealed ``data`` when its header names ``digest`` and its checksum holds, else None."""
    key = digest.encode("ascii")
    head = len(_MAGIC) + _KEY_LEN + _SUM_LEN
    if len(data) < head or not data.startswith(_MAGIC):
        return None
    stored_key = data[len(_MAGIC):len(_MAGIC) + _KEY_LEN]
    stored_sum = data[len(_MAGIC) + _KEY_LEN:head]
    payload = data[head:]
    if stored_key != key or not hmac.compare_digest(stored_sum, _checksum(key, payload)):
        return None
    return payload


def _read_sealed(path: Path, digest: str) -> bytes | None:
    """The verified payload of the entry at ``path``; None when it is absent or fails (then logged once)."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    payload = unseal(data, digest)
    if payload is None:
        stats["corrupt"] += 1
        logger.warning("cache entry %s failed its integrity check (%d bytes); computed again and overwritten",
                       path, len(data))
    return payload


def _write_entry(path: Path, digest: str, payload: bytes) -> None:
    """Write a sealed entry atomically (a concurrent reader sees the whole entry or none); the first entry of
    a new library version prunes the old versions."""
    data = seal(digest, payload)
    new_version = not path.parent.exists()
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=path.suffix)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    if new_version:
        _prune(path.parent)


def _prune(current: Path) -> None:
    """Remove the least recently used library versions beyond KEEP_VERSIONS (never ``current``)."""
    try:
        versions = [p for p in current.parent.iterdir() if p.is_dir() and p.name.startswith("v") and p != current]
        versions.sort(key=lambda p: p.stat().st_mtime, reverse=True)
        for old in versions[KEEP_VERSIONS - 1:]:
            shutil.rmtree(old, ignore_errors=True)
    except OSError:
        pass


# ``_without_jax_cache``'s state: how many compiles are inside it, and the setting to restore after the last.
_JAX_CACHE_OFF: dict = {"depth": 0, "was": None}
_JAX_CACHE_LOCK = threading.Lock()


@contextlib.contextmanager
def _without_jax_cache():
    """Compile without JAX's persistent cache: an executable it read back from disk serialises without part
    of its code (jaxlib 0.10 on CPU: "Function ... not found" when the re-serialised copy runs).

    The setting is process-wide: compiles in several threads at once share one "off" period, from the first
    to enter to the last to leave, which then restores the setting found by the first (each restoring its
    own would let a compile read the cache while another is still inside, and leave it off for good). A
    plain ``jax.jit`` compile in another thread during that period neither reads nor writes JAX's cache."""
    with _JAX_CACHE_LOCK:
        if _JAX_CACHE_OFF["depth"] == 0:
            _JAX_CACHE_OFF["was"] = jax.config.values["jax_enable_compilation_cache"]
            jax.config.update("jax_enable_compilation_cache", False)
            compilation_cache.reset_cache()
        _JAX_CACHE_OFF["depth"] += 1
    try:
        yield
    finally:
        with _JAX_CACHE_LOCK:
            _JAX_CACHE_OFF["depth"] -= 1
            if _JAX_CACHE_OFF["depth"] == 0:
                jax.config.update("jax_enable_compilation_cache", _JAX_CACHE_OFF["was"])
                compilation_cache.reset_cache()
