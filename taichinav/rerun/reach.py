"""A reachability map as a recording: N_T per release phase, the limit's classes, trajectories.

A reach study's results file (scenarios of kind ``reach_grid``: rows are the grid_shape nodes
over grid_x x grid_y, row-major over x then y, times the release phases, ``group`` = phase)
becomes, per phase k, under ``map/phase_<k>/xy`` (D, y up as in the slice):

========================  ===============================================================
``nav_time/image``        N_T at each grid node (viridis, 0 to the largest N_T of the phase;
                          transparent: not reached)
``nav_time/colorbar``     its colour scale, with tick labels (``colorbar_ticks``)
``classes/image``         with ``limit_<dim>d.h5`` beside the results (its ``class``): 1
                          reached by MPC, 2 reachable but missed by MPC, 3 unreachable in
                          the time allowed, a segmentation image named by the annotation
                          context on ``classes`` (skipped when there is no limit file), and
                          its legend (``classes/legend``)
``trajectories``          a subset of rows' whole paths (options.map_trails per phase,
                          evenly over the grid), coloured by final status; hover or select
                          one for its row, start, N_T and status
``anchor``, ``body``      the common target (to_target) or start (from_start); the cylinder
``position/x``, ``/y``    invisible images of the nodes' x and y (D) that hover reports
========================  ===============================================================
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from ..navigation.results import REACHED, STATUS_NAMES, Results
from .blueprint import reach_blueprint
from .geometry import (
    BODY_COLOR,
    STATUS_COLORS,
    STATUS_LABELS,
    TARGET_COLOR,
    TRAIL_RADIUS,
    end_index,
    grid_lines,
    group_name,
    position_images,
    strided,
    trail_colors,
)
from .wake import log_positions
from .writer import RecordingOptions

#: limit classes (taichinav.limit.tstar.CLASS_NAMES) and their colours
CLASS_NAMES = {1: "reached by MPC", 2: "reachable, missed by MPC",
               3: "unreachable in the time allowed"}
CLASS_COLORS = {1: (0, 175, 80, 255), 2: (230, 60, 60, 255), 3: (150, 150, 150, 255)}
NOT_REACHED_COLOR = (225, 225, 225)
LEGEND_ROW = 1.2  # D above the map for the classes' legend


def _scenarios(res: Results) -> dict:
    try:
        return tomllib.loads(res.attrs.get("config", "")).get("scenarios", {})
    except tomllib.TOMLDecodeError:
        return {}


def is_reach(res: Results) -> bool:
    """Whether a results file holds a reachability map (scenarios of kind reach_grid)."""
    return _scenarios(res).get("kind") == "reach_grid"


def limit_path(results_path) -> Path | None:
    """limit_<dim>d.h5 beside reach_<dim>d.h5 (or any results file: same folder, same dim)."""
    if results_path is None:
        return None
    p = Path(results_path)
    stem = p.stem.replace("reach_", "limit_", 1) if p.stem.startswith("reach_") else None
    return p.with_name(f"{stem}.h5") if stem else None


def read_classes(path: Path | None, res: Results):
    """(t_star (N,), class (N,) uint8) of a limit file aligned with the N rows of `res`, or
    None when the file is absent, holds another grid or has no classes.

    The classes are those of `res`'s statuses against T* (taichinav.limit.tstar.classes) when the
    file says its max_time: so a live recording gets them before ``taichinav reach`` stores
    them (after the run); otherwise the file's stored ``class``.
    """
    if path is None or not path.exists():
        return None
    import h5py

    try:
        with h5py.File(path, "r") as f:
            if "t_star" not in f or len(f["t_star"]) != res.n:
                return None
            if "group" in f and not np.array_equal(f["group"][:], res.group):
                return None
            t_star = f["t_star"][:]
            max_time = f.attrs.get("max_time")
            cls = f["class"][:].astype(np.uint8) if "class" in f else None
    except OSError:
        return None
    if max_time is not None:
        from ..limit.tstar import classes

        cls = classes(res.status, t_star, float(max_time))
    if cls is None or len(cls) != res.n:
        return None
    return t_star, cls


def log_reach(rec, res: Results, results_path, options: RecordingOptions | None = None,
              cfg=None, blueprint: bool = True) -> dict:
    """Log a reachability map (see the module docstring); return counts for reporting."""
    import rerun as rr

    opt = options or RecordingOptions()
    sc = _scenarios(res) if cfg is None else {
        "grid_shape": cfg.scenarios.grid_shape, "grid_x": cfg.scenarios.grid_x,
        "grid_y": cfg.scenarios.grid_y, "mode": cfg.scenarios.mode,
        "anchor": cfg.scenarios.anchor}
    nx, ny = (int(a) for a in sc["grid_shape"])
    gx, gy = np.linspace(*sc["grid_x"], nx), np.linspace(*sc["grid_y"], ny)
    dx = gx[1] - gx[0] if nx > 1 else 1.0
    dy = gy[1] - gy[0] if ny > 1 else 1.0
    max_time = float(tomllib.loads(res.attrs.get("config", "")).get("swimmer", {}).get(
        "max_time", np.nanmax(np.where(np.isfinite(res.nav_time), res.nav_time, 0)) or 1.0))
    limit = read_classes(limit_path(results_path), res)
    to_target = sc.get("mode", "to_target") == "to_target"
    anchor = np.asarray(sc.get("anchor", (0.0, 0.0)), np.float64)[:2]
    region = ((float(gx[0] - dx / 2), float(gx[-1] + dx / 2 + 0.16 * (gx[-1] - gx[0]))),
              (float(gy[0] - dy / 2), float(gy[-1] + dy / 2 + (LEGEND_ROW if limit else 0))))
    status_ctx = rr.AnnotationContext([rr.AnnotationInfo(id=i, label=STATUS_LABELS[i],
                                                         color=STATUS_COLORS[i])
                                       for i in sorted(STATUS_COLORS)])
    class_ctx = rr.AnnotationContext([rr.AnnotationInfo(id=i, label=CLASS_NAMES[i],
                                                        color=CLASS_COLORS[i])
                                      for i in sorted(CLASS_NAMES)])
    rec.log("map", status_ctx, static=True)
    phases = [int(g) for g in np.unique(res.group)]
    pixel = {"translation": [float(gx[0] - dx / 2), float(gy[0] - dy / 2), 0.0],
             "scale": [float(dx), float(dy), 1.0]}
    n_trails = 0
    for k in phases:
        base = f"map/{group_name(k)}/xy"
        rows = np.flatnonzero(res.group == k)
        rows = rows[np.argsort(res.pair[rows])]
        if len(rows) != nx * ny:
            continue
        rec.log(base, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        nt = res.nav_time[rows].reshape(nx, ny)
        reached = (res.status[rows] == REACHED).reshape(nx, ny) & np.isfinite(nt)
        vmax = float(nt[reached].max()) if reached.any() else max_time
        rgb = _viridis(np.where(reached, nt, 0.0) / vmax)[..., :3]
        rgb[~reached] = NOT_REACHED_COLOR  # (the viewer draws alpha 0 black, not see-through)
        rec.log(f"{base}/nav_time/image", rr.Transform3D(**pixel), static=True)
        rec.log(f"{base}/nav_time/image", rr.Image(np.ascontiguousarray(
            rgb.transpose(1, 0, 2)), draw_order=-10), static=True)
        _colorbar(rec, f"{base}/nav_time", gx, gy, vmax)
        # hover: the node's x and y in D (pixel centres are the grid nodes)
        log_positions(rec, base, position_images(pixel["translation"][0],
                                                 pixel["translation"][1], dx, dy, nx, ny))
        if limit is not None:
            cls = limit[1][rows].reshape(nx, ny).T.copy()
            rec.log(f"{base}/classes", class_ctx, static=True)
            rec.log(f"{base}/classes/image", rr.Transform3D(**pixel), static=True)
            rec.log(f"{base}/classes/image", rr.SegmentationImage(cls, opacity=1.0,
                                                                  draw_order=-10), static=True)
            legend_x = gx[0] + (gx[-1] - gx[0]) * np.array([0.1, 0.4, 0.75])
            rec.log(f"{base}/classes/legend", rr.Points2D(
                np.stack([legend_x, np.full(3, gy[-1] + 0.45 * LEGEND_ROW)], 1),
                class_ids=[1, 2, 3], radii=-5.0, show_labels=True, draw_order=40), static=True)
        seg, pos, lab = grid_lines((gx[0], gx[-1]), (gy[0], gy[-1]), step=2.0)
        rec.log(f"{base}/grid", rr.LineStrips2D(seg, radii=-0.5, colors=(200, 200, 200, 255),
                                                draw_order=1), static=True)
        _, pos, lab = grid_lines((gx[0] + 0.4, gx[-1] - 0.4), (gy[0] + 0.3, gy[-1] - 0.3),
                                 step=2.0)
        rec.log(f"{base}/grid/ticks", rr.Points2D(pos, radii=-0.01, colors=(90, 90, 90, 255),
                                                  labels=lab, show_labels=True, draw_order=2),
                static=True)
        rec.log(f"{base}/anchor", rr.Points2D(
            [anchor], radii=-6.0, colors=TARGET_COLOR,
            labels=["the target of every start" if to_target else "the start of every target"],
            show_labels=True, draw_order=45), static=True)
        if gx[0] < 0 < gx[-1] and gy[0] < 0 < gy[-1]:
            rec.log(f"{base}/body", rr.Points2D([[0.0, 0.0]], radii=0.5, colors=BODY_COLOR,
                                                draw_order=5), static=True)
        n_trails += _trajectories(rec, f"{base}/trajectories", res, rows, opt.map_trails,
                                  limit)
    if blueprint:
        rec.send_blueprint(reach_blueprint(phases, limit is not None, region))
    return {"swimmers": int(res.n), "groups": len(phases), "trails": n_trails,
            "classes": limit is not None, "points": 0, "wake_frames": 0, "mesh_frames": 0,
            "mesh_step": 0, "mesh_megabytes": 0.0}


def _viridis(values: np.ndarray) -> np.ndarray:
    """values in [0, 1] -> (..., 4) uint8 RGBA (matplotlib's viridis)."""
    from matplotlib import colormaps

    lut = (colormaps["viridis"](np.linspace(0, 1, 256)) * 255).round().astype(np.uint8)
    return lut[np.clip(np.asarray(values) * 255, 0, 255).astype(np.int64)]


def _colorbar(rec, entity, gx, gy, vmax):
    """A vertical colour scale right of the map, 0 (bottom) to vmax (top), with tick labels."""
    import rerun as rr

    n = 64
    span_x, span_y = gx[-1] - gx[0], gy[-1] - gy[0]
    width, height = 0.03 * span_x, 0.7 * span_y
    x0, y0 = gx[-1] + 0.04 * span_x, gy[0] + 0.22 * span_y
    bar = _viridis(np.linspace(0.5 / n, 1 - 0.5 / n, n))[:, None, :3]  # (n, 1, 3), row 0 low
    rec.log(f"{entity}/colorbar", rr.Transform3D(translation=[x0, y0, 0.0],
                                                 scale=[width, height / n, 1.0]), static=True)
    rec.log(f"{entity}/colorbar", rr.Image(np.ascontiguousarray(bar), draw_order=-5),
            static=True)
    ticks = np.linspace(0, vmax, 5)
    rec.log(f"{entity}/colorbar_ticks", rr.Points2D(
        np.stack([np.full(5, x0 + width + 0.03 * span_x), y0 + ticks / vmax * height], 1),
        radii=-0.01, colors=(60, 60, 60, 255),
        labels=[f"{t:.0f}" for t in ticks[:-1]] + [f"N_T {vmax:.0f} D/U"], show_labels=True,
        draw_order=2), static=True)
    swatch = [x0 + width / 2, gy[0] + 0.12 * span_y]
    rec.log(f"{entity}/not_reached", rr.Points2D([swatch], radii=-6.0,
                                                 colors=[NOT_REACHED_COLOR], draw_order=2),
            static=True)
    # (a label takes its point's colour: a dark point carries it)
    rec.log(f"{entity}/not_reached/label", rr.Points2D(
        [[swatch[0], swatch[1] - 0.02 * span_y]], radii=-0.01, colors=(60, 60, 60, 255),
        labels=["not reached"], show_labels=True, draw_order=2), static=True)


def _trajectories(rec, entity, res: Results, rows: np.ndarray, max_trails: int, limit) -> int:
    """Whole paths of an even subset of a phase's rows (static line strips), coloured by
    final status, with a label per strip that hover and selection show."""
    import rerun as rr

    pick = rows[strided(len(rows), max_trails)]
    end = end_index(res.trajectory[pick])
    pick, end = pick[end >= 1], end[end >= 1]
    if len(pick) == 0:
        return 0
    strips = [res.trajectory[r, :e + 1, :2] for r, e in zip(pick, end)]
    status = res.status[pick].astype(np.uint16)
    labels = []
    for r in pick:
        nt = res.nav_time[r]
        text = f"row {r}: {STATUS_NAMES.get(int(res.status[r]), '?')}"
        text += f", N_T = {nt:.2f}" if np.isfinite(nt) else ""
        if limit is not None and np.isfinite(limit[0][r]):
            text += f", T* = {limit[0][r]:.2f}"
        labels.append(text)
    rec.log(entity, rr.LineStrips2D(strips, class_ids=status, colors=trail_colors(status),
                                    radii=TRAIL_RADIUS, labels=labels, show_labels=False,
                                    draw_order=20), static=True)
    rec.log(f"{entity}/ends", rr.Points2D(
        [s[-1] for s in strips], class_ids=status, radii=-2.0, labels=labels,
        show_labels=False, draw_order=30), static=True)
    rec.log(entity, rr.AnyValues(row=pick.astype(np.int64),
                                 start_x=res.start[pick, 0].astype(np.float64),
                                 start_y=res.start[pick, 1].astype(np.float64),
                                 nav_time=res.nav_time[pick].astype(np.float64)), static=True)
    return len(pick)
