"""MkDocs hook: ``<!-- benchmark: NAME -->`` in a page becomes the record docs/benchmarks/NAME.json, rendered by
experiments/_record.py (its tables, then its machine, versions, device and command). A marker whose record is
missing or incomplete is a build error, never an empty table."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

from mkdocs.exceptions import PluginError

ROOT = Path(__file__).resolve().parents[2]
MARKER = re.compile(r"<!--\s*benchmark:\s*([\w.-]+)\s*-->")


def _writer():
    spec = importlib.util.spec_from_file_location("_record", ROOT / "experiments" / "_record.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def render_markers(markdown: str, where: str = "") -> str:
    """The page with each marker replaced by its rendered record."""
    writer = _writer()

    def one(match: re.Match) -> str:
        name = match.group(1)
        path = writer.record_path(name)
        if not path.is_file():
            raise PluginError(f"{where}: the benchmark marker names {path.relative_to(ROOT)}, which does not "
                              f"exist (run the benchmark with --record)")
        try:
            return writer.render(json.loads(path.read_text(encoding="utf-8")))
        except (ValueError, KeyError, TypeError) as exc:
            raise PluginError(f"{where}: {path.relative_to(ROOT)} does not render: {exc}") from exc

    return MARKER.sub(one, markdown)


def on_page_markdown(markdown, page, config, files):
    return render_markers(markdown, page.file.src_path)
