"""The thesis's six case studies (chapter 6) re-run with trajax, side by side with the published values.

For each route 1-3: minimum energy at tf = 1 s by the GA (Tables 6.3-6.5) and by the exhaustive search
(section 6.1.1), and minimum travel time from tf = 1 s by GA + bisection (Tables 6.6, 6.9, 6.12). Writes
``<out>/case_studies.md`` (a Markdown table) and ``<out>/case_studies.json``, and each run's own outputs
under ``<out>/<case>/``.

    python experiments/case_studies.py [--out experiments/out/case_studies] [--skip-exhaustive]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import jax

from trajax.run import main as trajax_main

HERE = Path(__file__).resolve().parent

# Published results (thesis Tables 6.3-6.6, 6.9, 6.12): index_m, value, compute time of the sequential GA
# (s), of the parallel GA on 8 processors (s), and of the exhaustive search (s).
THESIS = {
    ("energy", 1): dict(index_m=1.925412, value=25.143368, ga_s=45.142, par_s=7.236, exh_s=8672.102),
    ("energy", 2): dict(index_m=1.458334, value=19.577455, ga_s=47.926, par_s=7.577, exh_s=9266.387),
    ("energy", 3): dict(index_m=1.458334, value=22.711851, ga_s=47.926, par_s=7.59, exh_s=9034.103),
    ("time", 1): dict(index_m=1.760012, value=0.638971, ga_s=881.613, par_s=116.850),
    ("time", 2): dict(index_m=1.490444, value=0.579970, ga_s=924.878, par_s=123.794),
    ("time", 3): dict(index_m=1.96816, value=0.613566, ga_s=961.665, par_s=128.086),
}

WHY = ("The numbers differ from the thesis's because the model differs where the thesis could not be used as "
       "printed: links 1 and 3-6 are steel primitives (the thesis gives no usable masses, centres of mass or "
       "inertia tensors for them), link 2 is recomputed with the parallel-axis theorem's correct sign, the "
       "base sits at z = 0.33 m, the tool points down and route 1 ends at z = 0.5 m. The method (profile, IK, "
       "Newton-Euler, energy, GA, bisection) is the thesis's; only the robot's mass data and the routes' "
       "unstated details differ.")


def _run(config: Path, out: Path) -> dict:
    code = trajax_main([str(config), "--out", str(out)])
    if code != 0:
        raise SystemExit(f"{config}: trajax exited with {code}")
    return json.loads((out / "result.json").read_text())


def _exhaustive_config(route_no: int, out_dir: Path) -> Path:
    text = (HERE / f"route{route_no}_energy.toml").read_text()
    text = text.replace('kind = "energy"', 'kind = "exhaustive"\ntarget = "energy"')
    text = text.split("[ga]")[0]
    path = out_dir / f"route{route_no}_exhaustive.toml"
    path.write_text(text)
    return path


def main(argv=None) -> int:
    from trajax.app.cli import help_description
    p = argparse.ArgumentParser(description=help_description(__doc__))
    p.add_argument("--out", default=str(HERE / "out" / "case_studies"))
    p.add_argument("--skip-exhaustive", action="store_true")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for route_no in (1, 2, 3):
        for kind in ("energy", "time"):
            t0 = time.perf_counter()
            res = _run(HERE / f"route{route_no}_{kind}.toml", out / f"route{route_no}_{kind}")
            row = {"route": route_no, "kind": kind, "trajax": res, "total_s": time.perf_counter() - t0,
                   "thesis": THESIS[(kind, route_no)]}
            if kind == "energy" and not args.skip_exhaustive:
                cfg = _exhaustive_config(route_no, out)
                row["exhaustive"] = _run(cfg, out / f"route{route_no}_exhaustive")
            rows.append(row)
    machine = f"{platform.processor() or platform.machine()}, {jax.local_device_count()} x {jax.devices()[0].platform}"
    lines = [f"# Thesis case studies re-run with trajax ({machine})", "",
             "| case | thesis index_m | thesis value | thesis time (GA / parallel GA / exhaustive) | GA index_m | "
             "GA value | polished index_m | polished value | generations | evaluations | GA wall (compile) | "
             "exhaustive index_m | exhaustive value | exhaustive search |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        th, tr = row["thesis"], row["trajax"]
        unit = "J" if row["kind"] == "energy" else "s"
        value = tr["energy_J"] if row["kind"] == "energy" else tr["tf"]
        ga = tr.get("polish", {"ga_index_m": tr["index_m"], "ga_value": value})
        times = f"{th['ga_s']:.1f} / {th['par_s']:.1f}" + (f" / {th['exh_s']:.0f}" if "exh_s" in th else "") + " s"
        ex = row.get("exhaustive")
        ex_cols = (f"{ex['index_m']:.6f} | {ex['energy_J']:.6f} J | {ex['search_s']:.1f} s" if ex else "— | — | —")
        lines.append(f"| route {row['route']} {row['kind']} | {th['index_m']:.6f} | {th['value']:.6f} {unit} | {times} | "
                     f"{ga['ga_index_m']:.6f} | {ga['ga_value']:.6f} {unit} | {tr['index_m']:.6f} | {value:.6f} {unit} | "
                     f"{tr['generations']} | {tr['evaluations']} | {tr['wall_s']:.2f} s ({tr['compile_s']:.1f} s) | {ex_cols} |")
    lines += ["", WHY, ""]
    (out / "case_studies.md").write_text("\n".join(lines))
    (out / "case_studies.json").write_text(json.dumps(rows, indent=2, default=str))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
