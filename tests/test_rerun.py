"""Rerun recordings read back: verified by `rerun rrd verify`, the expected entities over the
expected time range, swimmer positions equal to the results file's trajectories, and what a
person sees first: the legend (annotation context) and class ids, labels hidden, the slice in
D, the timelines, the layout per dim, and the reachability map view."""

import shutil
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pytest

from taichinav import config
from taichinav.navigation.results import read_results
from taichinav.navigation.run_loop import run_experiment
from taichinav.rerun import (
    STATUS_COLORS,
    STEP_TIMELINE,
    TIMELINE,
    WAKE_TIMELINE,
    LiveLogger,
    RecordingOptions,
    build_blueprint,
    q_entity,
    record_results,
    release_groups,
)
from taichinav.rerun import end_index as _end_index
from taichinav.wake import analytic
from taichinav.wake.file import write_wake
from taichinav.wake.resolve import wake_file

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


def timed_rows(chunks, entity, component, timeline=WAKE_TIMELINE):
    """[(time in D/U, value)] of an entity's temporal rows, sorted by time (default: wake
    time, the results' clock)."""
    rows = []
    for static, rb in chunks.get(entity, []):
        if static or component not in rb.schema.names:
            continue
        t = rb.column(timeline).cast(pa.int64()).to_numpy() / 1e9
        width = (1 if component.endswith("class_ids") or component.startswith("Scalars")
                 else 3 if "3D" in component else 2)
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
    out = run_experiment(cfg, d / "res.h5", progress=False, arch="cpu", logger=logger,
                         wake=wake_file(cfg.wake))
    logger.close()
    return {"dir": d, "results": out, "wake": wake_path, "live": live, "cfg": cfg}


@pytest.fixture(scope="module")
def run3d(tmp_path_factory):
    d = tmp_path_factory.mktemp("rr3d")
    wake = analytic.karman3d(spacing=0.2, span=2.0, dt_snap=0.5,
                             extent=((-2.0, 8.0), (-3.0, 3.0)))
    wake_path = write_wake(d / "karman3d.h5", wake)
    cfg = _config(wake_path, d / "res.h5", phases=2, count=2, max_time=2.0)
    out = run_experiment(cfg, d / "res.h5", progress=False, arch="cpu",
                         wake=wake_file(cfg.wake))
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
    assert timelines == {TIMELINE, WAKE_TIMELINE, STEP_TIMELINE}
    chunks = read_chunks(rrd)
    expected = {"world/starts", "world/targets", "world/targets/success_radius", "world/body",
                "world/wake/vorticity", "slice/xy/vorticity", "slice/xy/starts",
                "slice/xy/targets", "plots/fraction_reached", "plots/mean_distance",
                "plots/status/running", "plots/nav_time", "world/swimmers/phase_0",
                "world/swimmers/phase_1", "world/trajectories/phase_0",
                "slice/xy/swimmers/phase_1", "slice/xy/trajectories/phase_0"}
    assert expected <= set(chunks)
    assert not any(e.startswith("world/wake/q_") for e in chunks)  # 2D: no iso-surfaces
    # time range: swimmers span [first release, last end]; the wake frames cover it
    lo, hi = _expected_span(res)
    ts = [t for k in range(2) for t, _ in timed_rows(chunks, f"world/swimmers/phase_{k}",
                                                      "Points3D:positions")]
    assert min(ts) == pytest.approx(lo, abs=1e-6) and max(ts) == pytest.approx(hi, abs=1e-6)
    frames = []
    for static, rb in chunks["slice/xy/vorticity"]:
        if not static:
            frames += list(rb.column(WAKE_TIMELINE).cast(pa.int64()).to_numpy() / 1e9)
    assert min(frames) == pytest.approx(lo, abs=1e-6)
    assert hi - 0.25 - 1e-6 <= max(frames) <= hi + 1e-6
    assert _check_positions(chunks, res) > 0
    nav = static_value(chunks, "world/swimmers/phase_0", "nav_time")
    rows0 = static_value(chunks, "world/swimmers/phase_0", "row")
    np.testing.assert_array_equal(nav, res.nav_time[rows0])
    # per-swimmer N_T and the fraction reached end at the results' success fraction
    # the N_T histogram of the reached swimmers, bars at their bins' centres (D/U)
    bar = static_value(chunks, "plots/nav_time", "BarChart:values")[0]
    counts = np.asarray(bar["buffer"])
    reached_nt = res.nav_time[res.status == 1]
    assert counts.sum() == len(reached_nt) > 0
    centres = np.asarray(static_value(chunks, "plots/nav_time", "BarChart:abscissa")[0]["buffer"])
    widths = np.asarray(static_value(chunks, "plots/nav_time", "BarChart:widths"))
    assert len(centres) == len(counts) == len(widths)
    first = np.argmax(counts > 0)
    assert centres[first] - widths[first] / 2 <= reached_nt.min() + 1e-9
    series = {}
    for name in ("fraction_reached", "mean_distance", "status/running"):
        rows = []
        for static, rb in chunks[f"plots/{name}"]:
            if static:
                continue
            t = rb.column(WAKE_TIMELINE).cast(pa.int64()).to_numpy() / 1e9
            rows += list(zip(t, [v[0] for v in rb.column("Scalars:scalars").to_pylist()]))
        series[name] = np.array(sorted(rows))
    frac, dist = series["fraction_reached"], series["mean_distance"]
    active = series["status/running"]
    assert np.all(np.diff(frac[:, 1]) >= 0)
    assert frac[-1, 1] == pytest.approx(np.mean(res.status == 1))
    assert frac[0, 0] == pytest.approx(lo, abs=1e-6) and frac[-1, 0] == pytest.approx(hi, abs=1e-6)
    first = res.release_time == res.release_time.min()
    assert active[0, 1] == first.sum()
    assert active[-1, 1] == 0
    # the status counts add up to the released swimmers; reached ends at the results' count
    reached = dict(timed_rows(chunks, "plots/status/reached", "Scalars:scalars"))
    assert reached[max(reached)][0] == np.sum(res.status == 1)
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
        table = store.reader(index=WAKE_TIMELINE, contents=entity).to_arrow_table()
        rows = np.asarray(table.column(f"{entity}:row")[0].as_py())
        end = _end_index(res.trajectory[rows])
        times = table.column(WAKE_TIMELINE).cast(pa.int64()).to_numpy() / 1e9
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
    assert "slice/xy/vorticity" not in chunks
    releases, group_of = release_groups(res.release_time)
    n_seg = 0
    for k in range(len(releases)):
        for _static, rb in chunks.get(f"world/trajectories/phase_{k}", []):
            if "LineStrips3D:strips" not in rb.schema.names:
                continue  # the static sizes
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
    assert {"world/swimmers/phase_0", "world/trajectories/phase_0", "slice/xy/vorticity",
            "plots/fraction_reached", "plots/nav_time"} <= set(chunks)
    # live logging every save_every steps sees the same samples as the results file
    assert _check_positions(chunks, res, exact=False) > 0


def test_live_recording_with_several_batches(run2d, tmp_path):
    cfg = run2d["cfg"].replace(run={"batch_size": 4})
    live = tmp_path / "batches.rrd"
    logger = LiveLogger(cfg, target=str(live))
    out = run_experiment(cfg, tmp_path / "res.h5", progress=False, arch="cpu", logger=logger,
                         wake=wake_file(cfg.wake))
    logger.close()
    res = read_results(out)
    chunks = read_chunks(live)
    assert any(e.startswith("world/swimmers/") and e.endswith("_batch1") for e in chunks)
    assert _check_positions(chunks, res, exact=False) > 0
    # resuming the finished file runs nothing, and must not replace the recording with an
    # empty one
    before = live.read_bytes()
    logger = LiveLogger(cfg, target=str(live))
    run_experiment(cfg, out, resume=True, progress=False, arch="cpu", logger=logger,
                   wake=wake_file(cfg.wake))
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
    from taichinav.cli.main import main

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
    assert "slice/xy/vorticity" not in read_chunks(out)


def test_run_cli_with_rerun_file(run2d, tmp_path):
    from taichinav.cli.main import main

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


# ---- what a person sees first -----------------------------------------------------------------

def _static_component(chunks, entity, component):
    """A static component's values (the whole column, first row) or None."""
    for static, rb in chunks.get(entity, []):
        if static and component in rb.schema.names:
            return rb.column(component)[0].as_py()
    return None


@pytest.fixture(scope="module")
def view2d(run2d):
    rrd = run2d["dir"] / "first_sight.rrd"
    record_results(run2d["results"], rrd)
    return read_chunks(rrd)


def test_status_legend_class_ids_and_hidden_labels(run2d, view2d):
    """One annotation context names and colours the statuses; swimmers and trails carry them
    as class ids and hide their labels; the legend shows its labels."""
    res = read_results(run2d["results"])
    for space in ("world", "slice"):
        ctx = _static_component(view2d, space, "AnnotationContext:context")
        assert ctx is not None, space
        infos = {c["class_id"]: c["class_description"]["info"] for c in ctx[0]}
        assert set(infos) == set(STATUS_COLORS)
        assert infos[1]["label"] == "reached" and infos[0]["label"] == "navigating"
        r, g, b, a = STATUS_COLORS[1]
        assert infos[1]["color"] == (r << 24) | (g << 16) | (b << 8) | a
    swimmers = [e for e in view2d if "/swimmers/" in e]
    trails = [e for e in view2d if "/trajectories/" in e]
    assert swimmers and trails
    for e in swimmers + trails:
        kind = ("Points3D" if e.startswith("world/swimmers") else "Points2D" if "swimmers" in e
                else "LineStrips3D" if e.startswith("world") else "LineStrips2D")
        assert _static_component(view2d, e, f"{kind}:show_labels") == [False], e
    ids = [v for _t, v in timed_rows(view2d, "slice/xy/swimmers/phase_0", "Points2D:class_ids")]
    assert set(np.concatenate(ids)[:, 0]) <= set(STATUS_COLORS)
    final = set(np.unique(res.status[res.release_time == res.release_time.min()]))
    assert final <= set(ids[-1][:, 0])  # the last sample holds the final statuses
    legend = _static_component(view2d, "slice/xy/legend", "Points2D:class_ids")
    assert set(legend) == {0} | set(np.unique(res.status))
    assert _static_component(view2d, "slice/xy/legend", "Points2D:show_labels") == [True]


def test_slice_is_in_diameters(run2d, view2d):
    """The slice's space is D (y flipped on screen): points are wake coordinates, and the
    vorticity image's transform puts its pixels on the wake nodes."""
    from taichinav.wake.file import read_wake

    res = read_results(run2d["results"])
    wake = read_wake(run2d["wake"], load_velocity=False)
    assert _static_component(view2d, "slice/xy", "Transform3D:scale") == [[1.0, -1.0, 1.0]]
    tr = np.asarray(_static_component(view2d, "slice/xy/vorticity",
                                      "Transform3D:translation")[0])
    sc = np.asarray(_static_component(view2d, "slice/xy/vorticity", "Transform3D:scale")[0])
    dx, dy = wake.spacing[:2]
    f = round(dx / sc[0])
    assert f >= 1 and sc[0] * f == pytest.approx(dx) and sc[1] * f == pytest.approx(dy)
    # the centre of the first f x f block of pixels is the first wake node
    assert tr[0] + sc[0] * f / 2 == pytest.approx(wake.x[0])
    assert tr[1] + sc[1] * f / 2 == pytest.approx(wake.y[0])
    fmt = None
    for static, rb in view2d["slice/xy/vorticity"]:
        if not static and "EncodedImage:blob" in rb.schema.names:
            fmt = rb.column("EncodedImage:blob")[0].as_py()
            break
    from io import BytesIO

    from PIL import Image

    w, h = Image.open(BytesIO(bytes(fmt[0] if isinstance(fmt, list) else fmt))).size
    assert (w, h) == (len(wake.x) * f, len(wake.y) * f)
    np.testing.assert_allclose(
        np.asarray(_static_component(view2d, "slice/xy/starts", "Points2D:positions")),
        res.start[res.status != 0], atol=1e-6)
    for t, pos in timed_rows(view2d, "slice/xy/swimmers/phase_0", "Points2D:positions")[:3]:
        rows = np.asarray(static_value(view2d, "world/swimmers/phase_0", "row"))
        j = int(np.rint((t - res.release_time[rows[0]]) / (res.time[1] - res.time[0])))
        np.testing.assert_allclose(pos, res.trajectory[rows, j], atol=1e-6)


def _position_image(chunks, entity):
    """(float32 (h, w) values, translation, scale, opacity) of a hover position image."""
    fmt = _static_component(chunks, entity, "Image:format")[0]
    buf = np.asarray(_static_component(chunks, entity, "Image:buffer")[0], np.uint8)
    img = buf.view(np.float32).reshape(fmt["height"], fmt["width"])
    tr = np.asarray(_static_component(chunks, entity, "Transform3D:translation")[0])
    sc = np.asarray(_static_component(chunks, entity, "Transform3D:scale")[0])
    return img, tr, sc, _static_component(chunks, entity, "Image:opacity")[0]


def _hovered(chunks, base, p):
    """The (x, y) that hovering point p (D) reads off base/position/{x,y}: the value of the
    pixel under p in each image (None where p is off an image)."""
    out = []
    for axis in "xy":
        img, tr, sc, _ = _position_image(chunks, f"{base}/position/{axis}")
        u, v = (int(np.floor((p[i] - tr[i]) / sc[i])) for i in (0, 1))
        inside = 0 <= u < img.shape[1] and 0 <= v < img.shape[0]
        out.append(float(img[v, u]) if inside else None)
    return out


def test_hover_reads_positions_in_d(run2d, view2d, reach2d):
    """Two invisible (opacity 0) images over the slice hold each pixel's x and y in D, so
    hovering anywhere on the slice reads the position there; over a map, the grid node's."""
    from taichinav.wake.file import read_wake

    wake = read_wake(run2d["wake"], load_velocity=False)
    img_tr = np.asarray(_static_component(view2d, "slice/xy/vorticity",
                                          "Transform3D:translation")[0])
    img_sc = np.asarray(_static_component(view2d, "slice/xy/vorticity", "Transform3D:scale")[0])
    (x0, x1), (y0, y1) = wake.bounds()[:2]
    rng = np.random.default_rng(1)
    for axis in "xy":
        img, tr, sc, opacity = _position_image(view2d, f"slice/xy/position/{axis}")
        assert opacity == 0.0  # invisible
        assert img.shape[0 if axis == "x" else 1] == 1  # one row of x, one column of y
        # it covers exactly the vorticity image: the same corner and extent
        np.testing.assert_allclose(tr[:2], img_tr[:2])
        np.testing.assert_allclose(np.array(img.shape[::-1]) * sc[:2],
                                   [len(wake.x) * wake.spacing[0], len(wake.y) * wake.spacing[1]])
    for p in [*rng.uniform([x0, y0], [x1, y1], (20, 2)), (wake.x[3], wake.y[5])]:
        hx, hy = _hovered(view2d, "slice/xy", p)
        assert abs(hx - p[0]) <= img_sc[0] / 2 + 1e-6 and abs(hy - p[1]) <= img_sc[1] / 2 + 1e-6
    assert _hovered(view2d, "slice/xy", (x1 + 1.0, 0.0))[0] is None  # off the slice: none
    # a map: the pixel under a node reads that node exactly
    chunks = read_chunks(reach2d["live"])
    gx, gy = np.linspace(1.0, 4.0, 4), np.linspace(-1.0, 1.0, 3)
    for x in gx:
        for y in gy:
            np.testing.assert_allclose(_hovered(chunks, "map/phase_0/xy", (x + 0.1, y - 0.1)),
                                       (x, y), atol=1e-6)


def test_timelines_start_at_the_first_release(run2d, view2d):
    """time_since_release is 0 at the first release and runs with wake_time."""
    res = read_results(run2d["results"])
    t0 = float(res.release_time.min())
    for k in (0, 1):
        e = f"world/swimmers/phase_{k}"
        since = [t for t, _ in timed_rows(view2d, e, "Points3D:positions", TIMELINE)]
        wake = [t for t, _ in timed_rows(view2d, e, "Points3D:positions", WAKE_TIMELINE)]
        np.testing.assert_allclose(np.array(wake) - t0, since, atol=1e-6)
        if k == 0:
            assert since[0] == pytest.approx(0.0, abs=1e-9)
    plot = [t for t, _ in timed_rows(view2d, "plots/fraction_reached", "Scalars:scalars",
                                     TIMELINE)]
    assert min(plot) == pytest.approx(0.0, abs=1e-9)


def test_plant_step_timeline_counts_steps_since_the_first_release(run2d, view2d):
    """plant_step: whole plant steps (swimmer.dt) since the first release, beside the wake
    time on every temporal row (swimmers, trails, wake frames, plots), in `view` and live; the
    trails' history is the same trail_time on it."""
    res = read_results(run2d["results"])
    t0, dt = float(res.release_time.min()), float(run2d["cfg"].swimmer.dt)
    live = read_chunks(run2d["live"])
    for chunks in (view2d, live):
        first = {}
        for e in ("world/swimmers/phase_0", "world/swimmers/phase_1",
                  "slice/xy/trajectories/phase_0", "slice/xy/vorticity",
                  "plots/fraction_reached"):
            rbs = [rb for static, rb in chunks[e] if not static]
            assert rbs, e
            for rb in rbs:
                steps = rb.column(STEP_TIMELINE).to_numpy()
                wake = rb.column(WAKE_TIMELINE).cast(pa.int64()).to_numpy() / 1e9
                assert steps.dtype == np.int64
                np.testing.assert_array_equal(steps, np.rint((wake - t0) / dt))
                first[e] = min(first.get(e, steps.min()), steps.min())
        assert first["world/swimmers/phase_0"] == 0 == first["slice/xy/vorticity"]
        r1 = np.unique(res.release_time)[1]
        assert first["world/swimmers/phase_1"] == round((r1 - t0) / dt) > 0
    bp = build_blueprint(2, 2, region=((-1.0, 9.0), (-3.5, 3.0)), tail=3.0, dt=dt)
    ranges = bp.root_container.contents[0].visualizer_overrides[
        "slice/xy/trajectories/phase_1"].ranges.as_arrow_array().to_pylist()
    assert {r["timeline"]: r["range"]["start"] for r in ranges}[STEP_TIMELINE] == -round(3.0 / dt)


def test_blueprint_opens_on_the_slice_in_2d_and_on_3d_in_3d():
    region = ((-1.0, 9.0), (-3.5, 3.0))
    bp2 = build_blueprint(2, 3, region=region, z_range=(0.0, 0.0))
    first2 = bp2.root_container.contents[0]
    assert first2.class_identifier == "2D" and first2.origin == "slice"
    bounds = first2.properties["VisualBounds2D"].range.as_arrow_array().to_pylist()[0]
    assert bounds == {"x_range": [-1.0, 9.0], "y_range": [-3.0, 3.5]}  # slice/xy's y flip
    views2 = _views(bp2.root_container)
    assert not any(v.class_identifier == "3D" for v in views2)  # no strip of a 3D view
    bp3 = build_blueprint(3, 3, region=region, z_range=(0.0, 2.0))
    first3 = bp3.root_container.contents[0]
    assert first3.class_identifier == "3D" and first3.origin == "world"
    eye = first3.properties["EyeControls3D"]
    look = np.asarray(eye.look_target.as_arrow_array().to_pylist()[0])
    pos = np.asarray(eye.position.as_arrow_array().to_pylist()[0])
    np.testing.assert_allclose(look, [4.0, -0.25, 1.0])  # the navigation region at mid-span
    assert pos[1] > look[1] and pos[2] > 2.0  # above the wake, in front of the span
    assert any(v.class_identifier == "2D" and v.origin == "slice"
               for v in _views(bp3.root_container))
    # trails: the last trail_time before the cursor, on both timelines
    over = first3.visualizer_overrides
    assert set(over) == {f"world/trajectories/phase_{k}" for k in range(3)}
    # a map with two phases and a limit: a tab per phase, the N_T map beside the classes
    from taichinav.rerun import reach_blueprint

    tabs = reach_blueprint([0, 1], True, region).root_container
    assert len(tabs.contents) == 2
    assert [v.origin for v in tabs.contents[1].contents] == ["map/phase_1", "map/phase_1"]


def _views(container):
    out = []
    for c in container.contents:
        out += _views(c) if hasattr(c, "contents") and not hasattr(c, "class_identifier") else [c]
    return out


# ---- reachability maps ---------------------------------------------------------------------

#: T* of the 12 rows of reach2d's limit file: every third row unreachable (inf), the rest 1 D/U
REACH_T_STAR = np.where(np.arange(12) % 3 == 2, np.inf, 1.0)


@pytest.fixture(scope="module")
def reach2d(run2d, tmp_path_factory):
    """A 4 x 3 reach_grid run to one target (the name a reach study gives it), logged live
    with a limit file beside it as ``taichinav reach`` leaves it before the MPC run (T*, the
    rows' phases and max_time; no classes yet)."""
    import h5py

    d = tmp_path_factory.mktemp("reach")
    cfg = config.from_dict({
        "name": "reach_test",
        "wake": {"source": "file", "path": str(run2d["wake"])},
        "swimmer": {"max_time": 2.0, "save_every": 5},
        "controller": {"samples": 8},
        "scenarios": {"kind": "reach_grid", "grid_shape": [4, 3], "grid_x": [1.0, 4.0],
                      "grid_y": [-1.0, 1.0], "anchor": [2.5, 0.2, 1.0], "mode": "to_target",
                      "phases": 1},
        "run": {"output": str(d / "reach_2d.h5")},
    })
    with h5py.File(d / "limit_2d.h5", "w") as f:
        f.attrs["max_time"] = 2.0
        f["t_star"] = REACH_T_STAR
        f["group"] = np.zeros(12, np.int64)
    live = d / "live.rrd"
    logger = LiveLogger(cfg, target=str(live))
    out = run_experiment(cfg, d / "reach_2d.h5", progress=False, arch="cpu", logger=logger,
                         wake=wake_file(cfg.wake))
    logger.close()
    return {"dir": d, "results": out, "live": live}


def test_reach_map_view_without_and_with_the_limit(reach2d, tmp_path):
    import h5py

    res = read_results(reach2d["results"])
    results = shutil.copy(reach2d["results"], tmp_path / "reach_2d.h5")  # no limit beside
    rrd = tmp_path / "map.rrd"
    info = record_results(results, rrd)
    assert info["classes"] is False and rerun_verify(rrd).returncode == 0
    chunks = read_chunks(rrd)
    base = "map/phase_0/xy"
    assert {f"{base}/nav_time/image", f"{base}/trajectories", f"{base}/anchor"} <= set(chunks)
    assert not any("classes" in e for e in chunks)  # no limit file: skipped quietly
    img = _static_component(chunks, f"{base}/nav_time/image", "Image:format")[0]
    assert (img["width"], img["height"]) == (4, 3)  # x across, y up the rows
    assert rr_blueprint_origins(rrd) >= {"map/phase_0"}
    # a limit file beside it: its classes become a segmentation image with their names
    cls = np.array([1, 2, 3] * 4, np.uint8)
    with h5py.File(tmp_path / "limit_2d.h5", "w") as f:  # stored classes (no max_time)
        f["t_star"] = np.where(cls == 3, np.inf, 1.0)
        f["class"] = cls
    info = record_results(results, rrd)
    assert info["classes"] is True
    chunks = read_chunks(rrd)
    ctx = _static_component(chunks, f"{base}/classes", "AnnotationContext:context")[0]
    assert {c["class_id"]: c["class_description"]["info"]["label"] for c in ctx} == {
        1: "reached by MPC", 2: "reachable, missed by MPC", 3: "unreachable in the time allowed"}
    seg = _static_component(chunks, f"{base}/classes/image", "SegmentationImage:buffer")[0]
    rows = np.argsort(res.pair[res.group == 0])
    np.testing.assert_array_equal(np.asarray(seg, np.uint8).reshape(3, 4),
                                  cls[rows].reshape(4, 3).T)
    labels = _static_component(chunks, f"{base}/trajectories", "LineStrips2D:labels")
    assert labels and all(lab.startswith("row ") for lab in labels)
    assert _static_component(chunks, f"{base}/trajectories", "LineStrips2D:show_labels") == [False]


def test_live_recording_of_a_reach_run_has_the_map_and_the_limit_classes(reach2d):
    chunks = read_chunks(reach2d["live"])
    assert "map/phase_0/xy/nav_time/image" in chunks
    assert "world/swimmers/phase_0" in chunks
    # the limit file beside the results: the classes of the run's statuses against its T*
    res = read_results(reach2d["results"])
    expect = np.where(res.status == 1, 1, np.where(REACH_T_STAR <= 2.0, 2, 3))
    rows = np.argsort(res.pair)
    seg = _static_component(chunks, "map/phase_0/xy/classes/image", "SegmentationImage:buffer")
    np.testing.assert_array_equal(np.asarray(seg, np.uint8).reshape(3, 4),
                                  expect[rows].reshape(4, 3).T)
    assert {2, 3} <= set(expect)
    labels = _static_component(chunks, "map/phase_0/xy/trajectories", "LineStrips2D:labels")
    assert any("T* = 1.00" in lab for lab in labels)


def rr_blueprint_origins(rrd) -> set:
    """The space origins of the views of a recording's (last) blueprint."""
    import rerun as rr

    reader = rr.chunk.RrdReader(str(rrd))
    out = set()
    for chunk in reader.stream(store=reader.blueprints()[-1]):
        rb = chunk.to_record_batch()
        if "ViewBlueprint:space_origin" in rb.schema.names:
            out |= {v[0] for v in rb.column("ViewBlueprint:space_origin").to_pylist() if v}
    return out
