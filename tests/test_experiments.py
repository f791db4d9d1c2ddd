"""Every experiments/*.toml is parsed and run through the command line at few samples, so that the README's
examples cannot rot. Each config is run as written except for its size: samples = 51, a GA of 20 individuals
(energy: 5 generations; time: 3 generations, 3 bisection steps), 2 polish steps, a 3 x 2 sweep grid. All cases
share those sizes, so the compiled programs are shared across routes. The UR5 configs run in tests/test_cli_urdf.py,
which checks their answers' files too."""
import json
import re
from pathlib import Path

import pytest

from trajax.app.config import load_config
from trajax.run import main

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"
CONFIGS = sorted(EXPERIMENTS.glob("*.toml"))
RUN_HERE = [p for p in CONFIGS if not p.stem.startswith("ur5_")]  # the UR5's run in tests/test_cli_urdf.py


def small(text: str) -> str:
    """The config with its sizes cut down (its tables, keys and comments otherwise as written)."""
    text = re.sub(r"(?m)^samples = \d+", "samples = 51", text)
    if "[[moves]]" in text:  # a cycle: its exact split on a coarse time grid and index_m grid
        text = re.sub(r"(?m)^t_steps = \d+", "t_steps = 32", text)
        text = re.sub(r"(?m)^index_m_num = \d+", "index_m_num = 9", text)
        return text + "[ga]\nbits = 10\n" if "[ga]" not in text else text  # the moves' floors on 2^10 genomes
    if re.search(r'(?m)^kind = "energy"', text):
        text += "population = 20\nmax_generations = 5\n[polish]\nsteps = 2\n"
    if re.search(r'(?m)^kind = "time"', text):
        text = re.sub(r'(?m)^kind = "time"', 'kind = "time"\ngenerations = 3\nmax_steps = 3', text)
        text += "population = 20\n[polish]\nsteps = 2\n"
    text = re.sub(r"(?m)^index_m = \{ start = ([^,]+), stop = ([^,]+), num = \d+ \}",
                  r"index_m = { start = \1, stop = \2, num = 3 }", text)
    text = re.sub(r"(?m)^tf = \{ start = ([^,]+), stop = ([^,]+), num = \d+ \}",
                  r"tf = { start = \1, stop = \2, num = 2 }", text)
    return text


def test_there_are_configs():
    assert len(CONFIGS) >= 7


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_config_parses_as_written(path):
    cfg = load_config(path)
    assert cfg.kind in ("energy", "time", "sweep") and cfg.trajectory.samples >= 201  # full size


def test_the_ur5_configs_run_in_the_urdf_cli_tests():
    """tests/test_cli_urdf.py runs the UR5 configs (and checks their answers' files), so they are not run
    twice: the list there must name every one of them."""
    from tests.test_cli_urdf import UR5_EXPERIMENTS

    assert sorted(UR5_EXPERIMENTS) == sorted(p.stem for p in CONFIGS if p.stem.startswith("ur5_"))


@pytest.mark.parametrize("path", RUN_HERE, ids=[p.stem for p in RUN_HERE])
def test_config_runs(path, tmp_path):
    text = path.read_text()
    if "[ga]" in text:
        assert text.rstrip().splitlines()[-1].startswith("seed"), "small() appends to the last table, [ga]"
    cfg = tmp_path / path.name  # a robot file named relative to experiments/ stays the same file
    cfg.write_text(small(text).replace('model = "../', f'model = "{EXPERIMENTS.parent.as_posix()}/'))
    out = tmp_path / "out"
    assert main([str(cfg), "--out", str(out), "--no-animation"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["kind"] == load_config(path).kind and result["samples"] == 51
    assert sorted(result["files"]) == sorted(p.name for p in out.iterdir())
