"""Bootstrap intervals over start/target pairs and the paired tests (taichinav.analysis.stats): no
Taichi kernel runs; Results objects are built directly."""

import json
from math import comb

import numpy as np
import pytest
from scipy import stats as sps

from taichinav.analysis import metrics as analysis
from taichinav.analysis import stats
from taichinav.navigation.results import Results


def results(nav_time, pair, group, energy=None):
    """A finished results file of 2D rows: reached where nav_time is finite."""
    nav_time = np.asarray(nav_time, np.float64)
    n = len(nav_time)
    status = np.where(np.isfinite(nav_time), 1, 2).astype(np.uint8)
    return Results(start=np.zeros((n, 2), np.float32), target=np.ones((n, 2), np.float32),
                   release_time=np.asarray(group, np.float64),
                   group=np.asarray(group, np.int32), pair=np.asarray(pair, np.int32),
                   time=np.zeros(1), status=status, nav_time=nav_time,
                   energy=np.ones(n) if energy is None else np.asarray(energy, np.float64),
                   final_position=np.ones((n, 2), np.float32))


def success_interval(reached, pairs, **kw):
    st = np.where(reached, 1, 2)
    nt = np.where(reached, 1.0, np.inf)
    return stats.group_intervals(st, nt, np.ones(len(st)), pairs, **kw)["success_ci"]


def test_weighted_median_is_the_median_of_the_repeated_sample():
    rng = np.random.default_rng(1)
    v = rng.normal(size=41)
    w = rng.integers(0, 4, (200, 41))
    w[3] = 0
    got = stats.weighted_median(v, w)
    want = [np.median(np.repeat(v, wk)) if wk.sum() else np.nan for wk in w]
    np.testing.assert_allclose(got, want, equal_nan=True)
    assert np.isnan(got[3])


def test_interval_covers_the_true_success_probability_at_the_nominal_rate():
    rng = np.random.default_rng(7)
    p, n = 0.3, 60
    hits = 0
    for _ in range(200):
        lo, hi = success_interval(rng.random(n) < p, np.arange(n), n_resamples=1000)
        hits += lo <= p <= hi
    assert 0.90 <= hits / 200 <= 0.99


def test_clustered_phases_coverage_needs_whole_pairs():
    # each pair reaches at all 5 phases or at none (probability 0.5): 20 pairs, 100 rows.
    # Resampling pairs keeps the nominal coverage; resampling rows one by one would not.
    rng = np.random.default_rng(11)
    n_pairs, phases, p = 20, 5, 0.5
    pairs = np.repeat(np.arange(n_pairs), phases)
    hit_pairs = hit_rows = 0
    for _ in range(200):
        reached = np.repeat(rng.random(n_pairs) < p, phases)
        lo, hi = success_interval(reached, pairs, n_resamples=1000)
        hit_pairs += lo <= p <= hi
        lo, hi = success_interval(reached, np.arange(len(pairs)), n_resamples=1000)
        hit_rows += lo <= p <= hi
    assert 0.90 <= hit_pairs / 200 <= 0.99
    assert hit_rows / 200 < 0.85


def test_resampling_keeps_all_phases_of_a_pair_together():
    # 10 pairs x 4 phases; pair k reaches at its phases 0..k % 4 (so the phases of a pair
    # differ). A resample of whole pairs has success (sum of drawn pairs' counts) / 40: a
    # multiple of 1/40 made only of the per-pair counts, and every row of a drawn pair counts
    n_pairs, phases = 10, 4
    pairs = np.repeat(np.arange(n_pairs), phases)
    group = np.tile(np.arange(phases), n_pairs)
    reached = group <= (pairs % 4)
    per_pair = np.bincount(pairs, weights=reached)
    seen = []

    def statistic(c):
        seen.append(c)
        return (c @ per_pair / (phases * c.sum(axis=1)))[None]

    _, dist = stats.bootstrap(pairs, statistic, n_resamples=500)
    counts = np.concatenate(seen[1:])  # the first call is the data itself
    assert counts.shape == (500, n_pairs) and np.all(counts.sum(axis=1) == n_pairs)
    np.testing.assert_allclose(dist[0], counts @ per_pair / 40)
    # and the group statistics resample the same way: the interval of "all" is that of the
    # pair-level resampling, not of 40 independent rows
    res = results(np.where(reached, 5.0, np.inf), pairs, group)
    g = analysis.group_stats(res)
    assert g["pairs"] == n_pairs
    assert g["pairs_one_outcome"] == 2  # pairs 3 and 7 reach at all 4 phases, none at none
    assert "(2 of the 10 pairs reach at all their phases or at none)" in \
        analysis.format_summary(res)
    row_level = success_interval(reached, np.arange(len(pairs)))
    assert (g["success_ci"][1] - g["success_ci"][0]) > (row_level[1] - row_level[0])


def test_percentile_interval_is_scipys():
    rng = np.random.default_rng(2)
    x = rng.normal(size=50)
    px = stats.PairIndex(np.arange(50))
    iv, _ = stats.bootstrap(np.arange(50), lambda c: (c @ px.sums(x) / c.sum(axis=1))[None])
    ref = sps.bootstrap((np.arange(50),), lambda i, axis=-1: x[i].mean(axis=axis),
                        n_resamples=stats.RESAMPLES, method="percentile",
                        rng=np.random.default_rng(stats.SEED))
    np.testing.assert_allclose(iv[0], [ref.confidence_interval.low,
                                       ref.confidence_interval.high])


def test_mcnemar_matches_the_exact_binomial_closed_form():
    inf = np.inf
    # 2 scenarios only 2D reaches, 9 only 3D reaches, 4 both, 3 neither
    nt2 = np.array([5, 6] + [inf] * 9 + [1, 2, 3, 4] + [inf] * 3, float)
    nt3 = np.array([inf, inf] + [7] * 9 + [2, 1, 3.5, 4] + [inf] * 3, float)
    t = stats.paired_tests(nt2, nt3)
    n, k = 11, 2
    closed = 2 * sum(comb(n, i) for i in range(k + 1)) / 2 ** n
    assert t["mcnemar"] == {"only_2d": 2, "only_3d": 9, "discordant": 11,
                            "p": pytest.approx(closed, rel=1e-12)}
    assert closed == pytest.approx(134 / 2048)
    # where both reach: delta = -1, +1, -0.5, 0 -> the tie is left out of both tests
    assert t["wilcoxon"]["n"] == 4 and t["wilcoxon"]["nonzero"] == 3
    assert t["sign"] == {"n": 3, "faster_2d": 2, "faster_3d": 1, "p": pytest.approx(1.0)}
    assert t["wilcoxon"]["p"] == pytest.approx(sps.wilcoxon([-1, 1, -0.5]).pvalue)
    assert stats.mcnemar(0, 0) == 1.0


def correlated_2d_3d(seed=5, n_pairs=60, phases=5):
    """2D and 3D outcomes that share each pair's difficulty: 3D flips a few outcomes."""
    rng = np.random.default_rng(seed)
    pairs = np.repeat(np.arange(n_pairs), phases)
    group = np.tile(np.arange(phases), n_pairs)
    easy = np.repeat(rng.random(n_pairs) < 0.55, phases)
    nt2 = np.where(easy, rng.uniform(5, 30, len(pairs)), np.inf)
    flip = rng.random(len(pairs)) < 0.08
    reach3 = np.where(flip, ~easy, easy)
    nt3 = np.where(reach3, np.where(np.isfinite(nt2), nt2, 20.0)
                   + rng.normal(0, 1, len(pairs)), np.inf)
    return results(nt2, pairs, group), results(nt3, pairs, group)


def test_paired_difference_is_narrower_than_unpaired():
    r2, r3 = correlated_2d_3d()
    c = analysis.compare_2d_3d(r2, r3)
    lo, hi = c["success_3d_minus_2d_ci"]
    assert lo <= c["success_3d_minus_2d"] <= hi
    # the same difference with 2D and 3D resampled independently (scipy, unpaired; whole
    # pairs in each: per-pair success counts)
    s2 = np.bincount(r2.pair, weights=np.isfinite(r2.nav_time)) / 5
    s3 = np.bincount(r3.pair, weights=np.isfinite(r3.nav_time)) / 5
    un = sps.bootstrap((s3, s2), lambda a, b, axis=-1: a.mean(axis) - b.mean(axis),
                       paired=False, n_resamples=2000, method="percentile",
                       rng=np.random.default_rng(0)).confidence_interval
    assert (hi - lo) < 0.5 * (un.high - un.low)
    # each wake's own interval is much wider than that of their difference
    w2 = np.diff(c["success_2d_ci"])[0]
    assert (hi - lo) < 0.5 * w2


def test_compare_2d_3d_intervals_and_tests():
    r2, r3 = correlated_2d_3d()
    c = analysis.compare_2d_3d(r2, r3, period=4.7)
    both = np.isfinite(r2.nav_time) & np.isfinite(r3.nav_time)
    d = r2.nav_time[both] - r3.nav_time[both]
    assert c["delta_nt_median"] == pytest.approx(np.median(d))
    assert c["faster_2d_fraction"] == pytest.approx(np.mean(d < 0))
    assert c["classes"]["2D faster"] == np.sum(d < 0)
    assert c["nav_time_median_reached_3d_minus_2d"] == pytest.approx(
        np.median(r3.nav_time[np.isfinite(r3.nav_time)])
        - np.median(r2.nav_time[np.isfinite(r2.nav_time)]))
    for k in stats.COMPARE_KEYS:
        lo, hi = c[f"{k}_ci"]
        assert lo <= c[k] <= hi, k
    assert c["delta_nt_median_over_period_ci"] == pytest.approx(
        [v / 4.7 for v in c["delta_nt_median_ci"]])
    assert c["tests"]["mcnemar"]["discordant"] == (c["classes"]["2D fails"]
                                                   + c["classes"]["3D fails"])
    assert c["tests"]["wilcoxon"]["n"] == both.sum()
    assert c["bootstrap"]["pairs"] == 60 and c["bootstrap"]["resamples"] == stats.RESAMPLES
    json.dumps(c)  # summary.json takes it as it is
    text = "\n".join(stats.format_compare(c))
    assert "McNemar" in text and "Wilcoxon" in text and "sign test" in text


def test_intervals_are_deterministic_given_the_seed():
    r2, r3 = correlated_2d_3d()
    a = analysis.compare_2d_3d(r2, r3)
    assert analysis.compare_2d_3d(r2, r3) == a
    assert analysis.group_stats(r2) == analysis.group_stats(r2)
    p = np.repeat(np.arange(60), 5)
    other = stats.compare_intervals(r2.nav_time, r3.nav_time, p, seed=stats.SEED + 1)
    assert other["delta_nt_median_ci"] != a["delta_nt_median_ci"]
    assert other["delta_nt_median"] == a["delta_nt_median"]


def test_group_stats_and_format_summary_print_the_intervals():
    r2, _ = correlated_2d_3d()
    g = analysis.group_stats(r2)
    for k in stats.GROUP_KEYS:
        lo, hi = g[f"{k}_ci"]
        assert lo <= g[k] <= hi, k
    assert analysis.group_stats(r2, ci=False).keys().isdisjoint({"success_ci", "pairs"})
    text = analysis.format_summary(r2)
    first = text.splitlines()[0]
    lo, hi = g["success_ci"]
    assert f"reached {g['reached']}/300 = {100 * g['success']:.1f}% " \
           f"[{100 * lo:.1f}, {100 * hi:.1f}]" in first
    row = next(ln for ln in text.splitlines()[-6:] if ln.split()[0] == "all")
    assert row.split()[1] == "60" and f"{g['nav_time_median']:.2f}" in row
    # one phase group: 60 pairs of one row each; a group of one pair has no interval
    r1 = results([3.0, np.inf], [0, 0], [0, 1])
    assert analysis.group_stats(r1)["success_ci"] is None
    assert "[" not in analysis.format_summary(r1).splitlines()[0]


def test_reference_comparison_has_intervals_and_tests():
    r2, r3 = correlated_2d_3d()
    c = analysis.compare_to_reference(r2, r3)
    lo, hi = c["median_delta_nav_time_ci"]
    assert lo <= c["median_delta_nav_time"] <= hi
    assert c["tests"]["mcnemar"]["only_ref"] == c["only_ref"]
    assert c["tests"]["mcnemar"]["only_other"] == c["only_other"]


def test_summary_sets_a_run_against_its_limit():
    """The rows the limit puts in reach, how many the run reached, N_T / T* where both arrive
    and the arrivals before T*, over the finished rows only."""
    import dataclasses

    nav = [10.0, 12.0, np.inf, 9.0, np.inf, 5.0]
    r = results(nav, [0, 1, 2, 3, 4, 5], [0] * 6)
    status = r.status.copy()
    status[5] = 0  # still running: left out
    r = dataclasses.replace(r, status=status,
                            t_star=np.array([8.0, 12.0, 30.0, 10.0, np.inf, 1.0]),
                            attrs={"config": "[swimmer]\nmax_time = 20.0\n"})
    c = analysis.limit_against_run(r)
    # reachable within 20: rows 0, 1, 3 (row 2's T* = 30 is beyond, row 4 never)
    assert c["finished"] == 5 and c["reachable"] == 3 and c["reached_of_reachable"] == 3
    assert c["ratio_median"] == pytest.approx(1.0)  # ratios 1.25, 1.0, 0.9
    assert c["arrived_before_t_star"] == 1 and c["most_before_t_star"] == pytest.approx(1.0)
    assert "3 of the 5 finished rows reachable" in analysis.format_summary(r)
    assert analysis.limit_against_run(results(nav, list(range(6)), [0] * 6)) is None


def test_summary_takes_the_limit_of_another_run_on_the_same_problem(tmp_path, capsys):
    """`summary --limit-from` puts a run that solved no limit against another run's T*; it
    refuses, in one sentence and with exit 2, a file on other scenarios, wake or bounds, and
    leaves out rows the other run has not solved yet."""
    import dataclasses

    from taichinav.cli.main import main
    from taichinav.navigation.results import write_results

    cfg = "[swimmer]\nmax_time = 20.0\n[controller]\nbounds = [0.9, 0.2, 0.5]\n"
    attrs = {"config": cfg, "wake_sha256": "abc"}
    mpc = dataclasses.replace(results([10.0, 24.0, np.inf, 9.0], [0, 1, 2, 3], [0] * 4),
                              attrs=attrs)
    ttg = dataclasses.replace(results([8.0, 12.0, 15.0, np.inf], [0, 1, 2, 3], [0] * 4),
                              t_star=np.array([8.0, 11.0, 14.0, np.nan]), attrs=attrs)
    c = analysis.limit_against_run(analysis.with_limit_of(mpc, ttg))
    # row 3 has no T* yet; rows 0-2 reachable, the run reached rows 0 and 1
    assert c["finished"] == 3 and c["reachable"] == 3 and c["reached_of_reachable"] == 2
    assert c["ratio_median"] == pytest.approx((10 / 8 + 24 / 11) / 2)
    write_results(tmp_path / "mpc.h5", mpc)
    write_results(tmp_path / "ttg.h5", ttg)
    assert main(["summary", str(tmp_path / "mpc.h5"), "--limit-from",
                 str(tmp_path / "ttg.h5")]) == 0
    assert "3 of the 3 finished rows reachable in the time allowed, 2 of them reached" \
        in capsys.readouterr().out
    # --plot draws both runs against T*; a run with no T* of its own or given has none to draw
    png = tmp_path / "against.png"
    assert main(["summary", str(tmp_path / "mpc.h5"), "--limit-from", str(tmp_path / "ttg.h5"),
                 "--plot", str(png)]) == 0
    assert png.stat().st_size > 10_000
    assert main(["summary", str(tmp_path / "mpc.h5"), "--plot", str(tmp_path / "no.png")]) == 2
    assert "holds no T*" in capsys.readouterr().err and not (tmp_path / "no.png").exists()

    for other, says in (
            (dataclasses.replace(ttg, target=ttg.target + 1), "target differs"),
            (dataclasses.replace(ttg, attrs={**attrs, "wake_sha256": "def"}), "another wake"),
            (dataclasses.replace(ttg, attrs={**attrs, "config": cfg.replace("0.2", "0.3")}),
             "bounds"),
            (dataclasses.replace(ttg, t_star=None), "holds no T*")):
        write_results(tmp_path / "other.h5", other)
        assert main(["summary", str(tmp_path / "mpc.h5"), "--limit-from",
                     str(tmp_path / "other.h5")]) == 2
        err = capsys.readouterr().err
        assert says in err and err.count("\n") == 1
