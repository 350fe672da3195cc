"""Figures of the findings' uncertainty: the controller's seeds beside the wake's difference
(matplotlib; never Taichi)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import COLORS, _save, plt


def seed_spread(seeds: dict, path, base_ci: dict | None = None) -> Path:
    """The crossing's headline numbers at each controller seed: who reaches and the median
    N_T per wake, and the 2D-against-3D differences with the base seed's 95% interval
    (base_ci: key -> [low, high]) as a band, so the seeds' spread reads against it."""
    s = seeds["seeds"]
    per = seeds["per_seed"]
    dims = sorted(int(k[-2]) for k in per[str(s[0])] if k.startswith("reached_"))
    diffs = [k for k in ("success_3d_minus_2d", "delta_nt_median", "faster_2d_fraction")
             if k in per[str(s[0])]]
    fig, axes = plt.subplots(1, 2 + len(diffs), figsize=(3.3 * (2 + len(diffs)), 3.2))
    x = np.arange(len(s))
    for d in dims:
        axes[0].plot(x, [100 * per[str(k)][f"success_{d}d"] for k in s], "o-",
                     color=COLORS[d], label=f"{d}D")
        axes[1].plot(x, [per[str(k)][f"nav_time_median_{d}d"] or np.nan for k in s], "o-",
                     color=COLORS[d], label=f"{d}D")
    axes[0].set_ylabel("reached (%)")
    axes[1].set_ylabel("median N_T of the reached (D/U)")
    axes[0].legend(frameon=False)
    labels = {"success_3d_minus_2d": "success, 3D minus 2D (points)",
              "delta_nt_median": "median N_T(2D) - N_T(3D) (D/U)",
              "faster_2d_fraction": "2D faster, of both reached (%)"}
    for ax, k in zip(axes[2:], diffs):
        scale = 100 if k != "delta_nt_median" else 1
        ax.plot(x, [scale * (per[str(j)][k] if per[str(j)][k] is not None else np.nan)
                    for j in s], "ko")
        ci = (base_ci or {}).get(k)
        if ci is not None:
            ax.axhspan(scale * ci[0], scale * ci[1], color="0.85", zorder=0,
                       label="95% interval\n(pairs, first seed)")
            ax.legend(frameon=False, fontsize=7)
        ax.axhline(50 if k == "faster_2d_fraction" else 0, color="0.5", lw=0.8)
        ax.set_ylabel(labels[k], fontsize=8)
    for ax in axes:
        ax.set_xticks(x, [str(k) for k in s])
        ax.set_xlabel("controller seed")
    fig.suptitle("wake crossing: the controller's own noise (seeds) against the wakes' "
                 "difference", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)
