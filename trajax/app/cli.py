"""Command line: ``python -m trajax.run [CONFIG.toml] [--out DIR]``.

Every failure is one line on stderr. Exit status 0: an answer (an infeasible problem is an answer too);
2: bad input (a config key, a robot file, a flag), reported before any output is written; 1: an internal
fault. No partial output is left behind. ``--debug`` adds the traceback.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import traceback
from pathlib import Path

from trajax.app.cache import enable_compilation_cache, show_warnings
from trajax.app.config import load_config
from trajax.app.devices import configure_host_devices
from trajax.app.distributed import initialize_from_args
from trajax.app.errors import ConfigError, InternalError
from trajax.app.modes import RunOptions, run
from trajax.app.plots import preload
from trajax.app.progress import ACTIVITY, stage
from trajax.app.resources import check_memory
from trajax.errors import TrajaxError
from trajax.precision import configure

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


DESCRIPTION = ("Run one trajax config (TOML): evaluate a trajectory, or find the least-energy or minimum-time one "
               "for a robot arm, and write the answer's files (result.json, trajectory.csv, figures).")


def program_name(argv0: str | None = None) -> str:
    """How the command was called, for its usage line: ``trajax`` (the installed script) or
    ``python -m trajax.run``."""
    name = Path(sys.argv[0] if argv0 is None else argv0).name
    return "trajax" if name in ("trajax", "trajax.exe") else "python -m trajax.run"


def help_description(doc: str) -> str:
    """A script's ``--help`` description from its docstring: the first paragraph as one line, without reST
    markup (double backticks)."""
    return " ".join(doc.strip().split("\n\n")[0].split()).replace("``", "")


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog or program_name(), description=DESCRIPTION,
                                epilog="exit status: 0 answer, 1 internal fault, 2 bad input")
    p.add_argument("config", nargs="?", help="run config (TOML); omitted: thesis route 1, evaluate mode")
    p.add_argument("--out", help="output directory (default ./trajax-out/<config name>/)")
    p.add_argument("--resume", action="store_true", help="sweep: continue from saved chunks")
    p.add_argument("--force", action="store_true", help="sweep: allow grids over 10^9 points")
    p.add_argument("--distributed", action="store_true",
                   help="sweep: jax.distributed.initialize() and split the grid over processes")
    p.add_argument("--coordinator", help="distributed: coordinator address host:port")
    p.add_argument("--num-processes", type=int, help="distributed: number of processes")
    p.add_argument("--process-id", type=int, help="distributed: this process's id")
    p.add_argument("--no-animation", action="store_true",
                   help="skip animation.gif (about 1-2 s of a run; every kind that draws one)")
    p.add_argument("--no-viewer", action="store_true",
                   help="skip viewer.html, the 3-D viewer (0.2-1 s of a run; every kind that draws an animation)")
    p.add_argument("--debug", action="store_true", help="print the traceback of an error")
    p.add_argument("--no-cache", action="store_true",
                   help="do not use the persistent compilation cache (also TRAJAX_NO_CACHE=1; the folder is "
                        "$TRAJAX_CACHE_DIR or ~/.cache/trajax/jax)")
    p.add_argument("--host-devices", type=int, metavar="N",
                   help="CPU: JAX host devices the batched calls are sharded over (default: $TRAJAX_HOST_DEVICES, "
                        "else one per usable core; the results do not depend on it)")
    return p


def _fail(args, code: int, message: str) -> int:
    ACTIVITY.close()  # the error is the last line
    if getattr(args, "debug", False):
        traceback.print_exc()
    print(f"trajax: {message}", file=sys.stderr)
    return code


class _PipeSafe:
    """The run's stdout: once the reader of a pipe has gone (``python -m trajax.run ... | head``), writes and
    flushes are dropped instead of raising BrokenPipeError, so that the run still finishes and writes its
    files (it would otherwise end as an internal error with nothing written)."""

    def __init__(self, stream):
        self._stream, self._gone = stream, False

    def write(self, text):
        if not self._gone:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._gone = True
        return len(text)

    def flush(self):
        if not self._gone:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._gone = True

    def __getattr__(self, name):
        return getattr(self._stream, name)


def main(argv: list[str] | None = None) -> int:
    stdout, sys.stdout = sys.stdout, _PipeSafe(sys.stdout)
    try:
        return _main(argv)
    finally:
        sys.stdout = stdout


def _main(argv: list[str] | None) -> int:
    started = time.perf_counter()
    args = build_parser().parse_args(argv)
    configure()  # float64 and the library's XLA options, before the first JAX computation
    show_warnings()  # the library's warnings (a damaged cache entry) as one line each on stderr
    enable_compilation_cache(disabled=args.no_cache)  # before the first compilation of the process
    try:
        configure_host_devices(args.host_devices)  # before the first JAX computation
    except ValueError as exc:
        return _fail(args, EXIT_BAD_INPUT, f"error: {exc}")
    ACTIVITY.start(started)
    try:
        if args.distributed:  # before any JAX computation (loading a robot already makes arrays)
            initialize_from_args(args)
        if args.out:
            check_out_dir(Path(args.out), "--out")  # before the config's robot is even loaded
        if args.config and Path(args.config).is_dir():
            raise ConfigError(f"config: {args.config!r} is a folder, not a config file")
        stage(f"config: reading {args.config or 'the default config'} and its robot")
        cfg = load_config(args.config, force=args.force)
        check_memory(cfg)  # the run's estimated memory against what it may use, before any compile
        out = Path(args.out) if args.out else Path("trajax-out") / cfg.name
        if not args.out:
            check_out_dir(out, "output folder (--out)")
        preload()  # matplotlib for the figures, imported while the run compiles
        run(cfg, out, RunOptions.from_args(args), started=started)
        ACTIVITY.close()
    except KeyboardInterrupt:
        return _fail(args, EXIT_INTERRUPTED, "interrupted")
    except (ConfigError, TrajaxError) as exc:  # bad input (a library error not mapped to a key is one too)
        return _fail(args, EXIT_BAD_INPUT, f"error: {exc}")
    except UnicodeDecodeError as exc:  # a file read as text that is not UTF-8
        return _fail(args, EXIT_BAD_INPUT, f"error: a file is not UTF-8 text ({exc.reason} at byte {exc.start})")
    except InternalError as exc:
        return _fail(args, EXIT_INTERNAL, f"internal error: {exc}" + _hint(args))
    except Exception as exc:  # NonFiniteOutput, the distributed merge's TimeoutError, anything else
        text = str(exc).splitlines()[0] if str(exc) else ""
        return _fail(args, EXIT_INTERNAL, f"internal error: {type(exc).__name__}: {text}" + _hint(args))
    return EXIT_OK


def check_out_dir(out: Path, what: str = "--out") -> None:
    """Refuse (ConfigError, before any computation) an output folder that cannot hold the run's files: a path
    that exists and is not a folder, one below a file, or one whose folder (or nearest existing ancestor,
    where it is to be created) does not take a new file. Tried by creating and removing a temporary file,
    so that the answer is the filesystem's (a read-only mount, permissions, a superuser) and nothing stays."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{what}: {str(out)!r} exists and is not a folder")
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"{what}: cannot create {str(out)!r}: {str(probe)!r} is not a folder")
    try:
        with tempfile.TemporaryFile(dir=probe, prefix=".trajax-probe-"):
            pass
    except OSError as exc:
        where = "" if probe == out else f": its nearest existing folder {str(probe)!r}"
        raise ConfigError(f"{what}: {str(out)!r} is not writable{where} ({exc.strerror or exc})") from None


def _hint(args) -> str:
    return "" if args.debug else " (rerun with --debug for the traceback)"


if __name__ == "__main__":
    sys.exit(main())
