"""Smoke test of the throughput benchmark: ``experiments/bench_throughput.py --quick`` in a subprocess."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
QUICK_TIMEOUT_S = 240  # this quick run takes < 30 s alone; the margin is for a loaded machine


def test_quick_benchmark_writes_json_and_plot(tmp_path, tables):
    # ``tables`` (conftest) has built the thesis routes' tables in this session, so the subprocess finds that
    # program in the suite's compilation cache (TRAJAX_CACHE_DIR, inherited) instead of compiling it again
    # one population size (each size is a compile per method), one repetition per timing; MJX is in the bench extra, not the test extra (its compile alone would double
    # this test), so it is switched off here and the JSON must say so
    proc = subprocess.run([sys.executable, str(ROOT / "experiments" / "bench_throughput.py"), "--quick", "--no-breakdown",
                           "--no-mjx", "--populations", "4", "--min-time", "0.01", "--max-reps", "1", "--out",
                           str(tmp_path)],
                          capture_output=True, text=True, timeout=QUICK_TIMEOUT_S, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads((tmp_path / "bench_throughput.json").read_text())
    assert (tmp_path / "bench_throughput.png").stat().st_size > 0
    assert doc["populations"] == [4] and doc["samples"] == 51 and doc["route"] == 2
    assert doc["compilation_cache"] == os.environ["TRAJAX_CACHE_DIR"]
    for key in ("cpu", "cores", "device", "jax", "jaxlib"):
        assert doc["machine"][key], key
    res = doc["results"]["float64"]
    for method in ("serial", "vmap", "sharded", "peer"):
        assert [e["population"] for e in res[method]] == [4], method
        for e in res[method]:
            assert e["traj_per_s"] > 0 and e["samples_per_s"] == e["traj_per_s"] * 51
    # central finite differences (np.gradient, first order at the ends) against exact rates: 1.6 % at 51 samples
    assert res["peer_energy_rel_diff"] < 5e-2
    assert set(doc["ratios"]["float64"]["4"]) >= {"vmap/serial", "sharded/serial", "vmap/peer", "sharded/peer"}
    assert "trajectories/s" in proc.stdout

    assert doc["settings"]["min_time_s"] == 0.01 and doc["settings"]["max_reps"] == 1  # the flags win over --quick
    # roofline: measured ceilings, and the path evaluator's fractions derived from its own throughput
    roof = doc["roofline"]
    assert roof["path_fma_per_sample"] == 113 and roof["path_bytes_per_sample"] == 768
    assert roof["fma"]["fma_per_s"] > 0 and roof["fma"]["devices"] >= 1
    # each ceiling is the best over XLA CPU's code generators (trajax.xla_options), each tried
    from trajax.xla_options import ELEMENTAL
    emitters = {"fusion", "elemental"} if ELEMENTAL else {"default"}
    assert {t["emitter"] for t in roof["fma"]["trials"]} == emitters
    assert roof["fma"]["fma_per_s"] == max(t["fma_per_s"] for t in roof["fma"]["trials"])
    assert set(roof["gather"]["tables"]) == {"65", "257"}
    for table in roof["gather"]["tables"].values():
        assert table["random"]["bytes_per_s"] > 0 and table["sequential"]["bytes_per_s"] > 0
        for pattern in ("random", "sequential"):
            by = table[pattern]["bytes_per_s_by_emitter"]
            assert set(by) == emitters and table[pattern]["bytes_per_s"] == max(by.values())
    bw = roof["gather"]["tables"][str(roof["bandwidth_table_nodes"])]
    assert [e["population"] for e in roof["path_float64"]] == [4]
    for e, path in zip(roof["path_float64"], res["path"]):
        rate = path["traj_per_s"] * 51
        assert math.isclose(e["fraction_of_fma_peak"], rate * 113 / roof["fma"]["fma_per_s"], rel_tol=1e-12)
        assert math.isclose(e["fraction_of_random_read"], rate * 768 / bw["random"]["bytes_per_s"], rel_tol=1e-12)
        assert math.isclose(e["fraction_of_sequential_read"], rate * 768 / bw["sequential"]["bytes_per_s"],
                            rel_tol=1e-12)
    assert "of peak" in proc.stdout
    # table builds: the thesis route's closed form timed (the UR5 numerical IK only outside --quick)
    tb = doc["table_build"]
    thesis = tb["thesis_route1_closed_form"]
    assert thesis["grid"] == tb["grid"] and thesis["reachable"] and thesis["finite"]
    # two timings, not an order between them: with the suite's cache warm the first call is a cache load and a
    # run, and the host's noise can make it quicker than a later run (CI stop 22: 0.018 s against 0.027 s)
    assert thesis["first_call_s"] > 0 and thesis["run_s"] > 0
    assert thesis["compile_s"] == max(0.0, thesis["first_call_s"] - thesis["run_s"])
    assert "--quick" in tb["ur5_numerical_ik"]["skipped"]
    assert doc["mjx"] == {"available": False, "skipped": "--no-mjx"}
