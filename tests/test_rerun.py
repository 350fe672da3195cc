"""Rerun recordings read back: verified by `rerun rrd verify`, the expected entities over the
expected time range, and swimmer positions equal to the results file's trajectories."""

import shutil
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pytest

from taichinav import analytic, config
from taichinav.navigate import run_experiment
from taichinav.rerun_log import (
    TIMELINE,
    LiveLogger,
    RecordingOptions,
    _end_index,
    q_entity,
    record_results,
    release_groups,
)
from taichinav.results import read_results
from taichinav.wakefile import write_wake

# ---- reading a recording back (rerun 0.41 chunk API: RrdReader -> chunks -> Arrow) ---------

def read_chunks(rrd):
    """entity path -> list of Arrow record batches (one per chunk) of the recording store."""
    import rerun as rr

    out = {}
    for chunk in rr.chunk.RrdReader(str(rrd)).stream():
        out.setdefault(chunk.entity_path.lstrip("/"), []).append(
            (chunk.is_static, chunk.to_record_batch()))
    return out


def _list_values(col, width):
    """A list<fixed_size_list<float>[width]> (or list<scalar>, width 1) column -> list of
    (n_i, width) arrays."""
    col = col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col
    flat = col.flatten()
    if pa.types.is_fixed_size_list(flat.type):
        flat = flat.flatten()
    flat = flat.to_numpy(zero_copy_only=False).reshape(-1, width)
    off = col.offsets.to_numpy()
    return [flat[off[i]:off[i + 1]] for i in range(len(col))]


def timed_rows(chunks, entity, component):
    """[(sim_time in D/U, value)] of an entity's temporal rows, sorted by time."""
    rows = []
    for static, rb in chunks.get(entity, []):
        if static or component not in rb.schema.names:
            continue
        t = rb.column(TIMELINE).cast(pa.int64()).to_numpy() / 1e9
        width = 1 if component.endswith("class_ids") else 3 if "3D" in component else 2
        vals = _list_values(rb.column(component), width)
        rows += list(zip(t, vals))
    return sorted(rows, key=lambda r: r[0])


def static_value(chunks, entity, component):
    for static, rb in chunks.get(entity, []):
        if static and component in rb.schema.names:
            return rb.column(component)[0].as_py()
    raise KeyError(f"{entity}:{component}")


def rerun_verify(path):
    exe = shutil.which("rerun")
    cmd = [exe] if exe else [sys.executable, "-m", "rerun"]
    return subprocess.run([*cmd, "rrd", "verify", str(path)], capture_output=True, text=True,
                          check=False, timeout=120)


# ---- fixtures: a small 2D and 3D run ----------------------------------------------------------

def _config(wake_path, out, phases=2, count=3, max_time=2.5):
    return config.from_dict({
        "name": "rerun_test",
        "wake": {"source": "file", "path": str(wake_path)},
        "swimmer": {"max_time": max_time, "save_every": 5},
        "controller": {"samples": 16},
        "scenarios": {"count": count, "phases": phases, "z_range": [0.5, 1.5]},
        "run": {"output": str(out)},
    })


@pytest.fixture(scope="module")
def run2d(tmp_path_factory):
    d = tmp_path_factory.mktemp("rr2d")
    wake_path = write_wake(d / "karman.h5", analytic.karman(spacing=0.1, dt_snap=0.25))
    cfg = _config(wake_path, d / "res.h5")
    live = d / "live.rrd"
    logger = LiveLogger(cfg, target=str(live))
    out = run_experiment(cfg, d / "res.h5", progress=False, arch="cpu", logger=logger)
    logger.close()
    return {"dir": d, "results": out, "wake": wake_path, "live": live, "cfg": cfg}


@pytest.fixture(scope="module")
def run3d(tmp_path_factory):
    d = tmp_path_factory.mktemp("rr3d")
    wake = analytic.karman3d(spacing=0.2, span=2.0, dt_snap=0.5,
                             extent=((-2.0, 8.0), (-3.0, 3.0)))
    wake_path = write_wake(d / "karman3d.h5", wake)
    cfg = _config(wake_path, d / "res.h5", phases=2, count=2, max_time=2.0)
    out = run_experiment(cfg, d / "res.h5", progress=False, arch="cpu")
    return {"dir": d, "results": out, "wake": wake_path}


def _expected_span(res):
    done = np.flatnonzero(res.status != 0)
    end = _end_index(res.trajectory[done])
    return (float(res.release_time[done].min()),
            float(np.max(res.release_time[done] + res.time[end])))


def _check_positions(chunks, res, exact=True):
    """Every logged swimmer point equals the results' trajectory sample at that time; every
    computed row is drawn exactly once."""
    dt_save = float(res.time[1] - res.time[0])
    checked = 0
    seen = []
    for entity in sorted(e for e in chunks if e.startswith("world/swimmers/")):
        rows = np.asarray(static_value(chunks, entity, "row"))
        seen += list(rows)
        r = float(res.release_time[rows[0]])
        assert np.all(res.release_time[rows] == r)  # one release time per entity
        end = _end_index(res.trajectory[rows])
        logged = timed_rows(chunks, entity, "Points3D:positions")
        ids = dict(timed_rows(chunks, entity, "Points3D:class_ids"))
        assert logged, entity
        for t, pos in logged:
            # class id = status: running before the last sample, the final status at it
            j = int(np.rint((t - r) / dt_save))
            np.testing.assert_array_equal(ids[t][:, 0], np.where(j < end, 0, res.status[rows]))
            j = int(np.rint((t - r) / dt_save))
            assert abs(r + j * dt_save - t) < 1e-6
            expect = res.trajectory[rows, np.minimum(j, end)]
            if res.dim == 2:
                assert np.all(pos[:, 2] == 0)
            np.testing.assert_allclose(pos[:, :res.dim], expect, rtol=0, atol=1e-6)
            checked += 1
        # one row per saved sample up to the last swimmer's end
        assert len(logged) == int(end.max()) + 1 or not exact
    assert sorted(seen) == list(np.flatnonzero(res.status != 0))
    return checked


# ---- tests -----------------------------------------------------------------------------------

def test_recording_of_2d_results_verifies_and_matches(run2d):
    res = read_results(run2d["results"])
    rrd = run2d["dir"] / "view.rrd"
    info = record_results(run2d["results"], rrd)
    assert info["bytes"] == rrd.stat().st_size > 0
    v = rerun_verify(rrd)
    assert v.returncode == 0, v.stderr
    import rerun as rr

    assert rr.chunk.RrdReader(str(rrd)).blueprints()  # the layout travels with the file
    timelines = set()
    for chunk in rr.chunk.RrdReader(str(rrd)).stream():
        timelines |= set(chunk.timeline_names)
    assert timelines == {TIMELINE}
    chunks = read_chunks(rrd)
    expected = {"world/starts", "world/targets", "world/targets/success_radius", "world/body",
                "world/wake/vorticity", "slice/vorticity", "slice/starts", "slice/targets",
                "plots/fraction_reached", "plots/mean_distance", "plots/active",
                "plots/nav_time", "world/swimmers/phase_0", "world/swimmers/phase_1",
                "world/trajectories/phase_0", "slice/swimmers/phase_1"}
    assert expected <= set(chunks)
    assert not any(e.startswith("world/wake/q_") for e in chunks)  # 2D: no iso-surfaces
    # time range: swimmers span [first release, last end]; the wake frames cover it
    lo, hi = _expected_span(res)
    ts = [t for k in range(2) for t, _ in timed_rows(chunks, f"world/swimmers/phase_{k}",
                                                      "Points3D:positions")]
    assert min(ts) == pytest.approx(lo, abs=1e-6) and max(ts) == pytest.approx(hi, abs=1e-6)
    frames = []
    for _static, rb in chunks["slice/vorticity"]:
        frames += list(rb.column(TIMELINE).cast(pa.int64()).to_numpy() / 1e9)
    assert min(frames) == pytest.approx(lo, abs=1e-6)
    assert hi - 0.25 - 1e-6 <= max(frames) <= hi + 1e-6
    assert _check_positions(chunks, res) > 0
    nav = static_value(chunks, "world/swimmers/phase_0", "nav_time")
    rows0 = static_value(chunks, "world/swimmers/phase_0", "row")
    np.testing.assert_array_equal(nav, res.nav_time[rows0])
    # per-swimmer N_T and the fraction reached end at the results' success fraction
    bar = static_value(chunks, "plots/nav_time", "BarChart:values")[0]
    assert bar["shape"] == [res.n]
    np.testing.assert_allclose(bar["buffer"], np.where(np.isfinite(res.nav_time), res.nav_time, 0))
    series = {}
    for name in ("fraction_reached", "mean_distance", "active"):
        rows = []
        for _static, rb in chunks[f"plots/{name}"]:
            t = rb.column(TIMELINE).cast(pa.int64()).to_numpy() / 1e9
            rows += list(zip(t, [v[0] for v in rb.column("Scalars:scalars").to_pylist()]))
        series[name] = np.array(sorted(rows))
    frac, dist, active = series["fraction_reached"], series["mean_distance"], series["active"]
    assert np.all(np.diff(frac[:, 1]) >= 0)
    assert frac[-1, 1] == pytest.approx(np.mean(res.status == 1))
    assert frac[0, 0] == pytest.approx(lo, abs=1e-6) and frac[-1, 0] == pytest.approx(hi, abs=1e-6)
    first = res.release_time == res.release_time.min()
    assert active[0, 1] == first.sum()
    assert active[-1, 1] == 0
    expect = np.linalg.norm(res.start[first] - res.target[first], axis=1).mean()
    assert dist[0, 1] == pytest.approx(expect, rel=1e-5)


def test_dataframe_query_gives_the_trajectories(run2d):
    """The same check through rerun's dataframe API (ChunkStore.reader, needs datafusion:
    the rerun-sdk[catalog] extra)."""
    pytest.importorskip("datafusion")
    import rerun as rr

    res = read_results(run2d["results"])
    rrd = run2d["dir"] / "view_df.rrd"
    record_results(run2d["results"], rrd, options=RecordingOptions(wake=False))
    store = rr.chunk.RrdReader(str(rrd)).stream().collect()
    releases, _ = release_groups(res.release_time)
    dt_save = float(res.time[1] - res.time[0])
    for k, r in enumerate(releases):
        entity = f"/world/swimmers/phase_{k}"
        table = store.reader(index=TIMELINE, contents=entity).to_arrow_table()
        rows = np.asarray(table.column(f"{entity}:row")[0].as_py())
        end = _end_index(res.trajectory[rows])
        times = table.column(TIMELINE).cast(pa.int64()).to_numpy() / 1e9
        n = 0
        for t, pos in zip(times, table.column(f"{entity}:Points3D:positions").to_pylist()):
            if pos is None:
                continue
            j = int(np.rint((t - r) / dt_save))
            np.testing.assert_allclose(np.asarray(pos)[:, :2],
                                       res.trajectory[rows, np.minimum(j, end)], atol=1e-6)
            n += 1
        assert n == int(end.max()) + 1


def test_trajectory_segments_join_up_to_the_trajectory(run2d):
    res = read_results(run2d["results"])
    rrd = run2d["dir"] / "view_seg.rrd"
    record_results(run2d["results"], rrd, options=RecordingOptions(wake=False))
    chunks = read_chunks(rrd)
    assert "slice/vorticity" not in chunks
    releases, group_of = release_groups(res.release_time)
    n_seg = 0
    for k in range(len(releases)):
        for _static, rb in chunks.get(f"world/trajectories/phase_{k}", []):
            for strips in rb.column("LineStrips3D:strips").to_pylist():
                for s in strips:
                    s = np.asarray(s)[:, :2]
                    assert s.shape == (2, 2)
                    # each segment joins two consecutive saved samples of one swimmer
                    hit = False
                    for i in np.flatnonzero(group_of == k):
                        tr = res.trajectory[i]
                        a = np.flatnonzero(np.all(np.abs(tr[:-1] - s[0]) < 1e-6, axis=1)
                                           & np.all(np.abs(tr[1:] - s[1]) < 1e-6, axis=1))
                        hit |= a.size > 0
                    assert hit
                    n_seg += 1
    end = _end_index(res.trajectory)
    assert n_seg == int(np.sum(np.maximum(end, 0)))


def test_live_recording_matches_the_results(run2d):
    res = read_results(run2d["results"])
    live = run2d["live"]
    v = rerun_verify(live)
    assert v.returncode == 0, v.stderr
    chunks = read_chunks(live)
    assert {"world/swimmers/phase_0", "world/trajectories/phase_0", "slice/vorticity",
            "plots/fraction_reached", "plots/nav_time"} <= set(chunks)
    # live logging every save_every steps sees the same samples as the results file
    assert _check_positions(chunks, res, exact=False) > 0


def test_live_recording_with_several_batches(run2d, tmp_path):
    cfg = run2d["cfg"].replace(run={"batch_size": 4})
    live = tmp_path / "batches.rrd"
    logger = LiveLogger(cfg, target=str(live))
    out = run_experiment(cfg, tmp_path / "res.h5", progress=False, arch="cpu", logger=logger)
    logger.close()
    res = read_results(out)
    chunks = read_chunks(live)
    assert any(e.startswith("world/swimmers/") and e.endswith("_batch1") for e in chunks)
    assert _check_positions(chunks, res, exact=False) > 0
    # resuming the finished file runs nothing, and must not replace the recording with an
    # empty one
    before = live.read_bytes()
    logger = LiveLogger(cfg, target=str(live))
    run_experiment(cfg, out, resume=True, progress=False, arch="cpu", logger=logger)
    logger.close()
    assert live.read_bytes() == before
    assert sorted(f.name for f in tmp_path.iterdir()) == ["batches.rrd", "res.h5"]


def test_recording_of_3d_results_has_q_surfaces(run3d):
    res = read_results(run3d["results"])
    rrd = run3d["dir"] / "view3d.rrd"
    info = record_results(run3d["results"], rrd,
                          options=RecordingOptions(wake_every=0.5, mesh_every=1.0, mesh_step=1))
    assert rerun_verify(rrd).returncode == 0
    chunks = read_chunks(rrd)
    for level in (0.5, 0.1):
        entity = q_entity(level)
        meshes = timed_rows(chunks, entity, "Mesh3D:vertex_positions")
        assert meshes, entity
        lo, hi = _expected_span(res)
        assert meshes[0][0] == pytest.approx(lo, abs=1e-6)
        for t, verts in meshes:
            assert lo - 1e-6 <= t <= hi + 1e-6
            assert len(verts) > 0
            assert verts[:, 0].min() >= -2 - 1e-4 and verts[:, 0].max() <= 8 + 1e-4
            assert verts[:, 2].min() >= -1e-4 and verts[:, 2].max() <= 2.0 + 1e-4
    assert info["wake_frames"] >= 2 and info["mesh_frames"] == len(meshes) >= 2
    assert info["mesh_step"] == 1
    assert _check_positions(chunks, res) > 0
    # a tight mesh budget coarsens the marching cubes, then leaves frames out
    full = info["mesh_megabytes"] / info["mesh_frames"]
    tight = record_results(run3d["results"], run3d["dir"] / "tight.rrd",
                           options=RecordingOptions(wake_every=0.5, mesh_every=1.0, mesh_step=1,
                                                    mesh_budget_mb=full * 0.6))
    assert tight["mesh_step"] > 1
    assert tight["mesh_megabytes"] <= full * 0.6 + 1e-9
    assert tight["bytes"] < info["bytes"]


def test_view_cli(run2d, tmp_path, capsys):
    from taichinav.cli import main

    out = tmp_path / "cli.rrd"
    assert main(["view", str(run2d["results"]), "--rrd", str(out), "--arch", "cpu"]) == 0
    assert out.exists() and "wrote" in capsys.readouterr().out
    assert main(["view", str(run2d["results"]), "--rrd", str(out), "--wake",
                 str(tmp_path / "gone.h5")]) == 2
    assert "does not exist" in capsys.readouterr().err
    # a moved wake: --wake finds it; a different wake file is drawn with a warning
    moved = tmp_path / "moved.h5"
    shutil.copy(run2d["wake"], moved)
    assert main(["view", str(run2d["results"]), "--rrd", str(out), "--wake", str(moved)]) == 0
    assert "warning" not in capsys.readouterr().err
    other = write_wake(tmp_path / "other.h5", analytic.karman(spacing=0.2, dt_snap=0.5))
    assert main(["view", str(run2d["results"]), "--rrd", str(out), "--wake", str(other)]) == 0
    assert "SHA-256 differs" in capsys.readouterr().err
    # swimmers and plots only
    assert main(["view", str(run2d["results"]), "--rrd", str(out), "--no-wake"]) == 0
    assert "slice/vorticity" not in read_chunks(out)


def test_run_cli_with_rerun_file(run2d, tmp_path):
    from taichinav.cli import main

    toml = tmp_path / "cfg.toml"
    toml.write_text(f"""name = "cli_rerun"
[wake]
source = "file"
path = "{run2d['wake']}"
[swimmer]
max_time = 1.0
save_every = 5
[controller]
samples = 8
[scenarios]
count = 2
phases = 1
[run]
output = "{tmp_path / 'res.h5'}"
""")
    rrd = tmp_path / "run.rrd"
    assert main(["run", str(toml), "--rerun", str(rrd), "--quiet", "--arch", "cpu"]) == 0
    assert rerun_verify(rrd).returncode == 0
    res = read_results(tmp_path / "res.h5")
    assert _check_positions(read_chunks(rrd), res) > 0


def test_wake_frames_are_capped(run2d, tmp_path):
    free = record_results(run2d["results"], tmp_path / "a.rrd")
    capped = record_results(run2d["results"], tmp_path / "b.rrd",
                            options=RecordingOptions(max_wake_frames=5))
    assert free["wake_frames"] > 5 >= capped["wake_frames"] >= 2
    assert capped["bytes"] < free["bytes"]
