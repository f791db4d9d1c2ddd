"""The benchmarks' records: what each benchmark script measured, as the performance page shows it.

A record is one JSON file, ``docs/benchmarks/<benchmark>.json``::

    {"benchmark": name, "command": the command line run (the script relative to the repository root),
     "machine": {"cpu", "cores", "memory_gib", "os", "load_average_start": [1, 5, 15 min],
                 "load_average_end"},
     "versions": {"python", "jax", "jaxlib", "numpy", and the peer libraries the script names},
     "device": {"backend": JAX's default backend, "devices": [its devices]},
     "wall_s": seconds from the record's start (``Record(...)``, first thing in the script) to its write,
     "tables": [{"title", "columns", "rows": [[cell, ...], ...], "note"}]}

A cell is a string (written as it is), an integer or a float (``cell``'s formats), or None (an empty cell).
No dates and no host names. A script writes its record only when run with ``--record`` (``add_record_flag``);
without it the tables are printed and nothing is written, so that a trial run cannot overwrite the
committed record. ``docs/hooks/benchmarks.py`` renders the records into docs/performance.md with ``render``.

This module imports only the standard library at its top (the docs build imports it); JAX is imported when a
record is written.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import os
import platform
import shlex
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RECORDS = ROOT / "docs" / "benchmarks"
KEYS = ("benchmark", "command", "machine", "versions", "device", "wall_s", "tables")
# distribution names of the peer libraries, by the name the record gives them
DISTRIBUTIONS = {"pinocchio": "pin", "mujoco": "mujoco", "mujoco_mjx": "mujoco-mjx"}


def record_path(name: str) -> Path:
    return RECORDS / f"{name}.json"


def add_record_flag(parser) -> None:
    """The scripts' ``--record``: write the record into docs/benchmarks/ (the performance page's source)."""
    parser.add_argument("--record", action="store_true",
                        help="write the record docs/benchmarks/<benchmark>.json, the performance page's source "
                             "(without it the tables are only printed)")


def memory_gib() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    return None


def load_average() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def machine(load_start: list[float]) -> dict:
    if str(HERE) not in sys.path:
        sys.path.insert(0, str(HERE))
    from _machine import cpu_model

    return {"cpu": cpu_model(), "cores": os.cpu_count(), "memory_gib": memory_gib(),
            "os": f"{platform.system()} {platform.release()}", "load_average_start": load_start,
            "load_average_end": load_average()}


def versions(peers=()) -> dict:
    """Python's, JAX's, NumPy's and the peers' versions ("not installed" for a peer that is not)."""
    out = {"python": platform.python_version()}
    for name in ("jax", "jaxlib", "numpy", *peers):
        try:
            out[name] = importlib.metadata.version(DISTRIBUTIONS.get(name, name))
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def device() -> dict:
    import jax

    return {"backend": jax.default_backend(), "devices": [str(d) for d in jax.devices()]}


def command(argv=None) -> str:
    """The command line: ``python`` and the script as run, relative to the repository root where it lies in it."""
    argv = list(sys.argv if argv is None else argv)
    script = Path(argv[0]).resolve()
    if script.is_relative_to(ROOT):
        argv[0] = script.relative_to(ROOT).as_posix()
    return shlex.join(["python", *argv])


class Record:
    """One benchmark's record, started when the script starts (its load average and clock)."""

    def __init__(self, benchmark: str, peers=()):
        self.benchmark, self.peers = benchmark, tuple(peers)
        self.t0, self.load_start = time.perf_counter(), load_average()
        self.tables: list[dict] = []

    def table(self, title: str, columns, rows, note: str = "") -> None:
        rows = [list(r) for r in rows]
        if any(len(r) != len(columns) for r in rows):
            raise ValueError(f"{self.benchmark}: a row of {title!r} has not {len(columns)} cells")
        self.tables.append({"title": title, "columns": list(columns), "rows": rows, "note": note})

    def document(self) -> dict:
        return {"benchmark": self.benchmark, "command": command(), "machine": machine(self.load_start),
                "versions": versions(self.peers), "device": device(),
                "wall_s": round(time.perf_counter() - self.t0, 1), "tables": self.tables}

    def finish(self, write: bool) -> dict:
        """Print the record as the page renders it; with ``write``, write it into docs/benchmarks/."""
        doc = self.document()
        print("\n" + render(doc), flush=True)
        if write:
            RECORDS.mkdir(parents=True, exist_ok=True)
            record_path(self.benchmark).write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n")
            print(f"wrote {record_path(self.benchmark).relative_to(ROOT)}", flush=True)
        return doc


def cell(v) -> str:
    """A cell as the page writes it: integers with thousands separators, floats to 4 significant digits
    (whole numbers from 1,000 up, powers of ten below 0.001), None as empty, strings as they are."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        if abs(v) >= 1000:
            return f"{v:,.0f}"
        if v != 0 and abs(v) < 1e-3:
            return f"{v:.2e}"
        return f"{v:.4g}"
    return str(v)


def missing(doc: dict) -> list[str]:
    """What a record lacks: its keys, the machine's and the versions' essentials, a table with a row."""
    out = [k for k in KEYS if k not in doc]
    out += [f"machine.{k}" for k in ("cpu", "cores", "memory_gib", "os", "load_average_start")
            if not (doc.get("machine") or {}).get(k)]
    out += [f"versions.{k}" for k in ("python", "jax", "jaxlib", "numpy") if not (doc.get("versions") or {}).get(k)]
    if not doc.get("command"):
        out.append("command")
    if not any(t.get("rows") and t.get("columns") for t in doc.get("tables") or []):
        out.append("a table with a row")
    return out


def _escape(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def render(doc: dict) -> str:
    """The record as Markdown: each table (its title in bold, the table, its note), then one line with the
    machine, the versions, the device, the command and the wall time."""
    lack = missing(doc)
    if lack:
        raise ValueError(f"record {doc.get('benchmark', '?')}: missing {', '.join(lack)}")
    parts = []
    for t in doc["tables"]:
        lines = [f"**{_escape(t['title'])}**", "",
                 "| " + " | ".join(_escape(c) for c in t["columns"]) + " |",
                 "|" + "---|" * len(t["columns"])]
        lines += ["| " + " | ".join(_escape(cell(v)) for v in row) + " |" for row in t["rows"]]
        if t.get("note"):
            lines += ["", t["note"]]
        parts.append("\n".join(lines))
    m, v, d = doc["machine"], doc["versions"], doc["device"]
    load = "/".join(f"{x:.2f}" for x in m["load_average_start"])
    if m.get("load_average_end"):
        load += " at the start, " + "/".join(f"{x:.2f}" for x in m["load_average_end"]) + " at the end"
    versions_text = ", ".join(f"{k} {val}" for k, val in v.items())
    devices = d.get("devices") or []
    parts.append(f"*Machine:* {m['cpu']}, {m['cores']} cores, {m['memory_gib']} GiB, {m['os']}; load average "
                 f"(1/5/15 min) {load}. *Versions:* {versions_text}. *Device:* {d.get('backend')} "
                 f"({len(devices)} device{'s' if len(devices) != 1 else ''}: {', '.join(devices)}). "
                 f"*Command:* `{doc['command']}` ({doc['wall_s']:.0f} s).")
    return "\n\n".join(parts) + "\n"
