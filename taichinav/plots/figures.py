"""Figures of the studies (matplotlib; numpy only, never Taichi).

Every figure is drawn from results files and wake files: lengths in D, times in D/U.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..analysis.metrics import CLASSES, classify, pair_rows  # noqa: E402
from ..navigation.results import Results  # noqa: E402
from ..wake.file import read_slice  # noqa: E402

COLORS = {2: "tab:orange", 3: "tab:blue"}
CLASS_COLORS = {"3D faster": "tab:blue", "2D fails": "black", "2D faster": "tab:red",
                "equal": "tab:gray", "3D fails": "tab:purple", "both fail": "tab:brown"}


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)
    return path


def vorticity(x, y, u, v) -> np.ndarray:
    """omega_z = dv/dx - du/dy on a uniform grid, (nx, ny), U/D."""
    return np.gradient(v, x, axis=0) - np.gradient(u, y, axis=1)


def draw_vorticity(ax, wake_path, time, z=None, vmax=3.0, absolute=True):
    x, y, u, v, ts = read_slice(wake_path, time, z)
    w = vorticity(x, y, u, v)
    img = np.abs(w) if absolute else w
    im = ax.pcolormesh(x, y, img.T, cmap="Greys" if absolute else "RdBu_r",
                       vmin=0 if absolute else -vmax, vmax=vmax, shading="auto",
                       rasterized=True)
    ax.add_patch(plt.Circle((0, 0), 0.5, color="0.6", zorder=3))
    ax.set_aspect("equal")
    ax.set_xlabel("x / D")
    ax.set_ylabel("y / D")
    return im, ts


def nav_time_distribution(results: dict, path, period: float | dict | None = None,
                          max_time: float | None = None, intervals: dict | None = None) -> Path:
    """The paper's Fig. 1b: probability of N_T in 2D and 3D, with an 'unreachable' bin.

    period : the shedding period T_p, one for all wakes or {dim: T_p} (each wake has its own).
    intervals : {dim: analysis.group_stats(...)}: the legend then gives the 95% intervals of
        the success fraction and the median N_T (over the start/target pairs)."""
    fig, ax = plt.subplots(figsize=(6, 3.6))
    finite = [r.nav_time[np.isfinite(r.nav_time)] for r in results.values()]
    hi = max([f.max() for f in finite if f.size] + [1.0])
    bins = np.linspace(0, hi * 1.02, 21)
    width = bins[1] - bins[0]
    for k, (dim, r) in enumerate(sorted(results.items())):
        nt = r.nav_time
        ok = np.isfinite(nt)
        h, _ = np.histogram(nt[ok], bins=bins)
        p = h / max(len(nt), 1)
        st = (intervals or {}).get(dim, {})
        ax.step(bins[:-1], p, where="post", color=COLORS.get(dim), lw=2,
                label=f"{dim}D: {100 * ok.mean():.0f}%{_ci(st.get('success_ci'), 100, 0)} "
                      f"reached, median N_T "
                      f"{np.median(nt[ok]) if ok.any() else np.nan:.1f}"
                      f"{_ci(st.get('nav_time_median_ci'), 1, 1)}")
        ax.bar(bins[-1] + width * (1 + 1.2 * k), 1 - ok.mean(), width=width,
               color=COLORS.get(dim), alpha=0.8)
    ax.axvline(bins[-1] + 0.5 * width, color="0.5", lw=0.5)
    ticks = [t for t in ax.get_xticks() if 0 <= t <= bins[-1]]
    ax.set_xticks(ticks + [bins[-1] + width * (1 + 0.6 * (len(results) - 1))])
    ax.set_xticklabels([f"{t:g}" for t in ticks] + ["not\nreached"])
    ax.set_xlabel("navigation time N_T (D/U)")
    ax.set_ylabel("fraction of scenarios")
    if period:
        periods = period if isinstance(period, dict) else {d: period for d in results}
        tp = ", ".join(f"{periods[d]:.2f} ({d}D)" for d in sorted(results) if periods.get(d))
        ax.set_title(f"wake crossing, {len(next(iter(results.values())).nav_time)} swimmers "
                     f"per wake (T_p = {tp} D/U)", fontsize=9)
    ax.legend(fontsize=8, loc="upper center")
    return _save(fig, path)


def class_trajectories(res_2d: Results, res_3d: Results, wake_2d, wake_3d, path,
                       per_class: int = 4) -> Path:
    """The paper's Fig. 2: xy trajectories of each delta-N_T class over |omega_z|,
    3D (top row) and 2D (bottom row)."""
    i2, i3 = pair_rows(res_2d, res_3d)
    cls = classify(res_2d.nav_time[i2], res_3d.nav_time[i3])
    shown = ["3D faster", "2D fails", "2D faster"]
    # rows sized to the panels' equal aspect (14 x 8 D), so they do not float apart
    fig, axes = plt.subplots(2, 3, figsize=(13, 5.0), sharex=True, sharey=True)
    for c, name in enumerate(shown):
        sel = np.flatnonzero(cls == name)
        if name == "3D faster" and sel.size:
            d = res_2d.nav_time[i2[sel]] - res_3d.nav_time[i3[sel]]
            sel = sel[np.argsort(-d)]
        sel = sel[:per_class]
        for row, (res, idx, wake, dim) in enumerate(((res_3d, i3, wake_3d, 3),
                                                     (res_2d, i2, wake_2d, 2))):
            ax = axes[row, c]
            t0 = float(res.release_time[idx[sel[0]]]) if sel.size else 0.0
            z = float(res.start[idx[sel[0]], 2]) if (sel.size and dim == 3) else None
            im, ts = draw_vorticity(ax, wake, t0, z=z)
            for s in sel:
                j = idx[s]
                tr = res.trajectory[j]
                ok = np.isfinite(tr[:, 0])
                reached = np.isfinite(res.nav_time[j])
                color = ("tab:blue" if name == "2D fails" else CLASS_COLORS[name]) if reached \
                    else "black"
                ax.plot(tr[ok, 0], tr[ok, 1], color=color, lw=1.2)
                ax.plot(*res.start[j, :2], "o", color="k", ms=4)
                ax.plot(*res.target[j, :2], "o", mfc="none", mec="k", ms=6)
            ax.set_title(f"{name} ({np.sum(cls == name)} of {len(cls)}) - {dim}D",
                         fontsize=9)
            ax.set_xlim(-2, 12)
            ax.set_ylim(-4, 4)
    fig.colorbar(im, ax=axes, shrink=0.8, label="|omega_z| D/U at release")
    return _save(fig, path)


def case_study(runs: dict, path, snapshots=(5.0, 10.0, 17.5, 25.0)) -> Path:
    """The paper's Fig. 3: one start/target pair in each wake; full trajectory over
    |omega_z| at release, then the swimmer at several times since release."""
    dims = sorted(runs)
    ncol = 1 + len(snapshots)
    fig, axes = plt.subplots(len(dims), ncol, figsize=(3.2 * ncol, 2.0 * len(dims) + 0.3),
                             squeeze=False, layout="constrained")
    for r, dim in enumerate(dims):
        res, wake = runs[dim]
        tr = res.trajectory[0]
        ok = np.isfinite(tr[:, 0])
        z = float(res.start[0, 2]) if dim == 3 else None
        for c, tsnap in enumerate((0.0, *snapshots)):
            ax = axes[r, c]
            im, _ = draw_vorticity(ax, wake, float(res.release_time[0]) + tsnap, z=z)
            if c:
                ax.set_ylabel("")
            upto = ok & (sample_times(res, 0) <= tsnap + 1e-9) if c else ok
            ax.plot(tr[upto, 0], tr[upto, 1], color=COLORS[dim], lw=1.5)
            if c and upto.any():
                last = np.flatnonzero(upto)[-1]
                ax.plot(tr[last, 0], tr[last, 1], "o", color="k", ms=4)
            ax.plot(*res.start[0, :2], "o", color="k", ms=5)
            ax.plot(*res.target[0, :2], "o", mfc="none", mec="k", ms=7)
            nt = res.nav_time[0]
            ax.set_title(f"{dim}D, " + (f"N_T = {nt:.2f}" if c == 0 and np.isfinite(nt)
                                        else ("not reached" if c == 0 else
                                              f"t = {tsnap:g}")), fontsize=9)
            ax.set_xlim(-1, 12)
            ax.set_ylim(-4, 3)
    fig.colorbar(im, ax=axes, shrink=0.8, pad=0.01,
                 label="|omega_z| D/U (3D: at the start's z)")
    return _save(fig, path)


def _ci(ci, scale: float = 1.0, digits: int = 2) -> str:
    """' [low, high]' of a 95% interval for a label ('' when there is none)."""
    if ci is None or ci[0] is None:
        return ""
    return f" [{scale * ci[0]:.{digits}f}, {scale * ci[1]:.{digits}f}]"


def _yerr(y, ci):
    """errorbar's yerr from [low, high] intervals per point (None: no bar there)."""
    y = np.asarray(y, float)
    if ci is None:
        return None
    lo = np.array([c[0] if c is not None and c[0] is not None else v for c, v in zip(ci, y)])
    hi = np.array([c[1] if c is not None and c[1] is not None else v for c, v in zip(ci, y)])
    return np.vstack([np.clip(y - lo, 0, None), np.clip(hi - y, 0, None)])


def sweep(xs, series: dict, path, xlabel: str, claim: float | None = None,
          claim_label: str = "") -> Path:
    """Success fraction and median N_T against a swept parameter, one line per series;
    a series may carry its own x values as (xs, success, median) and then its 95% intervals
    as (xs, success, median, {"success_ci": [...], "median_nt_ci": [...]}), drawn as
    error bars."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
    for name, values in series.items():
        ci = values[3] if len(values) == 4 else {}
        x, succ, med = values[:3] if len(values) >= 3 else (xs, *values)
        # the wakes keep their colours from figure to figure ("2D", or "<variant>, 2D")
        color = {"2D": COLORS[2], "3D": COLORS[3]}.get(name.split(", ")[-1])
        style = "o-"
        if ", " in name:  # variants of one wake: one line style each, in order
            k = [n for n in series if n.endswith(name.split(", ")[-1])].index(name)
            style = ["o-", "s--", "^:", "v-."][k % 4]
        a1.errorbar(x, succ, yerr=_yerr(succ, ci.get("success_ci")), fmt=style, label=name,
                    color=color, capsize=2, elinewidth=0.8)
        a2.errorbar(x, med, yerr=_yerr(med, ci.get("median_nt_ci")), fmt=style, label=name,
                    color=color, capsize=2, elinewidth=0.8)
    if any(len(v) == 4 for v in series.values()):
        a1.set_title("error bars: 95% intervals over the start/target pairs", fontsize=8)
    a1.set_ylabel("success fraction")
    a1.set_ylim(-0.02, 1.02)
    a2.set_ylabel("median N_T of reached (D/U)")
    for a in (a1, a2):
        a.set_xlabel(xlabel)
        a.grid(alpha=0.3)
        if claim is not None:
            a.axvline(claim, color="0.4", ls="--", lw=1, label=claim_label)
    a1.legend(fontsize=8)
    return _save(fig, path)


def bounds_map(eta_x, eta_y, success: np.ndarray, median: np.ndarray, path,
               title: str = "", success_ci=None, median_ci=None) -> Path:
    """Success and median N_T over the (eta_1, eta_2) actuation-bound grid; with the
    [i][j] grids of their 95% intervals, each cell also gives its interval."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), layout="constrained")
    for ax, data, lab, cmap, cis in ((axes[0], success, "success fraction", "viridis",
                                      success_ci),
                                     (axes[1], median, "median N_T (D/U)", "magma", median_ci)):
        im = ax.pcolormesh(eta_y, eta_x, data, cmap=cmap, shading="nearest")
        fig.colorbar(im, ax=ax, label=lab)
        ax.set_xlabel("eta_2 (transverse bound, U)")
        ax.set_ylabel("eta_1 (streamwise bound, U)")
        ax.set_xticks(eta_y)
        ax.set_yticks(eta_x)
        for i, ex in enumerate(eta_x):
            for j, ey in enumerate(eta_y):
                # dark text on the light end of the colour map, light text on the dark end
                light = np.isfinite(data[i, j]) and im.norm(data[i, j]) > 0.6
                text = f"{data[i, j]:.2f}"
                if cis is not None and cis[i][j] is not None and cis[i][j][0] is not None:
                    text += f"\n[{cis[i][j][0]:.2f}, {cis[i][j][1]:.2f}]"
                ax.text(ey, ex, text, ha="center", va="center",
                        fontsize=8 if cis is None else 6, color="k" if light else "w")
    if success_ci is not None:
        title = (title + "; " if title else "") + "[95% interval over the pairs]"
    fig.suptitle(title, fontsize=9)
    return _save(fig, path)


def sample_times(res, row: int) -> np.ndarray:
    """The time since release of each saved sample of one row: `res.time`, except that a
    swimmer stopping between two slots has its final position in the next slot, at its own
    stop time (`end_time`), not the slot's."""
    t = np.array(res.time, np.float64)
    finite = np.flatnonzero(np.isfinite(res.trajectory[row, :, 0]))
    if len(finite) and np.isfinite(res.end_time[row]):
        t[finite[-1]] = min(t[finite[-1]], float(res.end_time[row]))
    return t


def spanwise_bound(runs: dict, path) -> Path:
    """The paper's appendix: x, y, z of the case study against time for each eta_3."""
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2), layout="constrained")
    for (label, res) in runs.items():
        tr = res.trajectory[0]
        ok = np.isfinite(tr[:, 0])
        t = sample_times(res, 0)
        for k, ax in enumerate(axes):
            nt = res.nav_time[0]
            ax.plot(t[ok], tr[ok, k],
                    label=f"{label}: " + (f"N_T = {nt:.2f}" if np.isfinite(nt) else "not reached"))
    goal = next(iter(runs.values())).target[0]
    for k, ax in enumerate(axes):
        ax.axhline(goal[k], color="k", ls=":", lw=1, label="target" if k == 0 else None)
        ax.set_xlabel("t since release (D/U)")
        ax.set_ylabel(f"{'xyz'[k]} / D")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return _save(fig, path)


def controller_comparison(res_a: Results, res_b: Results, path, names=("MPPI", "gradient"),
                          ) -> Path:
    """N_T of the same scenarios under two controllers, and the energy they spend."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.8))
    na, nb = res_a.nav_time, res_b.nav_time
    big = np.nanmax(np.where(np.isfinite(np.r_[na, nb]), np.r_[na, nb], np.nan)) * 1.08
    pa = np.where(np.isfinite(na), na, big)
    pb = np.where(np.isfinite(nb), nb, big)
    a1.scatter(pb, pa, s=10, alpha=0.7)
    a1.plot([0, big], [0, big], "k--", lw=0.8)
    fail = ~np.isfinite(na) & ~np.isfinite(nb)
    a1.annotate(f"both fail: {int(fail.sum())}", (big, big), xytext=(-8, -4),
                textcoords="offset points", ha="right", va="top", fontsize=8)
    a1.set_xlabel(f"N_T {names[1]} (D/U; top/right edge: not reached)")
    a1.set_ylabel(f"N_T {names[0]} (D/U)")
    both = np.isfinite(na) & np.isfinite(nb)
    a2.scatter(res_b.energy[both], res_a.energy[both], s=10, alpha=0.7)
    lim = max(res_a.energy[both].max(initial=1), res_b.energy[both].max(initial=1))
    a2.plot([0, lim], [0, lim], "k--", lw=0.8)
    a2.set_xlabel(f"energy {names[1]} (integral |u|^2 dt, U D)")
    a2.set_ylabel(f"energy {names[0]} (U D)")
    return _save(fig, path)


def forecast_comparison(runs: dict, path, reference: str = "exact",
                        success_ci: dict | None = None) -> Path:
    """Success and N_T of the same scenarios under each flow model of the planner.

    runs: {dim: {forecast: Results}}. Left: success fraction per model, one bar per wake.
    Right: N_T of each scenario under a model against the reference model (not reached: on
    the top edge). success_ci: {dim: {forecast: [low, high]}}, drawn as error bars."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    names = list(next(iter(runs.values())).keys())
    w = 0.8 / max(len(runs), 1)
    for j, (d, by_model) in enumerate(sorted(runs.items())):
        succ = [float(np.mean(by_model[m].status == 1)) for m in names]
        xs = np.arange(len(names)) + (j - (len(runs) - 1) / 2) * w
        ci = [(success_ci or {}).get(d, {}).get(m) for m in names]
        bars = a1.bar(xs, succ, width=w, color=COLORS.get(d), label=f"{d}D wake",
                      yerr=_yerr(succ, ci) if success_ci else None, capsize=2,
                      error_kw={"elinewidth": 0.8})
        for b_, v in zip(bars, succ):
            a1.annotate(f"{100 * v:.0f}%", (b_.get_x() + b_.get_width() / 2, v),
                        xytext=(0, 2), textcoords="offset points", ha="center", fontsize=8)
    a1.set_xticks(np.arange(len(names)), names)
    a1.set_xlabel("planner's flow model over the horizon")
    a1.set_ylabel("success fraction")
    a1.set_ylim(0, 1.05)
    a1.legend(fontsize=8)
    markers = ["o", "s", "^", "v", "D"]
    allnt = np.concatenate([r.nav_time for bm in runs.values() for r in bm.values()])
    big = np.nanmax(np.where(np.isfinite(allnt), allnt, np.nan), initial=1.0) * 1.08
    for d, by_model in sorted(runs.items()):
        ref = np.where(np.isfinite(by_model[reference].nav_time),
                       by_model[reference].nav_time, big)
        for k, m in enumerate(x for x in names if x != reference):
            nt = np.where(np.isfinite(by_model[m].nav_time), by_model[m].nav_time, big)
            # one colour per wake; models by marker, the second and later ones hollow
            c = COLORS.get(d)
            a2.scatter(ref, nt, s=12, alpha=0.7, marker=markers[k % len(markers)],
                       facecolors=c if k == 0 else "none", edgecolors=c, linewidths=0.8,
                       label=f"{m}, {d}D")
    a2.plot([0, big], [0, big], "k--", lw=0.8)
    a2.set_xlabel(f"N_T with the {reference} model (D/U; right edge: not reached)")
    a2.set_ylabel("N_T with the other model (D/U; top edge: not reached)")
    a2.legend(fontsize=8)
    return _save(fig, path)


__all__ = ["CLASSES", "nav_time_distribution", "class_trajectories", "case_study", "sweep",
           "bounds_map", "spanwise_bound", "controller_comparison", "forecast_comparison"]
