"""Host devices on a CPU: one JAX device per usable core, so that the sharded population calls
(``trajax.evaluators.sharding``) run on every core (XLA runs one CPU device's program on one thread).

The count is ``--host-devices N`` (the command line), else ``$TRAJAX_HOST_DEVICES``, else the number of cores
this process may use (``os.sched_getaffinity``). It applies to the CPU platform only (an accelerator's devices
are its own) and is left alone when ``XLA_FLAGS`` already sets ``--xla_force_host_platform_device_count``. One
and several devices give bit-identical results (tests/test_parallel.py), so the count changes speed only.

Call it before the first JAX computation of the process (JAX fixes its devices when its backend starts); in a
process whose backend already runs (``main`` called from Python, as the tests do) the devices stay as they are.
"""

from __future__ import annotations

import os

import jax

ENV = "TRAJAX_HOST_DEVICES"
_XLA_FLAG = "--xla_force_host_platform_device_count"


def usable_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def requested_count(requested: int | None = None) -> int | None:
    """The host device count asked for: ``requested``, else ``$TRAJAX_HOST_DEVICES``, else the usable cores;
    None when XLA_FLAGS sets it already. Raises ValueError naming the source for a count that is not >= 1."""
    if requested is None and _XLA_FLAG in os.environ.get("XLA_FLAGS", ""):
        return None
    source = "--host-devices"
    if requested is None:
        text = os.environ.get(ENV, "").strip()
        if not text:
            return usable_cores()
        source = ENV
        try:
            requested = int(text)
        except ValueError:
            raise ValueError(f"{source} must be a whole number >= 1, got {text!r}") from None
    if requested < 1:
        raise ValueError(f"{source} must be a whole number >= 1, got {requested}")
    return int(requested)


def configure_host_devices(requested: int | None = None) -> int | None:
    """Ask JAX for ``requested_count(requested)`` CPU devices (``jax_num_cpu_devices``); returns the count set,
    or None when nothing was set (XLA_FLAGS names one, or the backend already started)."""
    count = requested_count(requested)
    if count is None:
        return None
    try:
        jax.config.update("jax_num_cpu_devices", count)
    except RuntimeError:  # JAX's backend is already initialised: its devices are fixed
        return None
    return count
