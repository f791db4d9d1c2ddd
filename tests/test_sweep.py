"""Sweep mode: values against one-at-a-time evaluation, chunk padding, one compile, resume, bad configs.

One tiny grid (route 1, 51 samples, 5 x 4 = 20 points, chunk 8: chunks of 8, 8 and a padded 4) is shared by
every test, so the batched evaluator compiles once for the whole module.
"""

from __future__ import annotations

import io
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from trajax.app import cli as run_cli
from trajax.app.config import load_config, parse_sweep
from trajax.joint_path import closed_form_path
from trajax.evaluators.direct import Summary, evaluate_jit
from trajax.app.progress import Progress
from trajax.app.sweep_store import effective_chunk
from trajax.sweep import SweepGrid, chunk_points, process_range, run_sweep

# The batched and the single-trajectory programs are compiled separately (different fusion), so they agree
# to rounding, not bit for bit.
_VALUE_RTOL = 1e-11

@pytest.fixture(scope="module")
def tiny(tmp_path_factory, tiny_sweep, count_compiles):
    """The uninterrupted tiny sweep: (config path, arrays of sweep.npz, result.json dict, compiles)."""
    folder = tmp_path_factory.mktemp("sweep")
    config = tiny_sweep.write_config(folder)
    with count_compiles() as counted:
        result = tiny_sweep.run_mode(config, folder / "out")
    return config, tiny_sweep.load_npz(folder / "out" / "sweep.npz"), result, counted.count


def test_files_and_shapes(tiny, tiny_sweep):
    config, z, result, _ = tiny
    out = config.parent / "out"
    for name in ("sweep.npz", "energy_map.png", "energy_surface.png", "energy_curves.png", "ratio_map.png",
                 "result.json"):
        assert (out / name).is_file(), name
    assert not (out / ".sweep_chunks").exists()  # chunks removed once sweep.npz is written
    assert set(tiny_sweep.ARRAYS) <= set(z)
    assert z["index_m"].shape == (5,) and z["tf"].shape == (4,)
    for k in ("energy_J", "torque_ratio", "torque_joint", "speed_ratio", "feasible"):
        assert z[k].shape == (5, 4), k
    assert str(z["config"]) == config.read_text()
    assert result["n_points"] == 20 and result["chunk"]["effective"] == 8 and result["chunk"]["chunks"] == 3
    best = result["best_feasible"]
    k = np.unravel_index(np.argmin(np.where(z["feasible"], z["energy_J"], np.inf)), (5, 4))
    assert best["energy_J"] == z["energy_J"][k] and best["index_m"] == z["index_m"][k[0]]


def test_a_second_sweep_compiles_nothing(tiny, tiny_sweep, count_compiles, tmp_path):
    """Every program of a sweep is reused by the next one (its chunks share one padded shape: the padding
    itself is checked in test_padding_discarded_with_fake_evaluator)."""
    config = tiny_sweep.write_config(tmp_path, "again")
    with count_compiles() as counted:
        tiny_sweep.run_mode(config, tmp_path / "out")
    assert counted.count == 0


@pytest.mark.parametrize("i,j", [(0, 0), (2, 1), (4, 3), (4, 2), (3, 0)])  # (4, *) and (3, 0) are in chunk 2
def test_values_equal_one_at_a_time(tiny, i, j):
    config, z, _, _ = tiny
    cfg = load_config(config)
    path = closed_form_path(cfg.robot, cfg.route.route, cfg.route.branch)
    s = evaluate_jit(cfg.robot, path, jnp.asarray(z["index_m"][i]), jnp.asarray(z["tf"][j]),
                     samples=cfg.trajectory.samples, profile=cfg.trajectory.profile).summary
    np.testing.assert_allclose(z["energy_J"][i, j], float(s.energy), rtol=_VALUE_RTOL)
    np.testing.assert_allclose(z["torque_ratio"][i, j], float(s.max_torque_ratio), rtol=_VALUE_RTOL)
    np.testing.assert_allclose(z["speed_ratio"][i, j], float(s.max_speed_ratio), rtol=_VALUE_RTOL)
    assert z["torque_joint"][i, j] == int(s.max_torque_joint)
    assert z["speed_joint"][i, j] == int(s.max_speed_joint)
    assert z["feasible"][i, j] == bool(s.feasible) and z["ok"][i, j] == bool(s.ok)


class _Stop(Exception):
    pass


def _interrupt(tiny_sweep, config, out, chunk: int) -> None:
    """Run the sweep mode and stop it (an exception, as a kill would) right after chunk ``chunk``."""
    def stop(c):
        if c == chunk:
            raise _Stop

    with pytest.raises(_Stop):
        tiny_sweep.run_mode(config, out, on_chunk=stop)


def test_resume_matches_uninterrupted(tiny, tmp_path, tiny_sweep):
    config = tiny_sweep.write_config(tmp_path)
    out = tmp_path / "out"

    _interrupt(tiny_sweep, config, out, 1)  # after two chunks
    assert not (out / "sweep.npz").exists()
    saved = sorted(p.name for p in (out / ".sweep_chunks").glob("chunk_*.npz"))
    assert saved == ["chunk_000000.npz", "chunk_000001.npz"]

    # A resume with another grid is refused (exit 2) and writes nothing.
    other = tiny_sweep.write_config(tmp_path, "tiny_other", tf0=0.4)
    assert run_cli.main([str(other), "--out", str(out), "--resume"]) == 2
    assert not (out / "sweep.npz").exists()

    (out / ".sweep_chunks" / "chunk_000000.npz").unlink()  # a lost chunk is recomputed
    computed = []
    result = tiny_sweep.run_mode(config, out, "--resume", on_chunk=computed.append)
    assert result["loaded_from_chunks"] == 8 and result["computed"] == 12
    resumed = tiny_sweep.load_npz(out / "sweep.npz")
    for k in tiny_sweep.ARRAYS:
        assert np.array_equal(resumed[k], tiny[1][k]), k


BAD = [
    ("index_m = { start = 2.0, stop = 1.5, num = 3 }", "sweep.index_m.stop"),
    ("index_m = { start = 1.5, stop = 1.5, num = 3 }", "sweep.index_m: empty range"),
    ("index_m = { start = 1.5, stop = 2.0, num = 0 }", "sweep.index_m.num: must be >= 1"),
    ("index_m = { start = 1.4, stop = 2.0, num = 3 }", "sweep.index_m.start: must lie in"),
    ("index_m = { start = 1.5, stop = 2.2, num = 3 }", "sweep.index_m.stop: must lie in"),
    ("index_m = { start = 1.5, stop = 2.0, num = 3, step = 0.1 }", "sweep.index_m: give exactly one"),
    ("index_m = { start = 1.5, stop = 2.0, step = 0.0 }", "sweep.index_m.step: must be > 0"),
    ("index_m = { start = 1.5, stop = 2.0 }", "sweep.index_m: give exactly one"),
    ("index_m = { start = 1.5, stop = 2.0, num = 3, typo = 1 }", "sweep.index_m.typo: unknown key"),
    ("tf = { start = 0.0, stop = 1.0, num = 3 }", "sweep.tf.start: must lie in [0.001, 100000] s, got 0.0"),
    ("tf = { start = -1.0, stop = 1.0, num = 3 }", "sweep.tf.start: must lie in [0.001, 100000] s"),
    ("tf = { start = 1.0, stop = 0.5, num = 3 }", "sweep.tf.stop"),
    ("chunk = 0", "sweep.chunk: must be >= 1"),
    ("chunk = 2.5", "sweep.chunk: expected an integer"),
    ("tf = { start = 0.3, stop = 1.5, num = 100000 }\nindex_m = { start = 1.5, stop = 2.0, num = 100000 }",
     "sweep: the grid has"),
    ("colour = 1", "sweep.colour: unknown key"),
]


def _bad_config(tmp_path: Path, line: str) -> Path:
    table = {"index_m": "index_m = { start = 1.5, stop = 2.0, num = 3 }",
             "tf": "tf = { start = 0.3, stop = 1.5, num = 3 }"}
    for key in ("index_m", "tf"):
        if line.startswith(key) or f"\n{key}" in line:
            table.pop(key)
    text = ("[route]\nstart = [0.4, 0.0, 0.5]\nend = [0.15, 0.0, 0.5]\n[objective]\nkind = \"sweep\"\n"
            "[sweep]\n" + "\n".join([*table.values(), line]) + "\n")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("line,message", BAD)
def test_bad_config_exit_2_and_no_output(tmp_path, capsys, line, message):
    config = _bad_config(tmp_path, line)
    out = tmp_path / "out"
    assert run_cli.main([str(config), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not out.exists()


@pytest.mark.parametrize("text,message", [
    ("[route]\nstart = [0.4, 0.0, 0.5]\nend = [0.15, 0.0, 0.5]\n[objective]\nkind = \"sweep\"\n", "sweep: missing"),
    ("[route]\nstart = [0.4, 0.0, 0.5]\nend = [0.15, 0.0, 0.5]\n[trajectory]\ntf = 1.0\n[objective]\n"
     "kind = \"sweep\"\n[sweep]\nindex_m = { start = 1.5, stop = 2.0, num = 3 }\n"
     "tf = { start = 0.3, stop = 1.5, num = 3 }\n", "trajectory.tf: not used"),
    ("[route]\nstart = [0.4, 0.0, 0.5]\nend = [0.15, 0.0, 0.5]\n[objective]\nkind = \"sweep\"\n[ga]\n"
     "population = 10\n", "ga: this table is not used"),
    ("[route]\nstart = [0.9, 0.0, 0.5]\nend = [0.95, 0.0, 0.5]\n[objective]\nkind = \"sweep\"\n[sweep]\n"
     "index_m = { start = 1.5, stop = 2.0, num = 3 }\ntf = { start = 0.3, stop = 1.5, num = 3 }\n",
     "out of reach"),
])
def test_bad_run_exit_2(tmp_path, capsys, text, message):
    config = tmp_path / "bad.toml"
    config.write_text(text)
    assert run_cli.main([str(config), "--out", str(tmp_path / "out")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_force_and_step_grids():
    big = {"index_m": {"start": 1.5, "stop": 2.0, "num": 100000}, "tf": {"start": 0.3, "stop": 1.5, "num": 20000}}
    assert parse_sweep(big, force=True).n_points == 2 * 10**9  # --force: allowed (the axes stay small)
    spec = parse_sweep({"index_m": {"start": 35 / 24 - 5e-13, "stop": 35 / 16, "num": 3},
                        "tf": {"start": 0.3, "stop": 1.5, "step": 0.1}})
    assert spec.grid.index_m[0] == 35 / 24  # the 1e-12 slack is clipped into the valid range
    np.testing.assert_allclose(spec.grid.tf, np.linspace(0.3, 1.5, 13))  # stop on the step grid is included
    assert spec.chunk == 65536


def test_effective_chunk():
    assert effective_chunk(65536, 12000, 1001, "direct") == 1300  # memory cap: 2 GB / (1001 * 1536 B)
    assert effective_chunk(65536, 20, 51, "direct") == 20  # never beyond the grid
    assert effective_chunk(65536, 20, 51, "direct", n_processes=2) == 10
    assert effective_chunk(5, 10**6, 1001, "direct") == 5
    assert effective_chunk(10**7, 10**8, 1001, "path") == 10**7  # no cap for the path evaluator


def test_process_range_covers_grid_in_whole_chunks():
    for n, chunk, procs in [(20, 8, 2), (20, 8, 3), (1000, 7, 4), (5, 8, 2)]:
        ranges = [process_range(n, chunk, procs, p) for p in range(procs)]
        assert ranges[0][0] == 0 and ranges[-1][1] == n
        for (a, b), (c, d) in zip(ranges, ranges[1:]):
            assert b == c and a % chunk == 0
        assert all(lo <= hi for lo, hi in ranges)


def test_padding_discarded_with_fake_evaluator():
    """run_sweep calls the evaluator with one shape; the padded tail never reaches the results."""
    spec = SweepGrid(np.linspace(1.5, 2.0, 3), np.array([0.5, 1.0, 1.5, 2.0, 2.5]))
    shapes = []

    def fake(m, tf):
        shapes.append(m.shape)
        energy = 100 * m + tf
        one = np.ones_like(m)
        return Summary(energy, energy, tf, 2 * one.astype(int), m, 3 * one.astype(int), tf < 2.2, tf < 2.4)

    res, stats = run_sweep(fake, spec, 4, np.float64)
    assert shapes == [(4,)] * 4 and stats.computed == 15 and stats.chunks == 4
    mm, tt = np.meshgrid(spec.index_m, spec.tf, indexing="ij")
    assert np.array_equal(res.energy_J, (100 * mm + tt).ravel())
    assert np.array_equal(res.feasible, (tt < 2.2).ravel())
    m, tf, valid = chunk_points(spec.index_m, spec.tf, 12, 4, 15, np.float64)
    assert valid == 3 and m[-1] == m[-2] and tf[-1] == tf[-2] == 2.5  # padding repeats the last point


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_bar_text():
    buf = _Terminal()
    bar = Progress("sweep", 200, stream=buf, width=10)
    bar(90, 200)
    bar(200, 200)
    bar.close()
    text = buf.getvalue()
    assert text.startswith("\rsweep [####......]  45% ") and "traj/s" in text and text.endswith("\n")


def test_progress_in_a_log_is_a_few_plain_lines():
    buf = io.StringIO()  # not a terminal
    bar = Progress("exhaustive", 1000, stream=buf)
    for done in range(10, 1001, 10):
        bar(done, 1000)
    bar.close()
    lines = buf.getvalue().splitlines()
    assert len(lines) == 4 and "\r" not in buf.getvalue()
    assert lines[-1].startswith("exhaustive: 1,000/1,000 (100%)")


def test_progress_rate_counts_from_start(monkeypatch):
    """``start()`` (an exhaustive search calls it once its program is ready) restarts the rate's clock: the
    compile before it is not counted."""
    import types

    import trajax.app.progress as progress

    now = iter([0.0, 10.0, 12.0])
    monkeypatch.setattr(progress, "time", types.SimpleNamespace(perf_counter=lambda: next(now)))
    buf = io.StringIO()
    bar = Progress("exhaustive", 100, stream=buf)  # t = 0
    bar.start()  # t = 10
    bar(100, 100)  # t = 12
    assert buf.getvalue() == "exhaustive: 100/100 (100%), 50 traj/s, 2.0 s\n"


def test_resume_of_a_finished_sweep_reuses_it(tiny, tmp_path, capsys, tiny_sweep):
    """--resume on a finished sweep says it is complete and reuses sweep.npz (nothing recomputed)."""
    config = tiny_sweep.write_config(tmp_path)
    out = tmp_path / "out"
    tiny_sweep.run_mode(config, out)
    capsys.readouterr()
    result = tiny_sweep.run_mode(config, out, "--resume")
    err = capsys.readouterr().err
    assert "already complete" in err and result["computed"] == 0 and result["reused_sweep_npz"]
    resumed = tiny_sweep.load_npz(out / "sweep.npz")
    for k in tiny_sweep.ARRAYS:
        assert np.array_equal(resumed[k], tiny[1][k]), k


def test_rerun_without_resume_says_it_discards_saved_chunks(tmp_path, capsys, tiny_sweep):
    config = tiny_sweep.write_config(tmp_path)
    out = tmp_path / "out"

    _interrupt(tiny_sweep, config, out, 0)
    capsys.readouterr()
    result = tiny_sweep.run_mode(config, out)
    assert "discarded 1 saved chunk(s)" in capsys.readouterr().err and result["computed"] == 20


def test_sweep_config_errors_name_the_key(tmp_path, capsys):
    """The ratio map and the result record the sweep's settings; unknown keys get a suggestion."""
    config = _bad_config(tmp_path, "chunks = 8")
    assert run_cli.main([str(config), "--out", str(tmp_path / "o")]) == 2
    assert "sweep.chunks: unknown key; did you mean chunk?" in capsys.readouterr().err


def _damage(path, how: str) -> None:
    """Damage a saved .npz as a crash or a disk would: cut it in half, empty it, or flip one bit inside the
    bytes of its energies (caught by the zip's CRC-32 and the chunk's checksum), or in its zip directory."""
    data = bytearray(path.read_bytes())
    if how == "truncated":
        data = data[: len(data) // 2]
    elif how == "emptied":
        data = bytearray()
    elif how == "flipped":
        with np.load(path) as z:
            energy = z["energy_J"].tobytes()
        at = bytes(data).index(energy) + len(energy) // 2
        data[at] ^= 0x04
    elif how == "flipped_directory":
        data[bytes(data).rindex(b"PK\x01\x02") + 16] ^= 0x01  # the last member's CRC-32 in the zip directory
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("how", ["truncated", "emptied", "flipped", "flipped_directory"])
def test_resume_recomputes_a_damaged_chunk_with_a_note(tiny, tmp_path, capsys, tiny_sweep, how):
    """A sweep stopped after two chunks, one saved chunk damaged, then --resume: the damaged chunk is
    computed again (one note naming it), the intact one loaded, and sweep.npz is the uninterrupted sweep's
    bit for bit; a damaged manifest is replaced with a note too."""
    config = tiny_sweep.write_config(tmp_path)
    out = tmp_path / "out"
    _interrupt(tiny_sweep, config, out, 1)
    _damage(out / ".sweep_chunks" / "chunk_000001.npz", how)
    (out / ".sweep_chunks" / "manifest.json").write_text('{"hash": "abc')  # cut short by the crash
    capsys.readouterr()
    result = tiny_sweep.run_mode(config, out, "--resume")
    err = capsys.readouterr().err
    assert "saved chunk chunk_000001.npz is damaged" in err and "manifest.json is damaged" in err, err
    assert result["loaded_from_chunks"] == 8 and result["computed"] == 12
    resumed = tiny_sweep.load_npz(out / "sweep.npz")
    for k in tiny_sweep.ARRAYS:
        assert np.array_equal(resumed[k], tiny[1][k]), k


@pytest.mark.parametrize("how", ["truncated", "flipped"])
def test_resume_recomputes_a_damaged_finished_sweep(tiny, tmp_path, capsys, tiny_sweep, how):
    """--resume over a finished sweep.npz that was damaged afterwards: a note, then the whole sweep computed
    again (exit 0), the uninterrupted sweep's bits."""
    config = tiny_sweep.write_config(tmp_path)
    out = tmp_path / "out"
    tiny_sweep.run_mode(config, out)
    _damage(out / "sweep.npz", how)
    capsys.readouterr()
    assert run_cli.main([str(config), "--out", str(out), "--resume", "--no-animation"]) == 0
    assert "sweep.npz is damaged" in capsys.readouterr().err
    resumed = tiny_sweep.load_npz(out / "sweep.npz")
    for k in tiny_sweep.ARRAYS:
        assert np.array_equal(resumed[k], tiny[1][k]), k


def test_a_chunk_whose_values_fail_their_checksum_is_computed_again(tmp_path, capsys):
    """A chunk rewritten whole (a valid zip, the right hash and range) with one value changed: the values'
    own checksum refuses it."""
    from trajax.app.outputs import write_npz
    from trajax.app.sweep_store import ChunkStore
    from trajax.sweep import RESULT_FIELDS

    store = ChunkStore(tmp_path, "h" * 64)
    values = {k: np.arange(4.0) for k in RESULT_FIELDS}
    store.save(3, 24, 28, values)
    assert all(np.array_equal(v, values[k]) for k, v in store.load(3, 24, 28).items())
    with np.load(store.path(3)) as z:
        kept = {k: z[k] for k in z.files}
    kept["energy_J"] = kept["energy_J"] + np.array([0.0, 0.0, 1e-12, 0.0])
    write_npz(store.path(3), **kept)
    capsys.readouterr()
    assert store.load(3, 24, 28) is None
    assert "values fail their checksum" in capsys.readouterr().err
