"""The documentation: README.md and the MkDocs site in docs/.

* ``mkdocs build --strict`` succeeds (every page in the navigation, every link and anchor between pages
  resolves, every API entry renders from its docstring); a missing mkdocs is a failure, not a skip.
* Every fenced ``toml`` block parses. Convention, written on the line before the block:
    - no marker, or ``<!-- toml: config -->``: a complete run config (``parse_config``, paths relative to the
      repository root);
    - ``<!-- toml: fragment -->``: merged over the default run config (``DEFAULT_CONFIG``): each table the
      fragment gives replaces the default's table of that name, and ``[[moves]]`` replaces ``[route]``;
    - ``<!-- toml: robot -->``: a robot file (``robot_from_dict``).
* Every fenced ``python`` block runs. The README's "From Python" block is run and checked by
  tests/test_readme_example.py.
* The README's expected output of the default run is what the run prints, but for its timings.
* Every ``python -m trajax.run`` command in a ``bash`` block parses with the command line's own parser and
  names config files that exist.
* The performance page: each ``<!-- benchmark: NAME -->`` marker names a record docs/benchmarks/NAME.json that
  exists and renders (the strict build's page shows it; a missing record fails the hook), each record is
  complete (machine, versions, command, a table with rows) and named by a marker, and each benchmark script in
  experiments/ names its record and is the command that record ran.
* Every config key the parser reads appears in docs/guide.md, and every robot-file key in docs/robots.md. The
  config keys are collected from the parser itself (``Table._get`` records them while representative configs
  are parsed), and a source scan of the parser makes sure the representative configs reach every key it
  reads, so that neither list can drift.
"""

from __future__ import annotations

import ast
import contextlib
import html
import importlib.util
import json
import os
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from trajax.app import config as config_module
from trajax.app.cli import build_parser
from trajax.app.config import DEFAULT_CONFIG, TOP_TABLES, parse_config

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.glob("*.md"))
MARKDOWN = [ROOT / "README.md", *PAGES]
RECORDS = DOCS / "benchmarks"
_MARKER = re.compile(r"<!--\s*benchmark:\s*([\w.-]+)\s*-->")
# the benchmark scripts: each writes its record through experiments/_record.py
BENCH_SCRIPTS = sorted([*(ROOT / "experiments").glob("bench_*.py"), ROOT / "experiments" / "speedup_ga.py",
                        ROOT / "experiments" / "topp_bound.py"])

_FENCE = re.compile(r"(?:<!--\s*toml:\s*([\w-]+)\s*-->[ \t]*\n)?^```(\w*)[ \t]*\n(.*?)^```[ \t]*$",
                    re.S | re.M)
_TOML_KINDS = ("config", "fragment", "robot")


def _blocks(lang: str):
    """(path, line, marker, code) of every fenced block of ``lang`` in README.md and docs/*.md."""
    out = []
    for path in MARKDOWN:
        text = path.read_text(encoding="utf-8")
        for m in _FENCE.finditer(text):
            if m.group(2) == lang:
                line = text.count("\n", 0, m.start(3)) + 1
                out.append((path, line, m.group(1), m.group(3)))
    return out


def _id(block) -> str:
    path, line, *_ = block
    return f"{path.relative_to(ROOT)}:{line}"


def _readme_from_python() -> str:
    """The README's "From Python" block, as tests/test_readme_example.py extracts it."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("\n## From Python\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)[0]


# --------------------------------------------------------------------------- the site
def test_mkdocs_build_strict(tmp_path):
    missing = []
    for module in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python"):
        try:
            found = importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:  # the parent package of a dotted name is missing
            found = False
        if not found:
            missing.append(module)
    assert not missing, (f"{', '.join(missing)} not installed: the test extra installs them "
                         "(pip install -e \".[test]\")")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
                           str(ROOT / "mkdocs.yml"), "--site-dir", str(tmp_path / "site")],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}"
    for page in PAGES:
        built = tmp_path / "site" / ("index.html" if page.stem == "index" else f"{page.stem}/index.html")
        assert built.is_file(), f"{page.name} was not built (is it in mkdocs.yml's nav?)"
        html_text = built.read_text(encoding="utf-8")
        for name in _markers(page):  # the hook rendered each record: its command and tables are on the page
            doc = json.loads((RECORDS / f"{name}.json").read_text(encoding="utf-8"))
            assert html.escape(doc["command"], quote=False) in html_text, f"{page.name}: {name} not rendered"
            assert html_text.count("<table>") >= len(doc["tables"]), f"{page.name}: {name}'s tables missing"
        assert not _MARKER.search(html_text), f"{page.name}: a benchmark marker was left in the page"


def test_readme_links_resolve():
    """Relative links in README.md (outside HTML comments) name files that exist."""
    text = re.sub(r"<!--.*?-->", "", (ROOT / "README.md").read_text(encoding="utf-8"), flags=re.S)
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    assert links, "the README links into docs/"
    missing = [link for link in links if "://" not in link and not (ROOT / link).exists()]
    assert not missing, f"README.md links to missing files: {missing}"


# Lines of the README's expected output that vary from run to run (timings) or with --no-animation.
_VARYING = ("animation.gif:", "evaluation", "wall time", "output", "trajax [")


def test_readme_expected_output_of_the_default_run(tmp_path, capsys, monkeypatch):
    """The tour's first block is what ``python -m trajax.run`` prints, but for its timings."""
    from trajax.run import main

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    tour = text.split("\n## A five-minute tour\n", 1)[1]
    expected = re.findall(r"```text\n(.*?)```", tour, flags=re.S)[0]
    monkeypatch.chdir(tmp_path)
    assert main(["--no-animation"]) == 0
    printed = {line.strip() for line in capsys.readouterr().out.splitlines()}
    stale = [line for line in expected.splitlines()
             if not line.strip().startswith(_VARYING) and line.strip() not in printed]
    assert not stale, f"README.md's expected output of the default run differs from the run's: {stale}"


# --------------------------------------------------------------------------- the performance page
def _markers(page: Path) -> list[str]:
    return _MARKER.findall(page.read_text(encoding="utf-8"))


def _module(path: Path):
    spec = importlib.util.spec_from_file_location(f"_docs_test_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def hook():
    return _module(DOCS / "hooks" / "benchmarks.py")


@pytest.fixture(scope="module")
def writer(hook):
    return hook._writer()


def _records() -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text(encoding="utf-8")) for p in sorted(RECORDS.glob("*.json"))}


def test_every_marker_names_a_record_that_renders(hook):
    markers = {name for page in PAGES for name in _markers(page)}
    assert markers, "docs/performance.md shows the benchmark records through <!-- benchmark: NAME --> markers"
    missing = sorted(name for name in markers if not (RECORDS / f"{name}.json").is_file())
    assert not missing, f"markers name records that do not exist: {missing}"
    page = (DOCS / "performance.md").read_text(encoding="utf-8")
    rendered = hook.render_markers(page, "performance.md")
    assert not _MARKER.search(rendered)
    for name in markers:
        doc = json.loads((RECORDS / f"{name}.json").read_text(encoding="utf-8"))
        assert f"`{doc['command']}`" in rendered and all(f"**{t['title']}**" in rendered for t in doc["tables"])


def test_a_missing_record_fails_the_build(hook):
    from mkdocs.exceptions import PluginError

    with pytest.raises(PluginError, match=r"docs/benchmarks/no_such_benchmark\.json, which does not exist"):
        hook.render_markers("text\n<!-- benchmark: no_such_benchmark -->\n", "performance.md")


def test_every_record_is_complete_and_shown(writer):
    records = _records()
    assert records, "docs/benchmarks/ holds the benchmarks' records"
    shown = {name for page in PAGES for name in _markers(page)}
    for name, doc in records.items():
        assert writer.missing(doc) == [], f"{name}.json lacks {writer.missing(doc)}"
        assert doc["benchmark"] == name and doc["command"].startswith("python experiments/"), name
        assert doc["device"]["backend"] and doc["device"]["devices"], name
        for table in doc["tables"]:
            assert table["title"] and table["rows"], f"{name}: an empty table {table['title']!r}"
            assert all(len(row) == len(table["columns"]) for row in table["rows"]), f"{name}: {table['title']}"
    assert sorted(set(records) - shown) == [], "records that no page shows"


@pytest.mark.parametrize("script", BENCH_SCRIPTS, ids=[p.stem for p in BENCH_SCRIPTS])
def test_each_benchmark_script_names_its_record(script):
    """A script and its record cannot drift apart: the script names the record, takes --record, and the record
    is of a run of that script."""
    source = script.read_text(encoding="utf-8")
    names = re.findall(r"\bRecord\(\s*\"([\w.-]+)\"", source)
    assert len(names) == 1, f"{script.name}: Record(\"NAME\") once, not {names}"
    assert "add_record_flag(" in source and "--record" in ast.get_docstring(ast.parse(source)), script.name
    doc = json.loads((RECORDS / f"{names[0]}.json").read_text(encoding="utf-8"))
    assert shlex.split(doc["command"])[1] == f"experiments/{script.name}", (script.name, doc["command"])


def test_the_writer_renders_a_record(writer):
    doc = {"benchmark": "demo", "command": "python experiments/demo.py --record",
           "machine": {"cpu": "CPU X", "cores": 2, "memory_gib": 8.0, "os": "Linux 6", "load_average_start":
                       [1.0, 0.5, 0.25], "load_average_end": [2.0, 1.0, 0.5]},
           "versions": {"python": "3.11.7", "jax": "0.10.2", "jaxlib": "0.10.2", "numpy": "2.4.6"},
           "device": {"backend": "cpu", "devices": ["cpu:0"]}, "wall_s": 12.34,
           "tables": [{"title": "A | B", "columns": ["n", "rate", "ratio"],
                       "rows": [[1000, 12345.6, "2.0×"], [10, 0.000123, None]], "note": "A note."}]}
    assert writer.render(doc) == (
        "**A \\| B**\n\n| n | rate | ratio |\n|---|---|---|\n| 1,000 | 12,346 | 2.0× |\n| 10 | 1.23e-04 |  |\n\n"
        "A note.\n\n*Machine:* CPU X, 2 cores, 8.0 GiB, Linux 6; load average (1/5/15 min) 1.00/0.50/0.25 at "
        "the start, 2.00/1.00/0.50 at the end. *Versions:* python 3.11.7, jax 0.10.2, jaxlib 0.10.2, numpy "
        "2.4.6. *Device:* cpu (1 device: cpu:0). *Command:* `python experiments/demo.py --record` (12 s).\n")
    assert [writer.cell(v) for v in (0.2347291, 626.31, 1.0, 3, True)] == ["0.2347", "626.3", "1", "3", "yes"]
    doc["tables"][0]["rows"] = []
    with pytest.raises(ValueError, match="missing a table with a row"):
        writer.render(doc)


# --------------------------------------------------------------------------- code blocks
def _merged_over_default(fragment: str) -> str:
    """DEFAULT_CONFIG with each table the fragment gives replaced by the fragment's ([[moves]] replaces
    [route]). Tables are cut at their headers, which is all DEFAULT_CONFIG's flat layout needs."""
    given = set(tomllib.loads(fragment))
    drop = given | ({"route"} if "moves" in given else set())
    kept, keep = [], True
    for line in DEFAULT_CONFIG.splitlines():
        header = re.match(r"^\[\[?([\w.]+)\]\]?", line)
        if header:
            keep = header.group(1).split(".")[0] not in drop
        if keep:
            kept.append(line)
    return "\n".join(kept) + "\n" + fragment


TOML_BLOCKS = _blocks("toml")


def test_there_are_toml_blocks():
    assert len(TOML_BLOCKS) >= 5 and all(b[2] in (None, *_TOML_KINDS) for b in TOML_BLOCKS), \
        [(_id(b), b[2]) for b in TOML_BLOCKS if b[2] not in (None, *_TOML_KINDS)]


@pytest.mark.parametrize("block", TOML_BLOCKS, ids=_id)
def test_toml_block_parses(block):
    path, line, marker, code = block
    where = f"{path.relative_to(ROOT)}:{line}"
    if marker == "robot":
        import trajax

        robot = trajax.robot_from_dict(tomllib.loads(code), source=where)
        assert robot.n_joints == len(tomllib.loads(code)["joints"])
        return
    text = _merged_over_default(code) if marker == "fragment" else code
    parse_config(text, "docs", ROOT)  # raises ConfigError naming the key


PYTHON_BLOCKS = [b for b in _blocks("python") if b[3] != _readme_from_python()]


def test_readme_from_python_is_run_by_its_own_test():
    source = (ROOT / "tests" / "test_readme_example.py").read_text(encoding="utf-8")
    assert "## From Python" in source and "exec(compile(readme_example()" in source
    assert PYTHON_BLOCKS, "the docs hold python blocks besides the README's From Python example"


@pytest.mark.parametrize("block", PYTHON_BLOCKS, ids=_id)
def test_python_block_runs(block, capsys, tmp_path, monkeypatch):
    """Every Python block runs, in a scratch folder (a block may write files, as a user's would)."""
    monkeypatch.chdir(tmp_path)
    path, line, _, code = block
    exec(compile(code, f"{path.relative_to(ROOT)}:{line}", "exec"), {"__name__": "__docs__"})


def _cli_commands():
    out = []
    for path, line, _, code in _blocks("bash"):
        for i, text in enumerate(code.splitlines()):
            command = text.split(" #")[0].strip().rstrip("&").strip()
            command = command.removeprefix("pip install -e . && ")
            if command.startswith("python -m trajax.run"):
                out.append((path, line + i, command))
    return out


def test_cli_commands_in_docs_parse():
    commands = _cli_commands()
    assert len(commands) >= 8
    parser = build_parser()
    for path, line, command in commands:
        argv = shlex.split(command)[3:]
        try:
            args = parser.parse_args(argv)
        except SystemExit:
            pytest.fail(f"{path.relative_to(ROOT)}:{line}: {command!r} does not parse")
        if args.config and args.config.startswith("experiments/"):
            assert (ROOT / args.config).is_file(), f"{path.relative_to(ROOT)}:{line}: no {args.config}"


# --------------------------------------------------------------------------- config keys in the guide
# Representative configs: together they take every branch of the parser that reads a key. A key the parser
# gains is found by the source scan below until a config here reaches it.
_LINE = """
[robot]
model = "thesis"
[route]
kind = "line"
start = [0.4, 0.0, 0.5]
end = [0.15, 0.0, 0.5]
rpy_deg = [180.0, 0.0, 0.0]
rpy_deg_end = [170.0, 10.0, 0.0]
q_seed_deg = [0.0, -60.0, 0.0, 0.0, 60.0, 0.0]
branch = { shoulder = 1, elbow = 1, wrist = -1 }
"""
REPRESENTATIVE = {
    "evaluate": _LINE + """
[trajectory]
profile = "octic"
samples = 101
index_m = 1.8
tf = 1.0
precision = "float64"
evaluator = "direct"
[objective]
kind = "evaluate"
""",
    "trapezoid": _LINE + """
[trajectory]
profile = "trapezoid"
cruise_ratio = 1.5
tf = 1.0
""",
    "joint": """
[robot]
model = "panda"
[route]
kind = "joint"
q_start_deg = [0.0, 0.0, 0.0, -90.0, 0.0, 90.0, 0.0]
q_end_deg = [30.0, 10.0, 0.0, -80.0, 0.0, 100.0, 10.0]
[trajectory]
index_m = 1.8
tf = 1.0
""",
    "urdf": """
[robot]
model = "tests/data/ur5.urdf"
base_link = "base_link"
tip_link = "tool0"
[robot.limits]
shoulder_pan_joint = { tau_max = 150.0, qd_max = 3.14 }
[route]
start = [0.5337, 0.3104, 0.1228]
end = [0.40, 0.10, 0.30]
[trajectory]
index_m = 1.8
tf = 1.0
""",
    "energy": _LINE + """
[trajectory]
tf = 1.0
[objective]
kind = "energy"
method = "ga"
certify = true
energy = "thesis"
[ga]
population = 100
bits = 20
mutation_bits = 5
tol = 1e-6
max_generations = 200
seed = 0
elitism = 0
converge_count = 96
[polish]
steps = 50
""",
    "time": _LINE + """
[trajectory]
tf = 1.0
[objective]
kind = "time"
method = "ga-bisection"
tf_lo = 0.2
tol_tf = 1e-3
tol_r = 1e-3
max_steps = 40
tf_max_cap = 60.0
generations = 20
certify = false
""",
    "optimal": _LINE + """
[trajectory]
profile = "optimal"
samples = 1001
tf = 1.0
[objective]
kind = "energy"
energy = "thesis"
[optimal]
intervals = 1000
path_jerk_max = 2000.0
scp_iterations = 30
""",
    "optimal-joint-jerk": _LINE + """
[trajectory]
profile = "optimal"
[objective]
kind = "time"
[optimal]
joint_jerk_max = [1000.0, 1000.0, 2000.0, 5000.0, 5000.0, 5000.0]
""",
    "octic-best-timing": _LINE + """
[trajectory]
tf = 1.0
[objective]
kind = "energy"
best_timing = false
""",
    "output": _LINE + """
[trajectory]
index_m = 1.8
tf = 1.0
[output]
rate_hz = 500.0
formats = ["csv", "ros2_yaml", "json"]
""",
    "waypoints": """
[robot]
model = "ur5"
[route]
kind = "waypoints"
points = [[-0.58, 0.21, 0.30], [-0.47, -0.40, 0.30]]
blend_radius = [0.05, 0.05]
start_q_deg = [-30.0, -60.0, 100.0, -130.0, -90.0, 0.0]
end_q_deg = [30.0, -60.0, 100.0, -130.0, -90.0, 0.0]
[trajectory]
index_m = 1.8
tf = 1.0
""",
    "exhaustive": _LINE + """
[trajectory]
tf = 1.0
[objective]
kind = "exhaustive"
target = "energy"
step = 1e-3
chunk = 4096
""",
    "sweep-num-step": _LINE + """
[objective]
kind = "sweep"
[sweep]
index_m = { start = 1.5, stop = 2.0, num = 5 }
tf = { start = 0.5, stop = 1.0, step = 0.25 }
chunk = 1024
part_timeout_s = 60.0
""",
    "sweep-step-num": _LINE + """
[objective]
kind = "sweep"
[sweep]
index_m = { start = 1.5, stop = 2.0, step = 0.1 }
tf = { start = 0.5, stop = 1.0, num = 3 }
""",
    "cycle-evaluate": """
[robot]
model = "thesis"
[[moves]]
kind = "line"
start = [0.4, 0.0, 0.4]
end = [0.4, 0.0, 0.5]
rpy_deg = [180.0, 0.0, 0.0]
rpy_deg_end = [180.0, 0.0, 10.0]
q_seed_deg = [0.0, -60.0, 0.0, 0.0, 60.0, 0.0]
branch = { shoulder = 1, elbow = 1, wrist = 1 }
dwell_s = 0.2
index_m = 1.8
tf = 0.5
[[moves]]
kind = "joint"
q_start_deg = [0.0, -60.0, 0.0, 0.0, 60.0, 0.0]
q_end_deg = [10.0, -60.0, 0.0, 0.0, 60.0, 0.0]
index_m = 1.8
tf = 0.5
[objective]
kind = "evaluate"
""",
    "cycle-energy": """
[robot]
model = "thesis"
[[moves]]
start = [0.4, 0.0, 0.4]
end = [0.4, 0.0, 0.5]
[trajectory]
cycle_time = 1.0
[objective]
kind = "energy"
method = "exact"
t_steps = 64
index_m_num = 17
""",
    "cycle-time": """
[robot]
model = "thesis"
[[moves]]
start = [0.4, 0.0, 0.4]
end = [0.4, 0.0, 0.5]
[objective]
kind = "time"
method = "exact"
""",
    "cycle-sweep": """
[robot]
model = "thesis"
[[moves]]
start = [0.4, 0.0, 0.4]
end = [0.4, 0.0, 0.5]
[objective]
kind = "sweep"
[sweep]
cycle_time_max = 2.0
t_steps = 64
index_m_num = 17
""",
}


def _dotted(table: str, key: str) -> str | None:
    """The key as the guide writes it: moves[2] -> moves, robot.limits.<joint name> -> robot.limits.<joint>;
    None for the joint names themselves (the keys of [robot.limits] are the user's)."""
    if table == "robot.limits":
        return None
    table = re.sub(r"^moves\[\d+\]", "moves", table)
    table = re.sub(r"^robot\.limits\.[^.]+$", "robot.limits.<joint>", table)
    return f"{table}.{key}"


@pytest.fixture(scope="module")
def parser_keys() -> set[str]:
    """Every dotted config key the parser reads while it parses the representative configs."""
    seen: set[tuple[str, str]] = set()
    original = config_module.Table._get

    def recording_get(self, key, default):
        seen.add((self.name, key))
        return original(self, key, default)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(config_module.Table, "_get", recording_get)
        for name, text in REPRESENTATIVE.items():
            parse_config(text, name, ROOT)
    return {d for d in (_dotted(t, k) for t, k in seen) if d is not None}


def _source_keys() -> dict[str, list[str]]:
    """Literal keys passed to a Table's readers anywhere in trajax/app, with where they are read."""
    readers = {"number", "string", "boolean", "vector", "table", "raw", "has", "reject", "_get"}
    out: dict[str, list[str]] = {}
    for path in sorted((ROOT / "trajax" / "app").rglob("*.py")):
        source = path.read_text(encoding="utf-8")
        if "Table" not in source:
            continue
        def reads(node, arg) -> bool:
            return (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr in readers and bool(node.args) and arg(node.args[0]))

        for node in ast.walk(ast.parse(source)):
            where = f"{path.relative_to(ROOT)}:{getattr(node, 'lineno', 0)}"
            if reads(node, lambda a: isinstance(a, ast.Constant) and isinstance(a.value, str)):
                out.setdefault(node.args[0].value, []).append(where)
            # for key in ("a", "b"): table.number(key, ...)
            if (isinstance(node, ast.For) and isinstance(node.target, ast.Name) and isinstance(node.iter, ast.Tuple)
                    and all(isinstance(e, ast.Constant) and isinstance(e.value, str) for e in node.iter.elts)):
                name = node.target.id
                if any(reads(n, lambda a: isinstance(a, ast.Name) and a.id == name)
                       for stmt in node.body for n in ast.walk(stmt)):
                    for e in node.iter.elts:
                        out.setdefault(e.value, []).append(where)
    return out


def test_representative_configs_reach_every_key_the_parser_reads(parser_keys):
    reached = {part for key in parser_keys for part in key.split(".")}
    unreached = {k: where for k, where in _source_keys().items() if k not in reached}
    assert not unreached, ("config keys read by the parser that no representative config in "
                           "tests/test_docs.py reaches (add a config that uses them to REPRESENTATIVE, and "
                           f"document them in docs/guide.md): {unreached}")


def test_every_config_key_is_in_the_guide(parser_keys):
    guide = (DOCS / "guide.md").read_text(encoding="utf-8")
    missing = sorted(k for k in parser_keys if f"`{k}`" not in guide and f"`{k}." not in guide)
    assert not missing, f"config keys missing from docs/guide.md (write each as `table.key`): {missing}"
    tables = sorted(t for t in TOP_TABLES if f"`[{t}]`" not in guide and f"`[[{t}]]`" not in guide)
    assert not tables, f"config tables missing from docs/guide.md (write each as `[table]`): {tables}"


def test_every_robot_file_key_is_in_robots_page():
    from trajax.parsers import _JOINT_KEYS, _TOP_KEYS
    from trajax.robot import DRIVE_KEYS

    page = (DOCS / "robots.md").read_text(encoding="utf-8")
    missing = sorted(k for k in (*_TOP_KEYS, *_JOINT_KEYS, *DRIVE_KEYS) if f"`{k}`" not in page)
    assert not missing, f"robot-file keys missing from docs/robots.md: {missing}"
