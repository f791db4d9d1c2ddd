"""Sweeps over several processes and hosts: ``jax.distributed.initialize()`` and the merge of the parts.

Each process evaluates a contiguous range of whole chunks of the flat grid (``trajax.app.sweep_store.process_range``)
on its own local devices (``trajax.evaluators.sharding.shard_batched``) and writes ``part_<pid>.npz`` into the output
folder's hidden ``.sweep_chunks/``. Process 0 then polls for every part (on a shared filesystem), checks each
part's hash and range, merges them into ``sweep.npz`` and draws the plots. No collective communication is
used: the coordinator only starts the processes together.

Launching (the README's text):

    # one host, two processes on loopback (what the tests do):
    python -m trajax.run sweep.toml --out OUT --distributed \\
        --coordinator 127.0.0.1:12345 --num-processes 2 --process-id 0 &
    python -m trajax.run sweep.toml --out OUT --distributed \\
        --coordinator 127.0.0.1:12345 --num-processes 2 --process-id 1

    # a cluster: the same command on every host, OUT on a filesystem all hosts share (NFS, Lustre, ...);
    # process 0's host is the coordinator, the port must be free and reachable from the other hosts.
    python -m trajax.run sweep.toml --out /shared/sweep --distributed \\
        --coordinator HOST0:12345 --num-processes N --process-id I      # I = 0 .. N-1

    # under SLURM (or Open MPI, Kubernetes JobSets, Cloud TPU) the flags may be left out: JAX's
    # auto-detection reads the scheduler's environment (SLURM_* / OMPI_*) or JAX_COORDINATOR_ADDRESS.
    srun --nodes=4 --ntasks-per-node=1 python -m trajax.run sweep.toml --out /shared/sweep --distributed

Every process must see the same config (same hash) and the same output folder. Process 0 waits at most
``[sweep] part_timeout_s`` (default 3600 s) after finishing its own part. ``--resume`` works per process
(each reloads its own saved chunks). ``--distributed`` makes the command line call ``jax.distributed.initialize()`` once, before the config loads
(the config's arrays start the JAX backend, after which JAX refuses to initialise the distributed runtime).
"""

from __future__ import annotations

import time
from pathlib import Path

import jax
import numpy as np

from trajax.app.errors import ConfigError

PART_POLL_S = 0.5


def initialize(coordinator: str | None = None, num_processes: int | None = None,
               process_id: int | None = None) -> None:
    """``jax.distributed.initialize`` once; None arguments are left to JAX's auto-detection (SLURM, Open MPI,
    ``JAX_COORDINATOR_ADDRESS``, ...). Raises ConfigError when it cannot start (for example because a JAX
    computation already ran in this process: the command line calls this before loading the config)."""
    if jax.distributed.is_initialized():
        return
    if num_processes is not None and num_processes < 1:
        raise ConfigError(f"--num-processes: must be >= 1, got {num_processes}")
    if process_id is not None and num_processes is not None and not 0 <= process_id < num_processes:
        raise ConfigError(f"--process-id: must be in 0..{num_processes - 1}, got {process_id}")
    try:
        jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes,
                                   process_id=process_id)
    except ValueError as exc:  # nothing given and nothing auto-detected
        raise ConfigError(f"--distributed: {exc} (give --coordinator, --num-processes and --process-id)") from None
    except RuntimeError as exc:  # the backend already started in this process
        raise ConfigError(f"--distributed: jax.distributed.initialize() failed: {exc}; it must run before any "
                          "JAX computation (use `python -m trajax.run CONFIG --distributed ...`)") from None


def initialize_from_args(args) -> None:
    initialize(getattr(args, "coordinator", None), getattr(args, "num_processes", None),
               getattr(args, "process_id", None))


def process_layout() -> tuple[int, int]:
    """(number of processes, this process's id); (1, 0) without the distributed runtime."""
    return jax.process_count(), jax.process_index()


def part_path(folder: Path, pid: int) -> Path:
    return Path(folder) / f"part_{pid:04d}.npz"


def wait_for_parts(folder: Path, digest: str, ranges: dict[int, tuple[int, int]], timeout_s: float,
                   poll_s: float = PART_POLL_S) -> dict[int, dict]:
    """Poll until the part of every process in ``ranges`` ({pid: (lo, hi)}) exists with this sweep's hash
    and its range; return {pid: arrays}.

    A part from another sweep (other hash or range) or a half-copied file is waited for, never used.
    TimeoutError names the missing processes.
    """
    deadline = time.monotonic() + timeout_s
    parts: dict[int, dict] = {}
    while True:
        for pid, (lo, hi) in ranges.items():
            if pid in parts:
                continue
            p = part_path(folder, pid)
            if not p.is_file():
                continue
            try:
                with np.load(p) as z:
                    if str(z["hash"]) == digest and int(z["lo"]) == lo and int(z["hi"]) == hi:
                        parts[pid] = {k: z[k] for k in z.files}
            except (OSError, ValueError, KeyError, EOFError):
                pass  # being written on a filesystem without atomic rename: try again
        if len(parts) == len(ranges):
            return parts
        if time.monotonic() > deadline:
            missing = sorted(set(ranges) - set(parts))
            raise TimeoutError(f"sweep: no part from process(es) {missing} in {folder} after {timeout_s:g} s")
        time.sleep(poll_s)
