"""The command line over [[moves]]: a one-move cycle is today's single route, and every bad cycle input is
one line naming the key, exit 2, with no output folder left behind."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from trajax.run import main

ROBOT = '[robot]\nmodel = "thesis"\n'
ROUTE1 = 'start = [0.4, 0.0, 0.5]\nend = [0.15, 0.0, 0.5]\nrpy_deg = [180.0, 0.0, 0.0]\n'
TRAJ = '[trajectory]\nsamples = 51\n'


def _run(tmp_path, name, text):
    cfg = tmp_path / f"{name}.toml"
    cfg.write_text(text)
    out = tmp_path / name
    code = main([str(cfg), "--out", str(out), "--no-animation"])
    return code, out


def _csv(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], float)


def test_a_cycle_move_reproduces_the_single_route_and_dwells_are_rests(tmp_path):
    """One command-line run of a two-move cycle (route 1 with a dwell, then a line on) against one run of
    route 1 alone: the cycle's first move is the single route exactly, the dwell is a held sample, time runs
    on through the second move (two runs in all, to keep the suite's time)."""
    code, single = _run(tmp_path, "single", ROBOT + "[route]\n" + ROUTE1 + TRAJ + "index_m = 1.8\ntf = 1.0\n")
    assert code == 0
    code, cyc = _run(tmp_path, "cycle", ROBOT + "[[moves]]\n" + ROUTE1 + "index_m = 1.8\ntf = 1.0\ndwell_s = 0.3\n"
                     "[[moves]]\nend = [0.15, 0.25, 0.5]\nindex_m = 1.6\ntf = 0.7\n" + TRAJ)
    assert code == 0
    a, b = (json.loads((d / "result.json").read_text()) for d in (single, cyc))
    assert b["per_move"][0]["energy_J"] == a["energy_J"]
    for key in ("max_torque_ratio", "max_speed_ratio", "work_J", "feasible"):
        assert b["per_move"][0][key] == a[key]
    assert b["cycle_time_s"] == pytest.approx(1.0 + 0.3 + 0.7, rel=1e-14)
    assert sum(m["energy_J"] for m in b["per_move"]) == pytest.approx(b["energy_J"], rel=1e-14)
    ha, ra = _csv(single / "trajectory.csv")
    hb, rb = _csv(cyc / "trajectory.csv")
    assert hb == ["move"] + ha and np.array_equal(rb[:51, 1:], ra) and np.all(rb[:51, 0] == 1)
    t = rb[:, hb.index("t")]
    assert np.all(np.diff(t) >= 0) and t[-1] == pytest.approx(2.0, rel=1e-12)
    rest = rb[51]  # the held end of move 1, 0.3 s later
    assert rest[0] == 1 and rest[hb.index("t")] == pytest.approx(1.3) and rest[hb.index("qd1")] == 0.0
    assert rb[52][0] == 2 and rb[52][hb.index("t")] == pytest.approx(1.3) and np.all(rb[52:, 0] == 2)
    assert {"torques_speeds.png", "trajectory.csv", "result.json"} <= {p.name for p in cyc.iterdir()}


JOINT2 = '[[moves]]\nkind = "joint"\nq_start_deg = [0, 0, 0, 0, 0, 0]\nq_end_deg = [20, 10, 0, 0, 0, 0]\n'


@pytest.mark.parametrize("text, message", [
    (ROBOT + JOINT2 + 'index_m = 1.8\ntf = 1.0\n[[moves]]\nkind = "joint"\nq_start_deg = [20, 10, 0, 0, 0, 1]\n'
     'q_end_deg = [0, 0, 0, 0, 0, 0]\nindex_m = 1.8\ntf = 1.0\n',
     "moves[2].q_start_deg: a jump of 1 deg from where move 1 ends"),
    (ROBOT + "[[moves]]\n" + ROUTE1 + "[[moves]]\nstart = [0.2, 0.0, 0.5]\nend = [0.2, 0.2, 0.5]\n"
     "[objective]\nkind = \"time\"\n", "moves[2].start: a gap of 0.05 m from where move 1 ends"),
    (ROBOT + '[[moves]]\nend = [0.15, 0.0, 0.5]\n[objective]\nkind = "time"\n', "moves[1].start: missing"),
    (ROBOT + '[[moves]]\nkind = "joint"\nq_end_deg = [0, 0, 0, 0, 0, 0]\n[objective]\nkind = "time"\n',
     "moves[1].q_start_deg: missing"),
    (ROBOT + "[[moves]]\n" + ROUTE1 + '[trajectory]\ncycle_time = 0.0\n[objective]\nkind = "energy"\n',
     "trajectory.cycle_time: must be > 0"),
    (ROBOT + "[[moves]]\n" + ROUTE1 + '[trajectory]\ncycle_time = 1.0\n[objective]\nkind = "time"\n',
     "trajectory.cycle_time: not used by kind = \"time\""),
    (ROBOT + "[route]\n" + ROUTE1 + '[trajectory]\ntf = 1.0\ncycle_time = 1.0\n[objective]\nkind = "energy"\n',
     "trajectory.cycle_time: not used by kind = \"energy\" (a [route] is one move"),
    (ROBOT + "[[moves]]\n" + ROUTE1 + '[objective]\nkind = "energy"\n', "trajectory.cycle_time: missing"),
    (ROBOT + "[route]\n" + ROUTE1 + "[[moves]]\n" + ROUTE1 + '[objective]\nkind = "time"\n',
     "route: give either [route]"),
])
def test_bad_cycles_exit_2_with_one_line(tmp_path, capsys, text, message):
    code, out = _run(tmp_path, "bad", text)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err
    assert not out.exists()
