"""Uncertainty of the results' statistics: bootstrap intervals over start/target pairs and
paired tests of 2D against 3D (host code: numpy and scipy.stats, never Taichi).

What is resampled: the start/target pairs (a results file's ``pair`` column), with
replacement, each drawn pair bringing all its rows, i.e. all its shedding phases (the ``group``
column) together; where two runs are compared (2D against 3D) the same drawn pairs are used in
both. The phases of one pair share a start and a target and are not independent, so
resampling rows one by one would understate the uncertainty.

Intervals are percentile intervals (95%, 2000 resamples, a fixed seed: the same data gives the
same interval) from ``scipy.stats.bootstrap``, which draws the pair indices; the statistics
weigh each row by how often its pair was drawn, vectorised over the resamples. The paired tests
(McNemar's exact test on who reaches, Wilcoxon's signed-rank test and the sign test on
delta N_T where both reach) are scipy.stats' and treat each matched scenario as one unit.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import stats as sps

RESAMPLES = 2000
SEED = 18
LEVEL = 0.95
# resamples x rows handled by one vectorised call of a statistic (bounds the memory)
_CELLS = 2_000_000
_TIE = 1e-9  # |delta N_T| at or below this is a tie ("equal"), as analysis.classify


def bootstrap(pairs: np.ndarray, statistic, n_resamples: int = RESAMPLES, seed: int = SEED,
              level: float = LEVEL) -> tuple[np.ndarray, np.ndarray]:
    """Percentile intervals of ``statistic`` under resampling of whole pairs.

    pairs : (R,) the pair of each row; the rows of a pair are drawn together.
    statistic : f(c) -> (k, b) array, with c the (b, P) number of times each of the P pairs
        (np.unique(pairs), in that order) is drawn in each of b resamples; a row weighs as
        much as its pair, c[:, inverse] (c = ones((1, P)) gives the statistic of the data).
    Returns (intervals (k, 2) [low, high], distribution (k, n_resamples)). A statistic
    undefined (NaN) in a resample is left out of its interval; one undefined in more than
    1 - level of the resamples, or with fewer than two pairs, gets NaN bounds.
    """
    n_pairs = len(np.unique(np.asarray(pairs)))
    k = np.atleast_2d(statistic(np.ones((1, n_pairs), np.int64))).shape[0]
    if n_pairs < 2:
        return np.full((k, 2), np.nan), np.full((k, n_resamples), np.nan)

    def stat(idx, axis=-1):
        idx = np.atleast_2d(np.asarray(idx))  # (b, n_pairs) indices of the drawn pairs
        b = idx.shape[0]
        counts = np.bincount((idx + n_pairs * np.arange(b)[:, None]).ravel(),
                             minlength=b * n_pairs).reshape(b, n_pairs)
        return np.atleast_2d(statistic(counts.astype(np.int32)))

    batch = int(max(1, min(n_resamples, _CELLS // max(len(pairs), n_pairs))))
    with warnings.catch_warnings():  # a constant statistic: its interval is that constant
        warnings.simplefilter("ignore", sps.DegenerateDataWarning)
        res = sps.bootstrap((np.arange(n_pairs),), stat, n_resamples=n_resamples,
                            batch=batch, vectorized=True, method="percentile",
                            confidence_level=level, rng=np.random.default_rng(seed))
    dist = np.asarray(res.bootstrap_distribution, np.float64).reshape(k, n_resamples)
    return percentile_interval(dist, level), dist


class PairIndex:
    """The pairs of a set of rows: ``inverse`` maps each row to its pair (0..P-1, the order
    of ``bootstrap``'s counts); ``sums(x)`` adds a row quantity up per pair."""

    def __init__(self, pairs: np.ndarray):
        self.pairs, self.inverse = np.unique(np.asarray(pairs), return_inverse=True)
        self.n = len(self.pairs)

    def sums(self, x: np.ndarray) -> np.ndarray:
        return np.bincount(self.inverse, weights=np.asarray(x, np.float64), minlength=self.n)


def percentile_interval(dist: np.ndarray, level: float = LEVEL) -> np.ndarray:
    """(k, 2) percentile intervals of a (k, B) bootstrap distribution, over the resamples
    where the statistic is defined (NaN bounds where more than 1 - level are not)."""
    dist = np.atleast_2d(dist)
    alpha = 100 * (1 - level) / 2
    out = np.full((dist.shape[0], 2), np.nan)
    ok = np.isfinite(dist).mean(axis=1) >= level
    if ok.any():
        out[ok] = np.nanpercentile(dist[ok], [alpha, 100 - alpha], axis=1).T
    return out


def weighted_median(values: np.ndarray, w: np.ndarray, presorted: bool = False) -> np.ndarray:
    """(b,) median of ``values`` (n,) with each of b rows of integer weights w (b, n): the
    np.median of the sample that repeats values[i] w[k, i] times; NaN where w[k] sums to 0.
    presorted: the values are in ascending order already (saves a sort and a gather)."""
    v = np.asarray(values, np.float64)
    w = np.atleast_2d(w)
    b, n = w.shape
    if n == 0:
        return np.full(b, np.nan)
    if not presorted:
        order = np.argsort(v, kind="stable")
        v, w = v[order], w[:, order]
    c = np.cumsum(w, axis=1, dtype=np.int64)
    total = c[:, -1].copy()
    # the element at 0-based position j of the sorted sample is the first i with c[i] > j;
    # rows are searched at once by lifting row k by k * (max total + 1)
    lift = (np.arange(b) * (total.max() + 1))[:, None]
    c += lift
    flat = c.ravel()

    def at(j):
        i = np.searchsorted(flat, j + lift[:, 0], side="right") - np.arange(b) * n
        return v[np.clip(i, 0, n - 1)]

    med = 0.5 * (at((total - 1) // 2) + at(total // 2))
    med[total <= 0] = np.nan
    return med


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1), np.nan)


def _sorted(values: np.ndarray, pair_of: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(values, kind="stable")
    return np.asarray(values, np.float64)[order], pair_of[order]


def _ci(iv) -> list | None:
    """An interval for JSON: [low, high], or None where it is undefined."""
    return None if not np.all(np.isfinite(iv)) else [float(iv[0]), float(iv[1])]


def success_contrast(statuses, pairs: np.ndarray, combine) -> tuple[float | None,
                                                                    list | None]:
    """A contrast of the success fractions of several runs of the same scenarios (a horizon
    or bounds sweep) and its 95% interval, every run resampled with the same drawn pairs.

    statuses : list of (R,) status arrays, row i the same scenario in every run
    combine : f(list of (b,) success fractions) -> (b,), e.g. lambda s: s[1] - s[0]
    Returns (value, [low, high] or None)."""
    idx = PairIndex(pairs)
    n = idx.sums(np.ones(len(pairs)))
    reached = [idx.sums(np.asarray(st) == 1) for st in statuses]
    if n.sum() == 0:
        return None, None

    def stat(c):
        return np.asarray(combine([(c @ r) / (c @ n) for r in reached]))[None, :]

    value = float(stat(np.ones((1, idx.n)))[0, 0])
    iv, _ = bootstrap(pairs, stat)
    return value, _ci(iv[0])


# ---- one run --------------------------------------------------------------------------------
GROUP_KEYS = ("success", "nav_time_median", "energy_mean", "energy_median")


def group_intervals(status: np.ndarray, nav_time: np.ndarray, energy: np.ndarray,
                    pairs: np.ndarray, **kw) -> dict:
    """95% intervals of a set of rows' success fraction (reached / finished), median N_T and
    mean and median energy of the reached: {"<key>_ci": [low, high] or None, "pairs": number
    of start/target pairs resampled, "pairs_one_outcome": how many of them reached at all of
    their finished rows or at none}."""
    status = np.asarray(status)
    reached = status == 1
    px = PairIndex(pairs)
    n_reached, n_finished = px.sums(reached), px.sums(status != 0)
    e_sum = px.sums(np.where(reached, energy, 0.0))
    nt, p_nt = _sorted(np.asarray(nav_time)[reached], px.inverse[reached])
    en, p_en = _sorted(np.asarray(energy)[reached], px.inverse[reached])

    def statistic(c):
        return np.stack([_ratio(c @ n_reached, c @ n_finished),
                         weighted_median(nt, c[:, p_nt], presorted=True),
                         _ratio(c @ e_sum, c @ n_reached),
                         weighted_median(en, c[:, p_en], presorted=True)])

    iv, _ = bootstrap(pairs, statistic, **kw)
    out = {f"{k}_ci": _ci(iv[i]) for i, k in enumerate(GROUP_KEYS)}
    # pairs whose finished rows (phases) all reached or all did not: the more there are, the
    # less the phases add to what the pairs alone say
    out["pairs"] = px.n
    out["pairs_one_outcome"] = int(np.sum((n_finished > 0) & ((n_reached == 0)
                                                              | (n_reached == n_finished))))
    return out


# ---- 2D against 3D --------------------------------------------------------------------------
COMPARE_KEYS = ("success_2d", "success_3d", "success_3d_minus_2d", "delta_nt_median",
                "delta_nt_mean", "faster_2d_fraction", "nav_time_median_2d",
                "nav_time_median_3d", "nav_time_median_reached_2d",
                "nav_time_median_reached_3d", "nav_time_median_reached_3d_minus_2d")


def compare_intervals(nt_2d: np.ndarray, nt_3d: np.ndarray, pairs: np.ndarray,
                      period: float | None = None, **kw) -> dict:
    """Paired statistics of matched scenarios (row i of nt_2d and nt_3d: the same pair and
    phase; inf = not reached), each with its 95% interval from resampling the same pairs in
    both wakes, and the paired tests.

    delta N_T = N_T(2D) - N_T(3D) where both reach (positive: 3D faster);
    faster_2d_fraction: of the scenarios both reach, the fraction where 2D is faster;
    nav_time_median_2d / _3d: medians over the scenarios both reach; ..._reached_...: each
    wake's median over its own reached scenarios. Returns {key: value, "<key>_ci": [low, high]
    or None, ..., "tests": paired_tests(...), "bootstrap": {...}}.
    """
    a = np.asarray(nt_2d, np.float64)
    b = np.asarray(nt_3d, np.float64)
    r2, r3 = np.isfinite(a), np.isfinite(b)
    both = r2 & r3
    d = np.zeros(len(a))
    d[both] = a[both] - b[both]
    px = PairIndex(pairs)
    rows, s2, s3 = px.sums(np.ones(len(a))), px.sums(r2), px.sums(r3)
    s_both, s_d, s_f2 = px.sums(both), px.sums(d), px.sums(both & (d < -_TIE))
    # each median's values in ascending order with the pair of each value
    meds = [_sorted(x[m], px.inverse[m]) for x, m in
            ((d, both), (a, both), (b, both), (a, r2), (b, r3))]

    def statistic(c):
        n = c @ rows
        md, m2b, m3b, m2, m3 = (weighted_median(v, c[:, p], presorted=True) for v, p in meds)
        return np.stack([_ratio(c @ s2, n), _ratio(c @ s3, n), _ratio(c @ (s3 - s2), n),
                         md, _ratio(c @ s_d, c @ s_both), _ratio(c @ s_f2, c @ s_both),
                         m2b, m3b, m2, m3, m3 - m2])

    point = statistic(np.ones((1, px.n), np.int64))[:, 0]
    iv, _ = bootstrap(pairs, statistic, **kw)
    out = {}
    for i, k in enumerate(COMPARE_KEYS):
        out[k] = float(point[i]) if np.isfinite(point[i]) else None
        out[f"{k}_ci"] = _ci(iv[i])
    if period:
        j = COMPARE_KEYS.index("delta_nt_median")
        out["delta_nt_median_over_period_ci"] = _ci(iv[j] / period)
    out["tests"] = paired_tests(a, b)
    out["bootstrap"] = bootstrap_info(pairs, **kw)
    return out


def bootstrap_info(pairs, n_resamples: int = RESAMPLES, seed: int = SEED,
                   level: float = LEVEL) -> dict:
    return {"resampled": "start/target pairs, all phases of a pair together",
            "pairs": int(len(np.unique(pairs))), "resamples": n_resamples, "seed": seed,
            "level": level, "method": "percentile"}


def mcnemar(only_a: int, only_b: int) -> float:
    """McNemar's exact test: two-sided p-value that the discordant outcomes (only a reaches /
    only b reaches) are equally likely, the binomial test on the discordant count."""
    n = int(only_a) + int(only_b)
    return 1.0 if n == 0 else float(sps.binomtest(int(only_a), n, 0.5).pvalue)


def paired_tests(nt_2d: np.ndarray, nt_3d: np.ndarray, names=("2d", "3d")) -> dict:
    """McNemar's exact test on who reaches, and where both reach Wilcoxon's signed-rank test
    and the sign test on delta N_T = N_T(2D) - N_T(3D) (ties left out), with their sample
    sizes. Each matched scenario is one unit (the phases of a pair are not independent, so
    read the p-values as optimistic; the bootstrap intervals resample whole pairs).
    names: the two runs' names in the keys (only_<name>, faster_<name>)."""
    a = np.asarray(nt_2d, np.float64)
    b = np.asarray(nt_3d, np.float64)
    na, nb = names
    ra, rb = np.isfinite(a), np.isfinite(b)
    only_a, only_b = int((ra & ~rb).sum()), int((rb & ~ra).sum())
    out = {"n": int(len(a)),
           "mcnemar": {f"only_{na}": only_a, f"only_{nb}": only_b,
                       "discordant": only_a + only_b, "p": mcnemar(only_a, only_b)}}
    d = a[ra & rb] - b[ra & rb]
    nz = d[np.abs(d) > _TIE]
    fa, fb = int((nz < 0).sum()), int((nz > 0).sum())
    out["sign"] = {"n": int(nz.size), f"faster_{na}": fa, f"faster_{nb}": fb,
                   "p": float(sps.binomtest(fa, fa + fb, 0.5).pvalue) if nz.size else None}
    w = {"n": int(d.size), "nonzero": int(nz.size), "statistic": None, "p": None}
    if nz.size:
        t = sps.wilcoxon(nz)
        w.update(statistic=float(t.statistic), p=float(t.pvalue))
    out["wilcoxon"] = w
    return out


def reference_intervals(nt_ref: np.ndarray, nt_other: np.ndarray, pairs: np.ndarray,
                        **kw) -> dict:
    """The same scenarios under a reference and another setting (controllers, forecasts):
    95% intervals of the success difference (other minus ref, a fraction) and of the median
    delta N_T = N_T(other) - N_T(ref) where both reach, resampling pairs, and the paired
    tests (names "ref" and "other")."""
    a = np.asarray(nt_ref, np.float64)
    b = np.asarray(nt_other, np.float64)
    ra, rb = np.isfinite(a), np.isfinite(b)
    both = ra & rb
    px = PairIndex(pairs)
    rows, diff = px.sums(np.ones(len(a))), px.sums(rb.astype(float) - ra)
    d, pd = _sorted(b[both] - a[both], px.inverse[both])

    def statistic(c):
        return np.stack([_ratio(c @ diff, c @ rows),
                         weighted_median(d, c[:, pd], presorted=True)])

    iv, _ = bootstrap(pairs, statistic, **kw)
    return {"success_other_minus_ref": float((rb.astype(float) - ra).mean()) if len(a)
            else None, "success_other_minus_ref_ci": _ci(iv[0]),
            "median_delta_nav_time_ci": _ci(iv[1]),
            "tests": paired_tests(a, b, names=("ref", "other")),
            "bootstrap": bootstrap_info(pairs, **kw)}


# ---- text -----------------------------------------------------------------------------------
def fmt_ci(ci, digits: int = 2, scale: float = 1.0) -> str:
    return "-" if ci is None else f"[{scale * ci[0]:.{digits}f}, {scale * ci[1]:.{digits}f}]"


def _p(p) -> str:
    return "-" if p is None else (f"{p:.2g}" if p >= 1e-4 else f"{p:.1e}")


def format_compare(c: dict) -> list[str]:
    """The 2D-against-3D block of a crossing study as lines of text."""
    if not c.get("matched"):
        return ["2D against 3D: no matched scenarios"]
    t, bs = c.get("tests", {}), c.get("bootstrap", {})
    mc, sg, wx = t.get("mcnemar", {}), t.get("sign", {}), t.get("wilcoxon", {})

    def v(k, digits=2, scale=1.0, unit=""):
        x = c.get(k)
        return ("-" if x is None else f"{scale * x:.{digits}f}{unit}") + " " + fmt_ci(
            c.get(f"{k}_ci"), digits, scale)

    lines = [f"2D against 3D, {c['matched']} matched scenarios ({bs.get('pairs', '?')} pairs; "
             f"{100 * bs.get('level', LEVEL):.0f}% intervals, bootstrap over pairs):",
             f"  success 2D {v('success_2d', 1, 100, '%')}, 3D {v('success_3d', 1, 100, '%')}, "
             f"3D minus 2D {v('success_3d_minus_2d', 1, 100, ' points')}; McNemar: only 2D "
             f"{mc.get('only_2d')}, only 3D {mc.get('only_3d')}, p = {_p(mc.get('p'))}",
             f"  median N_T of the reached: 2D {v('nav_time_median_reached_2d')}, 3D "
             f"{v('nav_time_median_reached_3d')}, 3D minus 2D "
             f"{v('nav_time_median_reached_3d_minus_2d')} D/U"]
    if c.get("delta_nt_median") is not None:
        tp = (f" = {v('delta_nt_median_over_period')} T_p"
              if c.get("delta_nt_median_over_period") is not None else "")
        lines.append(f"  where both reach (n = {wx.get('n')}): median delta N_T = N_T(2D) - "
                     f"N_T(3D) {v('delta_nt_median')} D/U{tp} (Wilcoxon p = "
                     f"{_p(wx.get('p'))}, {wx.get('nonzero')} non-zero), mean "
                     f"{v('delta_nt_mean')}")
        lines.append(f"  2D faster in {v('faster_2d_fraction', 1, 100, '%')} of them (sign "
                     f"test {sg.get('faster_2d')} against {sg.get('faster_3d')}, p = "
                     f"{_p(sg.get('p'))})")
    return lines
