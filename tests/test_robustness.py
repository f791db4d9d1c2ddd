"""Bad paths and numbers are exit status 2 and one line, before any computation; the run's memory is
estimated and bounded before anything is compiled; one rule for position limits; an earlier run's files in
--out that this run does not write are removed. (The cache's integrity: tests/test_cache.py; resume:
tests/test_sweep.py; URDF walks: tests/test_urdf.py.)"""
import json
import os
import stat

import pytest

from trajax.app import resources
from trajax.app.config import load_config
from trajax.run import main

EVALUATE = """
[robot]
model = "{model}"
[route]
start = [0.4, 0.0, 0.5]
end = [0.15, 0.0, 0.5]
[trajectory]
samples = {samples}
index_m = 1.8
tf = {tf}
[objective]
kind = "evaluate"
"""


def _config(tmp_path, name="c", model="thesis", samples=51, tf=1.0, text=None):
    path = tmp_path / f"{name}.toml"
    path.write_text(text if text is not None else EVALUATE.format(model=model, samples=samples, tf=tf))
    return path


def _one_line_exit_2(capsys, argv, *needles):
    assert main([*map(str, argv), "--no-animation"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("trajax: error: ") and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


def test_out_that_is_a_file_or_below_a_file_or_not_writable_is_refused_up_front(tmp_path, capsys, monkeypatch):
    cfg = _config(tmp_path)
    a_file = tmp_path / "taken"
    a_file.write_text("mine")
    _one_line_exit_2(capsys, [cfg, "--out", a_file], "--out: ", "exists and is not a folder")
    _one_line_exit_2(capsys, [cfg, "--out", a_file / "sub"], "--out: cannot create", "is not a folder")
    assert a_file.read_text() == "mine"
    # not writable: /proc takes no new file, even from a superuser (permissions alone would not stop one)
    _one_line_exit_2(capsys, [cfg, "--out", "/proc/trajax-out"], "--out: '/proc/trajax-out' is not writable")
    # up front: the config is not even read (a config that would fail later is not reached)
    _one_line_exit_2(capsys, [tmp_path / "missing.toml", "--out", a_file], "--out: ")


def test_a_folder_given_as_config_or_model_is_refused(tmp_path, capsys):
    folder = tmp_path / "robots"
    folder.mkdir()
    _one_line_exit_2(capsys, [folder, "--out", tmp_path / "o"], "config: ", "is a folder, not a config file")
    cfg = _config(tmp_path, model="robots")
    _one_line_exit_2(capsys, [cfg, "--out", tmp_path / "o"], "robot.model: ", "is a folder, not a robot file")
    (tmp_path / "arm.urdf").mkdir()
    cfg = _config(tmp_path, model="arm.urdf")
    _one_line_exit_2(capsys, [cfg, "--out", tmp_path / "o"], "robot.model: ", "is a folder")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("tf,needle", [(1e-300, "got 1e-300"), (1e-4, "got 0.0001"), (1e9, "got 1000000000.0")])
def test_tf_outside_its_range_is_refused_with_the_range(tmp_path, capsys, tf, needle):
    cfg = _config(tmp_path, tf=tf)
    _one_line_exit_2(capsys, [cfg, "--out", tmp_path / "o"], "trajectory.tf: must be >= 0.001 and <= 100000.0",
                     needle)


@pytest.mark.parametrize("samples", [2**63 - 1, 10**9, 10**7 + 1])
def test_samples_outside_its_range_never_reach_xla(tmp_path, capsys, samples):
    cfg = _config(tmp_path, samples=samples)
    _one_line_exit_2(capsys, [cfg, "--out", tmp_path / "o"], "trajectory.samples: must be >= 3 and <= 10000000")


def test_a_cycle_with_too_many_samples_is_refused(tmp_path, capsys):
    text = ('[robot]\nmodel = "thesis"\n[[moves]]\nstart = [0.4, 0.0, 0.5]\nend = [0.15, 0.0, 0.5]\n'
            'index_m = 1.8\ntf = 1.0\n[trajectory]\nsamples = 100000000\n[objective]\nkind = "evaluate"\n')
    _one_line_exit_2(capsys, [_config(tmp_path, text=text), "--out", tmp_path / "o"], "trajectory.samples")


def test_every_integer_key_has_a_range(tmp_path, capsys):
    text = EVALUATE.format(model="thesis", samples=51, tf=1.0).replace('kind = "evaluate"', 'kind = "energy"')
    text = text.replace("index_m = 1.8\n", "") + "[ga]\nseed = 9223372036854775807\n"
    _one_line_exit_2(capsys, [_config(tmp_path, text=text), "--out", tmp_path / "o"],
                     "ga.seed: must be >= 0 and <= 2147483647")


def test_memory_estimate_refuses_a_run_that_does_not_fit(tmp_path, capsys, monkeypatch):
    """A run whose estimate exceeds the budget is refused naming the key that sizes it, before compiling;
    the estimate grows with what it says it counts (an oracle: the formula's terms, by hand)."""
    cfg_path = _config(tmp_path, samples=1_000_000)
    cfg = load_config(cfg_path)
    need, key = resources.estimate(cfg)
    assert key == "trajectory.samples"
    assert need == resources.BASE + 1_000_000 * resources.ANSWER_BYTES_PER_SAMPLE
    monkeypatch.setenv(resources.ENV_LIMIT, "2G")
    err = _one_line_exit_2(capsys, [cfg_path, "--out", tmp_path / "o"], "trajectory.samples: the run needs about "
                           "3 GB of memory, more than the 2 GB of TRAJAX_MEMORY_LIMIT")
    assert "reduce trajectory.samples" in err and not (tmp_path / "o").exists()
    text = (EVALUATE.format(model="thesis", samples=20001, tf=1.0).replace('kind = "evaluate"', 'kind = "energy"')
            .replace("index_m = 1.8\n", "") + '[ga]\npopulation = 100000\n')
    need, key = resources.estimate(load_config(_config(tmp_path, "ga", text=text)))
    assert key == "ga.population" and need >= 100000 * 20001 * resources.PER_SAMPLE["path"]
    monkeypatch.setenv(resources.ENV_LIMIT, "lots")
    _one_line_exit_2(capsys, [cfg_path, "--out", tmp_path / "o"], "TRAJAX_MEMORY_LIMIT: expected a size")


def test_the_default_budget_is_the_available_memory(monkeypatch):
    monkeypatch.delenv(resources.ENV_LIMIT, raising=False)
    budget, source = resources.memory_budget()
    with open("/proc/meminfo") as f:
        avail = next(int(ln.split()[1]) * 1024 for ln in f if ln.startswith("MemAvailable:"))
    assert source == "available memory" and abs(budget - avail) < 0.5 * avail


PANDA_LIMITS = "[-30, 0, 0, {q4}, 0, 90, 0]"


def test_a_move_leaving_position_limits_is_an_infeasible_answer_alone_and_in_a_cycle(tmp_path, capsys):
    """The panda's joint 4 lives in [-176, -4] deg: a joint move to q4 = 0 leaves it. As one move (energy) and
    as a move of a cycle (energy over [[moves]]): exit 0, result.json feasible = false with the note."""
    one = ('[robot]\nmodel = "panda"\n[route]\nkind = "joint"\n'
           f'q_start_deg = {PANDA_LIMITS.format(q4=-90)}\nq_end_deg = {PANDA_LIMITS.format(q4=0)}\n'
           '[trajectory]\nsamples = 51\ntf = 1.0\n[objective]\nkind = "energy"\n')
    cycle = ('[robot]\nmodel = "panda"\n[[moves]]\nkind = "joint"\n'
             f'q_start_deg = {PANDA_LIMITS.format(q4=-90)}\nq_end_deg = {PANDA_LIMITS.format(q4=-60)}\n'
             f'[[moves]]\nkind = "joint"\nq_end_deg = {PANDA_LIMITS.format(q4=0)}\n'
             '[trajectory]\nsamples = 51\ncycle_time = 2.0\n[objective]\nkind = "energy"\n')
    for name, text in (("one", one), ("cycle", cycle)):
        out = tmp_path / f"out-{name}"
        assert main([str(_config(tmp_path, name, text=text)), "--out", str(out), "--no-animation"]) == 0, \
            capsys.readouterr().err
        r = json.loads((out / "result.json").read_text())
        assert r["feasible"] is False and r["position_limits"]["joint"] == 4, r
        assert "leaves its position limit -3.999 deg" in r["note"]
    assert r["position_limits"]["move"] == 2 and r["note"].startswith("moves[2]")
    assert "INFEASIBLE" in capsys.readouterr().out


def test_files_of_an_earlier_run_that_this_run_does_not_write_are_removed(tmp_path, capsys):
    """An earlier run's result.json lists its files: those this run does not write are removed (with one line
    on stderr naming them); a file trajax did not write is left alone."""
    cfg = _config(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "convergence.png").write_bytes(b"an earlier energy run's figure")
    (out / "notes.txt").write_text("the user's")
    (out / "result.json").write_text(json.dumps({"files": ["convergence.png", "trajectory.csv", "result.json",
                                                           "../escape.txt"]}))
    (tmp_path / "escape.txt").write_text("outside")
    assert main([str(cfg), "--out", str(out), "--no-animation"]) == 0
    err = capsys.readouterr().err
    assert "removed 1 file(s) of an earlier run" in err and "convergence.png" in err
    assert not (out / "convergence.png").exists() and (out / "notes.txt").read_text() == "the user's"
    assert (tmp_path / "escape.txt").exists()
    r = json.loads((out / "result.json").read_text())
    assert "convergence.png" not in r["files"] and set(r["files"]) <= {p.name for p in out.iterdir()}


def test_a_huge_bisection_or_generation_count_is_refused_before_compiling(tmp_path, capsys):
    """Integer keys inside their range can still size a compiled program's arrays: the GA's history
    (max_generations) and the bisection's (max_steps) count in the estimate."""
    text = (EVALUATE.format(model="thesis", samples=51, tf=1.0).replace('kind = "evaluate"', 'kind = "time"\n'
            'max_steps = 2147483647').replace("index_m = 1.8\n", ""))
    _one_line_exit_2(capsys, [_config(tmp_path, "t", text=text), "--out", tmp_path / "o"],
                     "objective.max_steps: the run needs about")
    text = (EVALUATE.format(model="thesis", samples=51, tf=1.0).replace('kind = "evaluate"', 'kind = "energy"')
            .replace("index_m = 1.8\n", "") + "[ga]\nmax_generations = 2147483647\n")
    _one_line_exit_2(capsys, [_config(tmp_path, "g", text=text), "--out", tmp_path / "o"],
                     "ga.max_generations: the run needs about")
    text = ('[robot]\nmodel = "thesis"\n[[moves]]\nstart = [0.4, 0.0, 0.5]\nend = [0.15, 0.0, 0.5]\n'
            '[trajectory]\nsamples = 51\ncycle_time = 2.0\n[objective]\nkind = "energy"\nmethod = "exact"\n'
            't_steps = 2147483647\n')
    _one_line_exit_2(capsys, [_config(tmp_path, "c", text=text), "--out", tmp_path / "o"],
                     "objective.t_steps: the run needs about")
