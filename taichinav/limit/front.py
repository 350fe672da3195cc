"""The forward time-optimal limit in 2D by front tracking: T* at every target, without a grid
to lose the reached set's filaments.

A level set on a fixed grid loses (or leaks through) the thin filaments that the wake's strain
draws the reached set into (docs/reachability.md). Here the front itself is the unknown: a
closed curve of Pontryagin extremals from the start (kernels.front), each carrying the
front's normal as its costate. The kernels advance the front SUBSTEPS RK4 steps at a time
(a round), keeping every step, and sweep each step's segments past the targets; between
rounds the host keeps the curve resolved by inserting a point wherever two neighbours drift
more than `spacing` apart (or their normals turn by more than ANGLE). A point whose step would
enter the body slides along the wall instead (kernels.front), and beside it the inserted
points are not interpolated but emitted: fresh extremals leaving the wall from the wall point
(paths that hug the body leave it all along), inside a round too (kernels.front.emit). A point
that leaves the field is dropped, the segment it leaves being bisected first
(kernels.front.bisect_edge), so that the front ends at the edge; every round the points with
the reached set on both sides (folded behind the front) are dropped, the body counting as
never reached, and the ends of a dropped run are joined again where they meet. A target's T*
is the first time a segment of the front comes within the success radius (the disk first
meets the reached set on its boundary, and the boundary lies on the front), with the time
interpolated inside the step.

Every point of the front is where a swimmer can be (its controls lie in the bounds): the
solve errs only by the resolution of the curve (spacing, dt), which the error check measures
by solving again at twice both. The error is one-signed where it matters: a coarser front
samples the wall's departures more sparsely and arrives later, never earlier
(docs/reachability.md).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .front_result import DELTA, FrontArrivals, History
from .front_upkeep import FrontUpkeep, _next

INITIAL_POINTS = 64
MAX_POINTS = 4_000_000
SUBSTEPS = 4  # RK4 steps the kernels take between two refinements of the front


class FrontSolver(FrontUpkeep):
    """Front-tracking forward solves on one 2D GridField. The front's kernels compile once;
    the targets' take them as data, compiled once per capacity (a power of two) and number
    of radii.

    bounds : (2,) eta, U; spacing : D, the largest gap between neighbouring points;
    dt : D/U, the RK4 step of the extremals; wall_offset : D, the wall distance the front's
    wall lies at (0: the swimmers' own wall, taichinav.wake.wall; positive: a larger body;
    the wall check and bench/hj.py --wall move it)
    """

    def __init__(self, field, bounds, spacing: float, dt: float, wall_offset: float = 0.0):
        if field.dim != 2:
            raise ValueError("front tracking is 2D; a 3D limit uses the level set")
        self.field = field
        self.eta = tuple(float(b) for b in bounds[:2])
        if min(self.eta) <= 0:
            raise ValueError("the time-optimal limit needs positive bounds on every axis")
        self.spacing = float(spacing)
        self.dt = float(dt)
        self.wall_offset = float(wall_offset)
        if not abs(self.wall_offset) <= field.spacing[0]:
            raise ValueError(f"the front's wall offset must lie within a grid step "
                             f"({field.spacing[0]:g} D) of the body's wall, got {wall_offset}")
        self.substeps = SUBSTEPS
        self._kernels = None
        self._targets: dict = {}

    def kernels(self):
        """The front's kernels on this field (compiled once)."""
        from ..kernels.front import FrontKernels

        if self._kernels is None:  # one set per field: the wall's level is data
            key = id(self.field)
            if key not in _KERNELS:
                _KERNELS[key] = FrontKernels(self.field)
                _warm_up_front(_KERNELS[key], self.substeps)
            self._kernels = _KERNELS[key]
        return self._kernels

    def targets(self, n_targets: int, n_layers: int):
        """Target kernels for up to n_targets targets (rounded up to a power of two, at least
        1024) and n_layers radii: compiled once per capacity and layer count."""
        from ..kernels.front_targets import FrontTargets

        key = (max(1024, 1 << max(int(n_targets) - 1, 0).bit_length()), int(n_layers))
        if key not in self._targets:
            self._targets[key] = FrontTargets(*key)
            _warm_up_targets(self._targets[key])
        return self._targets[key]

    def _name(self, left):
        """Names for points inserted after the points named `left` (their parents)."""
        start = len(self._parent)
        self._parent.extend(int(v) for v in np.atleast_1d(left))
        return np.arange(start, len(self._parent), dtype=np.int64)

    def from_start(self, start, release: float, max_time: float, targets, radii,
                   progress: bool = False, keep_every: float | None = None) -> FrontArrivals:
        """First arrival within each of `radii` (D; the first is the success radius) at
        every (n, 2) target from `start` released at wake time `release`, up to max_time.

        keep_every : D/U; keep the front (its points' names, positions and normals) so
            often, and which extremal touched each disk: what FrontArrivals.paths rebuilds
            the optimal paths from (the certificates). None keeps nothing.

        The host refines and prunes the front every SUBSTEPS steps; in between the kernels
        advance it and sweep it past the targets step by step (a launch costs more than a
        step of a few thousand points)."""
        from tqdm import tqdm

        targets = np.ascontiguousarray(np.asarray(targets, float)[:, :2], np.float32)
        radii = tuple(float(r) for r in radii)
        kern, tgt = self.kernels(), self.targets(len(targets), len(radii))
        kern.wall_offset[None] = self.wall_offset
        _bin_targets(tgt, targets, radii)
        start = np.asarray(start, float)[:2]
        th = (np.arange(INITIAL_POINTS) + 0.5) * (2 * np.pi / INITIAL_POINTS)
        x = np.tile(start.astype(np.float32), (INITIAL_POINTS, 1))
        p = np.stack([np.cos(th), np.sin(th)], 1).astype(np.float32)
        link = np.ones(INITIAL_POINTS, bool)  # point i is joined to point i + 1 (cyclic)
        slide = np.zeros(INITIAL_POINTS, np.int32)  # 0 free, +-1 sliding along a wall
        ids = np.arange(INITIAL_POINTS, dtype=np.int64)  # each extremal's name
        q = None  # the departures' costates at wall points (kernels.front.advance)
        self._parent = list(range(INITIAL_POINTS))  # an inserted point's neighbour before it
        hist = History(keep_every)
        m = self.substeps
        n_rounds = max(1, math.ceil(max_time / (m * self.dt) - 1e-9))
        dt = max_time / (n_rounds * m)
        t0 = time.perf_counter()
        bar = tqdm(total=n_rounds * m, desc="time-optimal limit (front)", unit="step",
                   disable=not progress, leave=False)
        most, steps, open_targets = len(x), 0, len(targets) * len(radii)
        for r in range(n_rounds):
            t = r * m * dt
            x, p, link, slide, ids, q = self._refine(x, p, link, slide, ids, q)
            n = len(x)
            xs = np.empty((n, m + 1, 2), np.float32)
            ps = np.empty((n, m + 1, 2), np.float32)
            xs[:, 0], ps[:, 0] = x, p
            alive = np.ones(n, np.int32)
            q = np.empty((n, 2), np.float32)
            sides = np.empty((n, m + 1), np.int32)
            kern.advance(xs, ps, alive, slide, sides, q, n, m, float(release + t), float(dt),
                         self.eta[0], self.eta[1], DELTA)
            if m > 1 and (sides[:, 1:m] != 0).any():
                xs, ps, alive, link, slide, ids, q = self._emit(
                    kern, xs, ps, sides, alive, link, slide, ids, q, release + t, dt)
            if not alive.all():
                xs, ps, alive, link, slide, ids, q = self._bisect_deaths(
                    kern, xs, ps, alive, link, slide, ids, q, release + t, dt)
            for k in range(m):
                hist.keep(t + k * dt, ids, xs[:, k], ps[:, k])
            nxt = _next(len(xs))
            seg = link & (alive != 0) & (alive[nxt] != 0)
            sa = np.flatnonzero(seg).astype(np.int32)
            sb = nxt[sa].astype(np.int32)
            if len(sa):
                hit = np.zeros(len(sa), np.int32)
                new = tgt.sweep(xs, ps, sa, sb, hit, len(sa), m, float(t), float(dt))
                if new:
                    hist.touched(tgt, xs[:, -1], sa, sb, ids)
                    open_targets -= new
            x, p = xs[:, -1], ps[:, -1]
            if not alive.all():  # drop the dead; a point before one loses its segment
                keep = alive != 0
                link = link & keep[nxt]
                x, p, link, slide, ids, q = (x[keep], p[keep], link[keep], slide[keep],
                                             ids[keep], q[keep])
            if len(x) > INITIAL_POINTS:
                # a point sliding on the wall is on the boundary (the body is never reached)
                keep = self._behind(kern, x, p) | (slide != 0)
                if not keep.all():
                    x, p, link, slide, ids, q = self._prune(keep, x, p, link, slide, ids, q)
            x, p = np.ascontiguousarray(x), np.ascontiguousarray(p)
            steps += m
            most = max(most, len(x))
            bar.update(m)
            if progress and r % 10 == 0:
                bar.set_postfix(points=len(x), open=open_targets, refresh=False)
            if open_targets <= 0 or len(x) == 0:
                break
            if len(x) > MAX_POINTS:
                raise RuntimeError(f"the front grew past {MAX_POINTS} points; "
                                   f"use a coarser spacing than {self.spacing} D")
        bar.close()
        t_star = tgt.arrival.to_numpy()[:, : len(targets)].astype(float)
        t_star[t_star >= 1e29] = np.inf
        return FrontArrivals(
            t_star=t_star, hit_x=tgt.hit_x.to_numpy()[:, : len(targets)].astype(float),
            hit_p=tgt.hit_p.to_numpy()[:, : len(targets)].astype(float), radii=radii,
            start=start, release=float(release), max_time=float(max_time), dt=dt,
            spacing=self.spacing, steps=steps, max_points=most,
            wall_seconds=time.perf_counter() - t0,
            history=hist if keep_every else None, parent=np.asarray(self._parent, np.int64))

_SOLVERS: dict = {}
_KERNELS: dict = {}


def front_solver(field, bounds, settings, radius: float, wall_offset: float = 0.0
                 ) -> FrontSolver:
    """The process's FrontSolver on this field for these bounds, settings, success radius and
    wall: points hj.FRONT_SPACING radii / settings.refine apart, stepped by hj.FRONT_CFL such
    gaps at the fastest speed anywhere (max |v| + |eta|)."""
    from .settings import FRONT_CFL, FRONT_SPACING

    k = float(settings.refine)
    key = (id(field), tuple(float(b) for b in bounds[:2]), k, float(radius), float(wall_offset))
    if key not in _SOLVERS:
        spacing = FRONT_SPACING * float(radius) / k
        speed = float(np.sqrt((np.asarray(field.max_speed(), float) ** 2).sum())
                      + np.hypot(*bounds[:2]))
        _SOLVERS[key] = FrontSolver(field, bounds, spacing, FRONT_CFL * spacing / speed,
                                    wall_offset)
    return _SOLVERS[key]


def _warm_up_front(kern, m):
    """Compile every front kernel now, with empty arrays of the types the solves pass: a
    kernel first met mid-solve (the wall's, the field edge's) would otherwise be compiled
    inside a solve's time."""
    f, i = np.float32, np.int32
    x, n1, n2 = np.zeros((0, m + 1, 2), f), np.zeros(0, i), np.zeros((0, 2), f)
    kern.advance(x, x, n1, n1, np.zeros((0, m + 1), i), n2, 0, m, 0.0, 0.1, 1.0, 1.0, DELTA)
    kern.emit(x, x, np.zeros((0, m + 1), i), n1, n1, np.zeros((0, 1, m + 1, 2), f),
              np.zeros((0, 1, m + 1, 2), f), np.zeros((0, 1), i), np.zeros((0, 1, 2), f),
              np.zeros((0, 1), i), 0, m, 0.0, 0.1, 1.0, 1.0, DELTA, 0.1)
    kern.bisect_edge(x, x, n1, n1, x, x, n1, 0, m, 0.0, 0.1, 1.0, 1.0, DELTA, 1)
    kern.in_body_at(n2, n1, 0)
    from ..kernels.front_sheets import sheet_ahead

    sheet_ahead(n2, n2, n1, n1, n1, np.zeros(2, i), 0, 1, 1, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, n1,
                0, n1)


def _warm_up_targets(tgt):
    """Compile the target kernels now (as _warm_up_front)."""
    x, n1 = np.zeros((0, 2, 2), np.float32), np.zeros(0, np.int32)
    tgt.sweep(x, x, n1, n1, n1, 0, 1, 0.0, 0.1)


def _bin_targets(tgt, targets, radii):
    """Sort the targets into square bins (CSR) on the kernels: the success radius a side, or
    more where that would make more than 1024 a side."""
    lo = targets.min(0) - 1e-3
    extent = targets.max(0) + 1e-3 - lo
    bin_size = max(float(radii[0]), float(extent.max()) / 1024)
    nb = np.clip(np.ceil(extent / bin_size).astype(int), 1, 1024)
    ij = np.minimum(np.floor((targets - lo) / bin_size).astype(int), nb - 1)
    flat = ij[:, 0] * nb[1] + ij[:, 1]
    order = np.argsort(flat, kind="stable").astype(np.int32)
    counts = np.bincount(flat, minlength=nb[0] * nb[1])
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    tgt.set_targets(targets, radii, lo, bin_size, (int(nb[0]), int(nb[1])), starts, order)
