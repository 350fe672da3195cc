"""Reachability maps of a study: MPC's N_T over a grid of starts or targets per shedding
phase, and the time-optimal limit beside it (T*, the classes, N_T / T*, pruning).

Functions of a :class:`taichinav.analysis.studies.Study` (its config, wakes, output folder and
summary); ``Study.reach`` calls :func:`reach_study`.
"""

from __future__ import annotations

import numpy as np

from ..config import ExperimentConfig
from ..limit import solve_rows
from ..limit import tstar as limit_mod
from ..navigation.scenarios import build as build_scenarios
from ..navigation.scenarios import grid_points
from ..plots import limit as plots_limit
from ..plots import reach as plots
from . import metrics as analysis

QUICK_GRID = (40, 20)  # the --quick grid (studies.QUICK)


def reach_study(study) -> None:
    """Reachability maps: N_T from every start on a grid (or to every target)."""
    sc = study.cfg.scenarios
    shape = tuple(QUICK_GRID if study.quick else sc.grid_shape)
    gx, gy = grid_points(study.cfg.replace(scenarios={"grid_shape": shape}).scenarios)
    maps_by_phase, limit_maps, limit_only, cert_maps = {}, {}, {}, {}
    for d in study.dims:
        c = study.config(d, scenarios={"kind": "reach_grid", "grid_shape": shape,
                                      "phases": 1 if study.quick and study.phases is None
                                      else sc.phases})
        lim = time_optimal_limit(study, d, c) if study.limit or study.limit_only else None
        if lim is not None and lim.certificate_time is not None:
            for g in np.unique(lim.group):
                rows = np.flatnonzero(lim.group == g)  # rows are grid-ordered per phase
                beat, late = ((flag[rows] if flag is not None else np.zeros(len(rows), bool))
                              for flag in (lim.certificate_beat, lim.certificate_late))
                cert_maps.setdefault(int(g), {})[d] = {
                    "t_star": lim.t_star[rows].reshape(shape),
                    "error": np.asarray(lim.t_star_error)[rows].reshape(shape),
                    "certificate": lim.certificate_time[rows].reshape(shape),
                    "beat": beat.reshape(shape), "late": late.reshape(shape)}
        if study.limit_only:
            for g in np.unique(lim.group):
                rows = np.flatnonzero(lim.group == g)  # rows are grid-ordered per phase
                t = lim.t_star[rows].reshape(shape)
                limit_only.setdefault(int(g), {})[d] = np.where(t <= lim.max_time, t,
                                                                np.inf)
            continue
        r = study.run(f"reach_{d}d", c,
                     prune=lim.certified_unreachable() if lim is not None and study.prune
                     else None)
        if lim is not None:
            limit_mod.add_classes(study.out / f"limit_{d}d.h5", r.status)
        for g in np.unique(r.group):
            g = int(g)
            maps_by_phase.setdefault(g, {})[d] = analysis.reach_map(r, shape, g)
            if lim is not None:
                rows = np.flatnonzero(r.group == g)
                rows = rows[np.argsort(r.pair[rows])]
                limit_maps.setdefault(g, {})[d] = {
                    "t_star": lim.t_star[rows].reshape(shape),
                    "nav_time": r.nav_time[rows].reshape(shape),
                    "classes": limit_mod.classes(r.status[rows], lim.t_star[rows],
                                                 lim.max_time).reshape(shape)}
                study.summary.setdefault("limit", {}).setdefault(g, {})[d] = \
                    limit_mod.compare(r.status, r.nav_time, lim, r.group == g)
    for g, maps in cert_maps.items():
        study.figures.append(plots_limit.certificate_maps(
            gx, gy, maps, sc.anchor, study.out / f"limit_certificates_phase{g}.png", phase=g,
            n_phases=len(cert_maps), max_time=study.cfg.swimmer.max_time,
            tolerance=study.cfg.limit.tolerance, mode=sc.mode))
    _map_summaries(study, maps_by_phase, gx, gy, "reach", "", "N_T")
    _map_summaries(study, limit_only, gx, gy, "limit_only", "limit_", "T*")
    for g, maps in cert_maps.items():  # the limit's 3D-against-2D with its measured errors
        if 2 in maps and 3 in maps and g in study.summary.get("limit_compare_2d_3d", {}):
            tmax = study.cfg.swimmer.max_time
            m2, m3 = (np.where(maps[k]["t_star"] <= tmax, maps[k]["t_star"], np.inf)
                      for k in (2, 3))
            study.summary["limit_compare_2d_3d"][g] = analysis.compare_reach(
                m2, m3, maps[2]["error"], maps[3]["error"])
    for g, maps in limit_maps.items():
        study.figures.append(plots_limit.limit_maps(
            gx, gy, maps, sc.anchor, study.out / f"limit_phase{g}.png", sc.mode, phase=g,
            n_phases=len(limit_maps), max_time=study.cfg.swimmer.max_time))
        if 2 in maps and 3 in maps:  # the 2D-against-3D comparison, on the limit
            tmax = study.cfg.swimmer.max_time
            m2, m3 = (np.where(maps[k]["t_star"] <= tmax, maps[k]["t_star"], np.inf)
                      for k in (2, 3))
            study.summary.setdefault("limit_compare_2d_3d", {})[g] = \
                analysis.compare_reach(m2, m3)


def _map_summaries(study, maps_by_phase: dict, gx, gy, stem: str, prefix: str,
                   quantity: str) -> None:
    """Per phase the maps' figure (<stem>_phase<k>.png), reachable fraction and 3D minus 2D;
    over several phases their robustness (<stem>_phases.png). maps_by_phase: {phase: {dim:
    (nx, ny) map, inf = unreachable}} of MPC's N_T or of the limit's T*."""
    sc = study.cfg.scenarios
    for g, maps in maps_by_phase.items():
        study.figures.append(plots.reach_maps(
            gx, gy, maps, sc.anchor, study.out / f"{stem}_phase{g}.png", sc.mode, phase=g,
            n_phases=len(maps_by_phase), quantity=quantity))
        study.summary.setdefault(f"{prefix}reachable_fraction", {})[g] = {
            d: float(np.isfinite(m).mean()) for d, m in maps.items()}
        if 2 in maps and 3 in maps:
            study.summary.setdefault(f"{prefix}compare_2d_3d", {})[g] = analysis.compare_reach(
                maps[2], maps[3])
    if len(maps_by_phase) > 1:
        robust = {d: analysis.phase_robustness({g: m[d] for g, m in maps_by_phase.items()})
                  for d in study.dims}
        study.summary[f"{prefix}phase_robustness"] = {
            d: {k: v for k, v in r.items() if k != "phases_reached"}
            for d, r in robust.items()}
        study.figures.append(plots.reach_phases(gx, gy, robust, sc.anchor,
                                               study.out / f"{stem}_phases.png", sc.mode))


def time_optimal_limit(study, dim: int, cfg: ExperimentConfig, name: str | None = None):
    """T* of every row of a reach config in its wake of `dim` (<name>.h5, by default
    limit_<dim>d.h5, reused while the wake, the grid, the bounds and the times are the
    same)."""
    from ..backend import runtime
    from ..navigation.run_loop import _device_field, load_wake_cached
    from ..wake.resolve import wake_file

    runtime.require_init()
    wake, sha = load_wake_cached(wake_file(cfg.wake, progress=study.progress),
                                 no_slip=cfg.wake.no_slip)
    sc = build_scenarios(cfg.scenarios, wake)
    settings = cfg.limit.settings(dim, mode=cfg.scenarios.mode, no_slip=cfg.wake.no_slip)
    name = name or f"limit_{dim}d"
    path = study.out / f"{name}.h5"
    ident = solve_rows.identity(cfg, sha, settings)
    lim = limit_mod.cached(path, ident)
    if lim is None:
        lim = solve_rows.compute(cfg, sc, _device_field(wake, cfg.wake.dtype), wake, sha,
                                settings, progress=study.progress)
        study.out.mkdir(parents=True, exist_ok=True)
        limit_mod.write_limit(path, lim)
    study.summary.setdefault("limit_files", {})[name] = {
        "path": str(path), "wall_seconds": float(lim.attrs.get("wall_seconds", 0.0)),
        "margin": lim.margin, "certified_unreachable":
        int(lim.certified_unreachable().sum()),
        "reachable_fraction": float(np.mean(lim.t_star <= lim.max_time)),
        "error": limit_mod.error_summary(lim),
        "certificates": limit_mod.certificate_summary(lim)}
    return lim
