"""The command line in the optimiser modes: every output, one answer everywhere, the settings needed to rerun,
an infeasible exact problem as an answer, and one-line errors (exit 2) that write nothing.

Every run here uses 101 (energy) or 51 (time, exact) samples and small GAs: the tests check what the command
line does with the library's answers, not the answers (tests/test_optimise.py does that).
"""
import json

import numpy as np
import pytest

from trajax.run import main

CONFIG = """
[robot]
model = "thesis"
[route]
start = [0.4, 0.25, 0.5]
end = [-0.4, 0.25, 0.5]
[trajectory]
samples = 101
tf = 1.0
[objective]
kind = "energy"
{extra}
"""

TIME = """
[route]
start = [0.4, 0.0, 0.5]
end = [0.15, 0.0, 0.5]
[trajectory]
samples = 51
tf = 1.0
[objective]
kind = "time"
generations = 4
max_steps = 6
tol_tf = 0.01
[ga]
population = 20
[polish]
steps = 20
"""


def test_energy_run_writes_every_output(tmp_path):
    cfg = tmp_path / "route3_energy.toml"
    cfg.write_text(CONFIG.format(extra=""))
    out = tmp_path / "out"
    assert main([str(cfg), "--out", str(out), "--no-animation"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"result.json", "trajectory.csv", "torques_speeds.png", "convergence.png"} <= names
    assert "animation.gif" not in names  # --no-animation
    assert not [n for n in names if n.startswith(".")]  # no temp or staging files left behind
    result = json.loads((out / "result.json").read_text())
    for key in ("objective", "index_m", "tf", "energy_J", "max_torque_ratio", "max_speed_ratio", "feasible",
                "generations", "evaluations", "wall_s", "search_s", "compile_s", "seed", "config"):
        assert key in result
    assert result["feasible"] and result["evaluations"] == 100 * (result["generations"] + 1)
    assert result["wall_s"] >= result["search_s"] + result["compile_s"]  # the whole run
    assert result["config"]["ga"]["max_generations"] == 200 and result["config"]["polish"]["steps"] == 50
    assert sorted(result["files"]) == sorted(names)
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t_s", "s_path", "q_joint1_rad"] and header[-9:-7] == ["tau_joint6_Nm", "P_W"]
    assert len(header) == 34


@pytest.fixture(scope="module")
def time_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("time")
    (folder / "t.toml").write_text(TIME)
    assert main([str(folder / "t.toml"), "--out", str(folder / "out"), "--no-animation"]) == 0
    return folder / "out", json.loads((folder / "out" / "result.json").read_text())


def test_time_run_shows_one_answer_everywhere(time_run):
    out, r = time_run
    assert r["ratio"] == max(r["max_torque_ratio"], r["max_speed_ratio"])  # both of the answer's point
    assert r["tf_min"] == r["tf"]
    t = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)[:, 0]
    assert t[-1] == pytest.approx(r["tf"], rel=1e-12)  # the CSV is the answer's trajectory
    assert r["perturbation"]["tf_plus"]["index_m"] == r["index_m"]
    assert r["perturbation"]["tf_plus"]["tf"] == pytest.approx(r["tf"] + 1e-3, rel=1e-12)
    if r["answer"] == "polish":
        assert r["ga_answer"]["tf"] == r["polish"]["ga_tf"] and r["tf"] == r["polish"]["tf"] <= r["ga_answer"]["tf"]
    else:
        assert "ga_answer" not in r


def test_time_convergence_is_the_answer_s_ga_run(time_run):
    """convergence.png's history is the GA run behind the answer, not a rerun with another key."""
    _, r = time_run
    conv = r["convergence"]
    assert conv["history_best"][-1] == r["ga_bisection_ratio"]
    answer_tf = r["ga_answer"]["tf"] if "ga_answer" in r else r["tf"]
    assert conv["tf"] == answer_tf


def test_time_run_records_every_setting(time_run):
    _, r = time_run
    obj = r["config"]["objective"]
    assert (obj["tf_lo"], obj["tol_tf"], obj["tol_r"], obj["max_steps"], obj["tf_max_cap"], obj["generations"]) == \
        (0.2, 0.01, 1e-3, 6, 60.0, 4)
    assert r["settings"]["generations"] == 4
    assert "max_generations" not in r["ga"] and r["ga"]["population"] == 20


def test_exact_with_no_feasible_trajectory_is_an_answer(tmp_path, capsys):
    cfg = tmp_path / "e.toml"
    cfg.write_text(CONFIG.format(extra='method = "exact"').replace("samples = 101", "samples = 51")
                   .replace("tf = 1.0", "tf = 0.1"))
    out = tmp_path / "out"
    assert main([str(cfg), "--out", str(out), "--no-animation"]) == 0
    r = json.loads((out / "result.json").read_text())
    assert r["feasible"] is False and r["violation"] > 0 and r["answer"] == "least-violating"
    assert r["violation"] == pytest.approx(r["ratio"] - 1.0)
    assert r["index_m"] is not None and (out / "trajectory.csv").is_file()
    assert "INFEASIBLE" in capsys.readouterr().out


@pytest.mark.parametrize("extra, message", [
    ("[ga]\npopulation = 1", "ga.population: must be >= 2"),
    ("[ga]\nbits = 1", "ga.bits: must be in 2..30"),
    ("[ga]\nbits = 31", "ga.bits: must be in 2..30"),
    ("[ga]\ntol = 0.0", "ga.tol: must be > 0"),
    ("[ga]\nmutation = 3", "ga.mutation: unknown key; did you mean mutation_bits?"),
    ("[ga]\nseed = -1", "ga.seed: must be >= 0"),
    ("[ga]\nelitism = 100", "ga.elitism: must be in 0..population-1"),
    ("[sweep]\nchunk = 3", "sweep: this table is not used by kind = \"energy\""),
    ("tf_lo = 0.1", "objective.tf_lo: not used by kind = \"energy\""),
])
def test_bad_ga_values_exit_2(tmp_path, capsys, extra, message):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(CONFIG.format(extra=extra))
    out = tmp_path / "out"
    assert main([str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not out.exists()


TIME_KIND = CONFIG.format(extra="").replace('kind = "energy"', 'kind = "time"')


@pytest.mark.parametrize("text, message", [
    (CONFIG.format(extra="").replace("tf = 1.0", "tf = 0.0"), "trajectory.tf: must be >= 0.001 and <= 100000.0, got 0.0"),
    (CONFIG.format(extra="").replace('kind = "energy"', 'kind = "speed"'), "objective.kind: expected one of"),
    (CONFIG.format(extra="tf_lo = 2.0").replace('kind = "energy"', 'kind = "time"'), "objective.tf_lo: must be < tf_hi"),
    (TIME_KIND.replace("tf = 1.0", "tf = 0.1"),
     "objective.tf_lo: the default tf_lo = 0.2 s is not below tf_hi = trajectory.tf = 0.1 s; set objective.tf_lo"),
    (TIME_KIND + "[ga]\nmax_generations = 5\n", "ga.max_generations: not used by kind = \"time\""),
    (CONFIG.format(extra="").replace("samples = 101", "samples = 101\nindex_m = 1.8"),
     "trajectory.index_m: not used by kind = \"energy\""),
    (CONFIG.format(extra="").replace("samples = 101", "samples = 2"), "trajectory.samples: must be >= 3"),
    (CONFIG.format(extra="").replace("[0.4, 0.25, 0.5]", "[0.4, 0.25]"), "route.start: expected a list of 3"),
    (CONFIG.format(extra="").replace("[0.4, 0.25, 0.5]", "[0.9, 0.25, 0.5]"), "out of reach by"),
    (CONFIG.format(extra="").replace('model = "thesis"', 'model = "nosuch"'), "robot.model: no built-in robot"),
    (CONFIG.format(extra="").replace("samples = 101", "samples = 101\nindex_m = 3.0").replace('"energy"', '"evaluate"'),
     "trajectory.index_m: must lie in"),
    (CONFIG.format(extra="").replace("tf = 1.0", "tf = 1.0\nprofile = \"cubic\""),
     "trajectory.profile: kind = \"energy\" searches the octic profile's index_m"),
    (CONFIG.format(extra="").replace("[route]", "[route]\nrpy_degs = [180.0, 0.0, 0.0]"),
     "route.rpy_degs: unknown key; did you mean rpy_deg?"),
])
def test_bad_values_exit_2(tmp_path, capsys, text, message):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    assert main([str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not out.exists()
