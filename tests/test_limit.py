"""The limit beside a reachability map: classes, the file, pruning and what --no-prune finds."""

import json

import numpy as np

from taichinav import config
from taichinav.analysis.studies import run_study
from taichinav.limit import tstar as limit_mod
from taichinav.navigation.results import CERTIFIED_UNREACHABLE, read_results
from taichinav.wake import analytic
from taichinav.wake.file import write_wake


def reach_cfg(wake, mode, anchor):
    return config.from_dict({
        "name": "reach",
        "wake": {"source": "file", "path": str(wake)},
        "swimmer": {"max_time": 6.0},
        "controller": {"samples": 32},
        "scenarios": {"kind": "reach_grid", "grid_shape": [9, 5], "grid_x": [-1.0, 7.0],
                      "grid_y": [-2.5, 2.5], "anchor": anchor, "mode": mode, "phases": 2},
        "study": {"kind": "reach"},
        "limit": {"refine": 1},  # on the wake's own 0.1 D nodes, checked at 0.2 D
    })


def test_limit_classes_pruning_and_no_prune(tmp_path):
    wake = tmp_path / "k2d.h5"
    write_wake(wake, analytic.karman(extent=((-2, 8), (-3, 3)), spacing=0.1))
    for mode, anchor in (("to_target", [3.0, 0.5, 1.0]), ("from_start", [2.0, -1.5, 1.0])):
        out = tmp_path / mode
        cfg = reach_cfg(wake, mode, anchor)
        s = run_study(cfg, out, progress=False, dims=[2])
        res = read_results(out / "reach" / "reach_2d.h5")
        lim = limit_mod.read_limit(out / "reach" / "limit_2d.h5")
        # the classes stored in the limit file are those of the statuses and T*
        import h5py

        with h5py.File(out / "reach" / "limit_2d.h5") as f:
            cls = f["class"][()]
        np.testing.assert_array_equal(cls, limit_mod.classes(res.status, lim.t_star, 6.0))
        # MPC never beats the limit by more than its measured error
        ok = res.status == 1
        assert ok.any()
        assert np.all(res.nav_time[ok] >= lim.t_star[ok] - lim.t_star_error[ok])
        # every row has its measured error: 0 where both solves put the target beyond the
        # time allowed, the two solves' difference where both reach it
        both_out = ~(lim.t_star <= 6.0) & np.isfinite(lim.t_star_error)
        assert np.all(lim.t_star_error[both_out] == 0.0)
        assert np.isfinite(lim.t_star_error[lim.t_star <= 6.0]).mean() > 0.8
        # pruned rows are exactly those certified unreachable (beyond the time allowed by
        # more than the error at both resolutions), and were not rolled out
        pruned = res.status == CERTIFIED_UNREACHABLE
        assert pruned.any() and not pruned.all()
        np.testing.assert_array_equal(pruned, lim.certified_unreachable())
        # a flown path per reached row (from the start the optimal path backtracked, to the
        # target the time-optimal feedback), none before T* less its error once a flight
        # that beat the solve has become T* (and its row is never called converged)
        cs = limit_mod.certificate_summary(lim)
        assert cs["arrived"] >= (0.6 if mode == "from_start" else 0.9) * cs["flown"]
        assert cs["beat_t_star_beyond_error"] == 0 and cs["ratio_median"] < 1.05
        assert not np.any(lim.converged()[lim.certificate_beat])
        assert not np.any(res.end_time[pruned] > 0)  # (NaN: never run)
        for by_dim in s["limit"].values():
            c = by_dim[2]
            assert c["violations"] == 0
            assert c["reachable_limit"] >= c["reached_mpc"]
        # --no-prune: the same study rolls the certified rows out; none of them reaches
        run_study(cfg, out, progress=False, dims=[2], prune=False)
        again = read_results(out / "reach" / "reach_2d.h5")
        assert not np.any(again.status == CERTIFIED_UNREACHABLE)
        assert np.all(np.isin(again.status[pruned], (2, 3, 4)))  # ran, and none reached
        np.testing.assert_array_equal(again.status[~pruned], res.status[~pruned])
        # the limit file is reused, not recomputed, for the same identity, and not for one
        # solved by another revision of the scheme (a fix that changes the times)
        assert limit_mod.cached(out / "reach" / "limit_2d.h5", lim.identity) is not None
        older = json.loads(lim.identity)
        older["solver_revision"] -= 1
        assert limit_mod.cached(out / "reach" / "limit_2d.h5",
                                json.dumps(older, sort_keys=True)) is None


def test_limit_only_map_is_the_limit_file(tmp_path):
    """--limit-only: no MPC row runs; the reachable fractions are those of T* in the file."""
    wake = tmp_path / "k2d.h5"
    write_wake(wake, analytic.karman(extent=((-2, 8), (-3, 3)), spacing=0.1))
    s = run_study(reach_cfg(wake, "to_target", [3.0, 0.5, 1.0]), tmp_path, progress=False,
                  dims=[2], limit_only=True)
    assert "runs" not in s and not (tmp_path / "reach" / "reach_2d.h5").exists()
    lim = limit_mod.read_limit(tmp_path / "reach" / "limit_2d.h5")
    for g in (0, 1):
        reach = lim.t_star[lim.group == g] <= lim.max_time
        assert s["limit_reachable_fraction"][g][2] == float(reach.mean())
        assert 0 < reach.mean() < 1
    assert (tmp_path / "reach" / "limit_only_phase1.png").exists()
    assert (tmp_path / "reach" / "limit_only_phases.png").exists()


def test_t_star_is_never_later_than_a_flown_arrival():
    """A certificate is an admissible path: T* takes its time wherever it arrives earlier
    (within max_time); one that beats T* by more than the measured error marks the row, whose
    error becomes the gap (never converged); a later one (from a start: a backtracked path)
    changes nothing; applying the rule again changes nothing."""
    lim = limit_mod.LimitResult(
        t_star=np.array([5.0, 5.0, 5.0, 41.0, np.inf]), group=np.zeros(5, np.int32),
        mode="from_start", anchor=np.zeros(2), max_time=40.0, margin=4.5, solve_horizon=44.5,
        identity="{}", attrs={"tolerance": 0.25},
        t_star_error=np.array([0.1, 1.0, 0.1, 0.1, 0.0]))
    lim.certificate_time = np.array([4.0, 4.5, 6.0, 39.0, np.inf])
    lim.take_certificates()
    np.testing.assert_array_equal(lim.t_star, [4.0, 4.5, 5.0, 39.0, np.inf])
    np.testing.assert_array_equal(lim.certificate_beat, [True, False, False, True, False])
    assert not lim.certificate_late.any()
    np.testing.assert_allclose(lim.t_star_error, [1.0, 1.0, 0.1, 2.0, 0.0])
    assert not lim.converged()[[0, 1, 3]].any() and lim.converged()[2]
    before = (lim.t_star.copy(), lim.t_star_error.copy(), lim.certificate_beat.copy())
    lim.take_certificates()
    for a, b in zip(before, (lim.t_star, lim.t_star_error, lim.certificate_beat)):
        np.testing.assert_array_equal(a, b)


def test_a_feedback_flight_brackets_the_time_to_go():
    """To a target the feedback's flight bounds T* from above: one later than T* widens its
    error to the gap; one later beyond the error and the tolerance marks the row late and T*
    takes the achieved time (within max_time or past it, then not certified unreachable);
    one that never arrives leaves T* with an infinite error; idempotent."""
    lim = limit_mod.LimitResult(
        t_star=np.array([5.0, 5.0, 5.0, 5.0, 39.0, 41.0, np.inf]),
        group=np.zeros(7, np.int32), mode="to_target", anchor=np.zeros(2), max_time=40.0,
        margin=4.5, solve_horizon=44.5, identity="{}", attrs={"tolerance": 0.25},
        t_star_error=np.array([0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.0]))
    lim.certificate_time = np.array([4.0, 5.2, 6.0, np.inf, 41.0, np.inf, np.inf])
    lim.take_certificates()
    np.testing.assert_array_equal(lim.t_star, [4.0, 5.0, 6.0, 5.0, 41.0, 41.0, np.inf])
    np.testing.assert_allclose(lim.t_star_error, [1.0, 0.2, 1.0, np.inf, 2.0, 0.1, 0.0])
    np.testing.assert_array_equal(lim.certificate_late,
                                  [False, False, True, True, True, False, False])
    np.testing.assert_array_equal(lim.converged(), [False, True, False, False, False, True,
                                                    True])
    np.testing.assert_array_equal(lim.certified_unreachable(),
                                  [False, False, False, False, False, True, True])
    before = (lim.t_star.copy(), lim.t_star_error.copy(), lim.certificate_late.copy())
    lim.take_certificates()
    for a, b in zip(before, (lim.t_star, lim.t_star_error, lim.certificate_late)):
        np.testing.assert_array_equal(a, b)
