"""XLA compiler options of the library's compiled programs (``jax.jit(..., compiler_options=...)``).

XLA's CPU backend has two code generators for fused loops: its newer MLIR fusion emitters (XLA's default)
and its elemental emitters. Neither suits every program (loops of gathers and small matrix products against
the window kernel's long fused sweeps over dense sorted grids), so each program is compiled with the emitters
that suit it, as listed here.

- ``ELEMENTAL``: the direct evaluator's populations, the numerical IK, the GA searches, the polish and the
  exact minimum time.
- ``FUSION``: ``path_summary`` and the population evaluators built on it (every kernel: they agree bit for
  bit with each other), the exhaustive search and the exact minimum energy.
- ``ONE_SHOT``: ``ELEMENTAL`` at LLVM's optimisation level 0, for the programs that run once per route or
  per answer: the table build, ``joint_states`` and the one-trajectory dynamics of ``evaluate_jit``, the
  energy breakdown, the joint-path and reach checks. Half the compile time, run times of tens of ms. A path
  whose samples iterate (the numerical IK: ``solves_ik``) is first solved at the samples by a program of
  its own with ``ELEMENTAL`` (``trajax.compiled.solve_path``: at level 0 its sequential Newton steps ran
  twice as long), which the one-shot program then takes as an argument.
- ``use_elemental_by_default()`` (called by ``trajax.configure()``, which the command line calls; never at
  import) makes the elemental emitters the process's default for every other program (``XLA_FLAGS``), when
  JAX's backend has not started yet, XLA_FLAGS does not choose already and ``TRAJAX_XLA_DEFAULTS`` is not set.

Two private JAX queries are used, each behind a public fallback (``tests/test_precision.py`` runs both
paths): whether JAX's backend has started (``backends_started``; unknown: XLA_FLAGS is left alone, as it
could no longer take effect) and whether a trace is active (``tracing``; unknown: tracers among the
arguments decide).

Values: the two emitters contract multiply-adds differently, so a program's last bits (about 1e-16
relative) depend on its emitter, never on the device count. The option is a field of XLA's debug options
that other jaxlib versions may lack (an unknown option is a compile error, an unknown XLA_FLAGS entry a fatal
one), so it is used only on the jaxlib versions where it was measured; elsewhere every program compiles with
XLA's defaults.
"""

from __future__ import annotations

import functools
import os

import jax
import jaxlib

_MEASURED = ((0, 10),)  # jaxlib (major, minor) versions where ELEMENTAL was measured


def _version() -> tuple[int, int]:
    try:
        major, minor = jaxlib.__version__.split(".")[:2]
        return int(major), int(minor)
    except (AttributeError, ValueError):
        return (-1, -1)


_OPTION = "xla_cpu_use_fusion_emitters"
_KNOWN = _version() in _MEASURED
ELEMENTAL: dict = {_OPTION: False} if _KNOWN else {}
FUSION: dict = {_OPTION: True} if _KNOWN else {}
# Programs that run once per route or per answer (the table build, one trajectory's states and torques, its
# energy breakdown): LLVM's optimisation level 0 halves their compile time for a run time that stays in the
# tens of milliseconds; their values move by rounding only (1e-13 absolute in
# the tables' rows of up to 400).
ONE_SHOT: dict = {**ELEMENTAL, "xla_backend_optimization_level": 0} if _KNOWN else {}
ENV_KEEP = "TRAJAX_XLA_DEFAULTS"  # set (to anything but "" or "0"): leave XLA_FLAGS as it is


def use_elemental_by_default() -> bool:
    """Make the elemental emitters the default of this process's XLA (``XLA_FLAGS``); True when set. Only
    before JAX's backend starts (XLA reads the flags then), only on the measured jaxlib versions, not when
    XLA_FLAGS names the option already or ``TRAJAX_XLA_DEFAULTS`` is set."""
    if not _KNOWN or os.environ.get(ENV_KEEP, "") not in ("", "0"):
        return False
    flags = os.environ.get("XLA_FLAGS", "")
    if _OPTION in flags:
        return False
    if backends_started() is not False:  # started, or unknown: the flags would not (surely) take effect
        return False
    os.environ["XLA_FLAGS"] = f"{flags} --{_OPTION}=false".strip()
    return True


def _backends_query():
    """JAX's private ``backends_are_initialized`` (None on a JAX without it)."""
    try:
        from jax._src import xla_bridge

        return xla_bridge.backends_are_initialized
    except Exception:  # ImportError, AttributeError: another JAX
        return None


_BACKENDS_STARTED = _backends_query()


def backends_started() -> bool | None:
    """Whether JAX's backend has started (XLA has read ``XLA_FLAGS``); None when JAX cannot be asked (the
    private query is missing: the caller must not guess)."""
    if _BACKENDS_STARTED is None:
        return None
    try:
        return bool(_BACKENDS_STARTED())
    except Exception:
        return None


def _trace_query():
    """JAX's private answer to "is no trace active?" (None on a JAX without it)."""
    try:
        from jax._src.core import trace_state_clean

        return trace_state_clean
    except Exception:  # ImportError: another JAX
        return None


_trace_state_clean = _trace_query()


def tracing(args=()) -> bool:
    """True inside another transformation's trace (a jit, vmap, grad or eval_shape of the caller), whether or
    not the arguments ``args`` (a pytree) hold tracers: a function that closes over concrete arrays is traced
    too. Where JAX cannot be asked, tracers among ``args`` decide."""
    if _trace_state_clean is not None:
        return not _trace_state_clean()
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(args))


def jit(fun=None, *, compiler_options: dict | None = None, **jit_kwargs):
    """``jax.jit(fun, compiler_options=..., **jit_kwargs)`` that may also be called inside another jit: JAX
    takes compiler options at the top level only, so a traced call (``tracing``) runs the plain ``jax.jit`` of fun
    (inlined into the caller's program, compiled with the caller's options). ``lower`` and the other
    attributes (but ``clear_cache``, which clears both) are the top-level jit's."""
    if fun is None:
        return functools.partial(jit, compiler_options=compiler_options, **jit_kwargs)
    return _TopLevel(fun, compiler_options, jit_kwargs)


class _TopLevel:
    def __init__(self, fun, compiler_options, jit_kwargs):
        self._top = jax.jit(fun, compiler_options=compiler_options or None, **jit_kwargs)
        self._nested = jax.jit(fun, **jit_kwargs) if compiler_options else self._top
        functools.update_wrapper(self, fun)

    def __call__(self, *args, **kwargs):
        if self._nested is not self._top and tracing((args, kwargs)):
            return self._nested(*args, **kwargs)
        return self._top(*args, **kwargs)

    def clear_cache(self) -> None:
        self._top.clear_cache()
        if self._nested is not self._top:
            self._nested.clear_cache()

    def __getattr__(self, name):
        return getattr(self._top, name)
