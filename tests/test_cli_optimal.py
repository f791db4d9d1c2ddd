"""The command line with profile = "optimal" (the best timing of the path, trajax.timing) and the comparison
every octic energy or time answer reports: outputs, the answer sampled and checked, infeasible durations as
answers, and one-line errors (exit 2) that write nothing."""

import json

import numpy as np
import pytest

from trajax.run import main

K = 400  # the grid of tests/test_timing.py: one path-tables program of 2 K + 1 nodes for both files

OPTIMAL = """
[robot]
model = "thesis"
[route]
start = [0.4, 0.0, 0.5]
end = [0.15, 0.0, 0.5]
[trajectory]
profile = "optimal"
samples = 201
{tf}
[objective]
kind = "{kind}"
[optimal]
intervals = {intervals}
{extra}
"""


def _run(tmp_path, text, name="opt"):
    cfg = tmp_path / f"{name}.toml"
    cfg.write_text(text)
    out = tmp_path / name
    code = main([str(cfg), "--out", str(out), "--no-animation", "--no-viewer"])
    return code, out


def test_least_energy_run_writes_every_output(tmp_path, capsys):
    code, out = _run(tmp_path, OPTIMAL.format(tf="tf = 1.0", kind="energy", intervals=K, extra=""))
    assert code == 0
    names = {p.name for p in out.iterdir()}
    assert {"result.json", "trajectory.csv", "torques_speeds.png", "power.png", "path_speed.png"} <= names
    r = json.loads((out / "result.json").read_text())
    assert r["feasible"] and r["method"] == "cone program (Clarabel)" and r["energy_model"] == "thesis"
    assert r["duration_s"] == pytest.approx(1.0, rel=1e-4)
    prog = r["program"]
    assert prog["global_optimum"] and prog["intervals"] == K and max(prog["kkt"].values()) < 1e-6
    # the reported energy is the sampled trajectory's; the program's beside it, with their difference
    assert r["energy_J"] == pytest.approx(prog["value"] + prog["sampled_minus_program"], rel=1e-12)
    assert abs(prog["sampled_minus_program_relative"]) < 2e-2  # 201 samples across a bang-bang start
    assert r["max_torque_ratio"] <= 1.0 and r["max_speed_ratio"] <= 1.0
    octic = r["best_octic"]
    assert octic["value"] > r["energy_J"] and octic["above_best_percent"] > 5.0
    assert r["config"]["optimal"]["intervals"] == K
    csv = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    assert csv.shape[0] == 201
    text = capsys.readouterr().out
    assert "above the best timing of this path" in text


def test_a_controller_rate_samples_the_optimal_timing_exactly(tmp_path):
    """[output] rate_hz with profile = "optimal": rows every 1 / rate_hz s of the cone program's time scaling,
    the last on its end; at the times the run's own uniform samples share (5 ms apart here), the same joint
    angles and torques as trajectory.csv without a rate."""
    base = OPTIMAL.format(tf="tf = 1.0", kind="energy", intervals=K, extra="")
    code, plain = _run(tmp_path, base, "plain")
    assert code == 0
    code, rated = _run(tmp_path, base + "[output]\nrate_hz = 400\n", "rated")
    assert code == 0
    a = np.genfromtxt(plain / "trajectory.csv", delimiter=",", names=True)
    b = np.genfromtxt(rated / "trajectory.csv", delimiter=",", names=True)
    duration = json.loads((rated / "result.json").read_text())["duration_s"]
    assert np.all(np.diff(b["t_s"]) > 0) and b["t_s"][-1] == pytest.approx(duration, abs=1e-12)
    assert np.diff(b["t_s"])[:-1] == pytest.approx(1 / 400, abs=1e-12)
    # every second row at 400 Hz is a 200 Hz sample: the same times but for the shift (T - 1 s) i / 200, with
    # T within 1e-7 of 1 s (the motion ends by tf: optimal_timing rescales an overshoot of the solver's
    # tolerance), which moves q by < 3e-6 rad and qd by < 3e-4 rad/s (decelerations reach 2,500 rad/s^2); the
    # torques jump with the piecewise-constant acceleration and are not compared across that shift
    shared = b[::2][:a.shape[0]]
    assert 1.0 - 1e-7 < duration <= 1.0 + 1e-12
    for name, atol in (("q_joint2_rad", 3e-6), ("q_joint5_rad", 3e-6), ("qd_joint3_rad_s", 3e-4)):
        np.testing.assert_allclose(shared[name][:-1], a[name][:shared.shape[0] - 1], rtol=0, atol=atol)


def test_least_time_run(tmp_path):
    code, out = _run(tmp_path, OPTIMAL.format(tf="", kind="time", intervals=K, extra=""))
    assert code == 0
    r = json.loads((out / "result.json").read_text())
    assert r["feasible"] and r["tf_min"] == pytest.approx(r["program"]["value"], rel=1e-5)
    assert r["max_torque_ratio"] > 0.99  # a limit binds
    assert r["best_octic"]["value"] > r["tf_min"]


def test_too_short_a_duration_is_an_infeasible_answer(tmp_path, capsys):
    code, out = _run(tmp_path, OPTIMAL.format(tf="tf = 0.1", kind="energy", intervals=K, extra=""))
    assert code == 0
    r = json.loads((out / "result.json").read_text())
    assert r["feasible"] is False and r["program"]["min_time_s"] == pytest.approx(0.2348, rel=1e-3)
    assert "below the least time" in r["note"]
    assert {p.name for p in out.iterdir()} == {"result.json"}
    assert "INFEASIBLE" in capsys.readouterr().out


def test_joint_jerk_limits_hold_on_the_sampled_trajectory(tmp_path, capsys):
    """[optimal] joint_jerk_max: the least time under a binding jerk limit is longer than without it, says it is
    a local optimum with the jerk-free lower bound, and its sampled trajectory's jerk meets the limits."""
    extra = "joint_jerk_max = 1000.0"
    code, out = _run(tmp_path, OPTIMAL.format(tf="", kind="time", intervals=100, extra=extra), "jerk")
    assert code == 0
    r = json.loads((out / "result.json").read_text())
    prog = r["program"]
    assert r["feasible"] and not prog["global_optimum"] and prog["cone_programs"] >= 3
    assert 0.99 < prog["max_jerk_ratio"] <= 1.0 + 1e-3
    assert r["duration_s"] > 1.3 * prog["lower_bound"]
    assert r["max_torque_ratio"] <= 1.0 + 1e-3 and r["config"]["optimal"]["joint_jerk_max"] == [1000.0] * 6
    assert "max jerk ratio" in capsys.readouterr().out


@pytest.mark.parametrize("tf, kind, intervals, extra, message", [
    ("tf = 1.0", "energy", 1, "", "optimal.intervals: must be >= 2"),
    ("tf = 1.0", "energy", K, "path_jerk_max = -1.0", "optimal.path_jerk_max: must be > 0"),
    ("tf = 1.0", "energy", K, "[ga]\npopulation = 20", "ga: this table is not used by profile = \"optimal\""),
    ("tf = 1.0", "evaluate", K, "", "optimal: this table is not used by kind = \"evaluate\""),
    ("", "energy", K, "", "trajectory.tf: missing"),
    ("tf = 1.0", "time", K, "", "trajectory.tf: not used by kind = \"time\" with profile = \"optimal\""),
    ("tf = 1.0", "energy\"\nmethod = \"exact", K, "", "objective.method: not used by profile = \"optimal\""),
    ("tf = 1.0", "energy", K, "joint_jerk_max = 0.0", "optimal.joint_jerk_max: must be > 0"),
    ("tf = 1.0", "energy", K, "joint_jerk_max = [1.0, 2.0]", "optimal.joint_jerk_max: expected a list of 6 numbers"),
    ("tf = 1.0", "energy", K, "joint_jerk_max = 1e3\npath_jerk_max = 1e3",
     "optimal.joint_jerk_max: not with optimal.path_jerk_max"),
    ("tf = 1.0", "energy\"\nenergy = \"electrical", K, "joint_jerk_max = 1e3",
     "optimal.joint_jerk_max: the joint-jerk timing minimises time or the thesis energy"),
])
def test_bad_optimal_configs_exit_2_with_one_line(tmp_path, capsys, tf, kind, intervals, extra, message):
    code, out = _run(tmp_path, OPTIMAL.format(tf=tf, kind=kind, intervals=intervals, extra=extra))
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and not out.exists()
    assert len(err) == 1 and message in err[0], err


def test_an_octic_answer_reports_the_best_timing_of_its_path(tmp_path, capsys):
    """kind = "energy" with the octic GA: result.json's best_timing (the least energy at the answer's tf and
    the least time) lies below the octic, and the console says how far."""
    text = f"""
[route]
start = [0.4, 0.0, 0.5]
end = [0.15, 0.0, 0.5]
[trajectory]
samples = 201
tf = 1.0
[objective]
kind = "energy"
[ga]
population = 20
max_generations = 10
[polish]
steps = 0
[optimal]
intervals = {K}
"""
    code, out = _run(tmp_path, text, "octic")
    assert code == 0
    r = json.loads((out / "result.json").read_text())
    best = r["best_timing"]
    assert best["energy_J"] < r["energy_J"] and best["octic_above_percent"] > 5.0
    assert best["min_time_s"] == pytest.approx(0.2348, rel=1e-3) and best["intervals"] == K
    assert "above the best timing of this path" in capsys.readouterr().out
    off = text.replace('kind = "energy"', 'kind = "energy"\nbest_timing = false')
    code, out = _run(tmp_path, off, "octic_off")
    assert code == 0 and "best_timing" not in json.loads((out / "result.json").read_text())


CYCLE = f"""
[robot]
model = "thesis"
[[moves]]
start = [0.4, 0.0, 0.5]
end = [0.15, 0.0, 0.5]
dwell_s = 0.2
[[moves]]
end = [0.4, 0.0, 0.5]
[trajectory]
samples = 101
cycle_time = 1.2
[objective]
kind = "energy"
method = "exact"
t_steps = 64
index_m_num = 17
{{extra}}
[optimal]
intervals = {K}
"""


def test_a_cycle_answer_reports_the_best_timing_of_its_moves(tmp_path, capsys):
    """An octic cycle at a motion time: best_timing (one cone program over both moves, the split its own)
    below the octic cycle's energy, its durations adding up to the motion time; best_timing = false: none."""
    code, out = _run(tmp_path, CYCLE.format(extra=""), "cycle")
    assert code == 0
    r = json.loads((out / "result.json").read_text())
    best = r["best_timing"]
    assert best["value"] < r["energy_J"] and best["octic_above_percent"] > 0
    assert sum(best["durations_s"]) == pytest.approx(1.2, rel=1e-6) and len(best["durations_s"]) == 2
    assert max(best["kkt"].values()) < 1e-6
    assert best["value"] == pytest.approx(best["program_value"], rel=1e-2)  # sampled against the program
    assert "above the best timing of these paths" in capsys.readouterr().out
    code, out = _run(tmp_path, CYCLE.format(extra="best_timing = false"), "cycle_off")
    assert code == 0 and "best_timing" not in json.loads((out / "result.json").read_text())


def test_a_cycle_timed_by_the_best_timing(tmp_path):
    """profile = "optimal" over [[moves]]: the cycle's moves timed by one cone program, the same program as
    the octic cycle's best_timing (the same value to 1e-9), its durations adding up to the motion time, every
    move's trajectory sampled and feasible, the CSV's time strictly increasing through the dwell; a motion time
    below the least one is an answer."""
    text = CYCLE.format(extra="").replace('method = "exact"\nt_steps = 64\nindex_m_num = 17\n', "")
    text = text.replace("samples = 101\n", 'samples = 101\nprofile = "optimal"\n')
    code, out = _run(tmp_path, text, "opt_cycle")
    assert code == 0
    r = json.loads((out / "result.json").read_text())
    assert r["feasible"] and r["motion_time_s"] == pytest.approx(1.2, rel=1e-6)
    assert r["cycle_time_s"] == pytest.approx(1.4, rel=1e-6)
    code, octic = _run(tmp_path, CYCLE.format(extra=""), "octic_cycle")
    best = json.loads((octic / "result.json").read_text())["best_timing"]
    assert r["program"]["value"] == pytest.approx(best["program_value"], rel=1e-9)
    assert r["program"]["global_optimum"] and best["global_optimum"] and r["program"]["lower_bound"] is None
    assert [m["tf"] for m in r["per_move"]] == pytest.approx(best["durations_s"], rel=1e-9)
    assert all(m["feasible"] for m in r["per_move"])
    rows = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    assert np.all(np.diff(rows["t_s"]) > 0) and rows["t_s"][-1] == pytest.approx(1.4, rel=1e-6)
    code, out = _run(tmp_path, text.replace("cycle_time = 1.2", "cycle_time = 0.3"), "opt_cycle_short")
    r = json.loads((out / "result.json").read_text())
    assert code == 0 and not r["feasible"] and "below the least motion time" in r["note"]
