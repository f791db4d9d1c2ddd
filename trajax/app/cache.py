"""JAX's persistent compilation cache for trajax runs (warm starts).

A second run of the same configuration reads its compiled programs from disk instead of compiling them
again. The cache is on by default, in a per-user folder:

- ``$TRAJAX_CACHE_DIR`` when set (any path; created if missing);
- else ``$XDG_CACHE_HOME/trajax/jax`` when ``XDG_CACHE_HOME`` is set;
- else ``~/.cache/trajax/jax``.

``TRAJAX_NO_CACHE=1`` (or ``true``/``yes``/``on``), or ``disabled=True`` (the command line's ``--no-cache``)
turns it off. Only public ``jax.config`` options are used: ``jax_compilation_cache_dir`` and, so that the
many small programs of a run are cached too, ``jax_persistent_cache_min_compile_time_secs = 0`` and
``jax_persistent_cache_min_entry_size_bytes = -1`` (no size threshold, no filesystem override).

Beside it, in the subfolder ``executables``, ``trajax.aot`` keeps the whole compiled programs of the library's
stable entry points (the path tables, the GA, the answer's evaluation ...) under a key known before tracing,
so that a second run skips Python tracing and lowering too; ``--no-cache`` / ``TRAJAX_NO_CACHE`` turn it off
as well.

Every entry of the executable cache is sealed with a checksum of its payload and key, verified on every read
(``trajax.aot``): a damaged entry is a miss (computed again and overwritten), never a value, and the command
line says so in one ``trajax: warning:`` line on stderr (``show_warnings``). JAX's own entries are JAX's:
it checks them as it reads them (a damaged one is compiled again).

Call it once, before the first compilation of the process. JAX reads the folder when it first compiles;
later changes of the folder in the same process are not picked up. The cache is trusted code: it must not be
writable by other users (the folder is created with mode 0700).
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import warnings
from pathlib import Path

import jax

from trajax import aot

ENV_DIR = "TRAJAX_CACHE_DIR"
ENV_OFF = "TRAJAX_NO_CACHE"
_TRUE = {"1", "true", "yes", "on"}
EXECUTABLES = "executables"  # the subfolder of trajax.aot's whole compiled programs


class _OneLine(logging.Handler):
    """One ``trajax: warning: ...`` line per record on ``stream``, or on the stderr of the moment."""

    def __init__(self, stream=None):
        super().__init__(logging.WARNING)
        self.stream = stream

    def emit(self, record: logging.LogRecord) -> None:
        try:
            stream = self.stream if self.stream is not None else sys.stderr
            stream.write("trajax: warning: " + " ".join(record.getMessage().split()) + "\n")
            stream.flush()
        except Exception:  # a closed stream: a warning is never a reason to fail
            pass


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    stream = file if file is not None else sys.stderr
    with contextlib.suppress(Exception):
        stream.write(f"trajax: warning: {category.__name__}: {' '.join(str(message).split())}\n")


def show_warnings(stream=None) -> logging.Handler:
    """Show the library's warnings (the ``trajax`` loggers: a cache entry that failed its check) as one
    ``trajax: warning: ...`` line each on ``stream`` (default: stderr), and Python warnings of the process
    (JAX's, reading a damaged entry of its own cache) as one such line each too. Installed once; returns the
    handler. For the command line only: a library leaves the host's display of warnings alone."""
    warnings.showwarning = _one_line_warning
    root = logging.getLogger("trajax")
    for h in root.handlers:
        if isinstance(h, _OneLine):
            return h
    handler = _OneLine(stream)
    root.addHandler(handler)
    root.setLevel(logging.WARNING)
    return handler


def cache_dir() -> Path:
    """The folder the cache uses: ``$TRAJAX_CACHE_DIR``, ``$XDG_CACHE_HOME/trajax/jax`` or ``~/.cache/trajax/jax``."""
    explicit = os.environ.get(ENV_DIR, "").strip()
    if explicit:
        return Path(explicit).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "trajax" / "jax"


def cache_disabled_by_env() -> bool:
    """True when ``TRAJAX_NO_CACHE`` is set to 1 / true / yes / on (any case)."""
    return os.environ.get(ENV_OFF, "").strip().lower() in _TRUE


def enable_compilation_cache(disabled: bool = False) -> Path | None:
    """Turn on JAX's persistent compilation cache; return the folder used, or None when it is off.

    Off when ``disabled`` (``--no-cache``) or ``TRAJAX_NO_CACHE`` is set. If the folder cannot be created the
    run goes on without a cache (None): a cache is an optimisation, never a reason to fail. The executable
    cache (``trajax.aot``, off in a fresh process) is turned on with it, in ``<folder>/executables``; when
    the cache is off nothing is changed (neither cache is turned on).
    """
    if disabled or cache_disabled_by_env():
        return None
    folder = cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError:
        return None
    if not os.access(folder, os.W_OK | os.X_OK):
        return None
    folder = folder.resolve()
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    aot.set_cache_dir(folder / EXECUTABLES)
    return folder
