"""The writer shared by ``taichinav view`` and the live logger: the static scene, the swimmers
and their trails, and the plots, on both timelines (see :mod:`.geometry`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..analysis.metrics import min_image
from ..navigation.results import REACHED, RUNNING, STATUS_NAMES, TIMED_OUT, Results
from ..wake.file import Wake
from .geometry import (
    BODY_COLOR,
    MAX_TARGET_RINGS,
    RING_RADIUS,
    SLICE,
    SLICE_XY,
    START_COLOR,
    START_RADIUS,
    STATUS_COLORS,
    STATUS_LABELS,
    STEP_TIMELINE,
    SWIMMER_RADIUS,
    TARGET_COLOR,
    TARGET_RADIUS,
    TARGET_RING,
    TIMELINE,
    TRAIL_RADIUS,
    WAKE_TIMELINE,
    SliceGeometry,
    end_index,
    grid_lines,
    group_name,
    navigation_region,
    pad3,
    release_groups,
    selected_rows,
    trail_colors,
)


class ViewError(ValueError):
    """A recording cannot be made (one sentence: what and why)."""


@dataclass(frozen=True)
class RecordingOptions:
    """What goes into a recording and how finely it is decimated.

    Attributes
    ----------
    wake : bool
        Log the wake (vorticity slice; Q iso-surfaces in 3D).
    wake_every : float, D/U
        Sim time between vorticity frames.
    mesh_every : float, D/U
        Sim time between Q iso-surface frames (3D); their size dominates a 3D recording.
    q_levels : tuple of float, (U/D)^2
        Q iso values (the paper draws 0.5 and 0.1).
    mesh_step : int
        Marching-cubes step in grid nodes (2 makes meshes about 4x smaller and extraction
        much faster than 1).
    slice_z : float or None, D
        z of the vorticity slice (3D); default: the median start z of the swimmers.
    vorticity_range : float or None, U/D
        Colour scale: omega_z in [-range, range]; default: the 99.5th percentile of
        |omega_z| on the first frame.
    max_swimmers : int
        Draw at most this many swimmers (evenly strided over the rows); the plots use all.
    max_trails : int
        Of the drawn swimmers, at most this many (evenly strided) leave a trail; the others
        are points only (30,000 trails are a grey haze).
    map_trails : int
        A reachability map draws the whole paths of at most this many rows per phase.
    trail_time : float, D/U
        A trail shows the last trail_time of its swimmer's path (0: the whole path so far).
    slice_nodes : int
        At most this many nodes along each axis of the 3D-view vorticity mesh.
    max_wake_frames, max_mesh_frames : int
        Caps on the number of vorticity and Q-mesh frames: a long run gets a coarser cadence
        (wake_every, mesh_every stretched by whole multiples) rather than a huge file.
    mesh_budget_mb : float, MB
        Budget for all Q meshes (uncompressed; the .rrd is smaller). When a frame would
        overdraw its share, the marching-cubes step grows (up to 4) for it and the frames
        after it; a frame still too big at step 4 is left out (the previous one stays shown).
    """

    wake: bool = True
    wake_every: float = 0.25
    mesh_every: float = 0.5
    q_levels: tuple = (0.5, 0.1)
    mesh_step: int = 1
    slice_z: float | None = None
    vorticity_range: float | None = None
    max_swimmers: int = 5000
    max_trails: int = 500
    map_trails: int = 60
    trail_time: float = 3.0
    slice_nodes: int = 160
    max_wake_frames: int = 2000
    max_mesh_frames: int = 200
    mesh_budget_mb: float = 200.0


def _rr():
    import rerun as rr

    return rr


class Writer:
    """Logs one (results, wake) pair into a RecordingStream.

    t0 : wake time of the first release (D/U): TIMELINE = wake time - t0.
    dt : the plant step (D/U): STEP_TIMELINE = round((wake time - t0) / dt); None: none.
    """

    def __init__(self, rec, wake: Wake | None, dim: int, options: RecordingOptions,
                 t0: float = 0.0, dt: float | None = None):
        self.rec = rec
        self.dt = float(dt) if dt else None
        self.wake = wake
        self.dim = dim
        self.opt = options
        self.t0 = float(t0)
        self.slice: SliceGeometry | None = None
        self.region = None  # ((x0, x1), (y0, y1)) framed by the views, D
        self.radius = SWIMMER_RADIUS  # of the swimmer points (see swimmer_radius)

    # -- time --
    def indexes(self, wake_times: np.ndarray) -> list:
        rr = _rr()
        w = np.asarray(wake_times, np.float64)
        steps = [] if self.dt is None else [rr.TimeColumn(STEP_TIMELINE, sequence=np.rint(
            (w - self.t0) / self.dt).astype(np.int64))]
        return [rr.TimeColumn(TIMELINE, duration=w - self.t0),
                rr.TimeColumn(WAKE_TIMELINE, duration=w), *steps]

    def set_time(self, wake_time: float):
        self.rec.set_time(TIMELINE, duration=float(wake_time) - self.t0)
        self.rec.set_time(WAKE_TIMELINE, duration=float(wake_time))
        if self.dt is not None:
            self.rec.set_time(STEP_TIMELINE, sequence=int(round((wake_time - self.t0)
                                                                / self.dt)))

    # -- static scene --
    def log_static(self, start, target, radius: float, statuses=None):
        """Starts, targets, body, annotation context, the slice's frame and legend.

        statuses: the status ids the legend lists (default: navigating, reached, timed out).
        """
        rr = _rr()
        rec = self.rec
        start3, target3 = pad3(start), pad3(target)
        legend = rr.AnnotationContext([rr.AnnotationInfo(id=i, label=STATUS_LABELS[i],
                                                         color=STATUS_COLORS[i])
                                       for i in sorted(STATUS_COLORS)])
        rec.log("world", legend, static=True)  # swimmer class id = status
        rec.log(SLICE, legend, static=True)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
        rec.log("world/starts", rr.Points3D(start3, radii=START_RADIUS, colors=START_COLOR,
                                            show_labels=False), static=True)
        rec.log("world/targets", rr.Points3D(target3, radii=TARGET_RADIUS, colors=TARGET_COLOR,
                                             show_labels=False), static=True)
        rings = len(np.unique(np.round(target3, 6), axis=0)) <= MAX_TARGET_RINGS
        if rings:
            rec.log("world/targets/success_radius",
                    rr.Ellipsoids3D(centers=target3, half_sizes=np.full_like(target3, radius),
                                    colors=(*TARGET_COLOR[:3], 160), line_radii=RING_RADIUS,
                                    fill_mode="majorwireframe"), static=True)
        w = self.wake
        body = False
        if w is not None:
            (x0, x1), (y0, y1) = w.bounds()[:2]
            body = x0 < 0 < x1 and y0 < 0 < y1  # the cylinder sits at the origin
        if body:
            span = (w.span or (w.z[-1] - w.z[0])) if w.dim == 3 else 0.05
            z0 = float(w.z[0]) if w.dim == 3 else -0.025
            rec.log("world/body", rr.Cylinders3D(lengths=[span], radii=[0.5],
                                                 centers=[[0, 0, z0 + span / 2]],
                                                 colors=BODY_COLOR), static=True)
        # the slice: y flipped on screen (Rerun's 2D views point y down), D below
        rec.log(SLICE_XY, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        self.region = navigation_region(np.concatenate([start3, target3]), body=body)
        rec.log(f"{SLICE_XY}/starts", rr.Points2D(start3[:, :2], radii=START_RADIUS,
                                                  colors=START_COLOR, show_labels=False,
                                                  draw_order=25), static=True)
        rec.log(f"{SLICE_XY}/targets", rr.Ellipses2D(
            centers=target3[:, :2], half_sizes=np.full((len(target3), 2), TARGET_RING),
            colors=TARGET_COLOR,
            line_radii=RING_RADIUS, show_labels=False, draw_order=26), static=True)
        if rings:
            rec.log(f"{SLICE_XY}/targets/success_radius",
                    rr.Ellipses2D(centers=target3[:, :2],
                                  half_sizes=np.full((len(target3), 2), radius),
                                  colors=(*TARGET_COLOR[:3], 200), line_radii=RING_RADIUS,
                                  show_labels=False, draw_order=26), static=True)
        if body:
            rec.log(f"{SLICE_XY}/body", rr.Points2D([[0.0, 0.0]], radii=0.5, colors=BODY_COLOR,
                                                    draw_order=5), static=True)
        self._log_frame(statuses)
        if w is not None:
            z = float(np.median(start3[:, 2])) if w.dim == 3 else 0.0
            if self.opt.slice_z is not None:
                z = self.opt.slice_z
            self.slice = SliceGeometry(w, z, self.opt.slice_nodes)

    def _log_frame(self, statuses):
        """Coordinate lines every 1 D with tick labels, and the legend, in the slice."""
        rr = _rr()
        (x0, x1), (y0, y1) = self.region
        seg, _, _ = grid_lines((np.floor(x0), np.ceil(x1)), (np.floor(y0), np.ceil(y1)))
        self.rec.log(f"{SLICE_XY}/grid", rr.LineStrips2D(seg, radii=-0.5,
                                                         colors=(200, 200, 200, 255),
                                                         draw_order=1), static=True)
        _, pos, lab = grid_lines((x0 + 0.3, x1 - 0.3), (y0 + 0.25, y1 - 0.3))
        # x ticks along the bottom, y ticks along the right edge (the legend is top left)
        pos = [[p[0], p[1]] if lab_.startswith("x") else [x1 - 0.3, p[1]]
               for p, lab_ in zip(pos, lab)]
        self.rec.log(f"{SLICE_XY}/grid/ticks", rr.Points2D(
            pos, radii=-0.01, colors=(90, 90, 90, 255), labels=lab, show_labels=True,
            draw_order=2), static=True)
        ids = sorted(set(statuses) if statuses is not None else {RUNNING, REACHED, TIMED_OUT})
        n = len(ids) + 2
        at = np.stack([np.full(n, x0 + 0.9), y1 - 0.35 - 0.4 * np.arange(n)], 1)
        self.rec.log(f"{SLICE_XY}/legend", rr.Points2D(at[:-2], class_ids=ids, radii=-4.0,
                                                       show_labels=True, draw_order=40),
                     static=True)
        # (an ellipse's label lands on the wrong side of the y flip: a point carries it)
        self.rec.log(f"{SLICE_XY}/legend/target", rr.Ellipses2D(
            centers=at[-2:-1], half_sizes=[[TARGET_RING, TARGET_RING]], colors=TARGET_COLOR,
            line_radii=RING_RADIUS, draw_order=40), static=True)
        self.rec.log(f"{SLICE_XY}/legend/labels", rr.Points2D(
            at[-2:], colors=[TARGET_COLOR, START_COLOR], radii=[-0.01, START_RADIUS],
            labels=["target", "start"], show_labels=True, draw_order=40), static=True)

    # -- swimmers: bulk (file) --
    def send_group(self, k: int, times: np.ndarray, positions: np.ndarray, status: np.ndarray,
                   rows: np.ndarray, trail: np.ndarray, extra: dict | None = None):
        """One release group: wake `times` (S,), positions (S, n, 3), status (S, n) (class
        ids: the annotation context names and colours them), rows (n,) results rows, trail
        (n,) bool: those that leave a trail; `extra`: more per-swimmer static values (name ->
        (n,) array) next to ``row``. The swimmer holds its last sample once it stopped."""
        rr = _rr()
        rec = self.rec
        name = group_name(k)
        s, n = positions.shape[:2]
        status = status.astype(np.uint16)
        idx = self.indexes(times)
        sw, sl = f"world/swimmers/{name}", f"{SLICE_XY}/swimmers/{name}"
        rec.log(sw, rr.AnyValues(row=np.asarray(rows, np.int64), **(extra or {})), static=True)
        rec.log(sw, rr.Points3D.from_fields(radii=self.radius, show_labels=False),
                static=True)
        rec.log(sl, rr.Points2D.from_fields(radii=self.radius, show_labels=False,
                                            draw_order=30), static=True)
        rec.send_columns(sw, indexes=idx, columns=rr.Points3D.columns(
            positions=positions.reshape(-1, 3), class_ids=status.reshape(-1)).partition(
            np.full(s, n)))
        rec.send_columns(sl, indexes=idx, columns=rr.Points2D.columns(
            positions=positions[..., :2].reshape(-1, 2),
            class_ids=status.reshape(-1)).partition(np.full(s, n)))
        # trail segments: sample j-1 -> j of every trailing swimmer still moving at j
        end = np.argmax(np.append(status != RUNNING, np.ones((1, n), bool), axis=0), axis=0)
        sj, si = np.nonzero((np.arange(1, s)[:, None] <= end[None, :]) & trail[None, :])
        seg = np.stack([positions[sj, si], positions[sj + 1, si]], 1)
        if self.wake is not None and self.wake.span is not None:
            # a swimmer that crosses the periodic span re-enters on the other side: no segment
            ok = np.abs(seg[:, 1, 2] - seg[:, 0, 2]) < self.wake.span / 2
            sj, si, seg = sj[ok], si[ok], seg[ok]
        counts = np.bincount(sj, minlength=s - 1)
        has = counts > 0
        if not has.any():
            return
        seg_status = status[sj + 1, si]
        sidx = self.indexes(times[1:][has])
        cols = trail_colors(seg_status)
        for entity, arch, strips in (
                (f"world/trajectories/{name}", rr.LineStrips3D, seg),
                (f"{SLICE_XY}/trajectories/{name}", rr.LineStrips2D, seg[..., :2])):
            kw = {"draw_order": 20} if arch is rr.LineStrips2D else {}
            rec.log(entity, arch.from_fields(radii=TRAIL_RADIUS, show_labels=False, **kw),
                    static=True)
            rec.send_columns(entity, indexes=sidx, columns=arch.columns(
                strips=strips, class_ids=seg_status, colors=cols).partition(counts[has]))

    # -- swimmers: one step (live) --
    def log_step_static(self, name: str, rows: np.ndarray):
        rr = _rr()
        sw = f"world/swimmers/{name}"
        self.rec.log(sw, rr.AnyValues(row=np.asarray(rows, np.int64)), static=True)
        self.rec.log(sw, rr.Points3D.from_fields(radii=self.radius, show_labels=False),
                     static=True)
        self.rec.log(f"{SLICE_XY}/swimmers/{name}", rr.Points2D.from_fields(
            radii=self.radius, show_labels=False, draw_order=30), static=True)
        for entity, arch in ((f"world/trajectories/{name}", rr.LineStrips3D),
                             (f"{SLICE_XY}/trajectories/{name}", rr.LineStrips2D)):
            kw = {"draw_order": 20} if arch is rr.LineStrips2D else {}
            self.rec.log(entity, arch.from_fields(radii=TRAIL_RADIUS, show_labels=False, **kw),
                         static=True)

    def log_step(self, name: str, t: float, positions: np.ndarray, status: np.ndarray,
                 previous: np.ndarray | None, moved: np.ndarray | None,
                 trail: np.ndarray | None = None):
        """Swimmers of one entity at wake time t; segments from `previous` for those that
        `moved` (and leave a trail)."""
        rr = _rr()
        rec = self.rec
        ids = np.asarray(status).astype(np.uint16)
        p3 = pad3(positions)
        self.set_time(t)
        rec.log(f"world/swimmers/{name}", rr.Points3D(p3, class_ids=ids))
        rec.log(f"{SLICE_XY}/swimmers/{name}", rr.Points2D(p3[:, :2], class_ids=ids))
        if previous is None or moved is None:
            return
        moved = moved if trail is None else moved & trail
        if self.wake is not None and self.wake.span is not None:
            moved = moved & (np.abs(p3[:, 2] - pad3(previous)[:, 2]) < self.wake.span / 2)
        if np.any(moved):
            seg = np.stack([pad3(previous)[moved], p3[moved]], 1)
            cols = trail_colors(ids[moved])
            rec.log(f"world/trajectories/{name}",
                    rr.LineStrips3D(seg, class_ids=ids[moved], colors=cols))
            rec.log(f"{SLICE_XY}/trajectories/{name}",
                    rr.LineStrips2D(seg[..., :2], class_ids=ids[moved], colors=cols))

    # -- plots --
    def log_plots(self, res: Results, max_swimmers: int | None = None):
        """Fraction reached, swimmers by status and mean distance over time; per-row N_T.

        Fraction reached and the status counts use every computed row; the mean distance uses
        at most max_swimmers of them (the drawn ones), which bounds its (times, rows) array.
        """
        rr = _rr()
        rec = self.rec
        done = np.flatnonzero(res.status != RUNNING)
        if len(done) == 0:
            return
        tt = res.time.astype(np.float64)
        rel = res.release_time[done].astype(np.float64)
        end = end_index(res.trajectory[done])
        # when each swimmer stopped: recorded exactly (end_time), else its last saved slot
        t_end = rel + np.where(np.isfinite(res.end_time[done]), res.end_time[done],
                               tt[np.maximum(end, 0)])
        releases, _ = release_groups(rel)
        grid = np.unique(np.round((releases[:, None] + tt[None, :]) * 1e9).astype(np.int64))
        grid = grid / 1e9
        grid = grid[grid <= t_end.max() + 1e-9]
        eps = 1e-9
        final = res.status[done]
        reached_at = np.where(final == REACHED, rel + res.nav_time[done], np.inf)
        frac = np.searchsorted(np.sort(reached_at), grid + eps) / res.n
        active = (np.searchsorted(np.sort(rel), grid + eps)
                  - np.searchsorted(np.sort(t_end), grid + eps))
        counts = {RUNNING: active}
        for s in np.unique(final):
            counts[int(s)] = np.searchsorted(np.sort(t_end[final == s]), grid + eps)
        # mean distance of the released swimmers (held sample at each grid time)
        sel = selected_rows(res, max_swimmers or self.opt.max_swimmers)
        traj = res.trajectory[sel]
        rel_s = res.release_time[sel].astype(np.float64)
        end_s = np.maximum(end_index(traj), 0)
        step = tt[1] - tt[0] if len(tt) > 1 else 1.0
        j = np.floor((grid[:, None] - rel_s[None, :]) / step + 1e-6).astype(np.int64)
        released = j >= 0
        jj = np.clip(j, 0, end_s[None, :])
        sep = traj[np.arange(len(sel))[None, :], jj] - res.target[sel][None].astype(np.float32)
        if self.wake is not None:
            sep = min_image(sep, self.wake.span)
        dist = np.linalg.norm(sep, axis=-1)
        n_rel = released.sum(1)
        mean_d = np.where(n_rel > 0, np.sum(np.where(released, dist, 0), 1)
                          / np.maximum(n_rel, 1), np.nan)
        idx = self.indexes(grid)
        series = [("plots/fraction_reached", frac, "fraction reached", STATUS_COLORS[REACHED]),
                  ("plots/mean_distance", mean_d, "mean |x - target| (D)", (60, 60, 200))]
        series += [(f"plots/status/{STATUS_NAMES[s].replace(' ', '_')}", c.astype(np.float64),
                    STATUS_LABELS[s], STATUS_COLORS[s]) for s, c in sorted(counts.items())]
        for entity, values, label, color in series:
            rec.log(entity, rr.SeriesLines(colors=color, names=label, widths=2.0), static=True)
            rec.send_columns(entity, indexes=idx, columns=rr.Scalars.columns(scalars=values))
        counts, edges = nav_time_histogram(res)
        rec.log("plots/nav_time", rr.BarChart(counts, abscissa=(edges[:-1] + edges[1:]) / 2,
                                              widths=np.diff(edges).astype(np.float32),
                                              color=STATUS_COLORS[REACHED]), static=True)


def nav_time_histogram(res: Results, bins: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """How many reached swimmers took each N_T: (bins,) counts and (bins + 1,) edges in D/U,
    from 0 to the largest N_T (or max_time)."""
    nt = res.nav_time[(res.status == REACHED) & np.isfinite(res.nav_time)].astype(np.float64)
    top = float(nt.max()) if len(nt) else 1.0
    counts, edges = np.histogram(nt, bins=bins, range=(0.0, max(top, 1e-6)))
    return counts.astype(np.float64), edges
