"""Errors the application reports to users as one line naming the config key or command-line flag."""

from __future__ import annotations

import contextlib

from trajax.errors import TrajaxError


class ConfigError(ValueError):
    """A bad input: the message names the config key (or flag) and what is wrong with it. Exit status 2."""


class InternalError(RuntimeError):
    """A fault of trajax itself (for example a non-finite number about to be written). Exit status 1."""


@contextlib.contextmanager
def config_key(prefix: str, default: str | None = None):
    """Turn a library error raised inside the block into a ConfigError naming ``prefix`` (a config table or
    key) and, when the library names one, its field: ``route`` + field ``end`` -> ``route.end: ...``; an error
    without a field names ``default`` (``robot`` + default ``model`` -> ``robot.model: ...``)."""
    try:
        yield
    except TrajaxError as exc:
        field = exc.field or default
        key = f"{prefix}.{field}" if field and not prefix.endswith(f".{field}") else prefix
        raise ConfigError(f"{key}: {exc}") from None
