"""The command line over [[moves]]: a one-move cycle is today's single route, a dwell is a rest that costs the
copper loss of holding against gravity under the drive model, and every bad cycle input is one line naming the
key, exit 2, with no output folder left behind."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from tests.test_exports import read_trajectory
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


PUMA = '[robot]\nmodel = "puma560"\n'
MOVE1 = 'kind = "joint"\nq_start_deg = [0, -30, 40, 0, 20, 0]\nq_end_deg = [30, -20, 30, 0, 30, 0]\n'
PUMA_CYCLE = (PUMA + "[[moves]]\n" + MOVE1 + "index_m = 1.8\ntf = 1.0\ndwell_s = 0.3\n[[moves]]\nkind = \"joint\"\n"
              "q_end_deg = [0, -30, 40, 0, 20, 0]\nindex_m = 1.6\ntf = 0.7\ndwell_s = 0.5\n" + TRAJ)


def test_a_cycle_move_reproduces_the_single_route_and_dwells_hold_against_gravity(tmp_path):
    """One command-line run of a two-move cycle on the PUMA 560 (drives; joint moves out and back, a dwell after
    each) against one run of its first move alone (two runs in all, to keep the suite's time): the cycle's
    first move is the single route exactly, time runs on through the dwells and the second move, and each
    dwell costs the copper loss of holding the move's end configuration, by hand from rnea(q_end, 0, 0) and the
    drive constants (R i^2, i = tau / (N k_t)), and nothing under the thesis's objective; the totals say which
    objective each number belongs to; the CSV's dwell rows hold still with the holding torque and bus power,
    the bus power the move's own last sample (at rest) shows."""
    import jax.numpy as jnp

    from trajax.dynamics import rnea
    from trajax.parsers import builtin_robot

    code, single = _run(tmp_path, "single", PUMA + "[route]\n" + MOVE1 + TRAJ + "index_m = 1.8\ntf = 1.0\n")
    assert code == 0
    code, cyc = _run(tmp_path, "cycle", PUMA_CYCLE)
    assert code == 0
    a, b = (json.loads((d / "result.json").read_text()) for d in (single, cyc))
    for key in ("energy_J", "energy_electrical_J", "max_torque_ratio", "max_speed_ratio", "work_J", "feasible"):
        assert b["per_move"][0][key] == a[key]
    assert b["cycle_time_s"] == pytest.approx(1.0 + 0.3 + 0.7 + 0.5, rel=1e-14)
    ha, ra = _csv(single / "trajectory.csv")
    hb, rb = _csv(cyc / "trajectory.csv")
    assert hb == ha[:1] + ["move"] + ha[1:] and np.array_equal(np.delete(rb[:51], 1, axis=1), ra)
    assert np.all(rb[:51, 1] == 1)
    col = read_trajectory(cyc / "trajectory.csv")
    # time strictly increasing: no boundary time twice, the dwells as rows at the move's sample spacing
    assert np.all(np.diff(col["t"]) > 0) and col["t"][-1] == pytest.approx(2.5, rel=1e-12)
    assert np.diff(col["t"]).max() <= 1.0 / 50 + 1e-12
    first2 = np.flatnonzero(col["move"] == 2)[0]
    assert col["t"][first2 - 1] == pytest.approx(1.3, rel=1e-12) and col["t"][first2] > 1.3
    assert np.all(col["move"][first2:] == 2)
    assert {"torques_speeds.png", "trajectory.csv", "result.json"} <= {p.name for p in cyc.iterdir()}
    # the dwells
    puma = builtin_robot("puma560")
    for k, (q_end, dwell) in enumerate(zip(np.radians([[30, -20, 30, 0, 30, 0], [0, -30, 40, 0, 20, 0]]), (0.3, 0.5))):
        tau = np.asarray(rnea(puma, jnp.asarray(q_end), jnp.zeros(6), jnp.zeros(6)))
        power = float(np.sum(np.asarray(puma.resistance)
                             * (tau / (np.asarray(puma.gear_ratio) * np.asarray(puma.torque_constant)))**2))
        row = b["per_move"][k]
        assert row["dwell_energy_thesis_J"] == 0.0 and power > 1.0
        assert row["dwell_bus_power_W"] == pytest.approx(power, rel=1e-12)
        assert row["dwell_energy_electrical_J"] == pytest.approx(power * dwell, rel=1e-12)
        np.testing.assert_allclose(row["dwell_holding_torque_Nm"], tau, rtol=1e-12, atol=1e-12)
        move = np.flatnonzero(col["move"] == k + 1)
        end = move[0] + (50 if k == 0 else 49)  # the move's last sample (at rest, at q_end); move 2 has no t = 0 row
        assert col["t"][move[-1]] - col["t"][end] == pytest.approx(dwell, rel=1e-12)
        for rest in move[move > end]:  # the dwell's rows
            for j in range(6):
                assert col[f"qd{j + 1}"][rest] == 0.0 and col[f"qdd{j + 1}"][rest] == 0.0
                assert col[f"q{j + 1}"][rest] == col[f"q{j + 1}"][end]
            np.testing.assert_allclose([col[f"tau{j + 1}"][rest] for j in range(6)], tau, rtol=1e-10, atol=1e-10)
            assert col["P"][rest] == pytest.approx(power, rel=1e-10)
        assert col["P"][end] == pytest.approx(power, rel=1e-9)
    motion = sum(m["energy_electrical_J"] for m in b["per_move"])
    dwells = sum(m["dwell_energy_electrical_J"] for m in b["per_move"])
    assert b["motion_energy_electrical_J"] == pytest.approx(motion, rel=1e-14)
    assert b["dwell_energy_electrical_J"] == pytest.approx(dwells, rel=1e-14)
    assert b["energy_electrical_J"] == pytest.approx(motion + dwells, rel=1e-14)
    assert b["energy_J"] == pytest.approx(sum(m["energy_J"] for m in b["per_move"]), rel=1e-14)
    assert set(b["energy_objectives"]) == {"energy_J", "energy_electrical_J"}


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
     "trajectory.cycle_time: must be >= 0.001 and <= 100000.0, got 0.0"),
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

