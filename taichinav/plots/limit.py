"""Figures of the time-optimal limit beside the MPC maps (matplotlib; never Taichi)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import ListedColormap

from ..limit.tstar import CLASS_NAMES
from .figures import _save, plt
from .reach import reach_axes

CLASS_COLORS = ("white", "tab:green", "tab:orange", "0.35")  # running, reached, missed, out


def limit_maps(gx, gy, maps: dict, anchor, path, mode: str = "to_target",
               phase: int | None = None, n_phases: int = 1, max_time: float = 40.0) -> Path:
    """Per wake (rows): the limit T*, MPC's N_T on the same colour scale, the classes
    (reached by MPC, reachable but missed, unreachable) and N_T / T* where MPC arrives.

    maps : {dim: {"t_star": (nx, ny), "nav_time": (nx, ny), "classes": (nx, ny)}}."""
    dims = sorted(maps)
    fig, axes = plt.subplots(len(dims), 4, figsize=(19, 3.7 * len(dims)), squeeze=False,
                             layout="constrained")
    what = "starts" if mode == "to_target" else "targets"
    when = f", phase {phase + 1} of {n_phases}" if phase is not None and n_phases > 1 else ""
    cmap_cls = ListedColormap(CLASS_COLORS)
    for row, dim in zip(axes, dims):
        m = maps[dim]
        ts, nt, cls = m["t_star"], m["nav_time"], m["classes"]
        reach = ts <= max_time
        for ax, data, title in (
                (row[0], ts, f"{dim}D{when}: time-optimal limit T*\n"
                 f"{100 * reach.mean():.0f}% of {what} reachable in {max_time:g} D/U"),
                (row[1], nt, f"{dim}D: MPC N_T\n{100 * np.isfinite(nt).mean():.0f}% of "
                 f"{what} reached")):
            shown = np.where(np.isfinite(data) & (data <= max_time), data, np.nan)
            im = ax.pcolormesh(gx, gy, shown.T, cmap="viridis", vmin=0, vmax=max_time,
                               shading="nearest")
            fig.colorbar(im, ax=ax, label="D/U")
            ax.set_title(title, fontsize=9)
        ax = row[2]
        ax.pcolormesh(gx, gy, cls.T, cmap=cmap_cls, vmin=-0.5, vmax=3.5, shading="nearest")
        share = (cls == 1).sum() / max(reach.sum(), 1)
        ax.set_title(f"{dim}D: MPC reaches {100 * share:.0f}% of the reachable", fontsize=9)
        handles = [plt.Rectangle((0, 0), 1, 1, color=CLASS_COLORS[k]) for k in (1, 2, 3)]
        ax.legend(handles, [CLASS_NAMES[k] for k in (1, 2, 3)], fontsize=7, loc="lower left",
                  framealpha=0.85)
        ax = row[3]
        ok = np.isfinite(nt) & np.isfinite(ts) & (ts > 0)
        ratio = np.where(ok, nt / np.where(ok, ts, 1.0), np.nan)
        im = ax.pcolormesh(gx, gy, ratio.T, cmap="magma_r", vmin=1.0,
                           vmax=max(2.0, float(np.nanpercentile(ratio, 95))) if ok.any()
                           else 2.0, shading="nearest")
        fig.colorbar(im, ax=ax, label="N_T / T*")
        med = f"median {np.nanmedian(ratio):.2f}" if ok.any() else "none reached"
        ax.set_title(f"{dim}D: MPC's time over the limit's ({med})", fontsize=9)
        for ax in row:
            reach_axes(ax, anchor)
    return _save(fig, path)


def nav_time_against_limit(runs: dict, path, title: str = "") -> Path:
    """Each run's N_T against the time-optimal limit T* of the same rows (left), and the
    share of the rows in reach that arrived within a factor of T* (right).

    runs : {label: Results with t_star}, finished rows only; rows the run did not reach sit
    on the line of the time allowed (x), rows without a T* or out of its reach are left out."""
    from ..analysis.metrics import limit_against_run, run_max_time

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.4), layout="constrained")
    top = 0.0
    for (label, res), color in zip(runs.items(), ("tab:red", "tab:blue", "tab:green",
                                                  "tab:purple")):
        max_time = run_max_time(res)
        ts, nt = res.t_star, res.nav_time
        rows = (res.status != 0) & np.isfinite(ts) & (ts <= max_time)
        hit = rows & (res.status == 1)
        c = limit_against_run(res)
        name = (f"{label}: reached {c['reached_of_reachable']} of the {c['reachable']} in reach"
                + (f", N_T / T* {c['ratio_median']:.2f}" if "ratio_median" in c else ""))
        ax.scatter(ts[hit], nt[hit], s=9, color=color, alpha=0.6, label=name)
        miss = rows & ~hit
        ax.scatter(ts[miss], np.full(miss.sum(), max_time), s=22, marker="x", color=color,
                   alpha=0.8)
        top = max(top, max_time)
        ratio = np.sort(np.where(hit, nt / np.where(hit, ts, 1.0), np.inf)[rows])
        share = np.arange(1, len(ratio) + 1) / max(len(ratio), 1)
        fin = np.isfinite(ratio)
        bx.step(np.r_[1.0, ratio[fin]], np.r_[0.0, share[fin]], where="post", color=color)
    ax.plot([0, top], [0, top], color="k", lw=1, label="N_T = T* (the limit)")
    ax.axhline(top, color="0.5", ls=":", lw=1)
    ax.text(top * 0.99, top * 1.01, "x: did not arrive in the time allowed", ha="right",
            va="bottom", fontsize=8, color="0.3")
    ax.set(xlabel="time-optimal limit T* (D/U)", ylabel="navigation time N_T (D/U)",
           xlim=(0, top), ylim=(0, top * 1.08))
    fig.legend(*ax.get_legend_handles_labels(), fontsize=8, loc="outside lower center")
    bx.set(xscale="log", xlabel="N_T / T*", ylabel="share of the rows in reach",
           xlim=(1.0, 10.0), ylim=(0, 1.02))
    bx.set_xticks([1, 1.5, 2, 3, 5, 10], ["1", "1.5", "2", "3", "5", "10"])
    bx.axvline(1.15, color="0.5", ls=":", lw=1)
    bx.text(1.16, 0.5, "1.15", fontsize=8, color="0.3")
    bx.grid(alpha=0.3)
    bx.set_title("arrived within a factor of the limit (colours as on the left)", fontsize=9)
    if title:
        ax.set_title(title, fontsize=9)
    return _save(fig, path)


def certificate_maps(gx, gy, maps: dict, anchor, path, phase: int | None = None,
                     n_phases: int = 1, max_time: float = 40.0, tolerance: float = 0.25,
                     mode: str = "from_start") -> Path:
    """Per wake (rows): T*'s measured error (pink beyond the tolerance: not converged), and
    N_cert - T*, how much later the flown certificate arrives than the limit (from a start
    the optimal path, to a target the time-optimal feedback; red crosses: a flight that beat
    the solved T*, which then takes the flight's time; blue dots, to a target: a flight later
    than the solved T* beyond its error, which then takes the flight's time too; grey: no
    flight arrived).

    maps : {dim: {"t_star", "error", "certificate": (nx, ny) D/U, "beat" and optionally
    "late": (nx, ny) bool}}."""
    dims = sorted(maps)
    fig, axes = plt.subplots(len(dims), 2, figsize=(11, 3.7 * len(dims)), squeeze=False,
                             layout="constrained")
    when = f", phase {phase + 1} of {n_phases}" if phase is not None and n_phases > 1 else ""
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    for row, dim in zip(axes, dims):
        m = maps[dim]
        ts, err, cert, beat = m["t_star"], m["error"], m["certificate"], m["beat"]
        reach = ts <= max_time
        ax = row[0]
        ax.pcolormesh(gx, gy, np.where(reach & ~(err <= tolerance), 1.0, np.nan).T,
                      cmap=ListedColormap(["#f2a3a3"]), shading="nearest")
        im = ax.pcolormesh(gx, gy, np.where(reach & (err <= tolerance), err, np.nan).T,
                           cmap="viridis", vmin=0, vmax=tolerance, shading="nearest")
        fig.colorbar(im, ax=ax, label="measured error of T*, D/U")
        conv = (reach & (err <= tolerance)).sum() / max(reach.sum(), 1)
        ax.set_title(f"{dim}D{when}: T* within {tolerance:g} D/U at {100 * conv:.1f}% of the "
                     f"reachable\n(pink: not converged; white: out of reach)", fontsize=9)
        ax = row[1]
        flown = reach & (ts > 0)
        arrived = flown & np.isfinite(cert)
        with np.errstate(invalid="ignore"):  # inf - inf where neither arrives
            gap = np.where(arrived, cert - ts, np.nan)
        ax.pcolormesh(gx, gy, np.where(flown & ~arrived, 1.0, np.nan).T,
                      cmap=ListedColormap(["0.55"]), shading="nearest")
        top = max(1.0, float(np.nanpercentile(gap, 95))) if arrived.any() else 1.0
        im = ax.pcolormesh(gx, gy, gap.T, cmap="magma_r", vmin=0.0, vmax=top,
                           shading="nearest")
        fig.colorbar(im, ax=ax, label="N_cert - T*, D/U")
        late = m.get("late", np.zeros_like(beat))
        if beat.any():
            ax.plot(X[beat], Y[beat], "x", color="r", ms=3, mew=0.8)
        if late.any():
            ax.plot(X[late], Y[late], ".", color="tab:blue", ms=2.5)
        share = 100 * arrived.sum() / max(flown.sum(), 1)
        flown_what = ("flown optimal paths" if mode == "from_start"
                      else "time-optimal feedback flights")
        later = f"; blue: {late.sum()} later beyond its error" if late.any() else ""
        ax.set_title(f"{dim}D: {flown_what} arrive for {share:.1f}% of the reachable\n"
                     f"(red: {beat.sum()} beat the solved T*{later};\ngrey: none arrived)",
                     fontsize=9)
        for ax in row:
            reach_axes(ax, anchor)
    return _save(fig, path)
