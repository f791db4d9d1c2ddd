"""``python -m trajax.run [CONFIG.toml] [--out DIR]``: the command line (``trajax.app.cli``)."""

import atexit
import os
import sys

from trajax.app.cli import main

__all__ = ["leave", "main"]


def leave(code: int) -> None:
    """End the process with ``code`` once the run has written its files: the exit handlers run (JAX's and any
    other library's), the standard streams are flushed, and the interpreter's own teardown, which frees every
    module and compiled program one by one (a noticeable part of a short run), is left to the operating
    system."""
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (``| head``) or stream: nothing more can reach it
            pass
    os._exit(code)


if __name__ == "__main__":
    leave(main())
