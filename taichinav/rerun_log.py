"""Rerun recordings of navigation runs: every bit of Rerun logging in taichinav lives here.

Two ways in:

* :func:`record_results` turns a finished (or partial) results file and its wake into a
  recording (a ``.rrd`` file or a spawned viewer): ``taichinav view RESULTS``.
* :class:`LiveLogger` logs a run while it goes: ``taichinav run CONFIG --rerun [FILE.rrd]``.

Timeline: ``sim_time``, the wake time in D/U (a swimmer released at wake time r is at
``r + t`` after navigating for t). Entity paths (dim 2 results live in the z = 0 plane):

========================================  =====================================================
``world/body``                            the cylinder (static)
``world/starts``, ``world/targets``       every scenario's start and target (static)
``world/targets/success_radius``          wire spheres of the success radius (static)
``world/swimmers/phase_<k>``              swimmers released at the k-th release time, points
                                          whose class id is the status (the annotation context
                                          on ``world`` and ``slice`` names and colours it);
                                          static ``AnyValues``: ``row`` (the results row of
                                          each point; ``view`` adds ``nav_time``, ``energy``,
                                          ``final_status``). Live logging names batches after
                                          the first ``phase_<k>_batch<b>``
``world/trajectories/phase_<k>``          one segment per swimmer and saved step; the
                                          blueprint shows their whole history up to the cursor
                                          (growing line strips)
``world/wake/vorticity``                  omega_z on a z-slice, a coloured mesh (static
                                          geometry, colours over time)
``world/wake/q_0_5``, ``q_0_1``           3D: Q-criterion iso-surfaces (Q = 0.5, 0.1),
                                          meshes coloured by omega_z
``slice/vorticity``                       omega_z on the slice as an image (pixel coordinates)
``slice/swimmers/phase_<k>`` ...          the same swimmers, trajectories, starts, targets and
                                          body projected on the slice, in pixels
``plots/fraction_reached``                fraction of all scenarios that reached by sim_time
``plots/mean_distance``                   mean |x - x_target| of the released swimmers, D
``plots/active``                          number of swimmers still navigating
``plots/nav_time``                        per-swimmer N_T (bar chart over results rows; 0 where
                                          the target was not reached), static
========================================  =====================================================

Sim time is a duration timeline, so the viewer prints D/U as seconds. Rows still at status 0
(not computed: an interrupted run) are left out.

Cost (2-core CPU, `python bench/rerun_cost.py`): the paper's 3D wake crossing (300 swimmers,
max_time 40 D/U, analytic karman3d wake 141 x 81 x 40 nodes) records to 36 MB in about 7 s
with the defaults (2D: 2.7 MB, 1.3 s). Live logging spends about 2.2 s of a 40 s run (5.6 %),
0.4 s of it during the run and the rest (wake, plots) after the last batch.
"""

from __future__ import annotations

import os
import time
import uuid
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .analysis import min_image
from .paths import new_part, publish
from .results import HIT_BODY, LEFT_FIELD, REACHED, RUNNING, STATUS_NAMES, TIMED_OUT, Results
from .wakefile import Wake

TIMELINE = "sim_time"
APPLICATION_ID = "taichinav"

#: RGBA per status; RUNNING is the colour of a swimmer still navigating.
STATUS_COLORS = {
    RUNNING: (235, 235, 235, 255),
    REACHED: (40, 200, 90, 255),
    TIMED_OUT: (250, 165, 30, 255),
    LEFT_FIELD: (225, 55, 55, 255),
    HIT_BODY: (165, 85, 225, 255),
}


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
    slice_nodes: int = 160
    max_wake_frames: int = 2000
    max_mesh_frames: int = 200
    mesh_budget_mb: float = 200.0


# ---- small helpers ------------------------------------------------------------------------

def _rr():
    import rerun as rr

    return rr


def group_name(k: int) -> str:
    return f"phase_{k}"


def q_entity(level: float) -> str:
    return "world/wake/q_" + f"{level:g}".replace(".", "_")


def release_groups(release_time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique release times (sorted) and each row's index into them."""
    key = np.round(np.asarray(release_time, np.float64) * 1e6).astype(np.int64)
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    return np.asarray(release_time, np.float64)[first], inverse.reshape(-1)


def _pad3(p: np.ndarray) -> np.ndarray:
    """(..., 2 or 3) -> (..., 3) float32 (2D points go to the z = 0 plane)."""
    p = np.asarray(p, np.float32)
    if p.shape[-1] == 3:
        return p
    return np.concatenate([p, np.zeros(p.shape[:-1] + (1,), np.float32)], axis=-1)


# ColorBrewer's 11-class RdBu, reversed (negative blue, positive red), as anchors of a LUT
_DIVERGING = np.array([(5, 48, 97), (33, 102, 172), (67, 147, 195), (146, 197, 222),
                       (209, 229, 240), (247, 247, 247), (253, 219, 199), (244, 165, 130),
                       (214, 96, 77), (178, 24, 43), (103, 0, 31)], np.float64)
_LUT = np.stack([np.interp(np.linspace(0, 10, 256), np.arange(11), _DIVERGING[:, c])
                 for c in range(3)], 1).round().astype(np.uint8)


def _colormap(values: np.ndarray, vmax: float) -> np.ndarray:
    """Diverging blue-white-red RGB uint8 colours for values in [-vmax, vmax]."""
    idx = np.clip((np.asarray(values) / max(vmax, 1e-12) * 0.5 + 0.5) * 255, 0, 255)
    return _LUT[idx.astype(np.int32)]


def _end_index(trajectory: np.ndarray) -> np.ndarray:
    """(N,) index of the last finite saved sample of each trajectory (-1: none)."""
    finite = np.all(np.isfinite(trajectory), axis=-1)
    n_saved = finite.shape[1]
    last = n_saved - 1 - np.argmax(finite[:, ::-1], axis=1)
    return np.where(finite.any(axis=1), last, -1)


class _SliceGeometry:
    """Maps wake (x, y) to pixels of the slice image and builds the 3D slice mesh."""

    def __init__(self, wake: Wake, z: float, max_nodes: int):
        self.x, self.y = wake.x, wake.y
        self.dx, self.dy = wake.spacing[0], wake.spacing[1]
        self.z = -0.02  # 2D: just below the swimmers' plane z = 0
        self.k = 0
        if wake.dim == 3:
            self.k = int(np.clip(round((z - wake.z[0]) / wake.spacing[2]), 0, len(wake.z) - 1))
            self.z = float(wake.z[self.k])
        self.stride = (max(1, int(np.ceil(len(self.x) / max_nodes))),
                       max(1, int(np.ceil(len(self.y) / max_nodes))))

    def pixels(self, p: np.ndarray) -> np.ndarray:
        """(..., >=2) wake points -> (..., 2) float32 pixel coordinates (pixel centres at .5)."""
        p = np.asarray(p)
        u = (p[..., 0] - self.x[0]) / self.dx + 0.5
        v = (self.y[-1] - p[..., 1]) / self.dy + 0.5
        return np.stack([u, v], -1).astype(np.float32)

    def image(self, omega_z_2d: np.ndarray, vmax: float) -> np.ndarray:
        """(nx, ny) omega_z -> (ny, nx, 3) uint8 image, row 0 at the largest y."""
        return np.ascontiguousarray(_colormap(omega_z_2d.T[::-1], vmax))

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        sx, sy = self.stride
        xs, ys = self.x[::sx], self.y[::sy]
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        verts = np.stack([X, Y, np.full_like(X, self.z)], -1).reshape(-1, 3).astype(np.float32)
        nx, ny = len(xs), len(ys)
        i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
        a = (i * ny + j).ravel()
        tri = np.concatenate([np.stack([a, a + ny, a + ny + 1], 1),
                              np.stack([a, a + ny + 1, a + 1], 1)]).astype(np.uint32)
        return verts, tri

    def mesh_colors(self, omega_z_2d: np.ndarray, vmax: float) -> np.ndarray:
        sx, sy = self.stride
        return _colormap(omega_z_2d[::sx, ::sy].reshape(-1), vmax)


# ---- the writer shared by the file viewer and the live logger ------------------------------

class _Writer:
    """Logs one (results, wake) pair into a RecordingStream."""

    def __init__(self, rec, wake: Wake | None, dim: int, options: RecordingOptions):
        self.rec = rec
        self.wake = wake
        self.dim = dim
        self.opt = options
        self.slice: _SliceGeometry | None = None
        self.vortical = None
        self.vmax = options.vorticity_range
        self._frames_logged: set[int] = set()
        self.mesh_step = max(1, int(options.mesh_step))
        self.mesh_bytes = 0
        self.mesh_frames = 0  # logged
        self._mesh_frames_seen = 0
        self._cache: dict[int, dict] = {}

    # -- static scene --
    def log_static(self, start, target, radius: float, slice_z: float | None = None):
        rr = _rr()
        rec = self.rec
        start3, target3 = _pad3(start), _pad3(target)
        legend = rr.AnnotationContext([rr.AnnotationInfo(id=i, label=STATUS_NAMES[i],
                                                         color=STATUS_COLORS[i])
                                       for i in sorted(STATUS_COLORS)])
        rec.log("world", legend, static=True)  # swimmer class id = status
        rec.log("slice", legend, static=True)
        rec.log("world/starts", rr.Points3D(start3, radii=0.06, colors=(70, 130, 255)),
                static=True)
        rec.log("world/targets", rr.Points3D(target3, radii=0.06, colors=(255, 215, 0)),
                static=True)
        rec.log("world/targets/success_radius",
                rr.Ellipsoids3D(centers=target3, half_sizes=np.full_like(target3, radius),
                                colors=(255, 215, 0, 90), fill_mode="majorwireframe"), static=True)
        w = self.wake
        if w is not None:
            span = (w.span or (w.z[-1] - w.z[0])) if w.dim == 3 else 0.05
            z0 = float(w.z[0]) if w.dim == 3 else -0.025
            (x0, x1), (y0, y1) = w.bounds()[:2]
            body = x0 < 0 < x1 and y0 < 0 < y1  # the cylinder sits at the origin
            if body:
                rec.log("world/body", rr.Cylinders3D(lengths=[span], radii=[0.5],
                                                     centers=[[0, 0, z0 + span / 2]],
                                                     colors=(150, 150, 150)), static=True)
            z = slice_z if slice_z is not None else (float(np.median(start3[:, 2]))
                                                     if w.dim == 3 else 0.0)
            if self.opt.slice_z is not None:
                z = self.opt.slice_z
            self.slice = sl = _SliceGeometry(w, z, self.opt.slice_nodes)
            px = sl.pixels
            rec.log("slice/starts", rr.Points2D(px(start3), radii=0.06 / sl.dx,
                                                colors=(70, 130, 255)), static=True)
            rec.log("slice/targets", rr.Points2D(px(target3), radii=radius / sl.dx,
                                                 colors=(255, 215, 0, 70)), static=True)
            if body:
                rec.log("slice/body", rr.Points2D(px(np.zeros((1, 3))), radii=0.5 / sl.dx,
                                                  colors=(150, 150, 150)), static=True)
            if self.opt.wake:
                verts, tri = sl.mesh()
                rec.log("world/wake/vorticity",
                        rr.Mesh3D(vertex_positions=verts, triangle_indices=tri), static=True)

    # -- swimmers: bulk (file) --
    def send_group(self, k: int, times: np.ndarray, positions: np.ndarray, status: np.ndarray,
                   rows: np.ndarray, seg_times: np.ndarray, segments: np.ndarray,
                   seg_status: np.ndarray, seg_counts: np.ndarray, extra: dict | None = None):
        """One release group: `times` (S,), positions (S, n, 3), status (S, n) (class ids:
        the annotation context names and colours them); trajectory segments (M, 2, 3) with
        their status (M,), seg_counts (len(seg_times),) segments per time; `extra`: more
        per-swimmer static values (name -> (n,) array) next to ``row``."""
        status = status.reshape(-1).astype(np.uint16)
        seg_status = seg_status.astype(np.uint16)
        rr = _rr()
        rec = self.rec
        name = group_name(k)
        s, n = positions.shape[:2]
        idx = [rr.TimeColumn(TIMELINE, duration=times)]
        rec.log(f"world/swimmers/{name}",
                rr.AnyValues(row=np.asarray(rows, np.int64), **(extra or {})), static=True)
        rec.send_columns(f"world/swimmers/{name}", indexes=idx,
                         columns=rr.Points3D.columns(positions=positions.reshape(-1, 3),
                                                     class_ids=status,
                                                     radii=np.full(s * n, 0.07, np.float32)
                                                     ).partition(np.full(s, n)))
        if self.slice is not None:
            rec.send_columns(f"slice/swimmers/{name}", indexes=idx,
                             columns=rr.Points2D.columns(
                                 positions=self.slice.pixels(positions).reshape(-1, 2),
                                 class_ids=status,
                                 radii=np.full(s * n, 0.07 / self.slice.dx, np.float32)
                             ).partition(np.full(s, n)))
        if len(seg_times):
            sidx = [rr.TimeColumn(TIMELINE, duration=seg_times)]
            rec.send_columns(f"world/trajectories/{name}", indexes=sidx,
                             columns=rr.LineStrips3D.columns(strips=segments,
                                                             class_ids=seg_status
                                                             ).partition(seg_counts))
            if self.slice is not None:
                rec.send_columns(f"slice/trajectories/{name}", indexes=sidx,
                                 columns=rr.LineStrips2D.columns(
                                     strips=self.slice.pixels(segments),
                                     class_ids=seg_status).partition(seg_counts))

    # -- swimmers: one step (live) --
    def log_step(self, name: str, t: float, positions: np.ndarray, status: np.ndarray,
                 previous: np.ndarray | None, moved: np.ndarray | None):
        rr = _rr()
        rec = self.rec
        ids = np.asarray(status).astype(np.uint16)
        p3 = _pad3(positions)
        rec.set_time(TIMELINE, duration=t)
        rec.log(f"world/swimmers/{name}", rr.Points3D(p3, class_ids=ids, radii=0.07))
        if self.slice is not None:
            rec.log(f"slice/swimmers/{name}", rr.Points2D(self.slice.pixels(p3), class_ids=ids,
                                                           radii=0.07 / self.slice.dx))
        if previous is not None and moved is not None and self.wake is not None \
                and self.wake.span is not None:
            moved = moved & (np.abs(p3[:, 2] - _pad3(previous)[:, 2]) < self.wake.span / 2)
        if previous is not None and moved is not None and np.any(moved):
            seg = np.stack([_pad3(previous)[moved], p3[moved]], 1)
            rec.log(f"world/trajectories/{name}", rr.LineStrips3D(seg,
                                                                  class_ids=ids[moved]))
            if self.slice is not None:
                rec.log(f"slice/trajectories/{name}",
                        rr.LineStrips2D(self.slice.pixels(seg), class_ids=ids[moved]))

    # -- wake --
    def _fields(self, index: int, full: bool) -> dict:
        """omega_z on the slice (cached for every snapshot) and, with full=True, the whole
        snapshot's fields (only the latest one is kept: 3D fields are large)."""
        if index in self._cache and (not full or self._cache[index].get("full") is not None):
            return self._cache[index]
        if self.vortical is None:
            from .vortical import Vortical

            self.vortical = Vortical(self.wake)
        if full:
            f = self.vortical.snapshot(index)
            oz = f["omega_z"] if self.dim == 2 else f["omega_z"][:, :, self.slice.k]
        else:
            f = None
            oz = self.vortical.omega_z_plane(index, self.slice.k)
        if self.wake.solid is not None:
            solid = self.wake.solid if self.dim == 2 else self.wake.solid[:, :, self.slice.k]
            oz = np.where(solid != 0, 0.0, oz).astype(np.float32)
        for v in self._cache.values():
            v["full"] = None
        if len(self._cache) >= 1024:  # long non-periodic wakes: keep the cache bounded
            self._cache.pop(next(iter(self._cache)))
        self._cache[index] = {"slice": np.ascontiguousarray(oz), "full": f if full else None}
        return self._cache[index]

    def log_wake_until(self, t_lo: float, t_hi: float):
        """Vorticity frames (and Q meshes in 3D) at every cadence time in [t_lo, t_hi]."""
        if self.wake is None or not self.opt.wake or self.slice is None:
            return
        rr = _rr()
        rec = self.rec
        opt = self.opt
        every = opt.wake_every
        n_frames = int(np.floor((t_hi - t_lo) / every + 1e-9)) + 1
        if n_frames > opt.max_wake_frames:
            every *= int(np.ceil(n_frames / opt.max_wake_frames))
            n_frames = int(np.floor((t_hi - t_lo) / every + 1e-9)) + 1
        mesh_ratio = max(1, int(np.rint(opt.mesh_every / every)))
        if n_frames / mesh_ratio > opt.max_mesh_frames:
            mesh_ratio *= int(np.ceil(n_frames / mesh_ratio / opt.max_mesh_frames))
        n_mesh = (n_frames + mesh_ratio - 1) // mesh_ratio
        budget = opt.mesh_budget_mb * 1e6
        for f in range(n_frames):
            if f in self._frames_logged:
                continue
            self._frames_logged.add(f)
            t = t_lo + f * every
            index = self.vortical_index(t)
            want_mesh = self.dim == 3 and f % mesh_ratio == 0
            fields = self._fields(index, full=want_mesh)
            oz = fields["slice"]
            if self.vmax is None:
                self.vmax = float(np.percentile(np.abs(oz), 99.5)) or 1.0
            rec.set_time(TIMELINE, duration=t)
            rec.log("slice/vorticity", rr.Image(self.slice.image(oz, self.vmax)).compress(90))
            rec.log("world/wake/vorticity",
                    rr.Mesh3D.from_fields(vertex_colors=self.slice.mesh_colors(oz, self.vmax)))
            if want_mesh:
                self._log_meshes(fields["full"], (budget - self.mesh_bytes)
                                 / max(1, n_mesh - self._mesh_frames_seen))
                self._mesh_frames_seen += 1

    def _log_meshes(self, fields: dict, allowance: float):
        """Q iso-surfaces of one snapshot, within `allowance` bytes (see mesh_budget_mb)."""
        from .vortical import q_surfaces

        rr = _rr()
        while True:
            surfs = q_surfaces(fields, self.wake, levels=self.opt.q_levels, step=self.mesh_step)
            # position (12 B) and colour (4 B) per vertex, 3 indices (12 B) per triangle
            nbytes = sum(16 * len(s.vertices) + 12 * s.n_triangles for s in surfs.values())
            if nbytes <= allowance or self.mesh_step >= 4:
                break
            self.mesh_step += 1
        if nbytes > allowance:
            return
        for level, s in surfs.items():
            self.rec.log(q_entity(level), rr.Mesh3D(
                vertex_positions=s.vertices, triangle_indices=s.triangles,
                vertex_colors=_colormap(s.values, self.vmax)))
        self.mesh_bytes += nbytes
        self.mesh_frames += 1

    def vortical_index(self, t: float) -> int:
        if self.vortical is None:
            from .vortical import Vortical

            self.vortical = Vortical(self.wake)
        return self.vortical.snapshot_index(t)

    # -- plots --
    def log_plots(self, res: Results, max_swimmers: int | None = None):
        """Fraction reached, mean distance and active count over sim time; per-row N_T.

        Fraction reached and the active count use every computed row; the mean distance uses
        at most max_swimmers of them (the drawn ones), which bounds its (times, rows) array.
        """
        rr = _rr()
        rec = self.rec
        done = np.flatnonzero(res.status != RUNNING)
        if len(done) == 0:
            return
        tt = res.time.astype(np.float64)
        rel = res.release_time[done].astype(np.float64)
        end = _end_index(res.trajectory[done])
        # when each swimmer stopped: recorded exactly (end_time), else its last saved slot
        t_end = rel + np.where(np.isfinite(res.end_time[done]), res.end_time[done],
                               tt[np.maximum(end, 0)])
        releases, _ = release_groups(rel)
        grid = np.unique(np.round((releases[:, None] + tt[None, :]) * 1e9).astype(np.int64))
        grid = grid / 1e9
        grid = grid[grid <= t_end.max() + 1e-9]
        eps = 1e-9
        reached_at = np.where(res.status[done] == REACHED, rel + res.nav_time[done], np.inf)
        frac = np.searchsorted(np.sort(reached_at), grid + eps) / res.n
        active = (np.searchsorted(np.sort(rel), grid + eps)
                  - np.searchsorted(np.sort(t_end), grid + eps))
        # mean distance of the released swimmers (held sample at each grid time)
        sel = selected_rows(res, max_swimmers or self.opt.max_swimmers)
        traj = res.trajectory[sel]
        rel_s = res.release_time[sel].astype(np.float64)
        end_s = np.maximum(_end_index(traj), 0)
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
        idx = [rr.TimeColumn(TIMELINE, duration=grid)]
        rec.send_columns("plots/fraction_reached", indexes=idx,
                         columns=rr.Scalars.columns(scalars=frac))
        rec.send_columns("plots/mean_distance", indexes=idx,
                         columns=rr.Scalars.columns(scalars=mean_d))
        rec.send_columns("plots/active", indexes=idx,
                         columns=rr.Scalars.columns(scalars=active.astype(np.float64)))
        nt = np.where(np.isfinite(res.nav_time), res.nav_time, 0.0)
        rec.log("plots/nav_time", rr.BarChart(nt.astype(np.float64)), static=True)


def build_blueprint(dim: int, groups: int | list[str], with_wake: bool = True):
    """The layout a recording opens on: 3D view (or the slice for 2D runs) and the plots.

    groups: the number of release groups, or the names of the swimmer entities.

    Trajectory entities get a visible time range from the beginning to the cursor, so their
    segments add up to growing line strips.
    """
    import rerun.blueprint as rrb

    history = rrb.VisibleTimeRanges(rrb.VisibleTimeRange(
        TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative()))
    if isinstance(groups, int):
        groups = [group_name(k) for k in range(groups)]
    view3d = rrb.Spatial3DView(origin="world", name="wake and swimmers (3D)",
                               overrides={f"world/trajectories/{g}": history for g in groups})
    view2d = rrb.Spatial2DView(origin="slice", name="vorticity slice" if with_wake else "x-y",
                               overrides={f"slice/trajectories/{g}": history for g in groups})
    plots = rrb.Vertical(
        rrb.TimeSeriesView(origin="plots", contents=["plots/fraction_reached"],
                           name="fraction reached"),
        rrb.TimeSeriesView(origin="plots", contents=["plots/mean_distance"],
                           name="mean distance to target (D)"),
        rrb.TimeSeriesView(origin="plots", contents=["plots/active"], name="active swimmers"),
        rrb.BarChartView(origin="plots/nav_time", name="N_T per swimmer (D/U)"),
    )
    if dim == 3:
        layout = rrb.Horizontal(view3d, rrb.Vertical(view2d, plots, row_shares=[2, 3]),
                                column_shares=[3, 2])
    else:
        layout = rrb.Horizontal(rrb.Vertical(view2d, view3d, row_shares=[3, 2]), plots,
                                column_shares=[3, 2])
    return rrb.Blueprint(layout, rrb.TimePanel(timeline=TIMELINE), collapse_panels=False)


def _open(target: str | Path | None, spawn: bool, recording_id: str | None = None):
    rr = _rr()
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or str(uuid.uuid4()))
    rr.set_log_time_enabled(False, recording=rec)  # sim_time is the one timeline
    if target is not None:
        Path(target).parent.mkdir(parents=True, exist_ok=True)
    if spawn and target is not None:
        rec.spawn(connect=False)  # start a viewer, then stream to it and to the file
        rec.set_sinks(rr.GrpcSink(), rr.FileSink(str(target)))
    elif spawn:
        rec.spawn()
    elif target is not None:
        rec.save(target)
    else:
        raise ViewError("say where the recording goes: an .rrd path or spawn=True")
    return rec


def _flush(rec, spawned: bool) -> None:
    try:
        rec.flush()
    except RuntimeError as e:
        if not spawned:
            raise
        raise ViewError("could not reach the spawned Rerun viewer (no display here?); write a "
                        f"file with --rrd FILE and open it elsewhere ({e})") from None
    finally:
        rec.disconnect()


def _load_wake(res: Results, results_path: str, wake_path: str | None) -> Wake:
    from .wakefile import read_wake

    p = wake_path or res.attrs.get("wake_path")
    if not p:
        raise ViewError(f"{results_path} records no wake_path; pass --wake FILE")
    if wake_path and not Path(p).exists():
        raise ViewError(f"the wake file {p} does not exist")
    if not wake_path and not Path(p).is_absolute() and not Path(p).exists():
        beside = Path(results_path).parent / p  # a relative path, from another directory
        if beside.exists():
            p = str(beside)
    if not Path(p).exists():
        raise ViewError(f"the wake file {p} recorded in {results_path} does not exist (moved or "
                        "deleted?); pass --wake FILE, or --no-wake")
    if wake_path and res.attrs.get("wake_sha256"):
        import sys

        from .wakefile import file_sha256

        if file_sha256(p) != res.attrs["wake_sha256"]:
            print(f"taichinav: warning: {p} is not the wake {results_path} was run with "
                  "(SHA-256 differs); drawing it anyway", file=sys.stderr)
    wake = read_wake(p, load_velocity=False)  # header only: snapshots are read when drawn
    if wake.dim != res.dim:
        raise ViewError(f"the wake {p} is {wake.dim}D but {results_path} is {res.dim}D")
    wake.velocity = LazySnapshots(p, wake.velocity.shape, wake.velocity.dtype)
    return wake


class LazySnapshots:
    """A wake file's velocity dataset read one snapshot at a time (multi-GB wakes are never
    loaded whole): ``snapshots[i]`` is the (nx, ny[, nz], dim) array of snapshot i."""

    def __init__(self, path, shape, dtype):
        self.path = str(path)
        self.shape = tuple(shape)
        self.dtype = np.dtype(dtype)
        self.ndim = len(self.shape)
        self._file = None

    def __getitem__(self, index):
        import h5py

        if not isinstance(index, (int, np.integer)):
            raise TypeError("LazySnapshots reads one snapshot at a time: snapshots[i]")
        if self._file is None:
            self._file = h5py.File(self.path, "r")
        out = np.asarray(self._file["velocity"][int(index)], dtype=np.float32)
        if not np.all(np.isfinite(out)):
            from .wakefile import WakeFormatError

            raise WakeFormatError(f"{self.path}: dataset 'velocity' contains NaN or Inf "
                                  f"(snapshot {index})")
        return out

    def __len__(self):
        return self.shape[0]

    def close(self):
        if self._file is not None:
            self._file.close()
            self._file = None


def selected_rows(res: Results, max_swimmers: int) -> np.ndarray:
    """Results rows that are drawn: computed rows, evenly strided down to max_swimmers."""
    done = np.flatnonzero(res.status != RUNNING)
    if len(done) > max_swimmers:
        done = done[np.linspace(0, len(done) - 1, max_swimmers).round().astype(np.int64)]
    return done


def log_results(rec, res: Results, wake: Wake | None, options: RecordingOptions | None = None,
                blueprint: bool = True) -> dict:
    """Log a whole results file into an open RecordingStream; return counts for reporting."""
    opt = options or RecordingOptions()
    if wake is None:
        opt = replace(opt, wake=False)
    w = _Writer(rec, wake, res.dim, opt)
    releases, group_of = release_groups(res.release_time)
    if blueprint:
        rec.send_blueprint(build_blueprint(res.dim, len(releases), with_wake=opt.wake))
    radius = float(res.attrs.get("success_radius", 1.0 / 3.0))
    rows = selected_rows(res, opt.max_swimmers)
    w.log_static(res.start[rows] if len(rows) else res.start, res.target[rows]
                 if len(rows) else res.target, radius)
    tt = res.time.astype(np.float64)
    n_points = 0
    t_hi = float(np.min(res.release_time)) if res.n else 0.0
    for k, r in enumerate(releases):
        g = rows[group_of[rows] == k]
        if len(g) == 0:
            continue
        traj = _pad3(res.trajectory[g])  # (n, S, 3)
        end = _end_index(res.trajectory[g])
        keep = end >= 0
        g, traj, end = g[keep], traj[keep], end[keep]
        if len(g) == 0:
            continue
        s_max = int(end.max()) + 1
        j = np.minimum(np.arange(s_max)[:, None], end[None, :])  # (S, n)
        pos = traj[np.arange(len(g))[None, :], j]  # (S, n, 3)
        status = np.where(np.arange(s_max)[:, None] < end[None, :], RUNNING,
                          res.status[g][None, :]).astype(np.uint8)
        times = r + tt[:s_max]
        # segments: sample j-1 -> j for every swimmer with j <= end
        sj, si = np.nonzero(np.arange(1, s_max)[:, None] <= end[None, :])
        segments = np.stack([traj[si, sj], traj[si, sj + 1]], 1)
        if wake is not None and wake.span is not None:
            # a swimmer that crosses the periodic span re-enters on the other side: no segment
            ok = np.abs(segments[:, 1, 2] - segments[:, 0, 2]) < wake.span / 2
            sj, si, segments = sj[ok], si[ok], segments[ok]
        seg_status = status[sj + 1, si]
        seg_counts = np.bincount(sj, minlength=s_max - 1)
        has = seg_counts > 0
        w.send_group(k, times, pos, status, g, times[1:][has], segments, seg_status,
                     seg_counts[has], extra={"nav_time": res.nav_time[g].astype(np.float64),
                                             "energy": res.energy[g].astype(np.float64),
                                             "final_status": res.status[g].astype(np.int64)})
        n_points += pos.shape[0] * pos.shape[1]
        t_hi = max(t_hi, float(times[-1]))
    w.log_plots(res)
    if opt.wake and len(rows):
        w.log_wake_until(float(np.min(res.release_time[rows])), t_hi)
    return {"swimmers": len(rows), "groups": len(releases), "points": n_points,
            "wake_frames": len(w._frames_logged), "mesh_frames": w.mesh_frames,
            "mesh_step": w.mesh_step, "mesh_megabytes": round(w.mesh_bytes / 1e6, 2)}


def record_results(results_path: str | Path, rrd: str | Path | None = None, spawn: bool = False,
                   wake_path: str | Path | None = None,
                   options: RecordingOptions | None = None) -> dict:
    """Make a recording of a results file (and its wake) for the Rerun viewer.

    Parameters
    ----------
    results_path : a results file (schema v1)
    rrd : write the recording to this .rrd file (default: next to the results, same stem)
    spawn : open a viewer (with rrd given as well, also write the file)
    wake_path : the wake file, when it is no longer where the results file says
    options : RecordingOptions (decimation, Q levels, slice height, ...)

    Returns
    -------
    dict: "rrd" (path or None), "seconds" (logging wall time), "bytes" (file size), and counts.
    """
    from .results import read_results

    opt = options or RecordingOptions()
    res = read_results(results_path)
    wake = _load_wake(res, str(results_path), wake_path and str(wake_path)) if opt.wake else None
    if rrd is None and not spawn:
        rrd = Path(results_path).with_suffix(".rrd")
    t0 = time.perf_counter()
    part = new_part(rrd) if rrd is not None else None  # never a half recording under rrd
    try:
        rec = _open(part, spawn)
        try:
            info = log_results(rec, res, wake, opt)
        finally:
            if wake is not None and isinstance(wake.velocity, LazySnapshots):
                wake.velocity.close()
        _flush(rec, spawn)
        if part is not None:
            publish(part, rrd)
    finally:
        if part is not None and os.path.exists(part):
            os.unlink(part)
    info["seconds"] = time.perf_counter() - t0
    info["rrd"] = str(rrd) if rrd is not None else None
    info["bytes"] = Path(rrd).stat().st_size if rrd is not None else 0
    return info


#: Live logging decimation: Q meshes every 1 D/U with marching-cubes step 2.
LIVE_OPTIONS = RecordingOptions(mesh_every=1.0, mesh_step=2)


# ---- live logging -------------------------------------------------------------------------

class LiveLogger:
    """Logs a run while it goes (``taichinav run CONFIG --rerun [FILE.rrd]``).

    The run loop calls ``hook = logger.step_hook(nav, rows)`` before each batch (the hook is
    called with the 1-based step number after every control step), ``logger.batch_done(res,
    rows)`` after it, and :meth:`close` at the end. Swimmers and their trajectory segments
    are logged every ``every`` steps (default: the results' trajectory cadence,
    swimmer.save_every) from a device-to-host copy of the positions and statuses of the
    batch; the wake (vorticity and Q iso-surfaces, independent of the swimmers) and the plots
    are logged after the last batch, so that the run itself is not slowed down by them.
    Batches past ``options.max_swimmers`` drawn swimmers are not drawn.

    Parameters
    ----------
    cfg : ExperimentConfig
    target : "spawn" (open a viewer) or a path to an .rrd file
    options : RecordingOptions (default LIVE_OPTIONS: coarser Q meshes than ``view``, so the
        wake costs a few percent of a run; ``taichinav view`` remakes a finer recording)
    every : int, plant steps between logged swimmer positions
    """

    def __init__(self, cfg, target: str = "spawn", options: RecordingOptions | None = None,
                 every: int | None = None):
        self.cfg = cfg
        self.opt = options or LIVE_OPTIONS
        self.every = int(every or cfg.swimmer.save_every)
        spawn = target == "spawn"
        self.path = None if spawn else Path(target)
        # the recording grows in a part file, renamed onto path by close(): an interrupted or
        # failed run leaves no half recording, and never clobbers an earlier one
        self._part = new_part(self.path) if self.path is not None else None
        self.rec = _open(self._part, spawn)
        self.writer: _Writer | None = None
        self.releases = None
        self.group_of = None
        self.res: Results | None = None
        self._plots_logged = False
        self._batches = 0
        self._drawn = 0
        self._names: list[str] = []
        self.seconds = 0.0  # wall time spent logging, in all
        self.seconds_after = 0.0  # of which after the last batch (plots, wake)

    def _setup(self, nav):
        from . import scenarios as scen

        wake = nav.wake
        sc = scen.build(self.cfg.scenarios, wake)
        self.releases, self.group_of = release_groups(sc.release_time)
        self.starts = sc.start
        self.writer = _Writer(self.rec, wake, wake.dim, self.opt)
        self.writer.log_static(sc.start, sc.target, self.cfg.swimmer.success_radius)

    def step_hook(self, nav, rows):
        t0 = time.perf_counter()
        if self.writer is None:
            self._setup(nav)
        rows = np.asarray(rows)
        m = len(rows)
        if self._drawn + m > self.opt.max_swimmers:
            return None  # enough swimmers drawn; the plots at the end still use every row
        self._drawn += m
        sw = nav.swarm
        dt = float(self.cfg.swimmer.dt)
        groups = self.group_of[rows]
        # later batches get entities of their own (the same sim times as the first batch)
        suffix = f"_batch{self._batches}" if self._batches else ""
        self._batches += 1
        members = [(group_name(k) + suffix, k, np.flatnonzero(groups == k))
                   for k in np.unique(groups)]
        self._names += [name for name, _, _ in members]
        self.rec.send_blueprint(build_blueprint(nav.wake.dim, self._names,
                                                with_wake=self.opt.wake))
        for name, _, idx in members:
            self.rec.log(f"world/swimmers/{name}",
                         _rr().AnyValues(row=rows[idx].astype(np.int64)), static=True)
        # the batch is not loaded on the device yet: step 0 is the scenarios' starts
        start = np.array(self.starts[rows], np.float32)
        w = nav.wake
        if w.span is not None:
            start[:, 2] = (start[:, 2] - w.z[0]) % w.span + w.z[0]
        state = {"prev": start, "prev_status": np.zeros(m, np.uint8)}
        for name, k, idx in members:
            self.writer.log_step(name, float(self.releases[k]), start[idx],
                                 state["prev_status"][idx], None, None)
        self.seconds += time.perf_counter() - t0

        def hook(step: int):
            if step % self.every:
                return
            t1 = time.perf_counter()
            pos = sw.position.to_numpy()[:m]
            status = sw.status.to_numpy()[:m].astype(np.uint8)
            # a swimmer moved if it was still navigating at the previous logged step
            moved = state["prev_status"] == RUNNING
            for name, k, idx in members:
                self.writer.log_step(name, float(self.releases[k]) + step * dt, pos[idx],
                                     status[idx], state["prev"][idx], moved[idx])
            state["prev"], state["prev_status"] = pos, status
            self.seconds += time.perf_counter() - t1

        return hook

    def batch_done(self, res: Results, rows):
        self.res = res
        if len(res.pending()) == 0:
            self._finish()

    def _finish(self):
        if self._plots_logged or self.res is None or self.writer is None:
            return
        t0 = time.perf_counter()
        self._plots_logged = True
        res = self.res
        self.writer.log_plots(res)
        if self.opt.wake:
            done = np.flatnonzero(res.status != RUNNING)
            if len(done):
                end = _end_index(res.trajectory[done])
                t_hi = float(np.max(res.release_time[done] + res.time[np.maximum(end, 0)]))
                self.writer.log_wake_until(float(np.min(res.release_time[done])), t_hi)
        self.seconds_after = time.perf_counter() - t0
        self.seconds += self.seconds_after

    def close(self):
        """Log what is left (plots, wake), flush and close the sink.

        A spawned viewer that cannot be reached is reported on stderr, not raised: the
        results file is complete by now.
        """
        import sys

        if self.writer is None:
            # no batch ran (the file was already complete): keep any earlier recording
            self.abort()
            print("taichinav: note: nothing was left to run, so no recording was made; "
                  "`taichinav view RESULTS` records a finished file", file=sys.stderr)
            return
        self._finish()
        try:
            _flush(self.rec, self.path is None)
        except ViewError as e:
            print(f"taichinav: warning: {e}", file=sys.stderr)
        if self._part is not None:
            publish(self._part, self.path)
            self._part = None

    def abort(self):
        """Drop the recording of a run that failed (its part file), keeping any old one."""
        try:
            self.rec.disconnect()
        finally:
            if self._part is not None and os.path.exists(self._part):
                os.unlink(self._part)
            self._part = None
