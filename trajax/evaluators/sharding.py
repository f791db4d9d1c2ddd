"""Sharding a batched function over the local devices (thesis sections 5.3 and 6.4: one population, one call).

``shard_batched(fn)`` turns ``fn(*args) -> pytree`` whose every argument and output has a leading batch axis
[B, ...] into the same function run data-parallel over all local devices: the batch is padded to a multiple
of the device count D by repeating its last element, split into D equal blocks with ``jax.shard_map``, each
device runs ``fn`` on its [B / D, ...] block, and the padding is dropped from the outputs. Every element is
computed by the same per-element program whatever D is (no cross-device reduction, no randomness), so one
and several devices give bitwise-identical results where XLA compiles that program alike on both: the path
evaluator's kernels and the dense-grid kernels (tested on two host devices). XLA compiles a several-device
program through its SPMD pipeline, which may optimise the per-element program otherwise: the direct
evaluator's (``batch_summary``) then differs from one device's in its last bits (at most 6e-16 relative,
measured). Such a function is sharded with ``spmd=False``: each device's block runs the one-device program,
dispatched from a thread per device (the same bits as one device, both cores busy); traced inside a
caller's program (a GA's compiled loop), where one program must hold the whole call, it runs on one device.
With one device the helper calls ``fn`` itself: no padding, no copy, no extra compile.

Every batched evaluation goes through this helper: the GA's population (``trajax.evaluators.population``) and each chunk
of a sweep (``trajax.app.sweep_store``). Across hosts, work is split by the callers (``trajax.app.distributed``); this
module only ever uses ``jax.local_devices()``.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

from trajax.batching import pad_rows
from trajax.xla_options import jit as xla_jit

try:  # jax >= 0.6 exports shard_map at the top level
    _shard_map = jax.shard_map
except AttributeError:  # pragma: no cover - older jax
    from jax.experimental.shard_map import shard_map as _shard_map

BATCH_AXIS = "batch"
_NO_CHECK = ({"check_vma": False} if "check_vma" in inspect.signature(_shard_map).parameters
             else {"check_rep": False})


def padded_size(batch: int, n_devices: int) -> int:
    """Smallest multiple of ``n_devices`` that is >= ``batch`` (and >= n_devices)."""
    return max(n_devices, -(-batch // n_devices) * n_devices)


def _barrier(tree):
    return jax.lax.optimization_barrier(tree)


@dataclasses.dataclass(frozen=True, eq=False)
class ShardedFunction:
    """``g(*batched) = fn(*replicated, *batched)`` over ``devices`` (what ``shard_batched`` returns).

    fn: the per-element batched function; replicated: the arguments every device gets whole; devices: the
    devices the batch is split over (one device: no split); compiler_options: its program's
    (``trajax.xla_options``), for a caller that compiles it into a program of its own.
    """

    fn: Callable
    replicated: tuple
    devices: tuple
    _run: Callable = dataclasses.field(repr=False, compare=False)
    compiler_options: dict | None = None

    def __call__(self, *batched):
        return self._run(*batched)


def _isolated(fn: Callable, replicated: tuple, traced_fn: Callable | None = None) -> Callable:
    """One device: ``fn(*replicated, *batched)``. Called with concrete arrays this is ``fn`` itself (its own
    jit compiles it as a unit). Traced inside a caller's jit (the GA's while loop) ``fn`` (or ``traced_fn``,
    the same quantities by another program, where one is given) would be inlined and XLA would optimise it
    together with its surroundings (a broadcast tf, loop invariants), changing the last bits; optimisation
    barriers around its inputs and outputs keep the per-element program the one that the sharded path
    compiles, so one and several devices agree bit for bit there too. Barriers are free at run time (they
    only fence the optimiser)."""
    inline = fn if traced_fn is None else traced_fn

    def call(*batched):
        args = (*replicated, *batched)
        if _traced(args):
            return _barrier(inline(*_barrier(args)))
        return fn(*args)

    return call


def _traced(tree) -> bool:
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def _per_device(fn: Callable, replicated: tuple, devices: list, traced_fn: Callable | None = None) -> Callable:
    """``shard_batched(..., spmd=False)``'s call: the batch padded to a multiple of D as the sharded call pads
    it, each device's contiguous block run by the one-device program on that device from a thread of its own
    (the executions release the GIL, so the devices run at once), and the blocks concatenated on the first
    device (through the host). The one-device program compiles once per device and padded block size.
    Traced (inside a caller's jit): ``_isolated``, the one-device program on the whole batch."""
    isolated = _isolated(fn, replicated, traced_fn)
    placed: dict = {}  # device index -> the replicated arguments on that device (put once)
    pools: list = []  # the threads of devices 1..D-1, started at the first call

    def run(*batched):
        if _traced((replicated, batched)):
            return isolated(*batched)
        batch = int(np.shape(batched[0])[0])
        if batch == 0:
            return fn(*replicated, *batched)
        n = len(devices)
        size = padded_size(batch, n)
        share = size // n
        rows = [pad_rows(np.asarray(x), size) for x in batched]  # on the host: slices are views

        def block(k: int):
            if k not in placed:
                placed[k] = jax.device_put(replicated, devices[k])
            part = jax.device_put([x[k * share:(k + 1) * share] for x in rows], devices[k])
            return jax.device_get(fn(*placed[k], *part))

        if not pools:
            pools.append(ThreadPoolExecutor(max_workers=n - 1, thread_name_prefix="trajax-device"))
        others = [pools[0].submit(block, k) for k in range(1, n)]
        blocks = [block(0)] + [f.result() for f in others]
        out = jax.tree_util.tree_map(lambda *a: np.concatenate(a)[:batch], *blocks)
        return jax.device_put(out, devices[0])

    return run


def shard_batched(fn: Callable, *replicated, devices: Sequence[jax.Device] | None = None,
                  compiler_options: dict | None = None, spmd: bool = True,
                  traced_fn: Callable | None = None) -> Callable:
    """``g(*batched) = fn(*replicated, *batched)`` data-parallel over ``devices`` (default: all local devices).

    batched: arrays [B, ...] (B >= 1; B = 0 calls ``fn`` directly); outputs: a pytree of [B, ...] arrays.
    replicated: pytrees (the robot, the route) given whole to every device. They are passed to the compiled
    function as arguments, never captured as constants: XLA would fold constants at compile time with other
    arithmetic than at run time and the results would then depend on the device count. For the same reason a
    ``functools.partial`` has its positional arguments moved to ``replicated`` (its keywords stay static).

    ``fn`` must be a per-element map along axis 0 (a ``vmap``), which makes the result independent of the
    device count bit for bit. With a single device the result is ``fn`` itself (or ``partial(fn,
    *replicated)``): no padding, no copy, no extra compile. With D devices it compiles once per padded batch
    size, a multiple of D; ``compiler_options`` are that program's (``trajax.xla_options``). spmd=False: the
    same padding and split, each block run by the one-device program (``_per_device``), for a function whose
    SPMD program XLA would optimise otherwise (the direct evaluator). traced_fn (with spmd=False or one device):
    what a traced call inlines instead of ``fn``, as ``traced_fn(*replicated, *batched)`` (the same quantities
    by another program, their last bits its own: the direct evaluator's vmap, faster than its map inside a
    caller's loop).
    """
    if isinstance(fn, functools.partial) and fn.args:
        replicated = tuple(fn.args) + tuple(replicated)
        fn = functools.partial(fn.func, **fn.keywords)
    devices = list(jax.local_devices() if devices is None else devices)
    n = len(devices)
    if n <= 1:
        return ShardedFunction(fn, replicated, tuple(devices), _isolated(fn, replicated, traced_fn),
                               compiler_options)
    if not spmd:
        return ShardedFunction(fn, replicated, tuple(devices), _per_device(fn, replicated, devices, traced_fn),
                               compiler_options)
    n_rep = len(replicated)
    mesh = Mesh(np.array(devices), (BATCH_AXIS,))
    in_specs = (PartitionSpec(),) * n_rep + (PartitionSpec(BATCH_AXIS),)
    body = lambda *a: _barrier(fn(*_barrier(a)))

    @functools.lru_cache(maxsize=None)
    def compiled(n_batched: int):
        # No collectives run inside: the replication/varying-axis check is off, so that per-shard scans whose
        # carries start from constants (the path evaluator) need no pcast.
        inner = _shard_map(body, mesh=mesh, in_specs=in_specs[:n_rep] + in_specs[n_rep:] * n_batched,
                           out_specs=PartitionSpec(BATCH_AXIS), **_NO_CHECK)

        def padded(*a):  # pad, shard, run, unpad: one compiled call (one dispatch) per batch size
            batch = a[n_rep].shape[0]
            size = padded_size(batch, n)
            out = inner(*a[:n_rep], *(pad_rows(jnp.asarray(x), size) for x in a[n_rep:]))
            return out if size == batch else jax.tree_util.tree_map(lambda y: y[:batch], out)

        return xla_jit(padded, compiler_options=compiler_options)  # also when traced by a caller (the GA)

    def run(*batched):
        if int(np.shape(batched[0])[0]) == 0:
            return fn(*replicated, *batched)
        return compiled(len(batched))(*replicated, *batched)

    return ShardedFunction(fn, replicated, tuple(devices), run, compiler_options)
