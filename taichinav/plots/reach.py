"""Figures of the reachability maps: N_T (or T*) over the grid of starts or targets per
wake, and at how many shedding phases each node reaches (matplotlib; never Taichi)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import _save, plt


def reach_axes(ax, anchor):
    """The body, the fixed end of every pair (a star), equal axes in D."""
    ax.add_patch(plt.Circle((0, 0), 0.5, color="0.6"))
    ax.plot(anchor[0], anchor[1], "*", color="w", mec="k", ms=12)
    ax.set_aspect("equal")
    ax.set_xlabel("x / D")
    ax.set_ylabel("y / D")


def reach_maps(gx, gy, maps: dict, anchor, path, mode: str = "to_target",
               phase: int | None = None, n_phases: int = 1, quantity: str = "N_T") -> Path:
    """N_T maps over the start (or target) grid per wake, the reachable boundary, and the
    3D-minus-2D difference where both reach; `phase` (of `n_phases`) names the release;
    `quantity` names what the maps hold (N_T of MPC, or T* of the time-optimal limit)."""
    dims = sorted(maps)
    ncol = len(dims) + (1 if len(dims) == 2 else 0)
    fig, axes = plt.subplots(1, ncol, figsize=(5.2 * ncol, 3.6), squeeze=False,
                             layout="constrained")
    axes = axes[0]
    vmax = max(float(np.nanmax(np.where(np.isfinite(m), m, np.nan))) if np.isfinite(m).any()
               else 1.0 for m in maps.values())
    for ax, dim in zip(axes, dims):
        m = maps[dim]
        im = ax.pcolormesh(gx, gy, np.where(np.isfinite(m), m, np.nan).T, cmap="viridis",
                           vmin=0, vmax=vmax, shading="nearest")
        ax.contour(gx, gy, np.isfinite(m).T.astype(float), levels=[0.5], colors="r",
                   linewidths=1)
        fig.colorbar(im, ax=ax, label=f"{quantity} (D/U)")
        when = f", phase {phase + 1} of {n_phases}" if phase is not None and n_phases > 1 else ""
        ax.set_title(f"{dim}D{when}, {quantity}: {100 * np.isfinite(m).mean():.0f}% of "
                     f"{'starts' if mode == 'to_target' else 'targets'} reachable\n"
                     "(red: the reachable boundary)", fontsize=9)
    if len(dims) == 2:
        ax = axes[2]
        both = np.isfinite(maps[2]) & np.isfinite(maps[3])
        d = np.where(both, np.nan_to_num(maps[3], posinf=0) - np.nan_to_num(maps[2], posinf=0),
                     np.nan)
        lim = float(np.nanmax(np.abs(np.where(both, d, np.nan)))) if both.any() else 1.0
        im = ax.pcolormesh(gx, gy, np.where(both, d, np.nan).T, cmap="RdBu_r", vmin=-lim,
                           vmax=lim, shading="nearest")
        only3 = np.isfinite(maps[3]) & ~np.isfinite(maps[2])
        ax.contourf(gx, gy, only3.T.astype(float), levels=[0.5, 1.5], colors="none",
                    hatches=["///"])
        fig.colorbar(im, ax=ax, label=f"{quantity}(3D) - {quantity}(2D) (D/U)")
        ax.set_title("3D minus 2D\n(blue: 3D faster; hatched: only 3D reaches)", fontsize=9)
    for ax in axes:
        reach_axes(ax, anchor)
    return _save(fig, path)


def reach_phases(gx, gy, robust: dict, anchor, path, mode: str = "to_target") -> Path:
    """Per wake, at how many of the released shedding phases each grid node reaches.

    robust : {dim: analysis.phase_robustness(...)}."""
    dims = sorted(robust)
    fig, axes = plt.subplots(1, len(dims), figsize=(5.2 * len(dims), 3.6), squeeze=False,
                             layout="constrained")
    n = max(r["n_phases"] for r in robust.values())
    cmap = plt.get_cmap("magma", n + 1)
    what = "starts" if mode == "to_target" else "targets"
    for ax, dim in zip(axes[0], dims):
        r = robust[dim]
        im = ax.pcolormesh(gx, gy, r["phases_reached"].T, cmap=cmap, vmin=-0.5, vmax=n + 0.5,
                           shading="nearest")
        cb = fig.colorbar(im, ax=ax, ticks=range(n + 1))
        cb.set_label(f"phases reached (of {n})")
        ax.set_title(f"{dim}D: {100 * r['all_phases']:.0f}% of {what} reach at every phase,\n"
                     f"{100 * r['any_phase']:.0f}% at some phase", fontsize=9)
        reach_axes(ax, anchor)
    return _save(fig, path)
