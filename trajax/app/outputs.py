"""Output files, written atomically (temp file in the same folder + rename), never half-written.

Every writer refuses non-finite numbers: a NaN or Inf that reaches an output is an error, not a value.
"""

from __future__ import annotations

import io
import json
import math
import os
import platform
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

import jax
import numpy as np


class NonFiniteOutput(RuntimeError):
    """A NaN or Inf was about to be written to an output file."""


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _check_finite(obj: Any, where: str = "result") -> None:
    if isinstance(obj, float):
        if not math.isfinite(obj):
            raise NonFiniteOutput(f"{where}: non-finite value {obj}")
    elif isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite(v, f"{where}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _check_finite(v, f"{where}[{i}]")


def to_jsonable(obj: Any) -> Any:
    """numpy / jax scalars and arrays to plain Python."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (np.ndarray, jax.Array)):
        return to_jsonable(np.asarray(obj).tolist())
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: Path, obj: dict) -> Path:
    obj = to_jsonable(obj)
    _check_finite(obj, Path(path).name)
    text = json.dumps(obj, indent=2, allow_nan=False) + "\n"
    return atomic_write_bytes(path, text.encode())


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> Path:
    """Columns of equal length as CSV with a header row, 12 significant digits; -0.0 written as 0."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names]) + 0.0  # -0.0 + 0.0 = 0.0
    if not np.all(np.isfinite(data)):
        bad = [n for n in names if not np.all(np.isfinite(columns[n]))]
        raise NonFiniteOutput(f"{Path(path).name}: non-finite values in columns {bad}")
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", header=",".join(names), comments="", fmt="%.12g")
    return atomic_write_bytes(path, buf.getvalue().encode())


def write_npz(path: Path, **arrays) -> Path:
    """``arrays`` as an uncompressed .npz, written atomically. Uncompressed: deflating route 1's exhaustive
    arrays (729,167 points) took 0.96 s of the run for a file 35 % smaller (8.5 against 13.1 MB); np.savez
    takes 0.02 s."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def device_description() -> str:
    """'cpu x2 (x86_64)' or 'gpu x1 (NVIDIA H100 ...)': platform, count and kind of the local devices."""
    devices = jax.local_devices()
    kind = devices[0].device_kind if devices else "none"
    if devices and devices[0].platform == "cpu":
        kind = platform.machine() or kind
    return f"{devices[0].platform} x{len(devices)} ({kind})"


def trajectory_columns(result) -> dict[str, np.ndarray]:
    """The trajectory CSV's columns: t, s, x, y, z, q1..q6, qd1..qd6, qdd1..qdd6, tau1..tau6 (the drive
    torques tau_d where the robot has drives) and P, the bus power in W (``trajax.drives``; SI, rad)."""
    cols = {"t": result.t, "s": result.s, "x": result.position[:, 0], "y": result.position[:, 1],
            "z": result.position[:, 2]}
    for name, arr in (("q", result.q), ("qd", result.qd), ("qdd", result.qdd), ("tau", result.tau)):
        arr = np.asarray(arr)
        for j in range(arr.shape[1]):
            cols[f"{name}{j + 1}"] = arr[:, j]
    if getattr(result, "power", None) is not None:
        cols["P"] = result.power
    return {k: np.asarray(v) for k, v in cols.items()}


class OutputDir:
    """The files of one run: written into a hidden staging folder inside ``out`` and moved into ``out`` by
    ``commit()`` (``result.json`` last), so that a run that fails leaves no partial output: ``discard()``
    removes the staging folder (and ``out`` itself when this run created it and it is empty)."""

    RESULT = "result.json"

    def __init__(self, out: Path):
        self.out = Path(out)
        self.created = not self.out.exists()
        self.stage: Path | None = None
        self.names: list[str] = []  # files written by this run, in order
        self.removed: list[str] = []  # files of the earlier run that this run did not write, removed at commit
        self._after: list = []
        self._earlier = self._earlier_files()

    def _earlier_files(self) -> list[str]:
        """The files an earlier trajax run recorded in ``out/result.json`` (its ``files``): plain names only."""
        try:
            files = json.loads((self.out / self.RESULT).read_text(encoding="utf-8")).get("files", [])
        except (OSError, ValueError, AttributeError):
            return []
        if not isinstance(files, list):
            return []
        return [n for n in files if isinstance(n, str) and n and "/" not in n and "\\" not in n
                and not n.startswith(".") and n != self.RESULT]

    def after_commit(self, fn) -> None:
        """Call ``fn()`` once the files are in ``out`` (e.g. remove what they supersede)."""
        self._after.append(fn)

    def path(self, name: str) -> Path:
        """Where to write output file ``name`` (in the staging folder); records it."""
        if self.stage is None:
            self.out.mkdir(parents=True, exist_ok=True)
            self.stage = Path(tempfile.mkdtemp(prefix=".trajax-staging-", dir=self.out))
        if name not in self.names:
            self.names.append(name)
        return self.stage / name

    def commit(self) -> None:
        """Move every staged file into ``out``; result.json goes last, so that it vouches for the others."""
        if self.stage is None:
            for fn in self._after:
                fn()
            return
        order = [n for n in self.names if n != self.RESULT] + [n for n in self.names if n == self.RESULT]
        for name in order:
            os.replace(self.stage / name, self.out / name)
        os.rmdir(self.stage)
        self.stage = None
        self._remove_earlier()
        for fn in self._after:
            fn()

    def _remove_earlier(self) -> None:
        """Remove the files of the earlier run in ``out`` (those its result.json listed) that this run did not
        write, so that the folder holds one run's files: a convergence.png of an earlier energy run is not
        left beside an evaluate run's result. Files trajax did not write are never touched."""
        for name in self._earlier:
            p = self.out / name
            if name not in self.names and p.is_file() and not p.is_symlink():
                try:
                    p.unlink()
                    self.removed.append(name)
                except OSError:
                    pass
        if self.removed:
            print(f"trajax: removed {len(self.removed)} file(s) of an earlier run in {self.out} that this run "
                  f"does not write: {', '.join(self.removed)}", file=sys.stderr)

    def discard(self) -> None:
        if self.stage is not None:
            shutil.rmtree(self.stage, ignore_errors=True)
            self.stage = None
        if self.created and self.out.is_dir() and not any(self.out.iterdir()):
            self.out.rmdir()
