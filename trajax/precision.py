"""The library's precision and process settings, switched on explicitly: ``configure()``.

Importing ``trajax`` changes nothing in its host process: no environment variable, no ``jax.config`` value.
trajax computes in float64 (float32 is an option for accelerators, ``Robot.astype``), which JAX gives only
with ``jax_enable_x64`` on. ``configure()`` switches it on, together with the library's default XLA CPU code
generator (``trajax.xla_options.use_elemental_by_default``); the command line (``python -m trajax.run``)
calls it itself. A library user calls ``trajax.configure()`` once, before the first JAX computation, or at
least ``jax.config.update("jax_enable_x64", True)``. Without x64, the entry points that build float64 arrays
(robot loading, joint-path building, evaluator factories) raise ``TrajaxError`` instead of computing in
float32 silently (``require_float64``).
"""

from __future__ import annotations

import jax

from trajax.errors import TrajaxError
from trajax.xla_options import use_elemental_by_default

__all__ = ["configure", "require_float64", "x64_enabled"]


def x64_enabled() -> bool:
    """Whether JAX's 64-bit types are on in this process (``jax_enable_x64``)."""
    return bool(jax.config.jax_enable_x64)


def configure(*, x64: bool = True, xla_defaults: bool = True) -> dict:
    """Switch on what trajax needs in this process; returns what it did, ``{"x64": bool, "xla_flags": bool}``.

    ``x64``: ``jax.config.update("jax_enable_x64", True)`` (the library's float64; a process-wide JAX setting,
    so it affects the process's other JAX code too). ``xla_defaults``: make XLA CPU's elemental emitters the
    default code generator of the programs the library does not compile with options of its own (a user's
    ``jax.jit`` of a library function), by appending ``--xla_cpu_use_fusion_emitters=false`` to ``XLA_FLAGS``
    (``trajax.xla_options.use_elemental_by_default``: only before JAX's backend starts, on the jaxlib
    versions where it was measured, when ``XLA_FLAGS`` does not choose already and ``TRAJAX_XLA_DEFAULTS``
    is not set). Idempotent: a second call changes nothing. Call it before the first JAX computation."""
    did_x64 = False
    if x64 and not x64_enabled():
        jax.config.update("jax_enable_x64", True)
        did_x64 = True
    flags = use_elemental_by_default() if xla_defaults else False
    return {"x64": did_x64, "xla_flags": flags}


def require_float64(what: str) -> None:
    """Raise ``TrajaxError`` naming ``what`` when ``jax_enable_x64`` is off: JAX would silently make float32
    arrays of the float64 values the library builds."""
    if not x64_enabled():
        raise TrajaxError(f"{what} computes in float64, but jax_enable_x64 is off: call trajax.configure() "
                          "(or jax.config.update(\"jax_enable_x64\", True)) before using trajax")
