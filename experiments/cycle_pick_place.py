"""Work-cycle study: a pick -> lift -> place -> return cycle of rest-to-rest moves on the thesis robot
(closed-form IK, experiments/cycle_pick_place.toml) and on the UR5 (numerical IK; the same cycle shape about a
reachable pick pose, kept small because its tables are slower to build).

For each robot: the minimum cycle time (exact: closed-form tf_min per move on 2^bits genomes), the E*(T) curve
(min-plus convolution of the per-move tables), and at a few motion times T the exact least energy (grid +
polish), with the energy saved against the equal time split t_k = T / K at the middle of the index_m range.

    PYTHONPATH=$PWD python experiments/cycle_pick_place.py [--out DIR] [--bits 16] [--skip-ur5]

Writes DIR/cycle_pick_place.json and DIR/cycle_energy_<robot>.png (default DIR trajax-out/cycle_pick_place).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

import trajax  # noqa: E402

trajax.configure()  # float64 and the library's XLA options (trajax.precision)

import numpy as np  # noqa: E402

from trajax import cycle as C  # noqa: E402
from trajax.app import plots  # noqa: E402
from trajax.app.config import load_config, parse_config  # noqa: E402
from trajax.app.modes.cycle import build_paths, equal_split_reference  # noqa: E402
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN  # noqa: E402

HERE = Path(__file__).resolve().parent
FACTORS = (1.1, 1.25, 1.5, 2.0)  # motion times T / T_min at which the least energy is reported
UR5_SEED_DEG = (0.0, -100.0, 100.0, -90.0, -90.0, 0.0)  # a tool-down configuration in front of the UR5


def ur5_config(samples: int) -> str:
    """The cycle's shape (lift 0.1 m, transfer, lower, return) about the UR5's tool pose at UR5_SEED_DEG."""
    from trajax.parsers import load_robot

    robot = load_robot("ur5")
    p0, _ = C.pose_of(robot, np.radians(UR5_SEED_DEG))
    p0 = np.round(p0, 4)
    up, place = p0 + [0, 0, 0.1], p0 + [-0.15, 0.15, 0.1]
    v = lambda x: "[" + ", ".join(f"{float(c):.4f}" for c in x) + "]"
    return f"""[robot]
model = "ur5"
[[moves]]
start = {v(p0)}
end = {v(up)}
rpy_deg = [180.0, 0.0, 0.0]
q_seed_deg = {list(UR5_SEED_DEG)}
[[moves]]
end = {v(place)}
[[moves]]
end = {v(place - [0, 0, 0.1])}
dwell_s = 0.2
[[moves]]
end = {v(p0)}
dwell_s = 0.2
[trajectory]
samples = {samples}
[objective]
kind = "time"
method = "exact"
"""


def study(cfg, *, bits: int, t_steps: int, m_num: int, grid: int, out: Path) -> dict:
    t0 = time.perf_counter()
    paths, _ = build_paths(cfg)
    dwells = [m.dwell_s for m in cfg.moves]
    cycle = C.make_cycle_evaluator(cfg.robot, paths, samples=cfg.trajectory.samples, grid=grid)
    ct = C.min_cycle_time_exact(cycle, dwells, bits=bits)
    m_grid = np.linspace(INDEX_M_MIN, INDEX_M_MAX, m_num)
    curve = C.energy_curve(cycle, 2.5 * ct.motion_time, 2 * t_steps, m_grid)
    ok = np.isfinite(curve.energy)
    dwell = sum(dwells)
    plots.plot_cycle_energy(out / f"cycle_energy_{cfg.robot.name}.png", curve.motion_time[ok] + dwell,
                            curve.energy[ok], ct.cycle_time, title=f"{cfg.robot.name}: pick-and-place cycle")
    rows = []
    for f in FACTORS:
        total = f * ct.motion_time
        ex = C.exact_cycle_energy(cycle, total, ct, t_steps=t_steps, index_m_grid=m_grid)
        ref = equal_split_reference(cycle, total)
        rows.append({"T_over_Tmin": f, "motion_time_s": total, "cycle_time_s": total + dwell,
                     "energy_J": ex.split.total, "grid_energy_J": ex.grid_split.total,
                     "tf_s": ex.split.tf.tolist(), "index_m": ex.split.index_m.tolist(),
                     "kkt_spread": ex.marginals.spread, "smooth_spread": ex.marginals.smooth_spread,
                     "common_marginal": ex.marginals.common, "energy_gap_bound_J": ex.marginals.gap_bound,
                     "optimality": ex.marginals.to_json(),
                     "equal_split_J": ref["energy_J"], "equal_split_feasible": ref["feasible"],
                     "saved_relative": (ref["energy_J"] - ex.split.total) / ref["energy_J"]})
    return {"robot": cfg.robot.name, "moves": len(paths), "samples": cfg.trajectory.samples, "bits": bits,
            "min_cycle_time_s": ct.cycle_time, "min_motion_time_s": ct.motion_time, "dwell_s": dwell,
            "per_move_min": [m._asdict() for m in ct.moves],
            "curve": {"cycle_time_s": (curve.motion_time[ok] + dwell).tolist(), "energy_J": curve.energy[ok].tolist()},
            "at": rows, "wall_s": time.perf_counter() - t0}


def report(res: dict) -> None:
    print(f"{res['robot']}: {res['moves']} moves, N = {res['samples']}, minimum cycle time "
          f"{res['min_cycle_time_s']:.4f} s (motion {res['min_motion_time_s']:.4f} s + dwells {res['dwell_s']:g} s), "
          f"{res['wall_s']:.0f} s")
    for m in res["per_move_min"]:
        print(f"  move tf_min {m['tf']:.4f} s at index_m {m['index_m']:.4f} ({m['binding']}, joint {m['joint']})")
    print("  | T / T_min | cycle time (s) | grid E (J) | E* (J) | equal split, index_m mid (J) | saved | at bound | "
          "at a kink [D-, D+] (J/s) | multiplier mu (J/s) | smooth moves' spread | KKT spread |")
    for r in res["at"]:
        eq = f"{r['equal_split_J']:.3f}" + ("" if r["equal_split_feasible"] else " (infeasible)")
        o = r["optimality"]
        bound = ", ".join(str(k + 1) for k, b in enumerate(o["at_bound"]) if b) or "none"
        kinks = "; ".join(f"{k + 1} [{o['dE_dt_minus_J_per_s'][k]:.4g}, {o['dE_dt_plus_J_per_s'][k]:.4g}]"
                          for k, b in enumerate(o["kinked"]) if b) or "none"
        print(f"  | {r['T_over_Tmin']:.2f} | {r['cycle_time_s']:.4f} | {r['grid_energy_J']:.4f} | "
              f"{r['energy_J']:.6f} | {eq} | {100 * r['saved_relative']:.1f} % | {bound} | {kinks} | "
              f"{r['common_marginal']:.6g} | {r['smooth_spread']:.0e} | {r['kkt_spread']:.0e} |")


def main(argv=None) -> int:
    from trajax.app.cli import help_description
    p = argparse.ArgumentParser(description=help_description(__doc__))
    p.add_argument("--out", default="trajax-out/cycle_pick_place")
    p.add_argument("--bits", type=int, default=16)
    p.add_argument("--skip-ur5", action="store_true")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    cfg = load_config(HERE / "cycle_pick_place.toml")
    results.append(study(cfg, bits=args.bits, t_steps=cfg.cycle.t_steps, m_num=cfg.cycle.index_m_num,
                         grid=4097, out=out))
    report(results[-1])
    if not args.skip_ur5:
        cfg = parse_config(ur5_config(101), "cycle_pick_place_ur5", HERE)
        results.append(study(cfg, bits=args.bits, t_steps=128, m_num=33, grid=1025, out=out))
        report(results[-1])
    (out / "cycle_pick_place.json").write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
