"""The reachability rows of the robustness table: the README's reachability findings, on the
time-optimal limit (what the flow allows) and on the paper's planner (MPPI's maps), against
the checks the crossing's conclusions get.

Each comes from one quick map per wake (study.reach_grid nodes over study.reach_region, the
first shedding phase), to the case target (from every start) or from the case start (to
every target):
- the limit, to the target: 3D expands the set, reachable(3D) - reachable(2D) > 0, in points
  of the grid's nodes;
- the limit, from the start: where both reach, T* is lower in 3D: the fraction of those nodes
  at which T*(3D) < T*(2D), minus one half, > 0;
- the planner, to the target: 3D reaches from more starts, > 0 (points);
- the planner, from the start: 3D reaches fewer targets, < 0 (points).

Intervals. The limit has no sampling: its interval is its measured error
(LimitResult.t_star_error: the same solve at half the resolution, at least the gap where a
flown certificate beat it), each node counted one way only where its arrival time is certain
that way, and no controller seed moves it. The planner's is a bootstrap over blocks of
BLOCK x BLOCK nodes (neighbouring starts share their fate: on the default quick grid a block
is 1.4 x 1.6 D, about one vortex across), and its maps are rerun at every controller seed of
the study (the limit's are not: they do not depend on it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import stats
from .reach import time_optimal_limit
from .robustness_cells import NOT_RUN, FineWake, cell, seeds_cell, trend_cell

BLOCK = 4
# (key, claim, the sign that makes it true, unit, map mode, on the limit)
REACH_ROWS = (
    ("limit_to_target", "reachability, the limit: 3D widens the set of starts that reach the "
     "case target", +1, "points", "to_target", True),
    ("limit_from_start", "reachability, the limit: from the case start, T* lower in 3D where "
     "both reach", +1, "% - 50", "from_start", True),
    ("planner_to_target", "reachability, the paper's planner: 3D reaches the case target from "
     "more starts", +1, "points", "to_target", False),
    ("planner_from_start", "reachability, the paper's planner: from the case start 3D reaches "
     "fewer targets", -1, "points", "from_start", False),
)


@dataclass
class QuickMap:
    """One map in one wake, at every node in grid order (x-major): T* (inf: beyond reach), its
    measured error (D/U, LimitResult.t_star_error; inf where reachability is unsettled), MPC's
    status; and the time allowed (D/U)."""

    t_star: np.ndarray
    margin: np.ndarray
    status: np.ndarray
    max_time: float

    @classmethod
    def of(cls, lim, res) -> QuickMap:
        order = np.argsort(res.pair)
        return cls(t_star=lim.t_star[order], margin=np.asarray(lim.t_star_error)[order],
                   status=res.status[order], max_time=float(lim.max_time))


def map_config(study, dim: int, mode: str, path=None, seed=None):
    s = study.cfg.study
    x0, x1, y0, y1 = (float(v) for v in s.reach_region)
    anchor = s.case_target if mode == "to_target" else s.case_start
    c = study.config(dim, scenarios={
        "kind": "reach_grid", "grid_shape": tuple(int(n) for n in s.reach_grid),
        "grid_x": (x0, x1), "grid_y": (y0, y1), "anchor": tuple(anchor), "mode": mode,
        "phases": 1}, swimmer={"save_every": 100})
    if seed is not None:
        c = c.replace(run={"seed": int(seed)})
    if path is not None:
        c = c.replace(wake={"source": "file", "path": str(path), "dim": dim})
    return c


def quick_map(study, dim: int, mode: str, w: FineWake | None = None, seed=None) -> QuickMap:
    """The limit (limit_<mode>_<dim>d[<finer wake's tag>].h5) and MPC's map
    (map_...[_seed<n>].h5, the rows the limit rules out pruned; seed: another controller seed
    than run.seed) of the base wake or of the finer wake w, reused when already there."""
    cfg = map_config(study, dim, mode, w and w.path, seed)
    tag = f"{mode}_{dim}d" + (w.tag if w is not None else "")
    lim = time_optimal_limit(study, dim, cfg, name=f"limit_{tag}")
    res = study.run(f"map_{tag}" + (f"_seed{seed}" if seed is not None else ""), cfg,
                    prune=lim.certified_unreachable())
    return QuickMap.of(lim, res)


def limit_reach(m2: QuickMap, m3: QuickMap):
    """reachable(3D) - reachable(2D) and its interval from the solver's error: at the low end
    only the certain 3D nodes and every possible 2D node count, at the high end the reverse."""
    def frac(m, sure):
        t = m.t_star
        return float(np.mean(t + m.margin <= m.max_time) if sure else
                     np.mean(t - m.margin <= m.max_time))

    value = float(np.mean(m3.t_star <= m3.max_time) - np.mean(m2.t_star <= m2.max_time))
    return value, [frac(m3, True) - frac(m2, False), frac(m3, False) - frac(m2, True)]


def limit_faster(m2: QuickMap, m3: QuickMap):
    """Of the nodes both reach in time, the fraction where T*(3D) < T*(2D), minus 0.5; the
    interval counts a node 3D-faster only where it is beyond both errors (low end) and
    2D-faster only where that is (high end)."""
    both = (m2.t_star <= m2.max_time) & (m3.t_star <= m3.max_time)
    if not both.any():
        return None, None
    t2, t3, e2, e3 = m2.t_star[both], m3.t_star[both], m2.margin[both], m3.margin[both]
    value = float(np.mean(t3 < t2)) - 0.5
    return value, [float(np.mean(t3 + e3 < t2 - e2)) - 0.5,
                   float(np.mean(t3 - e3 <= t2 + e2)) - 0.5]


def blocks(shape) -> np.ndarray:
    """The bootstrap block of every node of an (nx, ny) grid, in grid order (x-major)."""
    nx, ny = shape
    ix, iy = np.meshgrid(np.arange(nx) // BLOCK, np.arange(ny) // BLOCK, indexing="ij")
    return (ix * (-(-ny // BLOCK)) + iy).ravel()


def planner_gap(m2: QuickMap, m3: QuickMap) -> float:
    """success(3D) - success(2D) over the nodes (a seed's value: no interval needed)."""
    return float(np.mean(m3.status == 1) - np.mean(m2.status == 1))


def planner_reach(m2: QuickMap, m3: QuickMap, shape):
    """success(3D) - success(2D) over the nodes, with a block bootstrap interval."""
    return stats.success_contrast([m2.status, m3.status], blocks(shape),
                                  lambda s: s[1] - s[0])


def reach_rows(study, fine: list[FineWake], columns, seeds=(), base_seed: int = 0) -> list[dict]:
    """The four rows (robustness.py's row format, one cell per column), computing or reusing
    the quick maps of the base wakes (at each controller seed for the planner's) and of each
    finer wake made."""

    shape = tuple(int(n) for n in study.cfg.study.reach_grid)
    modes = ("to_target", "from_start")
    base = {(d, m): quick_map(study, d, m) for d in (2, 3) for m in modes}
    wakes = {"interval": base}
    for w in fine:
        if w.exists:
            wakes[w.check] = {**base, **{(w.dim, m): quick_map(study, w.dim, m, w)
                                         for m in modes}}

    def value(check, mode, on_limit):
        m2, m3 = wakes[check][(2, mode)], wakes[check][(3, mode)]
        if not on_limit:
            return planner_reach(m2, m3, shape)
        return limit_reach(m2, m3) if mode == "to_target" else limit_faster(m2, m3)

    rows = []
    for key, claim, sign, unit, mode, on_limit in REACH_ROWS:
        row = {"key": key, "claim": claim, "unit": unit, "cells": {}}
        for check in columns:
            if check == "seeds":
                if on_limit:
                    row["cells"][check] = {"verdict": "no controller"}
                    continue
                vals = [planner_gap(*[base[(d, mode)] if sd == base_seed else
                                      quick_map(study, d, mode, seed=sd) for d in (2, 3)])
                        for sd in seeds]
                row["cells"][check] = seeds_cell(sign, vals)
            elif check.endswith("converging?"):
                ws = [w for w in fine if w.dim == int(check[0])]
                row["cells"][check] = (
                    dict(NOT_RUN) if not all(w.exists for w in ws) else
                    trend_cell(sign, [value(c, mode, on_limit)[0]
                                      for c in ["interval"] + [w.check for w in ws]]))
            elif check not in wakes:
                row["cells"][check] = dict(NOT_RUN)
            else:
                row["cells"][check] = cell(sign, *value(check, mode, on_limit))
        rows.append(row)
    return rows
