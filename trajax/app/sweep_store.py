"""The application side of a sweep (the grid and its chunked evaluation are ``trajax.sweep``, the [sweep]
table is parsed by ``trajax.app.config.parse_sweep``): the memory policy for the chunk size, the sweep's hash,
and the chunk store behind ``--resume``.

Completed chunks may be saved as ``chunk_<c>.npz`` files in a chunk
folder together with a manifest holding a hash of everything that determines the numbers (robot, route,
branch, profile, samples, precision, evaluator, grid, C); a resume loads the chunks whose hash matches and
computes the rest.

A resume heals itself: a saved chunk that cannot be read whole and right (truncated, emptied, a flipped bit
caught by the zip's CRC-32 or by the chunk's own BLAKE2b checksum of its values, another sweep's, another
range) is computed again, with one note on stderr; an unreadable manifest is replaced (each chunk carries the
sweep's hash itself); a damaged finished ``sweep.npz`` is recomputed from the chunks or from scratch
(``read_finished``). Nothing a damaged file holds can reach the answer, and none is an internal error.

Units: index_m dimensionless in [35/24, 35/16], tf s, energy J, ratios dimensionless; joints 1-based.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import jax
import numpy as np

from trajax.app.config import RunConfig, SweepSpec
from trajax.app.errors import ConfigError
from trajax.app.outputs import write_json, write_npz
from trajax.sweep import RESULT_FIELDS

# Direct evaluator: about samples * 6 joints * 8 bytes * 32 live [N, 6]-sized arrays per trajectory (IK, its
# two forward-mode derivatives, rates, RNEA intermediates, torques): measured 1.5 kB per sample in float64
# (route 1, 1001 samples, 2081 trajectories: 3.5 GB peak RSS) when its batch was a vmap over the population.
# The effective chunk is capped to what DIRECT_MEMORY_BYTES would hold of such a batch. The batch now maps the
# population one trajectory at a time (``trajax.evaluators.direct.batch_summary``) and holds one trajectory's
# intermediates whatever the chunk; the cap stays, as the bound of a chunk (the unit a sweep saves and resumes)
# at under a second of work (1300 trajectories at 1001 samples: 0.7-0.8 s on a 2-core CPU).
DIRECT_BYTES_PER_SAMPLE = 6 * 8 * 32
DIRECT_MEMORY_BYTES = 2 * 10**9


def effective_chunk(chunk: int, n_points: int, samples: int, evaluator: str, itemsize: int = 8,
                    n_processes: int = 1) -> int:
    """Trajectories per compiled call: ``chunk``, capped for the direct evaluator and by the grid.

    For the direct evaluator the chunk is capped at ``DIRECT_MEMORY_BYTES`` = 2 GB over samples * 6 * itemsize *
    32 bytes per trajectory (samples * 1536 B in float64: 1300 trajectories at 1001 samples in float64, 2601
    in float32; what a vmapped batch held, see above). It is never larger than one
    process's share of the grid, ceil(n_points / n_processes), so that a small grid is not padded to 65536.
    """
    c = int(chunk)
    if evaluator == "direct":
        per_traj = samples * DIRECT_BYTES_PER_SAMPLE * itemsize // 8
        c = min(c, max(1, DIRECT_MEMORY_BYTES // per_traj))
    return max(1, min(c, -(-n_points // max(1, n_processes))))


def grid_hash(cfg: RunConfig, spec: SweepSpec, chunk: int, evaluator: str) -> str:
    """sha256 of everything that fixes the sweep's numbers (not the config's comments or layout)."""
    h = hashlib.sha256()
    traj = cfg.trajectory
    meta = {"robot": [cfg.robot.name, cfg.robot.n_joints, cfg.robot.ik_family], "branch": list(cfg.route.branch), "route": cfg.route.to_json(),
            "profile": traj.profile, "samples": traj.samples, "precision": traj.precision, "evaluator": evaluator,
            "chunk": chunk, "grid": list(spec.grid.shape)}
    h.update(json.dumps(meta, sort_keys=True).encode())

    for leaf in jax.tree_util.tree_leaves((cfg.robot, cfg.route.route)):
        h.update(np.ascontiguousarray(np.asarray(leaf, np.float64)).tobytes())
    h.update(np.ascontiguousarray(spec.grid.index_m).tobytes())
    h.update(np.ascontiguousarray(spec.grid.tf).tobytes())
    return h.hexdigest()


def values_check(values: dict) -> str:
    """BLAKE2b-256 (hex) of a chunk's result arrays: names, dtypes, shapes and bytes, in name order."""
    h = hashlib.blake2b(digest_size=32)
    for k in sorted(values):
        a = np.ascontiguousarray(np.asarray(values[k]))
        h.update(f"{k}\0{a.dtype.str}\0{a.shape}\0".encode() + a.tobytes())
    return h.hexdigest()


def _note(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _problem(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def read_finished(path: Path, digest: str, fields=RESULT_FIELDS) -> dict | None:
    """The flat arrays of a finished ``sweep.npz`` when it is whole and this very sweep's (same hash), else
    None; a file that exists but cannot be read (truncated, emptied, a flipped bit) gets a note."""
    if not path.is_file():
        return None
    try:
        with np.load(path) as z:
            if str(z["hash"]) != digest:
                return None
            return {k: z[k].ravel() for k in fields}
    except Exception as exc:  # BadZipFile, EOFError, zlib.error, ValueError, KeyError, OSError ...
        _note(f"sweep: {path} is damaged ({_problem(exc)}): not reused, the sweep is computed again")
        return None


class ChunkStore:
    """Saved chunks of one sweep: ``<folder>/chunk_<c>.npz`` (c zero-padded to 6 digits) + ``manifest.json``.

    Every chunk file carries the hash, its flat range and a checksum of its values (``values_check``), and is
    written atomically, so a chunk file is either whole and right or computed again (with a note).
    """

    def __init__(self, folder: Path, digest: str):
        self.folder = Path(folder)
        self.digest = digest

    def path(self, c: int) -> Path:
        return self.folder / f"chunk_{c:06d}.npz"

    def check_manifest(self) -> None:
        """Refuse a resume of a different sweep (ConfigError)."""
        manifest = self.folder / "manifest.json"
        if manifest.is_file():
            try:
                old = json.loads(manifest.read_text())
                old = old.get("hash") if isinstance(old, dict) else None
            except (OSError, ValueError) as exc:  # damaged: the chunks' own hashes still decide
                _note(f"sweep: {manifest} is damaged ({_problem(exc)}): replaced; each saved chunk is checked "
                      "against this sweep's hash")
                return
            if old != self.digest:
                raise ConfigError(f"--resume: the saved chunks in {self.folder} belong to a different sweep "
                                  "(config, grid, precision or chunk changed); rerun without --resume")

    def start(self, chunks: range, resume: bool, info: dict) -> int:
        """Open the store for ``chunks``; without ``resume`` the saved ones are discarded. Returns how many saved
        chunk files were discarded (0 with ``resume``)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        discarded = 0
        if resume:
            self.check_manifest()
        else:
            for c in chunks:
                if self.path(c).is_file():
                    discarded += 1
                    self.path(c).unlink()
        write_json(self.folder / "manifest.json", {"hash": self.digest, **info})
        return discarded

    def load(self, c: int, lo: int, hi: int) -> dict | None:
        """Chunk ``c``'s values when its file is whole and right; None (computed again) otherwise."""
        p = self.path(c)
        if not p.is_file():
            return None
        try:
            with np.load(p) as z:
                if str(z["hash"]) != self.digest or int(z["lo"]) != lo or int(z["hi"]) != hi:
                    why = "another sweep's or another range"
                else:
                    values = {k: z[k] for k in RESULT_FIELDS}
                    if str(z["check"]) == values_check(values):
                        return values
                    why = "its values fail their checksum"
        except Exception as exc:  # BadZipFile (a bad CRC-32, a truncated file), EOFError (empty), zlib.error ...
            why = _problem(exc)
        _note(f"sweep: saved chunk {p.name} is damaged ({why}): computing it again")
        return None

    def save(self, c: int, lo: int, hi: int, values: dict) -> None:
        write_npz(self.path(c), hash=np.array(self.digest), lo=np.array(lo), hi=np.array(hi),
                  check=np.array(values_check(values)), **values)

    def remove(self, chunks: range) -> None:
        for c in chunks:
            self.path(c).unlink(missing_ok=True)


