"""UR5 pick-and-place through three waypoints: one blended move (experiments/ur5_waypoints.toml, 5 cm blend
radius) against the same five points as a stop-and-go cycle of four rest-to-rest line moves.

For both: the octic minimum (motion) time, exact over 2^20 genomes (per move for the cycle), and the least
energy (the thesis's objective, eq. 5.2) at a common motion time T = FACTOR x the larger minimum time (exact:
the blended move's index_m grid + polish; the cycle's min-plus split of T over its moves). Every number comes
from the command line's own runs (result.json). A figure of the tool path: the polyline, the blends and the
path the tool follows (the least-energy answer's trajectory.csv, fk of its joint angles), in 3-D and from
above.

    PYTHONPATH=$PWD python experiments/ur5_waypoints.py [--out DIR] [--samples 201]

Writes DIR/ur5_waypoints.json and DIR/ur5_waypoints_path.png (default DIR experiments/out/ur5_waypoints).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
CONFIG = HERE / "ur5_waypoints.toml"
FACTOR = 1.25  # the common motion time T / max(minimum times)


def _run(text: str, out: Path, name: str) -> dict:
    from trajax.run import main

    out.mkdir(parents=True, exist_ok=True)
    cfg = out / f"{name}.toml"
    cfg.write_text(text)
    code = main([str(cfg), "--out", str(out / name), "--no-animation"])
    if code != 0:
        raise SystemExit(f"{name}: exit status {code}")
    return json.loads((out / name / "result.json").read_text())


def _blended(samples: int, objective: str) -> str:
    """experiments/ur5_waypoints.toml with [trajectory] and [objective] replaced."""
    text = CONFIG.read_text().replace('model = "../', f'model = "{HERE.parent.as_posix()}/')
    text = text[:text.index("[trajectory]")]
    return text + f"[trajectory]\nsamples = {samples}\n{objective}"


def _stop_and_go(samples: int, objective: str) -> str:
    """The same points as four line moves (the tool down), each from rest to rest."""
    from trajax.app.config import load_config

    cfg = load_config(CONFIG)
    pts = [list(p) for p in cfg.route.points]
    moves = [f'[[moves]]\nstart = {pts[0]}\nend = {pts[1]}\nrpy_deg = [180.0, 0.0, 0.0]\n']
    moves += [f"[[moves]]\nend = {p}\n" for p in pts[2:]]
    return (f'[robot]\nmodel = "{(HERE.parent / "tests/data/ur5.urdf").as_posix()}"\n' + "".join(moves)
            + f"[trajectory]\nsamples = {samples}\n{objective}")


def _figure(path: Path, cfg, csv: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from trajax.route import point
    from trajax.waypoints import blend_spans

    route = cfg.route.route
    pts = np.asarray(cfg.route.points)
    header = csv.read_text().splitlines()[0].split(",")
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    followed = np.column_stack([data[:, header.index(c)] for c in ("x", "y", "z")])
    blends = [np.array([np.asarray(point(route, s)) for s in np.linspace(a, b, 60)]) for a, b in blend_spans(route)]
    fig = plt.figure(figsize=(11, 5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    top = fig.add_subplot(1, 2, 2)
    for ax, cols in ((ax3, (0, 1, 2)), (top, (0, 1))):
        ax.plot(*(pts[:, c] for c in cols), "--o", color="0.6", lw=1, label="polyline (waypoints)")
        ax.plot(*(followed[:, c] for c in cols), color="C0", lw=2, label="tool path followed (fk of q)")
        for k, b in enumerate(blends):
            ax.plot(*(b[:, c] for c in cols), color="C3", lw=3, alpha=0.8, label="blends (5 cm)" if k == 0 else None)
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_title("UR5 pick and place through three waypoints")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("from above")
    top.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE / "out" / "ur5_waypoints"))
    ap.add_argument("--samples", type=int, default=201)
    args = ap.parse_args(argv)
    out = Path(args.out)
    t0 = time.perf_counter()
    exact_time = 'tf = 2.0\n[objective]\nkind = "time"\nmethod = "exact"\n'
    blended_t = _run(_blended(args.samples, exact_time), out, "blended_time")
    cycle_t = _run(_stop_and_go(args.samples, '[objective]\nkind = "time"\nmethod = "exact"\n'), out, "cycle_time")
    t_min_b, t_min_c = blended_t["tf_min"], cycle_t["min_motion_time_s"]
    common = round(FACTOR * max(t_min_b, t_min_c), 3)
    blended_e = _run(_blended(args.samples, f'tf = {common}\n[objective]\nkind = "energy"\nmethod = "exact"\n'),
                     out, "blended_energy")
    cycle_e = _run(_stop_and_go(args.samples, f'cycle_time = {common}\n[objective]\nkind = "energy"\n'
                                              'method = "exact"\n'), out, "cycle_energy")
    from trajax.app.config import parse_config

    cfg = parse_config(_blended(args.samples, exact_time))
    _figure(out / "ur5_waypoints_path.png", cfg, out / "blended_energy" / "trajectory.csv")
    summary = {
        "blend_radius_m": list(cfg.route.blend_radius), "points": [list(p) for p in cfg.route.points],
        "path_length_m": float(cfg.route.route.length), "ik_start": blended_t.get("ik_start"),
        "min_time_s": {"blended": t_min_b, "stop_and_go": t_min_c,
                       "stop_and_go_per_move": [m["tf"] for m in cycle_t["per_move"]]},
        "min_time_binding": {"blended": [blended_t.get("binding"), blended_t.get("binding_joint")]},
        "common_motion_time_s": common,
        "least_energy_J": {"blended": blended_e["energy_J"], "stop_and_go": cycle_e["energy_J"]},
        "least_energy_index_m": {"blended": blended_e["index_m"]},
        "wall_s": time.perf_counter() - t0,
    }
    (out / "ur5_waypoints.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
