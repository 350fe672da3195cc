"""Statistics of results (numpy, and scipy through taichinav.analysis.stats; never imports
Taichi)."""

from __future__ import annotations

import numpy as np

from ..navigation.results import REACHED, STATUS_NAMES, Results
from . import stats


def group_stats(res: Results, mask: np.ndarray | None = None, ci: bool = True) -> dict:
    """Success fraction and N_T / energy / path-length statistics of a set of rows; with ci,
    95% intervals of the success fraction, median N_T and mean and median energy
    ("<key>_ci": [low, high] or None) from a bootstrap over their start/target pairs, each
    pair with all its phases (taichinav.analysis.stats), and "pairs", how many there are."""
    mask = np.ones(res.n, bool) if mask is None else mask
    st = res.status[mask]
    done = st != 0
    ok = st == REACHED
    nt = res.nav_time[mask][ok]
    out = {
        "n": int(mask.sum()),
        "finished": int(done.sum()),
        "reached": int(ok.sum()),
        "success": float(ok.sum() / max(done.sum(), 1)),
        "statuses": {STATUS_NAMES[k]: int((st == k).sum()) for k in STATUS_NAMES
                     if (st == k).any()},
    }
    if nt.size:
        out.update(nav_time_median=float(np.median(nt)), nav_time_mean=float(nt.mean()),
                   nav_time_min=float(nt.min()), nav_time_max=float(nt.max()),
                   energy_mean=float(res.energy[mask][ok].mean()),
                   energy_median=float(np.median(res.energy[mask][ok])),
                   path_length_mean=float(res.path_length[mask][ok].mean()))
    miss = done & ~ok
    if miss.any():
        # how close the swimmers that did not reach came: their final distance to the target,
        # and what they spent trying
        out.update(miss_distance_median=float(np.median(final_distance(res)[mask][miss])),
                   miss_energy_mean=float(res.energy[mask][miss].mean()),
                   miss_path_length_mean=float(res.path_length[mask][miss].mean()))
    if ci:
        out.update(stats.group_intervals(st, res.nav_time[mask], res.energy[mask],
                                         res.pair[mask]))
    return out


def min_image(sep: np.ndarray, span: float | None) -> np.ndarray:
    """Separations (..., dim) with z wrapped into [-span/2, span/2) along a periodic span
    (span None or 0: unchanged), as the kernels' field.separation does."""
    if span and sep.shape[-1] == 3:
        sep = sep.copy()
        sep[..., 2] -= np.floor(sep[..., 2] / span + 0.5) * span
    return sep


def final_distance(res: Results) -> np.ndarray:
    """(N,) distance (D) from each swimmer's final position to its target, with the
    minimum-image convention along a periodic span (results attr ``wake_span`` > 0)."""
    e = np.asarray(res.final_position, np.float64) - np.asarray(res.target, np.float64)
    e = min_image(e, float(res.attrs.get("wake_span", 0.0) or 0.0))
    return np.sqrt((e ** 2).sum(axis=1))


def summary(res: Results) -> dict:
    """{"all": stats, "groups": {g: stats}} for a results file."""
    groups = {int(g): group_stats(res, res.group == g) for g in np.unique(res.group)}
    return {"all": group_stats(res), "groups": groups}


def format_summary(res: Results, title: str = "") -> str:
    s = summary(res)
    lines = []
    if title:
        lines.append(title)
    a = s["all"]
    lines.append(f"{a['n']} swimmers, {a['finished']} finished; reached {a['reached']}/"
                 f"{a['finished']} = {100 * a['success']:.1f}% "
                 f"{stats.fmt_ci(a.get('success_ci'), 1, 100)}; "
                 + ", ".join(f"{k}: {v}" for k, v in a["statuses"].items()))
    hdr = (f"{'group':>5} {'n':>6} {'success':>8} {'N_T med':>8} {'N_T mean':>8} "
           f"{'N_T min':>8} {'N_T max':>8} {'energy':>8} {'path':>7} | {'miss':>6} "
           f"{'energy':>8} {'path':>7}")
    lines.append(hdr)

    def row(name, g):
        # a group none of whose swimmers has finished has no success fraction yet
        success = f"{100 * g['success']:>7.1f}%" if g["finished"] else f"{'-':>8}"
        if "nav_time_median" in g:
            r = (f"{name:>5} {g['n']:>6} {success} "
                 f"{g['nav_time_median']:>8.2f} {g['nav_time_mean']:>8.2f} "
                 f"{g['nav_time_min']:>8.2f} {g['nav_time_max']:>8.2f} "
                 f"{g['energy_mean']:>8.3f} {g['path_length_mean']:>7.2f}")
        else:
            r = f"{name:>5} {g['n']:>6} {success} " + " ".join(
                f"{'-':>{w}}" for w in (8, 8, 8, 8, 8, 7))
        if "miss_distance_median" in g:
            r += (f" | {g['miss_distance_median']:>6.2f} {g['miss_energy_mean']:>8.3f} "
                  f"{g['miss_path_length_mean']:>7.2f}")
        return r

    for k, g in s["groups"].items():
        lines.append(row(str(k), g))
    lines.append(row("all", a))
    lines.append("N_T in D/U, energy (mean integral of |u|^2 dt) and path (D) over reached "
                 "swimmers; after |: the others' median final distance to the target (D), "
                 "energy and path" + ("; success over the finished swimmers (the file is "
                                      "still being run)" if a["finished"] < a["n"] else ""))
    lines += _format_intervals(s)
    lines += _format_limit(res)
    return "\n".join(lines)


def controller_label(res: Results) -> str:
    """What steered a run, in the paper's terms, from its config."""
    import tomllib

    ct = tomllib.loads(res.attrs.get("config", "")).get("controller", {})
    kind = {"mppi": "MPPI", "gradient": "gradient MPC", "time_optimal": "time-optimal feedback",
            "none": "no control"}.get(ct.get("kind", "mppi"), ct.get("kind", "?"))
    if ct.get("kind", "mppi") in ("mppi", "gradient"):
        kind += (" + time to go" if ct.get("terminal") == "time_to_go"
                 else ", the paper's cost")
    return f"{kind} (H = {ct.get('horizon', '?')})" if "horizon" in ct else kind


def run_max_time(res: Results) -> float:
    """The time allowed of a run (swimmer.max_time of its config; 40 D/U without one)."""
    import tomllib

    return float(tomllib.loads(res.attrs.get("config", "")).get("swimmer", {})
                 .get("max_time", 40.0))


def limit_against_run(res: Results) -> dict | None:
    """The run against the time-optimal limit its controller solved (res.t_star; None when
    it solved none), over the finished rows that have a T*: how many the limit puts within
    the time allowed, how many of those the run reached, N_T / T* where both arrive, and the
    rows that arrived before T* (the limit is a lower bound up to its stated error)."""
    if res.t_star is None:
        return None
    from ..limit.tstar import nav_time_ratio, ratio_stats

    max_time = run_max_time(res)
    # finished rows with a solved limit (T* is NaN where none was solved, e.g. the rows of
    # a limit file still being run)
    done = (res.status != 0) & ~np.isnan(res.t_star)
    ts, nt = res.t_star[done], res.nav_time[done]
    reachable = np.isfinite(ts) & (ts <= max_time)
    reached = res.status[done] == 1
    early = reached & np.isfinite(ts) & (nt < ts)
    return {"finished": int(done.sum()), "reachable": int(reachable.sum()),
            "reached_of_reachable": int((reached & reachable).sum()),
            "arrived_before_t_star": int(early.sum()),
            "most_before_t_star": float((ts[early] - nt[early]).max()) if early.any() else 0.0,
            **ratio_stats(nav_time_ratio(res.status[done], nt, ts))}


def with_limit_of(res: Results, other: Results) -> Results:
    """res with the T* of another run on the same scenarios, wake, bounds, success radius
    and time allowed (the limit depends on nothing else): puts a run whose controller solved
    no limit, the paper's MPPI say, against the limit another run solved. ValueError names
    the first thing that differs."""
    import dataclasses
    import tomllib

    if other.t_star is None:
        raise ValueError("the limit file holds no T* (its controller solved no limit: "
                         "controller.terminal = 'time_to_go' or kind = 'time_optimal' do)")
    if res.start.shape != other.start.shape:
        raise ValueError(f"the limit file has {other.n} rows of dimension {other.dim}, the "
                         f"results {res.n} of dimension {res.dim}: not the same scenarios")
    for name in ("start", "target", "release_time"):
        if not np.allclose(getattr(res, name), getattr(other, name), atol=1e-5):
            raise ValueError(f"the limit file's {name} differs from the results': not the "
                             "same scenarios")
    sha = (res.attrs.get("wake_sha256"), other.attrs.get("wake_sha256"))
    if sha[0] != sha[1]:
        raise ValueError(f"the limit file was solved in another wake (sha256 {sha[1]}, the "
                         f"results' {sha[0]})")

    def limit_settings(r: Results) -> tuple:
        cfg = tomllib.loads(r.attrs.get("config", ""))
        sw, ct = cfg.get("swimmer", {}), cfg.get("controller", {})
        return (tuple(ct.get("bounds", ()))[:r.dim], sw.get("max_time"),
                sw.get("success_radius"))

    mine, theirs = limit_settings(res), limit_settings(other)
    for what, a, b in zip(("bounds", "max_time", "success_radius"), mine, theirs):
        if a != b:
            raise ValueError(f"the limit file's {what} is {b}, the results' {a}: its T* is "
                             "another problem's")
    return dataclasses.replace(res, t_star=np.asarray(other.t_star, np.float64).copy())


def _format_limit(res: Results) -> list[str]:
    c = limit_against_run(res)
    if c is None or not c["finished"]:
        return []
    line = (f"the time-optimal limit (T* of each row): {c['reachable']} of the "
            f"{c['finished']} finished rows reachable in the time allowed, "
            f"{c['reached_of_reachable']} of them reached "
            f"({100 * c['reached_of_reachable'] / max(c['reachable'], 1):.1f}%)")
    if "ratio_median" in c:
        q = c["ratio_quartiles"]
        line += f"; N_T / T* median {c['ratio_median']:.3f} (quartiles {q[0]:.3f}, {q[1]:.3f})"
    line += (f"; {c['arrived_before_t_star']} arrived before T*"
             + (f" (by at most {c['most_before_t_star']:.2f} D/U)"
                if c["arrived_before_t_star"] else ""))
    return [line]


def _format_intervals(s: dict) -> list[str]:
    """Each group's success, median N_T and mean and median energy with its 95% interval."""
    cols = (("success", 1, 100), ("nav_time_median", 2, 1), ("energy_mean", 2, 1),
            ("energy_median", 2, 1))

    def cell(g, k, digits, scale):
        v = f"{scale * g[k]:.{digits}f}" if k in g and (k != "success" or g["finished"]) \
            else "-"
        return f"{v + ' ' + stats.fmt_ci(g.get(k + '_ci'), digits, scale):>20}"

    a = s["all"]
    lines = [f"with {100 * stats.LEVEL:.0f}% intervals, a bootstrap over the start/target "
             f"pairs ({stats.RESAMPLES} resamples; in 'all' each pair with all its phases):"]
    if len(s["groups"]) > 1 and "pairs_one_outcome" in a:
        lines.append(f"({a['pairs_one_outcome']} of the {a['pairs']} pairs reach at all their "
                     "phases or at none)")
    lines += [
              f"{'group':>5} {'pairs':>6} {'success %':>20} {'N_T med':>20} "
              f"{'energy mean':>20} {'energy med':>20}"]
    for name, g in [*((str(k), g) for k, g in s["groups"].items()), ("all", a)]:
        lines.append(f"{name:>5} {g.get('pairs', 0):>6} "
                     + " ".join(cell(g, *c) for c in cols))
    return lines


# ---- 2D against 3D ----------------------------------------------------------------------
CLASSES = ("3D faster", "2D faster", "equal", "2D fails", "3D fails", "both fail")


def classify(nt_2d: np.ndarray, nt_3d: np.ndarray) -> np.ndarray:
    """The paper's pairwise classes of delta N_T = N_T(2D) - N_T(3D) (inf = not reached).

    "3D faster" (both reach, delta > 0), "2D faster" (both reach, delta < 0), "equal",
    "2D fails" (only 3D reaches), "3D fails" (only 2D reaches), "both fail".
    """
    a = np.asarray(nt_2d, np.float64)
    b = np.asarray(nt_3d, np.float64)
    ra, rb = np.isfinite(a), np.isfinite(b)
    out = np.full(a.shape, "both fail", dtype=object)
    both = ra & rb
    d = np.zeros_like(a)
    d[both] = a[both] - b[both]
    out[both & (d > 1e-9)] = "3D faster"
    out[both & (d < -1e-9)] = "2D faster"
    out[both & (np.abs(d) <= 1e-9)] = "equal"
    out[~ra & rb] = "2D fails"
    out[ra & ~rb] = "3D fails"
    return out


def pair_rows(res_2d: Results, res_3d: Results) -> tuple[np.ndarray, np.ndarray]:
    """Row indices (i2, i3) of the same (pair, phase) scenario in a 2D and a 3D results file."""
    key2 = {(int(p), int(g)): i for i, (p, g) in enumerate(zip(res_2d.pair, res_2d.group))}
    i2, i3 = [], []
    for j, (p, g) in enumerate(zip(res_3d.pair, res_3d.group)):
        i = key2.get((int(p), int(g)))
        if i is not None:
            i2.append(i)
            i3.append(j)
    return np.asarray(i2, int), np.asarray(i3, int)


def compare_2d_3d(res_2d: Results, res_3d: Results, period: float | None = None) -> dict:
    """Counts of each class and the paired statistics of matched scenarios, each with its 95%
    interval from a bootstrap that resamples the same start/target pairs in both wakes, and
    the paired tests (McNemar, Wilcoxon, sign): taichinav.analysis.stats.compare_intervals."""
    i2, i3 = pair_rows(res_2d, res_3d)
    n2, n3 = res_2d.nav_time[i2], res_3d.nav_time[i3]
    cls = classify(n2, n3)
    out = {"matched": int(len(i2)), "classes": {c: int(np.sum(cls == c)) for c in CLASSES}}
    out.update(stats.compare_intervals(n2, n3, res_2d.pair[i2], period=period))
    if period and out["delta_nt_median"] is not None:
        out["delta_nt_median_over_period"] = out["delta_nt_median"] / period
    return out


def reach_map(res: Results, shape: tuple[int, int], group: int = 0) -> np.ndarray:
    """N_T of a reach_grid run as an (nx, ny) map for one phase group (inf = unreachable)."""
    rows = np.flatnonzero(res.group == group)
    rows = rows[np.argsort(res.pair[rows])]
    nx, ny = shape
    if len(rows) != nx * ny:
        raise ValueError(f"group {group} has {len(rows)} rows, expected {nx * ny} for a "
                         f"{nx} x {ny} grid")
    return res.nav_time[rows].reshape(nx, ny)


def phase_robustness(maps_by_phase: dict[int, np.ndarray]) -> dict:
    """How a reachability map depends on the shedding phase at release.

    maps_by_phase : {phase group: (nx, ny) N_T map, inf = unreachable}, all of one wake.
    Returns {"phases_reached": (nx, ny) count of phases at which the node reaches,
    "n_phases", "all_phases": fraction of nodes reachable at every phase, "any_phase":
    fraction reachable at some phase, "per_phase": {group: reachable fraction}}.
    """
    groups = sorted(maps_by_phase)
    if not groups:
        raise ValueError("phase_robustness needs at least one phase map")
    stack = np.stack([np.isfinite(maps_by_phase[g]) for g in groups])
    count = stack.sum(axis=0)
    return {"phases_reached": count, "n_phases": len(groups),
            "all_phases": float((count == len(groups)).mean()),
            "any_phase": float((count > 0).mean()),
            "per_phase": {int(g): float(stack[i].mean()) for i, g in enumerate(groups)}}


def compare_reach(map_2d: np.ndarray, map_3d: np.ndarray, error_2d=None,
                  error_3d=None) -> dict:
    """The 3D-minus-2D comparison of two reachability maps of one grid and phase.

    Returns fractions of grid nodes reachable only in 3D / only in 2D / in both, and where both
    reach: the fraction at which 3D is faster and the median of N_T(3D) - N_T(2D) (D/U). With
    the maps' measured errors (maps of T*: D/U per node, inf where unknown) also the fractions
    of those nodes at which 3D, or 2D, is faster beyond both errors (the intervals T* +- error
    do not overlap; the rest are undecided).

    The sign is the issue's "3D-minus-2D difference" map (negative: 3D faster), the opposite of
    the crossing study's delta N_T = N_T(2D) - N_T(3D); the key names it to keep them apart."""
    a, b = np.isfinite(map_2d), np.isfinite(map_3d)
    both = a & b
    out = {"only_3d": float((b & ~a).mean()), "only_2d": float((a & ~b).mean()),
           "both": float(both.mean())}
    if both.any():
        d = map_3d[both] - map_2d[both]
        out.update(faster_3d=float((d < 0).mean()), median_nt_3d_minus_2d=float(np.median(d)))
        if error_2d is not None and error_3d is not None:
            e2, e3 = (np.nan_to_num(np.asarray(e, float)[both], nan=np.inf)
                      for e in (error_2d, error_3d))
            t2, t3 = map_2d[both], map_3d[both]
            out.update(faster_3d_beyond_errors=float((t3 + e3 < t2 - e2).mean()),
                       faster_2d_beyond_errors=float((t2 + e2 < t3 - e3).mean()))
    return out


def compare_to_reference(ref: Results, other: Results) -> dict:
    """The same scenarios under a reference and another setting, row by row: how many reach
    in each, how many only in one, and N_T / energy where both reach (other minus ref); with
    95% intervals of the success difference and the median delta N_T (resampling pairs) and
    the paired tests (taichinav.analysis.stats.reference_intervals)."""
    if ref.n != other.n or not np.allclose(ref.start, other.start):
        raise ValueError("compare_to_reference needs the same scenarios in both results")
    a, b = ref.status == REACHED, other.status == REACHED
    both = a & b
    out = {"reached_ref": int(a.sum()), "reached": int(b.sum()),
           "only_ref": int((a & ~b).sum()), "only_other": int((b & ~a).sum()),
           "both": int(both.sum())}
    if both.any():
        d_nt = other.nav_time[both] - ref.nav_time[both]
        out.update(median_delta_nav_time=float(np.median(d_nt)),
                   median_nav_time_ratio=float(np.median(other.nav_time[both])
                                               / np.median(ref.nav_time[both])),
                   median_delta_energy=float(np.median(other.energy[both] - ref.energy[both])))
    out.update(stats.reference_intervals(ref.nav_time, other.nav_time, ref.pair))
    return out
