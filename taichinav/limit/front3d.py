"""The forward time-optimal limit in 3D by front tracking: T* at every target from a start,
without a grid to lose the reached set's filaments (the 3D level set's weakness on its 0.1 D
grid, docs/reachability.md).

The front is a closed surface of Pontryagin extremals from the start (kernels.front3d), a
triangle mesh whose vertices start at the start with their costates spread over the box of
controls (box_costates on an icosphere). After every step the host
- drops the vertices behind the front (_behind: their outward side lies in a voxel the
  surface encloses), and the triangles of dead ones (those that left the field or ended in
  the body);
- collapses edges shorter than COLLAPSE gaps (_collapse: the strain squeezes the surface
  along one direction while it stretches it along another);
- splits each edge longer than `spacing` (or whose normals turn by more than ANGLE) at its
  middle, state and costate interpolated, until none is.
Every point of the surface is then within spacing / sqrt(3) of a vertex, and the kernels
sweep each step's triangles past the targets: a target is reached when a triangle first
comes within the success radius of it. Each vertex is an admissible path from the start but
for the interpolation of the vertices inserted along the way, which the error check (the
same solve at half the resolution) measures.

Against the 2D front (taichinav.limit.front) this one does not yet emit the extremals that
leave the body's wall (it slides a vertex that meets the wall along it, and a vertex
leaving the wall is wherever the slide took it), keeps no history for certificates, and
stops refining at MAX_VERTICES (reported: `saturated`). It is a check beside the 3D maps
(experiments/limit_3d_check.py --front), not yet their solver.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .front3d_mesh import _edges, _split, box_costates, icosphere
from .front_result import DELTA
from .front_upkeep import ANGLE, COS_ANGLE

SPACING = 0.3  # the largest gap between neighbouring vertices at refine 1, in success radii
CFL = 1.5  # the RK4 step at refine 1: so many gaps at the fastest speed (|v| + |eta|)
SUBSTEPS = 1  # RK4 steps between two refinements of the mesh (4 lets edges stretch far
# enough between them that their interpolated middles cost 0.5 D/U in a Karman street)
ICOSPHERE_LEVEL = 4  # 2,562 initial directions of the costate
MAX_VERTICES = 12_000_000
MAX_PASSES = 4  # edge splits per refinement (each at most halves an edge)
VOXEL = 2.0  # the raster that finds the vertices behind the front, in gaps (spacing)
PROBE = 1.5  # how far out along its normal a vertex's outward side is looked at, in voxels
COLLAPSE = 0.25  # edges shorter than this (in gaps) are collapsed, from COARSEN_AFTER on
COARSEN_AFTER = 2.0  # gaps of the slowest axis: the box of the first moments keeps its
# vertices (its faces are resolved by the initial costates, not by interpolation)


@dataclass
class Front3DArrivals:
    """What a 3D front solve gives: T* per target (D/U after release; inf: not within the
    solve's time), the solve's wall time (s), the largest mesh it held, the vertex-steps it
    took (its throughput: vertex_steps / wall_seconds) and whether it hit MAX_VERTICES (then
    it stopped refining and its T* may be late)."""
    t_star: np.ndarray
    wall_seconds: float
    vertices_max: int
    saturated: bool
    vertex_steps: int = 0


class Front3DSolver:
    """Front-tracking forward solves on one 3D GridField. bounds: (3,) eta, U; spacing: D,
    the largest gap between neighbouring vertices; dt: D/U, the extremals' RK4 step."""

    def __init__(self, field, bounds, spacing: float, dt: float):
        if field.dim != 3:
            raise ValueError("the 3D front needs a 3D wake")
        self.field = field
        self.eta = tuple(float(b) for b in bounds[:3])
        if len(self.eta) != 3 or min(self.eta) <= 0:
            raise ValueError("the 3D front needs positive bounds on all three axes")
        self.spacing = float(spacing)
        self.dt = float(dt)
        self.span = float(field.span) if field.span_periodic else 0.0
        self.coarsen_after = COARSEN_AFTER * self.spacing / min(self.eta)
        self._kernels: dict = {}

    def kernels(self, n_targets: int):
        """The kernels for up to n_targets targets (a power of two, at least 1024)."""
        from ..kernels.front3d import Front3DKernels

        cap = max(1024, 1 << max(int(n_targets) - 1, 0).bit_length())
        key = (id(self.field), cap)
        if key not in _KERNELS:
            _KERNELS[key] = Front3DKernels(self.field, cap)
        return _KERNELS[key]

    def from_start(self, start, release: float, max_time: float, targets, radius: float,
                   progress: bool = False) -> Front3DArrivals:
        """First arrival within `radius` (D) of every (n, 3) target from `start` released at
        wake time `release`, up to max_time (D/U)."""
        from tqdm import tqdm

        t0 = time.perf_counter()
        targets = np.ascontiguousarray(np.asarray(targets, float)[:, :3], np.float32)
        if targets.shape[1] != 3:
            raise ValueError("the 3D front's targets need three coordinates")
        start = np.asarray(start, float)[:3]
        kern = self.kernels(len(targets))
        kern.clear(kern.capacity)
        _bin_targets(kern, targets, float(radius), self.span, float(self.field.origin[2]))
        dirs, tris = icosphere(ICOSPHERE_LEVEL)
        x = np.ascontiguousarray(np.broadcast_to(start, dirs.shape), np.float32)
        p = box_costates(dirs).astype(np.float32)
        alive = np.ones(len(x), np.int32)
        tris = tris.astype(np.int64)
        steps = int(math.ceil(max_time / self.dt - 1e-9))
        k, peak, saturated, work = 0, len(x), False, 0
        bar = tqdm(total=steps, desc="3D front", unit="step", disable=not progress,
                   leave=False)
        while k < steps and alive.any():
            m = min(SUBSTEPS, steps - k)
            hist = np.empty((len(x), m + 1, 3), np.float32)
            hist[:, 0] = x
            kern.advance(hist, p, alive, len(x), m, float(release + k * self.dt), self.dt,
                         *self.eta, DELTA)
            tri32 = np.ascontiguousarray(tris, np.int32)
            kern.sweep(hist, tri32, alive, len(tri32), m, float(k * self.dt), self.dt,
                       float(radius))
            work += int((alive != 0).sum()) * m
            x = np.ascontiguousarray(hist[:, m])
            alive = (alive == m + 1).astype(np.int32)
            k += m
            bar.update(m)
            if len(x) < MAX_VERTICES:
                x, p, alive, tris = self._refine(x, p, alive, tris, k * self.dt)
            else:
                saturated = True
            peak = max(peak, len(x))
            reached = int(kern.n_new[None])
            bar.set_postfix(vertices=len(x), reached=reached)
            if reached >= len(targets):
                break
        bar.close()
        t_star = kern.arrival.to_numpy()[: len(targets)].astype(float)
        t_star = np.where(t_star <= max_time, t_star, np.inf)
        # a start inside a target's ball is there at once
        t_star[_within(targets, start, float(radius), self.span)] = 0.0
        return Front3DArrivals(t_star, time.perf_counter() - t0, int(peak), saturated, work)

    def _behind(self, x, p, alive, tris) -> np.ndarray:
        """The live vertices behind the front: those whose outward side (PROBE voxels along
        their normal) lies in a voxel the surface encloses. The surface (its vertices and
        triangles' centroids) is rasterised on voxels of VOXEL gaps; the voxels joined to the
        field's sides (6-connected, across the periodic span) without crossing it are
        outside; the others off it are enclosed. Robust to the surface's self-intersections
        (folds, the two faces of a set that has wrapped round the span): a leak through the
        raster only keeps vertices, which costs time, never an arrival."""
        from scipy import ndimage

        f = self.field
        size = VOXEL * self.spacing
        origin = np.asarray(f.origin, float)
        extent = (np.asarray(f.grid_shape) - 1) * np.asarray(f.spacing, float)
        dims = np.ceil(extent / size).astype(int) + 1
        if self.span:
            dims[2] = max(int(round(self.span / size)), 1)
            size_z = self.span / dims[2]
        else:
            size_z = size
        scale = np.array([size, size, size_z])

        def cells(q):
            c = np.floor((q - origin) / scale).astype(np.int64)
            if self.span:
                c[:, 2] = np.mod(c[:, 2], dims[2])
            return np.clip(c, 0, dims - 1)

        live = alive != 0
        pts = np.concatenate([x[live], x[tris].mean(1)]).astype(float)
        wall = np.zeros(tuple(dims), bool)
        c = cells(pts)
        wall[c[:, 0], c[:, 1], c[:, 2]] = True
        labels, n = ndimage.label(~wall)  # 6-connected
        if self.span and n:  # join the labels that meet across the span's seam
            a, b = labels[..., 0].ravel(), labels[..., -1].ravel()
            pair = (a > 0) & (b > 0) & (a != b)
            parent = np.arange(n + 1)
            for u, v in np.unique(np.stack([a[pair], b[pair]], 1), axis=0):
                ru, rv = u, v
                while parent[ru] != ru:
                    ru = parent[ru]
                while parent[rv] != rv:
                    rv = parent[rv]
                if ru != rv:
                    parent[max(ru, rv)] = min(ru, rv)
            for i in range(n + 1):  # flatten
                r = i
                while parent[r] != r:
                    r = parent[r]
                parent[i] = r
            labels = parent[labels]
        sides = [labels[0], labels[-1], labels[:, 0], labels[:, -1]]
        if not self.span:
            sides += [labels[..., 0], labels[..., -1]]
        outside = np.unique(np.concatenate([s.ravel() for s in sides]))
        enclosed = ~wall & ~np.isin(labels, outside)
        out = np.zeros(len(x), bool)
        if enclosed.any():
            idx = np.flatnonzero(live)
            q = x[idx] + PROBE * size * p[idx] / np.linalg.norm(p[idx], axis=1, keepdims=True)
            c = cells(q.astype(float))
            out[idx] = enclosed[c[:, 0], c[:, 1], c[:, 2]]
        return out

    def _edge_gaps(self, x, tris):
        """The mesh's edges (a, b), each one's separation x[b] - x[a] (the nearest image
        across the span) and its length."""
        edges, _ = _edges(tris, len(x))
        a, b = edges[:, 0], edges[:, 1]
        sep = _separation(x[b].astype(float) - x[a], self.span)
        return a, b, sep, np.sqrt((sep * sep).sum(1))

    def _collapse(self, x, p, tris):
        """Merge the ends of edges shorter than COLLAPSE gaps whose normals turn by less
        than ANGLE, one edge per vertex a pass (each vertex's shortest, where it is the
        other end's shortest too): the surviving end is kept, the other's triangles are
        given to it and the triangles left without area dropped. The wake's strain squeezes
        the surface along one direction while it stretches it along another; splitting
        alone would crowd the squeezed direction with ever more vertices."""
        if not len(tris):
            return tris
        a, b, _, gap = self._edge_gaps(x, tris)
        short = (gap < COLLAPSE * self.spacing) & ((p[a] * p[b]).sum(1) > COS_ANGLE)
        if not short.any():
            return tris
        a, b, gap = a[short], b[short], gap[short]
        best = np.full(len(x), np.inf)
        np.minimum.at(best, a, gap)
        np.minimum.at(best, b, gap)
        mutual = (best[a] == gap) & (best[b] == gap)
        a, b = a[mutual], b[mutual]
        taken = np.concatenate([a, b])  # a vertex in two such edges (a tie) waits
        dup = np.bincount(taken, minlength=len(x))[taken].reshape(2, -1).max(0) > 1
        a, b = a[~dup], b[~dup]
        into = np.arange(len(x))
        into[b] = a
        tris = into[tris]
        flat = ((tris[:, 0] == tris[:, 1]) | (tris[:, 1] == tris[:, 2])
                | (tris[:, 2] == tris[:, 0]))
        return tris[~flat]

    def _refine(self, x, p, alive, tris, t=np.inf):
        """Kill the vertices behind the front (_behind), drop the triangles of dead
        vertices (and, when they are many, the vertices), then split long edges until none
        is (MAX_PASSES at most)."""
        if len(tris):
            alive = np.where(self._behind(x, p, alive, tris), 0, alive).astype(np.int32)
        keep = alive[tris].all(1)
        tris = tris[keep]
        if t >= self.coarsen_after:
            tris = self._collapse(x, p, tris)
        used = np.zeros(len(x), bool)
        used[tris.ravel()] = True
        if (~used).sum() > 0.3 * len(x):  # dead, collapsed or behind: compact
            remap = np.cumsum(used) - 1
            x, p, alive, tris = x[used], p[used], alive[used], remap[tris]
        for _ in range(MAX_PASSES):
            if not len(tris) or len(x) >= MAX_VERTICES:
                break
            a, b, sep, gap = self._edge_gaps(x, tris)
            dot = (p[a] * p[b]).sum(1)
            long = (gap > self.spacing) | ((dot < COS_ANGLE) & (gap > self.spacing / 8)
                                           & (np.arccos(np.clip(dot, -1, 1)) > ANGLE))
            if not long.any():
                break
            mid_x = (x[a[long]] + 0.5 * sep[long]).astype(np.float32)
            q = p[a[long]].astype(float) + p[b[long]]
            norm = np.linalg.norm(q, axis=1, keepdims=True)
            q = np.where(norm > 1e-6, q / np.maximum(norm, 1e-12), p[a[long]])
            n0 = len(x)
            x, tris = _split(x, tris, long, mids=mid_x)
            p = np.concatenate([p, q.astype(np.float32)])
            alive = np.concatenate([alive, np.ones(len(x) - n0, np.int32)])
        return (np.ascontiguousarray(x, np.float32), np.ascontiguousarray(p, np.float32),
                np.ascontiguousarray(alive, np.int32), tris)


_KERNELS: dict = {}
_SOLVERS: dict = {}


def front3d_solver(field, bounds, settings, radius: float) -> Front3DSolver:
    """The process's Front3DSolver on this field for these bounds, settings and success
    radius: vertices SPACING radii / settings.refine apart, stepped by CFL such gaps at the
    fastest speed anywhere (max |v| + |eta|)."""
    k = float(settings.refine)
    key = (id(field), tuple(float(b) for b in bounds[:3]), k, float(radius))
    if key not in _SOLVERS:
        spacing = SPACING * float(radius) / k
        speed = float(np.sqrt((np.asarray(field.max_speed(), float) ** 2).sum())
                      + np.sqrt((np.asarray(bounds[:3], float) ** 2).sum()))
        _SOLVERS[key] = Front3DSolver(field, bounds, spacing, CFL * spacing / speed)
    return _SOLVERS[key]


def _separation(sep, span):
    """Separations (n, 3) with z taken to its nearest image across a periodic span (0: none),
    in place."""
    if span:
        sep[:, 2] -= np.round(sep[:, 2] / span) * span
    return sep


def _within(targets, start, radius, span):
    sep = _separation(targets.astype(float) - start, span)
    return (sep * sep).sum(1) <= radius * radius


def _bin_targets(kern, targets, radius, span, z0):
    """Targets into cubic bins of side `radius` (z wrapped into the span), CSR lists."""
    from ..kernels.front3d import MAX_BINS

    pts = targets.astype(float).copy()
    if span:
        pts[:, 2] = z0 + np.mod(pts[:, 2] - z0, span)
    size = max(radius, 1e-6)
    lo = pts.min(0) - radius
    dims = np.maximum(np.ceil((pts.max(0) + radius - lo) / size).astype(np.int64), 1)
    while dims.prod() > MAX_BINS:
        size *= 1.5
        dims = np.maximum(np.ceil((pts.max(0) + radius - lo) / size).astype(np.int64), 1)
    idx = np.minimum(((pts - lo) / size).astype(np.int64), dims - 1)
    cell = (idx[:, 0] * dims[1] + idx[:, 1]) * dims[2] + idx[:, 2]
    order = np.argsort(cell, kind="stable")
    starts = np.searchsorted(cell[order], np.arange(dims.prod() + 1))
    n = len(targets)
    tgt = np.zeros((kern.capacity, 3), np.float32)
    tgt[:n] = pts
    kern.target.from_numpy(tgt)
    items = np.zeros(kern.capacity, np.int32)
    items[:n] = order
    kern.bin_items.from_numpy(items)
    full = np.zeros(MAX_BINS + 1, np.int32)
    full[: len(starts)] = starts
    full[len(starts):] = n
    kern.bin_start.from_numpy(full)
    kern.bin_origin[None] = [float(v) for v in lo]
    kern.bin_size[None] = float(size)
    kern.bins[None] = [int(v) for v in dims]
