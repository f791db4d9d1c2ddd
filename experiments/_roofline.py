"""Two ceilings of this machine for the roofline of ``bench_throughput.py``, both measured with XLA itself.

* ``fma_peak``: float64 fused multiply-adds per second as XLA's CPU backend emits them (its default vector
  width, 256 bits here, not necessarily the silicon's AVX-512). Each device runs ``chains`` arrays of ``width``
  doubles (small enough to stay in L1/L2) through ``steps`` iterations of a ``fori_loop`` whose body applies
  x <- a x + b ``unroll`` times to every chain. The optimised HLO has one vectorised loop fusion per chain
  and step (XLA does not merge them): ``unroll`` dependent FMAs per element for one load and one store, and the
  out-of-order core overlaps the chains of consecutive elements. Several (chains, unroll) shapes are tried
  and the best is the peak.
* ``gather_bandwidth``: bytes of table rows read per second by the access pattern of the path evaluator
  (``trajax.evaluators.path_tables.path_summary``): a ``lax.scan`` over samples, each step gathering one
  ``row_width``-double row per trajectory of a batch from a [rows, row_width] table and consuming it at once
  as the evaluator does (a Horner step over the row's four blocks, fused with the gather; every column enters
  the carry, so none can be dropped before the gather). Rows are random
  (uniform over the table) or sequential (the batch reads consecutive rows, wrapping around).

Both run on every local device at once (``jax.pmap``; one copy of the data per device), as the sharded path
evaluator does, and report the total over devices. Each timing is the best of a few repetitions. Each
kernel is compiled with each of XLA CPU's code generators that ``trajax.xla_options`` names (the fusion
emitters, which the path evaluator uses, and the elemental ones, the default of a process that imported
trajax) and the best counts: the FMA chains run several times faster with the fusion emitters than with the
elemental ones, so a ceiling measured with one of them alone could put the evaluator above "100 %".
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from trajax.xla_options import ELEMENTAL, FUSION

# XLA CPU's code generators tried for each ceiling: (name, compiler options); XLA's default where
# trajax.xla_options knows neither (another jaxlib).
EMITTERS = tuple((name, opts) for name, opts in (("fusion", FUSION), ("elemental", ELEMENTAL)) if opts) or (
    ("default", {}),)


def _compiled(fn, *args):
    """{emitter name: fn (a jax.pmap) lowered for args and compiled with that emitter's options}."""
    lowered = fn.lower(*args)
    return {name: lowered.compile(compiler_options=opts or None) for name, opts in EMITTERS}


def _best(fn, min_time: float, max_reps: int) -> float:
    jax.block_until_ready(fn())  # compile + warm up
    times = []
    while len(times) < max(1, max_reps):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
        if sum(times) >= min_time:
            break
    return min(times)


def _fma_kernel(chains: int, unroll: int, steps: int):
    def kernel(x, a, b):
        def body(_, xs):
            xs = list(xs)
            for _ in range(unroll):
                xs = [v * a + b for v in xs]
            return tuple(xs)

        xs = jax.lax.fori_loop(0, steps, body, tuple(x + k for k in range(chains)))
        return sum(xs)

    return jax.pmap(kernel, in_axes=(0, None, None))


def fma_peak(*, width: int = 2048, steps: int = 2000, shapes=((8, 8), (16, 8), (8, 16), (4, 32)),
             min_time: float = 0.5, max_reps: int = 5) -> dict:
    """Measured float64 FMA/s over all local devices: the best of the (chains, unroll) ``shapes``."""
    n_dev = jax.local_device_count()
    x = jnp.broadcast_to(jnp.linspace(0.1, 0.2, width, dtype=jnp.float64), (n_dev, width))
    # |a| < 1 and a small b keep every chain bounded and normal (no denormal slow path, no overflow)
    a, b = jnp.float64(0.999999), jnp.float64(1e-7)
    trials = []
    for chains, unroll in shapes:
        for emitter, fn in _compiled(_fma_kernel(chains, unroll, steps), x, a, b).items():
            best = _best(lambda: fn(x, a, b), min_time, max_reps)
            fmas = n_dev * width * chains * unroll * steps
            trials.append({"chains": chains, "unroll": unroll, "emitter": emitter, "fma_per_s": fmas / best,
                           "seconds": best})
    peak = max(trials, key=lambda t: t["fma_per_s"])
    return {"fma_per_s": peak["fma_per_s"], "devices": n_dev, "width": width, "steps": steps,
            "best_shape": {"chains": peak["chains"], "unroll": peak["unroll"], "emitter": peak["emitter"]},
            "trials": trials}


@jax.jit
def _consume(table, rows):
    """scan over the samples: rows [S, B] int32 -> carry [B] (every gathered double summed in)."""
    width = table.shape[1] // 4

    def body(acc, r):
        row = table.at[r].get(mode="promise_in_bounds")  # [B, W]
        # as the evaluator consumes a row: a Horner step over its four blocks, then the columns summed
        # (written out: a reduce would be a separate kernel and materialise the gathered rows)
        c0, c1, c2, c3 = (row[:, k * width:(k + 1) * width] for k in range(4))
        f = ((c3 * 0.5 + c2) * 0.5 + c1) * 0.5 + c0
        return acc + sum(f[:, k] for k in range(width)), None

    acc, _ = jax.lax.scan(body, jnp.zeros(rows.shape[1], table.dtype), rows)
    return acc


_consume_all = jax.pmap(_consume)


def gather_bandwidth(*, tables=(1025, 4097), row_width: int = 96, batch: int = 10000, samples: int = 101,
                     min_time: float = 0.5, max_reps: int = 5, seed: int = 0) -> dict:
    """Measured bytes/s of table rows read over all local devices, per table size (nodes) and pattern.

    A table of G nodes has G - 1 rows of ``row_width`` float64 (the path tables' cubic coefficients); each
    of the ``samples`` scan steps reads ``batch`` rows per device.
    """
    n_dev = jax.local_device_count()
    rng = np.random.default_rng(seed)
    out = {"devices": n_dev, "row_bytes": row_width * 8, "batch": batch, "samples": samples, "tables": {}}
    for nodes in tables:
        n_rows = nodes - 1
        table = jnp.asarray(np.broadcast_to(rng.standard_normal((n_rows, row_width)), (n_dev, n_rows, row_width)))
        patterns = {
            "random": rng.integers(0, n_rows, (samples, batch)),
            "sequential": (np.arange(samples)[:, None] * batch + np.arange(batch)[None, :]) % n_rows,
        }
        res = {"table_bytes": n_rows * row_width * 8}
        patterns = {name: jnp.asarray(np.broadcast_to(rows.astype(np.int32), (n_dev,) + rows.shape))
                    for name, rows in patterns.items()}
        programs = _compiled(_consume_all, table, patterns["random"])  # both patterns have one shape
        for name, rows in patterns.items():
            times = {emitter: _best(lambda: fn(table, rows), min_time, max_reps) for emitter, fn in programs.items()}
            emitter = min(times, key=times.get)
            best = times[emitter]
            read = n_dev * samples * batch * row_width * 8
            res[name] = {"bytes_per_s": read / best, "rows_per_s": n_dev * samples * batch / best, "seconds": best,
                         "emitter": emitter, "bytes_per_s_by_emitter": {e: read / t for e, t in times.items()}}
        out["tables"][str(nodes)] = res
    return out
