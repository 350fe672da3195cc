"""Statistics of results (numpy only; never imports Taichi)."""

from __future__ import annotations

import numpy as np

from .results import REACHED, STATUS_NAMES, Results


def group_stats(res: Results, mask: np.ndarray | None = None) -> dict:
    """Success fraction and N_T / energy / path-length statistics of a set of rows."""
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
        "statuses": {STATUS_NAMES[k]: int((st == k).sum()) for k in STATUS_NAMES if (st == k).any()},
    }
    if nt.size:
        out.update(nav_time_median=float(np.median(nt)), nav_time_mean=float(nt.mean()),
                   nav_time_min=float(nt.min()), nav_time_max=float(nt.max()),
                   energy_mean=float(res.energy[mask][ok].mean()),
                   path_length_mean=float(res.path_length[mask][ok].mean()))
    return out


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
    lines.append(f"{a['n']} swimmers, {a['finished']} finished; reached {a['reached']} "
                 f"({100 * a['success']:.1f}%); " + ", ".join(f"{k}: {v}" for k, v in
                                                            a["statuses"].items()))
    hdr = (f"{'group':>5} {'n':>6} {'success':>8} {'N_T med':>8} {'N_T mean':>8} "
           f"{'N_T min':>8} {'N_T max':>8} {'energy':>8} {'path':>7}")
    lines.append(hdr)

    def row(name, g):
        if "nav_time_median" in g:
            return (f"{name:>5} {g['n']:>6} {100 * g['success']:>7.1f}% "
                    f"{g['nav_time_median']:>8.2f} {g['nav_time_mean']:>8.2f} "
                    f"{g['nav_time_min']:>8.2f} {g['nav_time_max']:>8.2f} "
                    f"{g['energy_mean']:>8.3f} {g['path_length_mean']:>7.2f}")
        return f"{name:>5} {g['n']:>6} {100 * g['success']:>7.1f}% {'-':>8}"

    for k, g in s["groups"].items():
        lines.append(row(str(k), g))
    lines.append(row("all", a))
    lines.append("N_T in D/U over reached swimmers; energy = mean integral of |u|^2 dt; "
                 "path in D")
    return "\n".join(lines)
