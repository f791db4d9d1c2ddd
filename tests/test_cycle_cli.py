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


def test_one_move_cycle_reproduces_the_single_route(tmp_path):
    code, single = _run(tmp_path, "single", ROBOT + "[route]\n" + ROUTE1 + TRAJ + "index_m = 1.8\ntf = 1.0\n")
    assert code == 0
    code, cyc = _run(tmp_path, "cycle", ROBOT + "[[moves]]\n" + ROUTE1 + "index_m = 1.8\ntf = 1.0\n" + TRAJ)
    assert code == 0
    a, b = (json.loads((d / "result.json").read_text()) for d in (single, cyc))
    assert b["energy_J"] == a["energy_J"] and b["per_move"][0]["energy_J"] == a["energy_J"]
    for key in ("max_torque_ratio", "max_speed_ratio", "work_J", "feasible"):
        assert b["per_move"][0][key] == a[key]
    ha, ra = _csv(single / "trajectory.csv")
    hb, rb = _csv(cyc / "trajectory.csv")
    assert hb == ["move"] + ha and np.array_equal(rb[:, 1:], ra) and np.all(rb[:, 0] == 1)
    assert {"torques_speeds.png", "trajectory.csv", "result.json"} <= {p.name for p in cyc.iterdir()}


def test_dwells_are_rests_in_the_cycle_csv(tmp_path):
    text = (ROBOT + '[[moves]]\nkind = "joint"\nq_start_deg = [0, 0, 0, 0, 0, 0]\nq_end_deg = [20, 10, 0, 0, 0, 0]\n'
            'dwell_s = 0.3\nindex_m = 1.8\ntf = 0.8\n[[moves]]\nkind = "joint"\nq_end_deg = [0, 0, 0, 0, 0, 0]\n'
            'index_m = 1.6\ntf = 0.7\n' + TRAJ)
    code, out = _run(tmp_path, "dwell", text)
    assert code == 0
    doc = json.loads((out / "result.json").read_text())
    assert doc["cycle_time_s"] == pytest.approx(0.8 + 0.3 + 0.7, rel=1e-14)
    head, rows = _csv(out / "trajectory.csv")
    t = rows[:, head.index("t")]
    assert np.all(np.diff(t) >= 0) and t[-1] == pytest.approx(1.8, rel=1e-12)
    rest = rows[51]  # the held end of move 1, 0.3 s later
    assert rest[0] == 1 and rest[head.index("t")] == pytest.approx(1.1) and rest[head.index("qd1")] == 0.0
    assert rows[52][0] == 2 and rows[52][head.index("t")] == pytest.approx(1.1)
    assert sum(m["energy_J"] for m in doc["per_move"]) == pytest.approx(doc["energy_J"], rel=1e-14)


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
