"""The command line in evaluate mode: the README's default run, the outputs, and one-line errors."""
import json
import subprocess
import sys

import numpy as np
import pytest

from trajax.run import main

EVALUATE = """
[robot]
model = "{model}"
[route]
start = [0.3, 0.2, 0.05]
end = [-0.3, 0.2, 0.05]
rpy_deg = [180.0, 0.0, 0.0]
[trajectory]
profile = "{profile}"
samples = 51
{shape}
tf = 1.0
[objective]
kind = "evaluate"
"""


def test_default_run_in_a_subprocess(tmp_path):
    """``python -m trajax.run`` with no config: thesis route 1 at index_m = 1.8, tf = 1 s (README)."""
    proc = subprocess.run([sys.executable, "-m", "trajax.run"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = tmp_path / "trajax-out" / "default"
    result = json.loads((out / "result.json").read_text())
    for key in ("kind", "robot", "route", "index_m", "tf", "energy_J", "max_torque_ratio", "max_torque_joint",
                "max_speed_ratio", "max_speed_joint", "feasible", "samples", "device", "wall_s"):
        assert key in result
    assert result["energy_J"] == pytest.approx(10.284189, abs=5e-7)
    assert "10.284189 J" in proc.stdout
    data = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert data.shape == (1001, 34)  # t, s, q, qd, qdd, tau (6 each), bus power P, tool position and quaternion
    for name, magic in (("torques_speeds.png", b"\x89PNG"), ("animation.gif", b"GIF8")):
        assert (out / name).read_bytes()[:4] == magic


# The library tests check every profile's numbers; here the command line reads the profile and its shape.
@pytest.mark.parametrize("profile, shape", [("trapezoid", "cruise_ratio = 1.5"), ("quintic", "")])
def test_evaluate_profiles(tmp_path, profile, shape):
    cfg = tmp_path / f"{profile}.toml"
    cfg.write_text(EVALUATE.format(model="thesis", profile=profile, shape=shape))
    assert main([str(cfg), "--out", str(tmp_path / "o"), "--no-animation"]) == 0
    result = json.loads((tmp_path / "o" / "result.json").read_text())
    assert result["profile"] == profile and result["energy_J"] > 0
    if profile == "trapezoid":  # the trapezoid's shape is reported as cruise_ratio, never as index_m
        assert result["cruise_ratio"] == 1.5 and "index_m" not in result
        assert "index_m" not in result["config"]["trajectory"]


def test_robot_file_relative_to_config(tmp_path):
    from trajax.parsers import BUILTIN_DIR

    (tmp_path / "arms").mkdir()
    (tmp_path / "arms" / "mine.toml").write_text((BUILTIN_DIR / "thesis.toml").read_text())
    cfg = tmp_path / "c.toml"
    cfg.write_text(EVALUATE.format(model="arms/mine.toml", profile="octic", shape="index_m = 1.8"))
    assert main([str(cfg), "--out", str(tmp_path / "o"), "--no-animation"]) == 0


@pytest.mark.parametrize("edit, message", [
    (("[objective]", "[objectives]"), "objectives: unknown table"),
    (("tf = 1.0", "tf = 1.0\ncolour = 1"), "trajectory.colour: unknown key"),
    (("tf = 1.0", ""), "trajectory.tf: missing"),
    (('profile = "octic"', 'profile = "septic"'), "trajectory.profile: expected one of"),
    (("index_m = 1.8", "index_m = 1.2"), "trajectory.index_m: must lie in [35/24, 35/16]"),
    (("rpy_deg = [180.0, 0.0, 0.0]", "rpy_deg = [180.0, 0.0, nan]"), "route.rpy_deg[2]: expected a finite number"),
    (("[route]", "[route]\nbranch = { elbow = 2 }"), "route.branch.elbow: must be 1 or -1"),
    (("samples = 51", "samples = 20.5"), "trajectory.samples: expected an integer"),
    (("end = [-0.3, 0.2, 0.05]", "end = [0.3, 0.2, 0.05]"), "zero-length route"),
    (("kind = \"evaluate\"", "kind = \"evaluate\"\n[ga]\nseed = 1"), "ga: this table is not used"),
    (("rpy_deg = ", "rpy_degs = "), "route.rpy_degs: unknown key; did you mean rpy_deg?"),
    (("index_m = 1.8", "cruise_ratio = 1.5"), "trajectory.cruise_ratio: not used by profile = \"octic\""),
    (("[objective]", "[objectiv]"), "did you mean [objective]?"),
])
def test_errors_are_one_line_and_write_nothing(tmp_path, capsys, edit, message):
    text = EVALUATE.format(model="thesis", profile="octic", shape="index_m = 1.8").replace(*edit)
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "o"
    assert main([str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()


def test_missing_config_file(tmp_path, capsys):
    assert main([str(tmp_path / "nope.toml")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_bad_robot_file_names_the_file_and_key(tmp_path, capsys):
    from trajax.parsers import BUILTIN_DIR

    text = (BUILTIN_DIR / "thesis.toml").read_text().replace("mass = 2.691", "mass = -2.691")
    (tmp_path / "arm.toml").write_text(text)
    cfg = tmp_path / "c.toml"
    cfg.write_text(EVALUATE.format(model="arm.toml", profile="octic", shape="index_m = 1.8"))
    assert main([str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "arm.toml: joint 1: mass: must be > 0" in err


def test_subprocess_error_has_no_traceback(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(EVALUATE.format(model="thesis", profile="octic", shape="index_m = 9"))
    proc = subprocess.run([sys.executable, "-m", "trajax.run", str(cfg)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1
    assert not (tmp_path / "trajax-out").exists()


def test_the_command_line_leaves_after_the_exit_handlers(tmp_path):
    """``python -m trajax.run`` ends by os._exit (``trajax.run.leave``): the exit handlers registered before
    it run, what was printed and not yet flushed comes out, and the status is the run's."""
    cfg = tmp_path / "bad.toml"
    cfg.write_text(EVALUATE.format(model="thesis", profile="octic", shape="index_m = 9"))
    code = ("import atexit, runpy, sys; atexit.register(print, 'handler ran'); print('unflushed', end=''); "
            f"sys.argv = ['trajax.run', {str(cfg)!r}]; runpy.run_module('trajax.run', run_name='__main__')")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert proc.stdout == "unflushedhandler ran\n"
    assert proc.stderr.startswith("trajax: ") and proc.stderr.count("\n") == 1


def test_a_closed_stdout_pipe_still_gives_the_answer(tmp_path):
    """``python -m trajax.run ... | head``: the reader of stdout goes away at once; the run still finishes,
    with status 0 and its files, and says nothing on stderr (cli._PipeSafe)."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(EVALUATE.format(model="thesis", profile="octic", shape="index_m = 1.8"))
    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", "trajax.run", str(cfg), "--no-animation", "--out", str(out)],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # as `head` does once it has its lines (here before any)
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=600) == 0, err[-2000:]
    assert err == ""
    assert json.loads((out / "result.json").read_text())["energy_J"] > 0


SMALL = EVALUATE.format(model="thesis", profile="octic", shape="index_m = 1.8")


def test_no_animation_is_honoured_in_evaluate_mode(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(SMALL)
    out = tmp_path / "o"
    assert main([str(cfg), "--out", str(out), "--no-animation", "--no-viewer"]) == 0
    assert not (out / "animation.gif").exists() and not (out / "viewer.html").exists()
    assert sorted(p.name for p in out.iterdir()) == ["power.png", "result.json", "torques_speeds.png", "trajectory.csv"]


def test_evaluate_honours_the_path_evaluator(tmp_path):
    """[trajectory] evaluator = "path": the tables' torques; energy equal to the direct evaluator's to 1e-9."""
    results = {}
    for evaluator in ("direct", "path"):
        cfg = tmp_path / f"{evaluator}.toml"
        cfg.write_text(SMALL.replace("tf = 1.0", f'tf = 1.0\nevaluator = "{evaluator}"'))
        assert main([str(cfg), "--out", str(tmp_path / evaluator), "--no-animation"]) == 0
        results[evaluator] = json.loads((tmp_path / evaluator / "result.json").read_text())
    assert results["path"]["evaluator"] == "path" and results["direct"]["evaluator"] == "direct"
    # 4,097 Hermite nodes: the README's 1e-13 relative at 1001 samples; 1e-9 leaves room at 51 samples
    assert results["path"]["energy_J"] == pytest.approx(results["direct"]["energy_J"], rel=1e-9)
    a = np.loadtxt(tmp_path / "path" / "trajectory.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(tmp_path / "direct" / "trajectory.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-8)


def test_internal_fault_exits_1_in_one_line_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    from trajax.app import exports
    from trajax.app.outputs import NonFiniteOutput

    def broken(*a, **k):
        raise NonFiniteOutput("trajectory.csv: non-finite values in columns ['tau1']")

    monkeypatch.setattr(exports, "write_csv", broken)
    cfg = tmp_path / "c.toml"
    cfg.write_text(SMALL)
    out = tmp_path / "o"
    assert main([str(cfg), "--out", str(out), "--no-animation"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "internal error: NonFiniteOutput" in err and "--debug" in err
    assert not out.exists()
    assert main([str(cfg), "--out", str(out), "--no-animation", "--debug"]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_files_that_are_not_utf8_exit_2(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_bytes(SMALL.encode() + b"# caf\xe9\n")
    assert main([str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "config:" in err and "not UTF-8" in err and len(err.splitlines()) == 1
    (tmp_path / "arm.toml").write_bytes(b"# \xff\xfe\n")
    cfg.write_text(SMALL.replace('model = "thesis"', 'model = "arm.toml"'))
    assert main([str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "robot.model" in err and "not UTF-8" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_a_run_shows_its_stages_on_stderr_once_it_lasts(tmp_path, capsys, monkeypatch):
    """TRAJAX_PROGRESS_AFTER_S = 0: every stage of the run as a plain line on stderr (not a terminal here),
    the stdout table untouched; "inf": none (as for a run shorter than the threshold)."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(SMALL)
    monkeypatch.setenv("TRAJAX_PROGRESS_AFTER_S", "0")
    assert main([str(cfg), "--out", str(tmp_path / "a"), "--no-animation"]) == 0
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert lines and all(line.startswith("trajax [") and " s] " in line for line in lines), lines
    text = captured.err
    for what in ("config: reading", "joint path: the closed-form IK", "evaluating the trajectory",
                 "writing trajectory.csv", "writing result.json"):
        assert what in text, text
    assert "trajax [" not in captured.out and "energy" in captured.out
    monkeypatch.setenv("TRAJAX_PROGRESS_AFTER_S", "inf")
    assert main([str(cfg), "--out", str(tmp_path / "b"), "--no-animation"]) == 0
    assert capsys.readouterr().err == ""


def test_stages_wait_for_the_threshold():
    import io

    from trajax.app.progress import Activity

    buf = io.StringIO()
    act = Activity(stream=buf, after_s=3600.0)
    act.start()
    act.stage("first")
    act.stage("second")
    assert buf.getvalue() == ""  # the run has not lasted the threshold
    act._go_live()  # what the timer does when the threshold passes: the current stage, then each new one
    act.stage("third")
    act.close()
    act.stage("after the run")
    assert [line.split("] ", 1)[1] for line in buf.getvalue().splitlines()] == ["second", "third"]


def test_the_least_feasible_tf_names_the_profiles_own_shape_parameter():
    """The sentence names the shape parameter of the run's profile (the trapezoid's is its cruise ratio), and
    none for a profile without one."""
    from trajax.app.modes.common import least_tf_text

    assert least_tf_text((0.5, 1.8), "index_m") == "the least feasible tf on this move is 0.5000 s (index_m 1.8000)"
    assert least_tf_text((0.5, 1.5), "cruise_ratio").endswith("0.5000 s (cruise_ratio 1.5000)")
    assert least_tf_text((0.5, None), None).endswith("0.5000 s")


def test_too_short_a_tf_says_the_least_feasible_tf(tmp_path, capsys, robot):
    """Evaluate mode at tf = 0.2 s on the route of SMALL (infeasible): the console and result.json give the
    least feasible tf; the direct evaluator meets every limit there and exceeds one 0.1 % below it."""
    from trajax.evaluators.direct import evaluate_jit
    from trajax.joint_path import closed_form_path
    from trajax.route import make_route

    cfg = tmp_path / "short.toml"
    cfg.write_text(SMALL.replace("tf = 1.0", "tf = 0.2"))
    assert main([str(cfg), "--out", str(tmp_path / "o"), "--no-animation"]) == 0
    r = json.loads((tmp_path / "o" / "result.json").read_text())
    assert not r["feasible"] and f"least feasible tf on this move is {r['least_feasible_tf']:.4f} s" in r["note"]
    assert "least feasible tf" in capsys.readouterr().out
    tf, m = r["least_feasible_tf"], r["least_feasible_tf_shape"]
    path = closed_form_path(robot, make_route([0.3, 0.2, 0.05], [-0.3, 0.2, 0.05]))
    at = evaluate_jit(robot, path, m, tf, samples=51).summary
    below = evaluate_jit(robot, path, m, tf * (1 - 1e-3), samples=51).summary
    assert bool(at.feasible) and not bool(below.feasible)


def test_usage_line_and_help_texts_read_as_plain_text(capsys):
    from trajax.app.cli import build_parser, help_description, program_name

    assert program_name("/venv/bin/trajax") == "trajax"
    assert program_name("/repo/trajax/run.py") == "python -m trajax.run"
    assert build_parser("trajax").format_usage().startswith("usage: trajax ")
    text = build_parser("trajax").format_help()
    assert "``" not in text
    doc = """Energy models side by side: the thesis's objective against
    ``trajax.drives``'s electrical energy.

    More text."""
    assert help_description(doc) == ("Energy models side by side: the thesis's objective against trajax.drives's "
                                      "electrical energy.")
