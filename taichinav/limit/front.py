"""The forward time-optimal limit in 2D by front tracking: T* at every target, without a grid
to lose the reached set's filaments.

A level set on a fixed grid loses (or leaks through) the thin filaments that the wake's strain
draws the reached set into (docs/reachability.md). Here the front itself is the unknown: a
closed curve of Pontryagin extremals from the start (kernels.front), each carrying the
front's normal as its costate. The curve is kept resolved by inserting a point wherever two
neighbours drift more than `spacing` apart (or their normals turn by more than ANGLE); a point
whose step would enter the body slides along the wall instead (kernels.front), and beside it
the inserted points are not interpolated but emitted: fresh extremals leaving the wall from
the wall point (paths that hug the body leave it all along). A point that leaves the field is
dropped, the segment it leaves being bisected first (kernels.front.bisect_edge), so that the
front ends at the edge; every PRUNE_EVERY steps the points with the reached set on both sides
(folded behind the front) are dropped, the body counting as never reached. A target's T* is
the first time a segment of the front comes within the success radius (the disk first meets
the reached set on its boundary, and the boundary lies on the front), with the time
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

ANGLE = 0.35  # rad: neighbours whose normals turn more than this are split (a corner)
INITIAL_POINTS = 64
MAX_POINTS = 4_000_000
DEATH_BISECTIONS = 8  # the front ends within 1/256 of a gap of the field's edge
PRUNE_EVERY = 4  # steps between prunings of the folded front (FrontSolver._behind)
SIDE_CELLS = 3.0  # how far off the front (raster cells) each side is sampled


class FrontSolver:
    """Front-tracking forward solves on one 2D GridField. The front's kernels compile once;
    the targets' take them as data, compiled once per capacity (a power of two) and number
    of radii.

    bounds : (2,) eta, U; spacing : D, the largest gap between neighbouring points;
    dt : D/U, the RK4 step of the extremals
    """

    def __init__(self, field, bounds, spacing: float, dt: float):
        if field.dim != 2:
            raise ValueError("front tracking is 2D; a 3D limit uses the level set")
        self.field = field
        self.eta = tuple(float(b) for b in bounds[:2])
        if min(self.eta) <= 0:
            raise ValueError("the time-optimal limit needs positive bounds on every axis")
        self.spacing = float(spacing)
        self.dt = float(dt)
        self.h = 0.5 * min(field.spacing)  # the costate's velocity gradient: central, h
        self._kernels = None
        self._targets: dict = {}

    def kernels(self):
        """The front's kernels on this field (compiled once)."""
        from ..kernels.front import FrontKernels

        if self._kernels is None:
            self._kernels = FrontKernels(self.field)
        return self._kernels

    def targets(self, n_targets: int, n_layers: int):
        """Target kernels for up to n_targets targets (rounded up to a power of two, at least
        1024) and n_layers radii: compiled once per capacity and layer count."""
        from ..kernels.front_targets import FrontTargets

        key = (max(1024, 1 << max(int(n_targets) - 1, 0).bit_length()), int(n_layers))
        if key not in self._targets:
            self._targets[key] = FrontTargets(*key)
        return self._targets[key]

    def _name(self, left):
        """Names for points inserted after the points named `left` (their parents)."""
        start = len(self._parent)
        self._parent.extend(int(v) for v in np.atleast_1d(left))
        return np.arange(start, len(self._parent), dtype=np.int64)

    def _advance(self, kern, x, p, alive, slide, t, dt):
        kern.advance(x, p, alive, slide, len(x), float(t), float(dt), self.eta[0],
                     self.eta[1], DELTA, self.h)

    def from_start(self, start, release: float, max_time: float, targets, radii,
                   progress: bool = False, keep_every: float | None = None) -> FrontArrivals:
        """First arrival within each of `radii` (D; the first is the success radius) at
        every (n, 2) target from `start` released at wake time `release`, up to max_time.

        keep_every : D/U; keep the front (its points' names, positions and normals) so
            often, and which extremal touched each disk: what FrontArrivals.paths rebuilds
            the optimal paths from (the certificates). None keeps nothing."""
        from tqdm import tqdm

        targets = np.ascontiguousarray(np.asarray(targets, float)[:, :2], np.float32)
        radii = tuple(float(r) for r in radii)
        kern, tgt = self.kernels(), self.targets(len(targets), len(radii))
        _bin_targets(tgt, targets, radii)
        start = np.asarray(start, float)[:2]
        th = (np.arange(INITIAL_POINTS) + 0.5) * (2 * np.pi / INITIAL_POINTS)
        x = np.tile(start.astype(np.float32), (INITIAL_POINTS, 1))
        p = np.stack([np.cos(th), np.sin(th)], 1).astype(np.float32)
        link = np.ones(INITIAL_POINTS, bool)  # point i is joined to point i + 1 (cyclic)
        slide = np.zeros(INITIAL_POINTS, np.int32)  # 0 free, +-1 sliding along a wall
        ids = np.arange(INITIAL_POINTS, dtype=np.int64)  # each extremal's name
        self._parent = list(range(INITIAL_POINTS))  # an inserted point's neighbour before it
        hist = History(keep_every)
        n_steps = max(1, math.ceil(max_time / self.dt - 1e-9))
        dt = max_time / n_steps
        t0 = time.perf_counter()
        bar = tqdm(total=n_steps, desc="time-optimal limit (front)", unit="step",
                   disable=not progress, leave=False)
        most, steps, open_targets = len(x), 0, len(targets) * len(radii)
        for k in range(n_steps):
            t = k * dt
            q = self._departures(kern, x, slide, release + t)
            x, p, link, slide, ids = self._refine(x, p, link, slide, ids, q)
            hist.keep(t, ids, x, p)
            x0, p0 = x.copy(), p.copy()
            alive = np.ones(len(x), np.int32)
            self._advance(kern, x, p, alive, slide, release + t, dt)
            if not alive.all():
                x0, p0, x, p, alive, link, slide, ids = self._bisect_deaths(
                    kern, x0, p0, x, p, alive, link, slide, ids, release + t, dt)
            nxt = np.roll(np.arange(len(x)), -1)
            seg = link & (alive != 0) & (alive[nxt] != 0)
            sa = np.flatnonzero(seg).astype(np.int32)
            sb = nxt[sa].astype(np.int32)
            tgt.n_new[None] = 0
            if len(sa):
                tgt.sweep(x0, x, p0, p, sa, sb, len(sa), float(t), float(dt))
                new = int(tgt.n_new[None])
                if new:
                    tgt.record(x0, x, p0, p, sa, sb, len(sa), float(t), float(dt))
                    hist.touched(tgt, x, sa, sb, ids)
                    tgt.close_bins()
                    open_targets -= new
            if not alive.all():  # drop the dead; a point before one loses its segment
                keep = alive != 0
                link = link & keep[nxt]
                x, p, link, slide, ids = x[keep], p[keep], link[keep], slide[keep], ids[keep]
            if k % PRUNE_EVERY == PRUNE_EVERY - 1 and len(x) > INITIAL_POINTS:
                # a point sliding on the wall is on the boundary (the body is never reached)
                keep = self._behind(kern, x, p) | (slide != 0)
                if not keep.all():
                    nxt = np.roll(np.arange(len(x)), -1)
                    link = link & keep[nxt]
                    x, p, link, slide, ids = (x[keep], p[keep], link[keep], slide[keep],
                                              ids[keep])
            steps += 1
            most = max(most, len(x))
            bar.update(1)
            if progress and k % 40 == 0:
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

    def _departures(self, kern, x, slide, t):
        """(n, 2) the costate of the extremal leaving the wall at each sliding point (0 at
        free points), or None when no point slides."""
        if not (slide != 0).any():
            return None
        q = np.zeros((len(x), 2), np.float32)
        kern.departure(np.ascontiguousarray(x, np.float32), slide, q, len(x), float(t),
                       self.eta[0], self.eta[1], DELTA)
        return q

    def _refine(self, x, p, link, slide, ids, q=None):
        """Split every joined pair farther apart than spacing, or whose normals turn by
        more than ANGLE (and which are more than spacing / 8 apart), until none is; a pair
        both sliding on the wall is not split (the wall is its chord), and a wall point
        within spacing / 4 of the wall point before it is merged into it (they slide as
        one)."""
        if len(x) > 2 and (slide != 0).any():
            prev = np.roll(np.arange(len(x)), 1)
            near = np.sqrt(((x - x[prev]) ** 2).sum(1)) < self.spacing / 4
            dup = (slide != 0) & (slide[prev] != 0) & link[prev] & near
            dup[0] = False
            if dup.any():
                keep = ~dup
                # a dropped point's predecessor takes over its link
                link = link.copy()
                for i in np.flatnonzero(dup)[::-1]:
                    link[prev[i]] = link[i]
                x, p, link, slide, ids = x[keep], p[keep], link[keep], slide[keep], ids[keep]
                q = None if q is None else q[keep]
        for _ in range(8):
            n = len(x)
            nxt = np.roll(np.arange(n), -1)
            gap = np.sqrt(((x[nxt] - x) ** 2).sum(1))
            turn = np.arccos(np.clip((p * p[nxt]).sum(1), -1.0, 1.0))
            walled = (slide != 0) & (slide[nxt] != 0)  # both on the wall: its chord
            # the points each joined pair needs, evenly along it, all in one pass: enough to
            # bring its gaps under spacing and (more than spacing / 8 apart) its normals'
            # turns under ANGLE
            need = np.maximum(np.ceil(gap / self.spacing) - 1,
                              np.where(gap > self.spacing / 8, np.ceil(turn / ANGLE) - 1, 0))
            need = np.where(link & ~walled, np.minimum(need, 1024), 0).astype(np.int64)
            if q is not None:
                # beside a wall point, the new point is an extremal leaving the wall from
                # it (emitted, not interpolated: paths that hug the body leave it all
                # along); the next pass fills the gap it leaves
                need[(need > 0) & ((slide != 0) != (slide[nxt] != 0))] = 1
            if not need.any():
                break
            i = np.repeat(np.arange(n), need)
            k = np.arange(len(i)) - np.repeat(np.cumsum(need) - need, need) + 1
            f = (k / (need[i] + 1.0))[:, None]
            j = nxt[i]
            xm = x[i] + f * (x[j] - x[i])
            pm = _unit(p[i] + f * (p[j] - p[i]), p[i])
            parent = ids[i]
            if q is not None:
                w = np.where(slide[i] != 0, i, j)
                emit = (slide[i] != 0) != (slide[j] != 0)
                xm[emit], pm[emit], parent[emit] = x[w[emit]], q[w[emit]], ids[w[emit]]
                (q,) = _insert_after(i, (q, 0.0))
            # a new point leaves the wall: free
            x, p, link, slide, ids = _insert_after(
                i, (x, xm), (p, pm), (link, True), (slide, 0), (ids, self._name(parent)))
        return x, p, link, slide, ids

    def _behind(self, kern, x, p) -> np.ndarray:
        """(n,) bool, False for the points with the reached set on both sides: the part of
        the front that folded behind itself (a swallowtail), no longer on the boundary.

        The reached set is where the front winds around a place (winding number not 0; a
        hole the set closes around has 0), computed on a raster of spacing / 2 by crossings
        of each row; a gap the dead left is closed by its chord for this. A point is kept
        when the raster a few cells out along its normal, or back, is outside."""
        c = 0.5 * self.spacing
        # the raster covers the front's box (and the samples off it), not the whole field
        pad = (SIDE_CELLS + 2.0) * c
        o = x.min(0).astype(np.float64) - pad
        shape = tuple(int(v) for v in np.ceil((x.max(0) + pad - o) / c) + 1)
        n = len(x)
        nxt = np.roll(np.arange(n), -1)
        a, b = x.astype(np.float64), x[nxt].astype(np.float64)
        ya, yb = (a[:, 1] - o[1]) / c - 0.5, (b[:, 1] - o[1]) / c - 0.5
        lo, hi = np.minimum(ya, yb), np.maximum(ya, yb)
        j0 = np.ceil(lo).astype(np.int64)
        j1 = np.ceil(hi).astype(np.int64) - 1  # rows j with lo <= j < hi (half open)
        cnt = np.maximum(j1 - j0 + 1, 0)
        seg = np.repeat(np.arange(n), cnt)
        j = j0[seg] + (np.arange(len(seg)) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        f = (j - ya[seg]) / (yb[seg] - ya[seg])
        xc = (a[seg, 0] + f * (b[seg, 0] - a[seg, 0]) - o[0]) / c - 0.5
        col = np.clip(np.ceil(xc).astype(np.int64), 0, shape[0])
        ok = (j >= 0) & (j < shape[1])
        sign = np.where(yb[seg] > ya[seg], 1.0, -1.0)
        # the winding number at a cell is the sum of the crossings' signs left of it in its
        # row: sorted by (row, column), a prefix sum answers every query without the raster
        key = j[ok] * (shape[0] + 1) + col[ok]
        order = np.argsort(key, kind="stable")
        key = key[order]
        acc = np.concatenate([[0.0], np.cumsum(sign[ok][order])])
        out = np.zeros(n, bool)
        for s in (SIDE_CELLS, -SIDE_CELLS):
            q = (x + s * c * p - np.asarray(o)) / c
            i = np.floor(q[:, 0]).astype(np.int64)
            jj = np.floor(q[:, 1]).astype(np.int64)
            off = (i < 0) | (i >= shape[0]) | (jj < 0) | (jj >= shape[1])
            row = jj * (shape[0] + 1)
            wind = (acc[np.searchsorted(key, row + i, side="right")]
                    - acc[np.searchsorted(key, row, side="left")])
            val = ~off & (np.abs(wind) > 0.5)
            # the body is never reached: a point with it on one side is on the boundary,
            # even where a chord between two wall points closes the front across the body
            out |= ~val | self._in_body(kern, x + s * c * p)
        return out

    def _in_body(self, kern, q) -> np.ndarray:
        """(n,) bool: q inside the body by the kernels' own test (the wall they slide on)."""
        if not self.field.has_body:
            return np.zeros(len(q), bool)
        out = np.zeros(len(q), np.int32)
        kern.in_body_at(np.ascontiguousarray(q, np.float32), out, len(q))
        return out != 0

    def _bisect_deaths(self, kern, x0, p0, x, p, alive, link, slide, ids, t, dt):
        """Where a joined pair has one point dying this step, insert the point between them
        (on their chord at the step's start, then advanced) nearest the dying one that
        survives: DEATH_BISECTIONS bisections in one kernel, so that the front ends within
        a 2**-DEATH_BISECTIONS share of the gap from the field's edge."""
        nxt = np.roll(np.arange(len(x)), -1)
        split = link & ((alive != 0) != (alive[nxt] != 0))
        if not split.any():
            return x0, p0, x, p, alive, link, slide, ids
        i = np.flatnonzero(split)
        j = nxt[i]
        live = np.where(alive[i] != 0, i, j).astype(np.int32)
        dead = np.where(alive[i] != 0, j, i).astype(np.int32)
        m = len(i)
        xm0, pm0, xm1, pm1 = (np.zeros((m, 2), np.float32) for _ in range(4))
        found = np.zeros(m, np.int32)
        kern.bisect_edge(np.ascontiguousarray(x0, np.float32),
                         np.ascontiguousarray(p0, np.float32), live, dead, xm0, pm0, xm1,
                         pm1, found, m, float(t), float(dt), self.eta[0], self.eta[1], DELTA,
                         self.h, DEATH_BISECTIONS)
        ok = found != 0
        if not ok.any():
            return x0, p0, x, p, alive, link, slide, ids
        x0, p0, x, p, alive, link, slide, ids = _insert_after(
            i[ok], (x0, xm0[ok]), (p0, pm0[ok]), (x, xm1[ok]), (p, pm1[ok]),
            (alive, 1), (link, True), (slide, 0), (ids, self._name(ids[live[ok]])))
        return x0, p0, x, p, alive, link, slide, ids


_SOLVERS: dict = {}


def front_solver(field, bounds, settings, radius: float) -> FrontSolver:
    """The process's FrontSolver on this field for these bounds, settings and success radius:
    points hj.FRONT_SPACING radii / settings.refine apart, stepped by hj.FRONT_CFL such gaps
    at the fastest speed anywhere (max |v| + |eta|)."""
    from .hj import FRONT_CFL, FRONT_SPACING

    k = float(settings.refine)
    key = (id(field), tuple(float(b) for b in bounds[:2]), k, float(radius))
    if key not in _SOLVERS:
        spacing = FRONT_SPACING * float(radius) / k
        speed = float(np.sqrt((np.asarray(field.max_speed(), float) ** 2).sum())
                      + np.hypot(*bounds[:2]))
        _SOLVERS[key] = FrontSolver(field, bounds, spacing, FRONT_CFL * spacing / speed)
    return _SOLVERS[key]


def _insert_after(i, *columns):
    """Each (array, values) of columns with values inserted after its rows i (ascending),
    as np.insert(array, i + 1, values) does, the destination rows found once for all."""
    n, m = len(columns[0][0]), len(i)
    new = i + 1 + np.arange(m)
    old = np.ones(n + m, bool)
    old[new] = False
    out = []
    for a, v in columns:
        b = np.empty((n + m,) + a.shape[1:], a.dtype)
        b[old] = a
        b[new] = v
        out.append(b)
    return out


def _unit(v, fallback):
    """Rows of v normalised; where v vanishes (opposite normals), the fallback's."""
    n = np.sqrt((v * v).sum(1, keepdims=True))
    return np.where(n > 1e-6, v / np.maximum(n, 1e-12), fallback).astype(np.float32)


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
