"""Energy models side by side: the thesis's objective (eq. 5.2, sum_i int |tau_i| |qd_i| dt) against
the electrical energy at the drives' bus (``trajax.drives``: rotor inertia, friction, copper loss, regeneration).

Cases:
* thesis routes 1-3 on the thesis arm given PUMA-class drive data: the PUMA 560's gear ratios, and its rotor
  inertia, friction, torque constant and winding resistance (``trajax/robots/puma560.toml``) each scaled by
  the joint's torque limit relative to the PUMA's, s_i = tau_max_i / tau_max_PUMA_i (a drive of the same
  technology sized for the joint; N unchanged), at the thesis's tf = 1 s (or 1.2 x the fastest feasible tf
  where 1 s is infeasible with the drives);
* three joint-space moves of the shipped ``puma560`` at tf = 2 s and at 1.2 x their fastest feasible tf.
Each case with a drive that burns braking energy (eta = 0, the PUMA's) and a regenerative one (eta = 0.8).

For each: the exact energy-optimal index_m under each objective (``trajax.exact.exact_min_energy`` on the
2^bits genome grid, refined), what each optimum costs under the other objective, what the thesis's own choice
(eq. 5.2 on the rigid-body model, no drives) costs at the bus, and where the electrical energy goes at the
electrical optimum (friction, copper loss, regeneration; shares of the energy drawn).
Writes ``<out>/energy_models.md`` and ``<out>/energy_models.json`` and prints the table.

    python experiments/energy_models.py [--out experiments/out/energy_models] [--bits 14] [--samples 1001]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

import trajax  # noqa: E402

trajax.configure()  # float64 and the library's XLA options (trajax.precision)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from trajax.app.cli import help_description  # noqa: E402
from trajax.drives import trajectory_breakdown  # noqa: E402
from trajax.evaluators.direct import evaluate_jit  # noqa: E402
from trajax.evaluators.path_tables import make_path_evaluator  # noqa: E402
from trajax.exact import NoFeasibleTrajectory, exact_min_energy  # noqa: E402
from trajax.joint_path import closed_form_path, joint_line_path  # noqa: E402
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN  # noqa: E402
from trajax.robot import drive_parameters, with_drives
from trajax.parsers import builtin_robot  # noqa: E402
from trajax.route import thesis_route  # noqa: E402

ETAS = (0.0, 0.8)
PUMA_MOVES = {  # joint-space moves of the puma560 (deg): a base swing with a lift, a large move, a lowering
    "P1": ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [90.0, 30.0, -60.0, 0.0, 45.0, 0.0]),
    "P2": ([-60.0, -20.0, 30.0, 0.0, -30.0, 0.0], [60.0, 40.0, -90.0, 90.0, 60.0, 180.0]),
    "P3": ([0.0, -40.0, 60.0, 0.0, 30.0, 0.0], [0.0, 60.0, -30.0, 0.0, 0.0, 0.0]),
}


def thesis_with_puma_class_drives():
    """The thesis arm with the PUMA 560's drives scaled to its torque limits (module docstring)."""
    thesis, puma = builtin_robot("thesis"), builtin_robot("puma560")
    scale = np.asarray(thesis.tau_max) / np.asarray(puma.tau_max)
    p = drive_parameters(puma)
    return with_drives(thesis, gear_ratio=p["gear_ratio"],
                       **{k: p[k] * scale for k in ("rotor_inertia", "viscous", "coulomb", "torque_constant",
                                                    "resistance")})


def _optimum(path_eval, tf, energy, bits):
    try:
        return exact_min_energy(path_eval, tf, bits=bits, energy=energy)
    except NoFeasibleTrajectory:
        return None


def _breakdown(robot, jpath, m, tf, samples):
    e = evaluate_jit(robot, jpath, jnp.asarray(m), jnp.asarray(tf), samples=samples)
    b = trajectory_breakdown(robot, e.q, e.qd, e.tau, jnp.asarray(tf / (samples - 1)))
    return {k: float(v) for k, v in b._asdict().items()}, e.summary


def run_case(name, robot, jpath, tf, samples, bits):
    path_eval = make_path_evaluator(robot, jpath, samples=samples)
    if not np.isfinite(tf):  # 1.2 x the fastest feasible travel time
        grid = jnp.linspace(INDEX_M_MIN, INDEX_M_MAX, 257)
        tf = 1.2 * float(np.min(np.asarray(path_eval.tf_min(grid))))
    rows = {}
    for energy in ("thesis", "electrical"):
        ex = _optimum(path_eval, tf, energy, bits)
        if ex is None:
            rows[energy] = None
            continue
        b, s = _breakdown(robot, jpath, ex.index_m, tf, samples)
        rows[energy] = {"index_m": ex.index_m, "thesis_J": b["thesis"], "electrical_J": b["electrical"],
                        "feasible": bool(s.feasible), "breakdown": b}
    # the thesis's own choice: eq. 5.2 on the rigid-body model (no drives), then paid at the bus with drives
    rigid = with_drives(robot, rotor_inertia=0.0, viscous=0.0, coulomb=0.0, resistance=0.0)
    ex = _optimum(make_path_evaluator(rigid, jpath, samples=samples), tf, "thesis", bits)
    if ex is not None:
        b, s = _breakdown(robot, jpath, ex.index_m, tf, samples)
        rows["rigid"] = {"index_m": ex.index_m, "rigid_thesis_J": ex.value, "electrical_J": b["electrical"],
                         "feasible_with_drives": bool(s.feasible)}
    else:
        rows["rigid"] = None
    return {"case": name, "robot": robot.name, "tf": tf, "eta": float(robot.regen_efficiency), "optima": rows}


def _fmt_case(c):
    th, el = c["optima"]["thesis"], c["optima"]["electrical"]
    if th is None or el is None:
        return f"| {c['case']} | {c['eta']:.1f} | {c['tf']:.3f} | no feasible index_m | | | | | | | | |"
    cross_el = th["electrical_J"] / el["electrical_J"] - 1.0  # the thesis optimum, paid electrically
    cross_th = el["thesis_J"] / th["thesis_J"] - 1.0  # the electrical optimum, under eq. 5.2
    b = el["breakdown"]
    drawn = b["drawn"]
    rg = c["optima"].get("rigid")
    rigid = "—" if rg is None else (f"{rg['index_m']:.4f}: {100 * (rg['electrical_J'] / el['electrical_J'] - 1):+.2f} %"
                                    + ("" if rg["feasible_with_drives"] else " (infeasible)"))
    return (f"| {c['case']} | {c['eta']:.1f} | {c['tf']:.3f} | {th['index_m']:.4f} | {th['thesis_J']:.3f} | "
            f"{el['index_m']:.4f} | {el['electrical_J']:.3f} | {100 * cross_el:+.2f} % | {100 * cross_th:+.2f} % | "
            f"{rigid} | "
            f"{100 * b['friction'] / drawn:.0f} / {100 * b['copper'] / drawn:.0f} / {100 * b['regenerated'] / drawn:.0f} % |")


HEADER = ("| case | η | tf (s) | index_m, eq. 5.2 optimum | eq. 5.2 (J) | index_m, electrical optimum | "
          "E_elec (J) | E_elec at the eq. 5.2 optimum | eq. 5.2 at the electrical optimum | "
          "rigid-body eq. 5.2 optimum: its E_elec | "
          "friction / copper / regenerated (of drawn) |\n|---|---|---|---|---|---|---|---|---|---|---|")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=help_description(__doc__))
    ap.add_argument("--out", default="experiments/out/energy_models")
    ap.add_argument("--bits", type=int, default=14, help="genome grid 2^bits (the GA's is 2^20)")
    ap.add_argument("--samples", type=int, default=1001)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    thesis = thesis_with_puma_class_drives()
    puma = builtin_robot("puma560")
    cases = []
    print(HEADER, flush=True)  # then one row per case as it is computed
    for eta in ETAS:
        robot = with_drives(thesis, regen_efficiency=eta)
        for n in (1, 2, 3):
            jpath = closed_form_path(robot, thesis_route(n))
            tf = 1.0
            pe = make_path_evaluator(robot, jpath, samples=args.samples)
            best = float(np.min(np.asarray(pe.tf_min(jnp.linspace(INDEX_M_MIN, INDEX_M_MAX, 257)))))
            cases.append(run_case(f"route {n}", robot, jpath, tf if best <= tf else float("inf"), args.samples,
                                  args.bits))
            print(_fmt_case(cases[-1]), flush=True)
        robot = with_drives(puma, regen_efficiency=eta)
        for name, (q0, q1) in PUMA_MOVES.items():
            jpath = joint_line_path(robot, np.radians(q0), np.radians(q1))
            for tf in (2.0, float("inf")):  # a leisurely move and a fast one (1.2 x the fastest feasible)
                cases.append(run_case(f"puma560 {name}", robot, jpath, tf, args.samples, args.bits))
                print(_fmt_case(cases[-1]), flush=True)
    table = HEADER + "\n" + "\n".join(_fmt_case(c) for c in cases)
    note = (f"\n\n{args.samples} samples, exact optima on 2^{args.bits} genomes (refined); "
            f"{time.perf_counter() - t0:.0f} s on {jax.devices()[0].platform}.\n")
    (out / "energy_models.md").write_text(table + note)
    (out / "energy_models.json").write_text(json.dumps({"cases": cases, "bits": args.bits,
                                                        "samples": args.samples}, indent=1))
    print(note.strip() + f"\nwritten: {out / 'energy_models.md'}, {out / 'energy_models.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
