"""The study pipeline end to end on small analytic wakes, and the 2D/3D classification."""

import json

import numpy as np
import pytest

from taichinav import config
from taichinav.analysis import metrics as analysis
from taichinav.analysis.studies import run_study
from taichinav.wake import analytic
from taichinav.wake.file import write_wake


def test_classification_on_constructed_cases():
    inf = np.inf
    nt2 = np.array([10.0, 5.0, inf, 7.0, inf, 4.0])
    nt3 = np.array([8.0, 6.0, 9.0, inf, inf, 4.0])
    np.testing.assert_array_equal(
        analysis.classify(nt2, nt3),
        ["3D faster", "2D faster", "2D fails", "3D fails", "both fail", "equal"])


def test_reach_map_layout():
    cfg = config.ScenarioConfig(kind="reach_grid", grid_shape=(4, 3), grid_x=(0, 3),
                                grid_y=(-1, 1), anchor=(5, 0), phases=1)
    from taichinav.navigation.scenarios import reach_grid

    starts, targets = reach_grid(cfg)
    assert starts.shape == (12, 3) and np.all(targets[:, 0] == 5)
    # row-major over x then y: node (i, j) is row i * ny + j
    np.testing.assert_allclose(starts[1 * 3 + 2, :2], [1.0, 1.0])


def test_phase_robustness_on_constructed_maps():
    inf = np.inf
    maps = {0: np.array([[1.0, inf], [2.0, inf]]),
            1: np.array([[3.0, 4.0], [inf, inf]]),
            2: np.array([[5.0, inf], [6.0, inf]])}
    r = analysis.phase_robustness(maps)
    np.testing.assert_array_equal(r["phases_reached"], [[3, 1], [2, 0]])
    assert r["n_phases"] == 3
    assert r["all_phases"] == 0.25 and r["any_phase"] == 0.75
    assert r["per_phase"] == {0: 0.5, 1: 0.5, 2: 0.5}


def test_compare_reach_on_constructed_maps():
    inf = np.inf
    m2 = np.array([[5.0, 4.0], [inf, 2.0], [inf, inf], [6.0, inf]])
    m3 = np.array([[3.0, 5.0], [1.0, inf], [inf, 1.5], [2.0, inf]])
    c = analysis.compare_reach(m2, m3)
    assert c["only_3d"] == pytest.approx(2 / 8) and c["only_2d"] == pytest.approx(1 / 8)
    assert c["both"] == pytest.approx(3 / 8)
    # where both reach, N_T(3D) - N_T(2D) is -2, +1, -4: 3D faster at 2 of 3, median -2
    assert c["faster_3d"] == pytest.approx(2 / 3) and c["median_nt_3d_minus_2d"] == -2.0
    # with errors: -2 is beyond 0.5 + 0.5, +1 is not, -4 is undecided (the 2D error unknown)
    e2 = np.array([[0.5, 0.5], [0.0, 1.0], [0.0, 0.0], [np.nan, 0.0]])
    e3 = np.array([[0.5, 0.5], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    c = analysis.compare_reach(m2, m3, e2, e3)
    assert c["faster_3d_beyond_errors"] == pytest.approx(1 / 3)
    assert c["faster_2d_beyond_errors"] == 0.0


@pytest.fixture(scope="module")
def small_wakes(tmp_path_factory):
    d = tmp_path_factory.mktemp("wakes")
    write_wake(d / "k2d.h5", analytic.karman(extent=((-2, 8), (-3, 3)), spacing=0.1))
    write_wake(d / "k3d.h5", analytic.karman3d(extent=((-2, 8), (-3, 3)), spacing=0.2))
    return d


def study_cfg(wakes, kind, **study):
    return config.from_dict({
        "name": kind,
        "wake": {"source": "file", "path": str(wakes / "k{dim}d.h5")},
        "swimmer": {"max_time": 6.0},
        "controller": {"samples": 32},
        "scenarios": {"count": 3, "phases": 2, "x_range": [2.0, 5.0]},
        "study": {"kind": kind, **study},
    })


def test_crossing_study_2d_3d(tmp_path, small_wakes):
    s = run_study(study_cfg(small_wakes, "crossing"), tmp_path, progress=False)
    cmp_ = s["compare_2d_3d"]
    assert cmp_["matched"] == 6
    assert set(s["runs"]) == {"crossing_2d", "crossing_3d"}
    for f in s["figures"]:
        assert open(f, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    saved = json.loads((tmp_path / "crossing" / "summary.json").read_text())
    assert saved["compare_2d_3d"]["matched"] == 6
    # with intervals over the 3 pairs (both phases of a pair together) and the paired tests
    assert saved["compare_2d_3d"]["bootstrap"]["pairs"] == 3
    assert "success_3d_minus_2d_ci" in saved["compare_2d_3d"]
    assert saved["compare_2d_3d"]["tests"]["n"] == 6
    assert saved["runs"]["crossing_2d"]["pairs"] == 3 and "success_ci" in saved["runs"][
        "crossing_2d"]
    # the summary names the code and both wakes it was made with
    assert saved["code_version"].startswith("0.") and set(saved["wakes"]) == {"2D", "3D"}
    assert all(len(w["sha256"]) == 64 for w in saved["wakes"].values())
    # the same pairs and phases in both wakes (3D keeps z, 2D drops it)
    from taichinav.navigation.results import read_results

    r2 = read_results(tmp_path / "crossing" / "crossing_2d.h5")
    r3 = read_results(tmp_path / "crossing" / "crossing_3d.h5")
    np.testing.assert_allclose(r2.start, r3.start[:, :2])
    # the summary's classes are those of the rows paired by (pair, phase) across the files
    i2 = np.lexsort((r2.pair, r2.group))
    i3 = np.lexsort((r3.pair, r3.group))
    cls = analysis.classify(r2.nav_time[i2], r3.nav_time[i3])
    assert cmp_["classes"] == {c: int(np.sum(cls == c)) for c in analysis.CLASSES}
    # every results file records energy and path length beside N_T
    assert np.all(r2.energy[r2.status == 1] > 0) and np.all(r2.path_length[r2.status == 1] > 0)


def test_reach_and_horizon_studies(tmp_path, small_wakes):
    cfg = study_cfg(small_wakes, "reach").replace(
        scenarios={"kind": "reach_grid", "grid_shape": [5, 3], "grid_x": [1.0, 5.0],
                   "grid_y": [0.0, 1.0], "anchor": [3.0, 0.5, 1.0], "phases": 2},
        limit={"refine": 1})  # the limit's own accuracy is tests/test_limit*.py's
    s = run_study(cfg, tmp_path, progress=False, dims=[2])
    assert s["runs"]["reach_2d"]["swimmers"] == 30
    from taichinav.navigation.results import read_results

    r = read_results(tmp_path / "reach" / "reach_2d.h5")
    frac = [s["reachable_fraction"][g][2] for g in (0, 1)]
    assert frac == [float(np.mean(r.status[r.group == g] == 1)) for g in (0, 1)]
    # no swimmer beats the straight line at the top speed of flow plus control
    from taichinav.wake.file import read_wake

    vmax = float(np.linalg.norm(read_wake(small_wakes / "k2d.h5").velocity, axis=-1).max())
    umax = float(np.hypot(0.9, 0.2))
    ok = r.status == 1
    dist = np.linalg.norm(r.target[ok] - r.start[ok], axis=1) - cfg.swimmer.success_radius
    assert 0 < ok.sum() < r.n and np.all(r.nav_time[ok] >= dist / (vmax + umax) - 1e-6)
    assert (tmp_path / "reach" / "reach_phases.png").exists()
    # the cost it reports: every plant step every swimmer took, and the rate over the run
    run = s["runs"]["reach_2d"]
    assert run["swimmer_steps"] == round(np.nansum(r.end_time) / cfg.swimmer.dt) > 0
    assert run["swimmer_steps_per_s"] == pytest.approx(run["swimmer_steps"]
                                                       / run["wall_seconds"])
    h = run_study(study_cfg(small_wakes, "horizon", horizons=[1, 10]), tmp_path,
                  progress=False, dims=[2])
    tab = h["horizon"]["2D"]
    assert len(tab["success"]) == 2 and tab["T_H/T_p"][1] == pytest.approx(10 * 0.05 * 0.212)


def test_controllers_study(tmp_path, small_wakes):
    """MPPI against gradient MPC on the same scenarios: the summary's counts are the files'."""
    from taichinav.navigation.results import read_results

    cfg = study_cfg(small_wakes, "controllers", controllers=["mppi", "gradient"]).replace(
        controller={"iterations": 5})
    s = run_study(cfg, tmp_path, progress=False, dims=[2])["controllers"]
    c = s["comparison"]
    a = read_results(tmp_path / "controllers" / "controller_mppi_2d.h5")
    b = read_results(tmp_path / "controllers" / "controller_gradient_2d.h5")
    ra, rb = a.status == 1, b.status == 1
    assert s["reached"] == {"mppi": int(ra.sum()), "gradient": int(rb.sum())}
    assert (c["only_ref"], c["only_other"], c["both"]) == (
        int((rb & ~ra).sum()), int((ra & ~rb).sum()), int((ra & rb).sum()))
    assert (ra & rb).any()  # a run where both reach something, so the ratio is checked
    assert c["median_nav_time_ratio"] == pytest.approx(
        np.median(a.nav_time[ra & rb]) / np.median(b.nav_time[ra & rb]))
    assert (tmp_path / "controllers" / "controllers.png").exists()


def test_compare_to_reference_on_constructed_results():
    from taichinav.navigation.results import Results

    def res(status, nt, energy):
        n = len(status)
        return Results(start=np.zeros((n, 2)), target=np.ones((n, 2)), release_time=np.zeros(n),
                       group=np.zeros(n, np.int32), pair=np.arange(n), time=np.zeros(1),
                       status=np.asarray(status, np.uint8),
                       nav_time=np.asarray(nt, float), energy=np.asarray(energy, float),
                       path_length=np.ones(n))

    inf = np.inf
    ref = res([1, 1, 1, 2], [4.0, 6.0, 8.0, inf], [1.0, 1.0, 1.0, 2.0])
    other = res([1, 2, 1, 1], [5.0, inf, 10.0, 9.0], [2.0, 3.0, 1.5, 1.0])
    c = analysis.compare_to_reference(ref, other)
    assert (c["reached_ref"], c["reached"], c["only_ref"], c["only_other"], c["both"]) == \
        (3, 3, 1, 1, 2)
    # where both reach: +1 and +2 D/U, medians 7.5 against 6
    assert c["median_delta_nav_time"] == 1.5 and c["median_nav_time_ratio"] == 7.5 / 6.0
    assert c["median_delta_energy"] == pytest.approx(0.5 * (1.0 + 0.5))
    with pytest.raises(ValueError, match="same scenarios"):
        analysis.compare_to_reference(ref, res([1], [1.0], [1.0]))


def test_miss_distance_uses_the_periodic_span():
    from taichinav.navigation.results import Results

    # three swimmers in a 4 D periodic span: reached; timed out 0.5 D short in x; timed out at
    # z = 3.9 against a target at z = 0.1 (0.2 D away through the wrap, 3.8 D without it)
    target = np.array([[1.0, 0.0, 0.5], [1.0, 0.0, 0.5], [1.0, 0.0, 0.1]])
    final = np.array([[1.0, 0.1, 0.5], [0.5, 0.0, 0.5], [1.0, 0.0, 3.9]])
    res = Results(start=np.zeros((3, 3)), target=target, release_time=np.zeros(3),
                  group=np.zeros(3, np.int32), pair=np.arange(3), time=np.zeros(1),
                  status=np.array([1, 2, 2], np.uint8), nav_time=np.array([3.0, np.inf, np.inf]),
                  energy=np.array([1.0, 2.0, 4.0]), path_length=np.array([1.0, 5.0, 7.0]),
                  final_position=final, attrs={"wake_span": 4.0})
    np.testing.assert_allclose(analysis.final_distance(res), [0.1, 0.5, 0.2], atol=1e-6)
    st = analysis.group_stats(res)
    assert st["miss_distance_median"] == pytest.approx(0.35, abs=1e-6)
    assert st["miss_energy_mean"] == 3.0 and st["miss_path_length_mean"] == 6.0
    assert st["energy_mean"] == 1.0  # reached swimmers only
    assert "0.35" in analysis.format_summary(res)
    assert "still being run" not in analysis.format_summary(res)
    # a partly run file: success over its finished swimmers, none for an unstarted group
    res.status[2], res.group[2] = 0, 1
    text = analysis.format_summary(res)
    assert "still being run" in text
    g1 = next(ln for ln in text.splitlines() if ln.split()[0] == "1")
    assert g1.split()[:3] == ["1", "1", "-"]
    res.status[2], res.group[2] = 2, 0
    res.attrs["wake_span"] = 0.0  # not periodic: the straight distance
    assert analysis.final_distance(res)[2] == pytest.approx(3.8, abs=1e-6)


def test_forecast_study(tmp_path, small_wakes):
    s = run_study(study_cfg(small_wakes, "forecast", forecasts=["exact", "still"],
                            forecast_horizons=[3]), tmp_path, progress=False, dims=[2])
    assert set(s["runs"]) == {"forecast_exact_2d", "forecast_still_2d",
                              "forecast_exact_2d_H3", "forecast_still_2d_H3"}
    tab = s["forecast_by_horizon"]["2D"]
    assert tab["T_H/T_p"] == pytest.approx([3 * 0.05 * 0.212, 10 * 0.05 * 0.212])
    assert tab["exact"]["success"][1] == s["runs"]["forecast_exact_2d"]["success"]
    assert (tmp_path / "forecast" / "forecast_horizon.png").exists()
    c = s["forecast"][2]["still"]
    n = s["runs"]["forecast_exact_2d"]["swimmers"]
    assert c["reached_ref"] == s["runs"]["forecast_exact_2d"]["reached"]
    # the row-by-row comparison with the exact forecast, recounted from the two files
    from taichinav.navigation.results import read_results

    ex = read_results(tmp_path / "forecast" / "forecast_exact_2d.h5").status == 1
    st = read_results(tmp_path / "forecast" / "forecast_still_2d.h5").status == 1
    assert (c["both"], c["only_ref"], c["only_other"]) == (
        int((ex & st).sum()), int((ex & ~st).sum()), int((st & ~ex).sum()))
    assert c["reached"] == int(st.sum()) and n == len(ex)
    assert (tmp_path / "forecast" / "forecast.png").read_bytes()[:4] == b"\x89PNG"


def test_shedding_period_and_phase_origin_from_the_velocity_probe():
    """A non-periodic record without a 'strouhal' attribute: T_p from the probe's spectrum
    and phase 0 at the probe's upward zero crossing (what LBM wakes rely on)."""
    import dataclasses

    from taichinav.navigation.scenarios import _probe_series, phase_origin, shedding_period

    k = analytic.karman(extent=((-2, 6), (-2, 2)), spacing=0.1)
    reps = 12  # about 57 D/U, like the LBM record
    nt = len(k.t)
    rec = dataclasses.replace(k, t=k.t[0] + 0.3 + np.arange(reps * nt) * (k.period / nt),
                              velocity=np.concatenate([np.roll(k.velocity, -6, 0)] * reps),
                              time_periodic=False, period=None, attrs={})
    assert shedding_period(rec) == pytest.approx(1 / 0.212, rel=0.005)
    t0 = phase_origin(rec)
    assert rec.t[0] <= t0 < rec.t[0] + k.period
    v = _probe_series(rec)
    i = int(np.searchsorted(rec.t, t0))
    assert v[i - 1] - v.mean() < 0 <= v[i] - v.mean()
    with pytest.raises(ValueError, match="too few snapshots"):
        shedding_period(dataclasses.replace(rec, t=rec.t[:8], velocity=rec.velocity[:8]))


def test_reproduce_refuses_an_unknown_study_name(tmp_path):
    from taichinav.analysis.studies import reproduce

    (tmp_path / "one.toml").write_text('name = "one"\n[study]\nkind = "crossing"\n')
    with pytest.raises(ValueError, match="no study named nosuch .*there are: one"):
        reproduce(tmp_path, tmp_path / "out", only=["nosuch"], progress=False)
    # a folder that is not there, or holds no study, is an error too, not "nothing to do"
    with pytest.raises(ValueError, match="is not a folder"):
        reproduce(tmp_path / "nosuch", tmp_path / "out", progress=False)
    (tmp_path / "one.toml").write_text('name = "one"\n')
    with pytest.raises(ValueError, match="holds no study config"):
        reproduce(tmp_path, tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


def test_a_study_refuses_one_wake_file_for_two_dimensions(tmp_path, small_wakes):
    from taichinav.navigation.run_loop import RunError

    cfg = study_cfg(small_wakes, "crossing").replace(wake={"path": str(small_wakes / "k2d.h5")})
    with pytest.raises(RunError, match="names one wake file but the study runs 2D and 3D"):
        run_study(cfg, tmp_path, progress=False)
    assert list(tmp_path.iterdir()) == []


def test_a_malformed_results_file_is_one_sentence(tmp_path):
    import h5py

    from taichinav.cli.main import main
    from taichinav.navigation.results import (
        Results,
        ResultsFormatError,
        read_results,
        write_results,
    )

    n = 4
    good = Results(start=np.zeros((n, 2)), target=np.ones((n, 2)), release_time=np.zeros(n),
                   group=np.zeros(n, np.int32), pair=np.arange(n), time=np.arange(3.0))
    path = write_results(tmp_path / "r.h5", good)
    assert read_results(path).trajectory.shape == (n, 3, 2)
    # a dataset one row short, or a start without its dim axis: named, not an IndexError later
    for name, data, msg in (("status", np.zeros(n - 1, np.uint8), r"'status' has shape \(3,\), "
                             r"expected \(4,\)"),
                            ("start", np.zeros(n), r"'start' has shape \(4,\)")):
        write_results(path, good)
        with h5py.File(path, "r+") as f:
            del f[name]
            f[name] = data
        with pytest.raises(ResultsFormatError, match=msg):
            read_results(path)
    assert main(["summary", str(path)]) == 2


def test_the_last_sample_sits_at_the_swimmers_own_stop_time():
    from taichinav.navigation.results import Results
    from taichinav.plots.figures import sample_times

    n = 3
    traj = np.zeros((n, 4, 2), np.float32)
    traj[0, 3:] = np.nan  # stopped at 0.8 D/U: final position in slot 2 (t = 1.0)
    res = Results(start=np.zeros((n, 2)), target=np.ones((n, 2)), release_time=np.zeros(n),
                  group=np.zeros(n, np.int32), pair=np.arange(n), time=np.arange(4) * 0.5,
                  trajectory=traj, end_time=np.array([0.8, 1.5, np.nan]))
    np.testing.assert_allclose(sample_times(res, 0), [0.0, 0.5, 0.8, 1.5])
    np.testing.assert_allclose(sample_times(res, 1), [0.0, 0.5, 1.0, 1.5])  # on a slot
    np.testing.assert_allclose(sample_times(res, 2), [0.0, 0.5, 1.0, 1.5])  # not recorded


def test_crossing_seeds_spread(tmp_path, small_wakes):
    """study.seeds: the crossing again at each seed (run.seed's own run reused), and each
    headline number's spread over them equal to what the seeds' files give."""
    s = run_study(study_cfg(small_wakes, "crossing", seeds=[0, 5]), tmp_path, progress=False,
                  dims=[2])
    assert set(s["runs"]) == {"crossing_2d", "crossing_2d_seed5"}  # seed 0 is run.seed's
    from taichinav.navigation.results import read_results

    files = {0: "crossing_2d", 5: "crossing_2d_seed5"}
    res = {k: read_results(tmp_path / "crossing" / f"{v}.h5") for k, v in files.items()}
    assert int(res[5].attrs["seed"]) == 5
    # another seed is another draw of MPPI's noise: the controls differ
    assert not np.array_equal(res[0].control, res[5].control, equal_nan=True)
    reached = [int((res[k].status == 1).sum()) for k in (0, 5)]
    sp = s["seeds"]["spread"]["reached_2d"]
    assert (sp["min"], sp["max"]) == (min(reached), max(reached))
    assert s["seeds"]["per_seed"]["5"]["reached_2d"] == reached[1]
    assert any(str(f).endswith("seeds.png") for f in s["figures"])


@pytest.mark.slow  # about 100 s warm, more on a cold kernel cache: run with -m slow
def test_robustness_table(tmp_path, small_wakes):
    """Each conclusion against each check: the verdicts follow from the numbers the runs give
    (recomputed here from the files), and a missing finer wake leaves its column not run. The
    reachability rows come from the limit's and MPC's maps, and MPC never beats the limit.
    Each wake's own conclusions: the horizon contrast is the success at H minus at H / 2 on
    the same scenarios (with its interval), and a finer wake of the other dimension is no
    check of a claim about one wake. (One test: the runs are shared, and compiling dominates.)"""
    # two finer 3D wakes (the resolution is the file's attribute, as wake generate writes it)
    # and a 2D one not made yet
    fine3 = small_wakes / "k3d_fine.h5"
    for path, res, circ in ((fine3, 20, 2.2), (small_wakes / "k3d_mid.h5", 16, 2.0)):
        w = analytic.karman3d(extent=((-2, 8), (-3, 3)), spacing=1 / 6, circulation=circ)
        w.attrs["resolution"] = res
        write_wake(path, w)
    cfg = study_cfg(small_wakes, "robustness", seeds=[0, 1],
                    fine_wakes=[str(fine3), str(small_wakes / "k3d_mid.h5"),
                                str(small_wakes / "cylinder2d_re300_n28.h5")],
                    case_start=[2.0, -1.0, 1.0], case_target=[3.0, 0.5, 1.0],
                    case_max_time=6.0, reach_grid=[6, 5],
                    reach_region=[0.0, 6.0, -2.0, 2.0]).replace(
        scenarios={"count": 3, "phases": 1})
    s = run_study(cfg, tmp_path, progress=False)
    rob = s["robustness"]
    from taichinav.analysis.robustness_cells import TREND

    fine20, fine16, trend = "3D wake at 20 cells/D", "3D wake at 16 cells/D", TREND.format(dim=3)
    assert rob["seeds"] == [0, 1]
    # the finer wakes in order of resolution, the one not made yet named from its file name
    assert rob["checks"] == ["interval", "seeds", fine16, fine20, "2D wake at 28 cells/D",
                             trend]
    rows = {r["key"]: r for r in rob["rows"]}
    from taichinav.analysis.robustness import verdict
    from taichinav.navigation.results import read_results

    out = tmp_path / "robustness"
    r2, r3 = (read_results(out / f"crossing_{d}d.h5") for d in (2, 3))
    c = analysis.compare_2d_3d(r2, r3)
    cell = rows["reach_3d"]["cells"]["interval"]
    assert cell["value"] == pytest.approx(100 * c["success_3d_minus_2d"])
    assert cell["verdict"] == verdict(+1, c["success_3d_minus_2d"], c["success_3d_minus_2d_ci"])
    f3 = read_results(out / "crossing_3d_n20.h5")
    assert f3.attrs["wake_path"] == str(fine3)
    cf = analysis.compare_2d_3d(r2, f3)
    assert rows["faster_2d"]["cells"][fine20]["value"] == pytest.approx(
        None if cf["faster_2d_fraction"] is None else 100 * (cf["faster_2d_fraction"] - 0.5))
    assert all(r["cells"]["2D wake at 28 cells/D"]["verdict"] in ("not run", "not this wake")
               for r in rob["rows"])
    # the trend over 12 (the base), 16 and 20: converging where the last step moves less
    for r in rob["rows"]:
        t = r["cells"][trend]
        if t["verdict"] in ("not this wake", "no controller"):
            continue
        want = [r["cells"][c].get("value") for c in ("interval", fine16, fine20)]
        assert t["values"] == pytest.approx(want), r["key"]
        if all(v is not None and np.isfinite(v) for v in want):
            a, b, c = want
            assert t["verdict"] == ("not converging" if abs(c - b) >= abs(b - a) else
                                    "converging, oscillating" if (c - b) * (b - a) < 0
                                    else "converging")
    assert len(rows["median_nt_3d"]["cells"]["seeds"]["values"]) == 2
    from taichinav.limit.tstar import read_limit

    # the reachability rows, recomputed from the maps' files (30 nodes, the first phase)
    for mode in ("to_target", "from_start"):
        for tag in ("2d", "3d", "3d_n20"):
            lim = read_limit(out / f"limit_{mode}_{tag}.h5")
            res = read_results(out / f"map_{mode}_{tag}.h5")
            assert res.n == 30 and res.attrs["wake_path"] == str(
                fine3 if tag == "3d_n20" else small_wakes / f"k{tag}.h5")
            # pruned exactly where the limit rules a node out beyond its error; MPC never
            # beats the limit
            assert np.array_equal(res.status == 5, lim.certified_unreachable())
            hit = res.status == 1
            assert np.all(res.nav_time[hit] >= lim.t_star[hit] - lim.margin_at(
                lim.t_star[hit]))
    lims = {t: read_limit(out / f"limit_to_target_{t}.h5") for t in ("2d", "3d")}
    cell = rows["limit_to_target"]["cells"]["interval"]
    assert cell["value"] == pytest.approx(100 * (np.mean(lims["3d"].t_star <= 6.0)
                                                 - np.mean(lims["2d"].t_star <= 6.0)))
    assert cell["ci"][0] <= cell["value"] <= cell["ci"][1]
    maps = {t: read_results(out / f"map_from_start_{t}.h5") for t in ("2d", "3d_n20")}
    cell = rows["planner_from_start"]["cells"][fine20]
    assert cell["value"] == pytest.approx(100 * (np.mean(maps["3d_n20"].status == 1)
                                                 - np.mean(maps["2d"].status == 1)))
    assert rows["limit_from_start"]["cells"]["seeds"]["verdict"] == "no controller"
    # the planner's maps at each seed, the limit's once
    seed1 = {t: read_results(out / f"map_to_target_{t}_seed1.h5") for t in ("2d", "3d")}
    assert rows["planner_to_target"]["cells"]["seeds"]["values"][1] == pytest.approx(
        100 * (np.mean(seed1["3d"].status == 1) - np.mean(seed1["2d"].status == 1)))
    assert not list(out.glob("limit_*seed*"))
    assert rows["case_sign"]["cells"]["interval"]["verdict"] == "one scenario"
    # each wake's own conclusions
    h = int(cfg.controller.horizon) // 2
    for d, r in ((2, r2), (3, r3)):
        low = read_results(out / f"horizon_H{h}_{d}d.h5")
        assert np.array_equal(low.start, r.start)
        cell = rows[f"horizon_{d}d"]["cells"]["interval"]
        assert cell["value"] == pytest.approx(100 * ((r.status == 1).mean()
                                                     - (low.status == 1).mean()))
        assert cell["ci"] is None or cell["ci"][0] <= cell["value"] <= cell["ci"][1]
        assert len(rows[f"horizon_{d}d"]["cells"]["seeds"]["values"]) == 2
    assert rows["eta1_2d"]["cells"][fine20]["verdict"] == "not this wake"
    assert rows["eta1_2d"]["cells"][trend]["verdict"] == "not this wake"
    assert rows["eta1_3d"]["cells"][fine16]["verdict"] in ("holds", "weakens", "flips",
                                                           "undecided")
    assert rows["eta1_2d"]["cells"]["interval"]["verdict"] in ("holds", "weakens", "flips",
                                                               "undecided")
    text = (out / "robustness.md").read_text()
    assert "Not in this study" not in text and text.count("- (no controller)") == 2


def test_reachability_intervals_on_constructed_maps():
    """The limit's intervals count a node one way only where its error allows, and the
    planner's bootstrap resamples blocks of neighbouring nodes."""
    from taichinav.analysis.robustness_reach import QuickMap, blocks, limit_faster, limit_reach

    inf = np.inf
    e = np.full(4, 1.0)
    m2 = QuickMap(np.array([5.0, 9.5, inf, 3.0]), e, np.zeros(4, int), 10.0)
    m3 = QuickMap(np.array([4.5, 8.0, 10.5, 0.5]), e, np.zeros(4, int), 10.0)
    v, ci = limit_reach(m2, m3)
    # 3 of 4 in time in each; low end: 3 sure in 3D, 3 possible in 2D; high end: 4 possible
    # in 3D (10.5 - 1 <= 10), 2 sure in 2D (9.5 + 1 > 10)
    assert v == 0.0 and ci == [pytest.approx(3 / 4 - 3 / 4), pytest.approx(4 / 4 - 2 / 4)]
    v, ci = limit_faster(m2, m3)
    # both reach at nodes 0, 1, 3; 3D lower at all three; beyond both errors only at 3
    assert v == pytest.approx(0.5) and ci == [pytest.approx(1 / 3 - 0.5), pytest.approx(0.5)]
    b = blocks((5, 6))
    assert b.shape == (30,) and b[0] == b[3 * 6 + 3] and b[0] != b[4] and b[0] != b[4 * 6]
    assert len(np.unique(b)) == 4


def test_verdicts():
    from taichinav.analysis.robustness import seeds_verdict, verdict

    assert verdict(+1, 0.1, [0.05, 0.2]) == "holds"
    assert verdict(+1, 0.1, [-0.05, 0.2]) == "weakens"
    assert verdict(+1, -0.1, [-0.2, 0.05]) == "flips"
    assert verdict(-1, -2.0) == "holds" and verdict(-1, None) == "undecided"
    assert seeds_verdict(+1, [1, 2, 3]) == "holds"
    assert seeds_verdict(+1, [1, 2, -3]) == "weakens"
    assert seeds_verdict(+1, [-1, -2, 3]) == "flips"
