"""The front's upkeep between rounds (taichinav.limit.front): its curve refined (the inner
layers of its folds coarsely), the wall's departures inside a round inserted, the dead
bisected at the field's edge and the folded parts pruned. A mixin of FrontSolver (spacing,
eta, field, _name)."""

from __future__ import annotations

import numpy as np

from .front_result import DELTA

ANGLE = 0.35  # rad: neighbours whose normals turn more than this are split (a corner)
COS_ANGLE = float(np.cos(ANGLE)) + 1e-6  # a dot product below this may turn by more
DEATH_BISECTIONS = 8  # the front ends within 1/256 of a gap of the field's edge
RELINK = 2.0  # gaps: the ends of a pruned run nearer than this are joined (_prune)
SIDE_CELLS = 3.0  # how far off the front (raster cells) each side is sampled
SHEET_REACH = 3.0  # gaps: how far ahead along its normal a point looks for a sheet
# the gaps allowed between two points just behind another sheet, in spacings (_refine): on
# the default map at refine 3 this keeps the front under 4,500 points (13,700 refined like
# the boundary), 30% faster, and moves T* by 0.013 D/U at the 99.9th percentile (at most
# 0.09), reachability nowhere
COARSE = 16.0
SHEET_CAP = 2.0  # gaps: a longer segment is passed over by the sheet test (its bins' size)


class FrontUpkeep:
    """The host's work on the curve of points between the kernels' rounds."""

    def _emit(self, kern, xs, ps, sides, alive, link, slide, ids, q, t, dt):
        """Insert the extremals that leave the wall inside this round (kernels.front.emit)
        between each point that slid and its free neighbours, the latest departure nearest
        the wall point: the rounds' ends alone would emit them SUBSTEPS times as sparsely
        along the wall, and a front that samples the departures sparsely arrives late."""
        m = xs.shape[1] - 1
        n = len(xs)
        rows = np.arange(n)
        nxt, prev = np.roll(rows, -1), np.roll(rows, 1)
        walled = (sides[:, 1:m] != 0).any(1)
        ahead = np.flatnonzero(walled & link & (slide[nxt] == 0) & (nxt != rows))
        behind = np.flatnonzero(walled & link[prev] & (slide[prev] == 0) & (prev != rows))
        src = np.r_[ahead, behind].astype(np.int32)
        if not len(src):
            return xs, ps, alive, link, slide, ids, q
        nbr = np.r_[nxt[ahead], prev[behind]].astype(np.int32)
        k = len(src)
        ex = np.zeros((k, m - 1, m + 1, 2), np.float32)
        ep = np.zeros((k, m - 1, m + 1, 2), np.float32)
        eside = np.zeros((k, m - 1), np.int32)
        eq = np.zeros((k, m - 1, 2), np.float32)
        ealive = np.zeros((k, m - 1), np.int32)
        kern.emit(xs, ps, sides, src, nbr, ex, ep, eside, eq, ealive, k, m, float(t),
                  float(dt), self.eta[0], self.eta[1], DELTA, self.spacing)
        # emitted in order away from the neighbour: after the wall point, the latest first;
        # after the free point before it, the earliest first
        order = np.r_[np.tile(np.arange(m - 2, -1, -1), len(ahead)),
                      np.tile(np.arange(m - 1), len(behind))]
        s = np.repeat(np.arange(k), m - 1)
        after = np.r_[np.repeat(ahead, m - 1), np.repeat(prev[behind], m - 1)]
        ok = ealive[s, order] != 0
        s, order, after = s[ok], order[ok], after[ok]
        if not len(s):
            return xs, ps, alive, link, slide, ids, q
        rank = np.argsort(after, kind="stable")
        s, order, after = s[rank], order[rank], after[rank]
        return tuple(_insert_after(
            after, (xs, ex[s, order]), (ps, ep[s, order]), (alive, 1), (link, True),
            (slide, eside[s, order]), (ids, self._name(ids[src[s]])), (q, eq[s, order])))

    def _refine(self, x, p, link, slide, ids, q=None):
        """Split every joined pair farther apart than spacing, or whose normals turn by
        more than ANGLE (and which are more than spacing / 8 apart), until none is; a pair
        both sliding on the wall is not split (the wall is its chord), and a wall point
        within spacing / 4 of the wall point before it is merged into it (they slide as
        one); a pair both just behind another sheet of the front (sheets_ahead: the inner
        layers of a fold) only beyond COARSE spacings. q: the departures' costates at the
        wall points (None: no point slides). Returns the refined (x, p, link, slide, ids,
        q)."""
        if not (slide != 0).any():
            q = None  # nothing to emit
        if len(x) > 2 and q is not None:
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
        inside = None  # the points just behind another sheet (first pass)
        fresh = None  # after a pass, the rows it inserted: only their pairs can need more
        for _ in range(8):
            n = len(x)
            nxt = _next(n)
            rows = np.arange(n) if fresh is None else np.flatnonzero(fresh | fresh[nxt])
            gap = np.sqrt(((x[nxt[rows]] - x[rows]) ** 2).sum(1))
            # the normals' turn, taken only where it can exceed ANGLE (arccos is costly)
            dot = (p[rows] * p[nxt[rows]]).sum(1)
            turn = np.zeros(len(rows))
            bent = dot < COS_ANGLE
            turn[bent] = np.arccos(np.clip(dot[bent], -1.0, 1.0))
            walled = (slide[rows] != 0) & (slide[nxt[rows]] != 0)  # on the wall: its chord
            # the points each joined pair needs, evenly along it, all in one pass: enough to
            # bring its gaps under spacing and (more than spacing / 8 apart) its normals'
            # turns under ANGLE
            need_r = np.maximum(np.ceil(gap / self.spacing) - 1,
                                np.where(gap > self.spacing / 8, np.ceil(turn / ANGLE) - 1, 0))
            if fresh is None and len(x) > 2:
                # the layers of a fold just behind another sheet are not the boundary: they
                # are kept (dropping them would tear the front where the fold is thinner than
                # a gap) but refined COARSE times more coarsely, so that they stop
                # multiplying as they stretch; only the pairs to be split are asked
                split = (need_r > 0) & link & ~walled
                ask = np.flatnonzero(split | split[np.roll(np.arange(n), 1)])  # both ends
                inside = np.zeros(n, bool)
                inside[ask] = sheets_ahead(x, p, link, slide, ask, self.spacing)
            if inside is not None:
                both = inside[rows] & inside[nxt[rows]]
                need_r[both] = np.maximum(np.ceil(gap[both] / (COARSE * self.spacing)) - 1, 0)
            need_r = np.where(link[rows] & ~walled, np.minimum(need_r, 1024), 0)
            if q is not None:
                # beside a wall point, the new point is an extremal leaving the wall from
                # it (emitted, not interpolated: paths that hug the body leave it all
                # along); the next pass fills the gap it leaves
                emit_r = (slide[rows] != 0) != (slide[nxt[rows]] != 0)
                need_r[(need_r > 0) & emit_r] = 1
            if not need_r.any():
                break
            need = np.zeros(n, np.int64)
            need[rows] = need_r
            i = np.repeat(np.arange(n), need)
            k = np.arange(len(i)) - np.repeat(np.cumsum(need) - need, need) + 1
            f = (k / (need[i] + 1.0))[:, None]
            j = nxt[i]
            xm = x[i] + f * (x[j] - x[i])
            pm = _unit(p[i] + f * (p[j] - p[i]), p[i])
            parent = ids[i]
            extra = ()
            if q is not None:
                w = np.where(slide[i] != 0, i, j)
                emit = (slide[i] != 0) != (slide[j] != 0)
                xm[emit], pm[emit], parent[emit] = x[w[emit]], q[w[emit]], ids[w[emit]]
                extra = ((q, 0.0),)
            # a new point leaves the wall: free
            if inside is not None:  # a point inserted between two inside is inside
                extra += ((inside, inside[i] & inside[j]),)
            x, p, link, slide, ids, fresh, *rest = _insert_after(
                i, (x, xm), (p, pm), (link, True), (slide, 0), (ids, self._name(parent)),
                (np.zeros(n, bool), True), *extra)
            if q is not None:
                q = rest.pop(0)
            if inside is not None:
                (inside,) = rest
        return x, p, link, slide, ids, q

    def _prune(self, keep, x, p, link, slide, ids, q):
        """Drop the points not kept (the folded swallowtails). The points either side of a
        dropped run are joined again where they lie within RELINK gaps of each other: the
        run folded behind the front at a crossing, and the two ends are the front's corner
        there; left open, an expanding corner would tear the front (no refinement fills an
        open gap, and no target is swept through it)."""
        nxt = _next(len(x))
        cut = link & ~keep[nxt]
        link = link & keep[nxt]
        x, p, link, slide, ids, q = (x[keep], p[keep], link[keep], slide[keep], ids[keep],
                                     q[keep])
        cut = cut[keep]
        if cut.any() and len(x) > 1:
            j = _next(len(x))
            near = np.sqrt(((x[j] - x) ** 2).sum(1)) <= RELINK * self.spacing
            link = link | (cut & near)
        return x, p, link, slide, ids, q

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
        nxt = _next(n)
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
        # both sides at once: (2n, 2), out along the normal then back
        side = np.concatenate([x + SIDE_CELLS * c * p, x - SIDE_CELLS * c * p])
        q = (side - np.asarray(o)) / c
        i = np.floor(q[:, 0]).astype(np.int64)
        jj = np.floor(q[:, 1]).astype(np.int64)
        off = (i < 0) | (i >= shape[0]) | (jj < 0) | (jj >= shape[1])
        row = jj * (shape[0] + 1)
        wind = (acc[np.searchsorted(key, row + i, side="right")]
                - acc[np.searchsorted(key, row, side="left")])
        # the body is never reached: a point with it on one side is on the boundary, even
        # where a chord between two wall points closes the front across the body
        out = off | (np.abs(wind) <= 0.5) | self._in_body(kern, side)
        return out[:n] | out[n:]

    def _in_body(self, kern, q) -> np.ndarray:
        """(n,) bool: q inside the body by the kernels' own test (the wall they slide on)."""
        if not self.field.has_body:
            return np.zeros(len(q), bool)
        # only the points near the body are asked (a launch costs more than the test)
        box = np.asarray(self.field.body_box, float)
        pad = 2.0 * float(np.max(self.field.spacing))
        near = np.flatnonzero((q[:, 0] >= box[0, 0] - pad) & (q[:, 0] <= box[0, 1] + pad)
                              & (q[:, 1] >= box[1, 0] - pad) & (q[:, 1] <= box[1, 1] + pad))
        hit = np.zeros(len(q), bool)
        if len(near):
            out = np.zeros(len(near), np.int32)
            kern.in_body_at(np.ascontiguousarray(q[near], np.float32), out, len(near))
            hit[near] = out != 0
        return hit

    def _bisect_deaths(self, kern, xs, ps, alive, link, slide, ids, q, t, dt):
        """Where a joined pair has one point dying in this round, insert the point between
        them (on their chord at the round's start, then advanced) nearest the dying one that
        survives: DEATH_BISECTIONS bisections in one kernel, so that the front ends within
        a 2**-DEATH_BISECTIONS share of the gap from the field's edge."""
        nxt = _next(len(xs))
        split = link & ((alive != 0) != (alive[nxt] != 0))
        if not split.any():
            return xs, ps, alive, link, slide, ids, q
        i = np.flatnonzero(split)
        j = nxt[i]
        live = np.where(alive[i] != 0, i, j).astype(np.int32)
        dead = np.where(alive[i] != 0, j, i).astype(np.int32)
        n_pairs, m = len(i), xs.shape[1] - 1
        xm = np.zeros((n_pairs, m + 1, 2), np.float32)
        pm = np.zeros((n_pairs, m + 1, 2), np.float32)
        found = np.zeros(n_pairs, np.int32)
        kern.bisect_edge(xs, ps, live, dead, xm, pm, found, n_pairs, m, float(t), float(dt),
                         self.eta[0], self.eta[1], DELTA, DEATH_BISECTIONS)
        ok = found != 0
        if not ok.any():
            return xs, ps, alive, link, slide, ids, q
        return tuple(_insert_after(
            i[ok], (xs, xm[ok]), (ps, pm[ok]), (alive, 1), (link, True), (slide, 0),
            (ids, self._name(ids[live[ok]])), (q, 0.0)))


def sheets_ahead(x, p, link, slide, ask, spacing: float) -> np.ndarray:
    """(len(ask),) bool: which of the points `ask` of the front (x, p, link, slide; gaps of
    about `spacing`) are free and have another sheet of it facing their way within
    SHEET_REACH gaps ahead along their normal (kernels.front_sheets)."""
    from ..kernels.front_sheets import sheet_ahead

    if not len(ask):
        return np.zeros(0, bool)
    n = len(x)
    nxt = _next(n)
    seg = np.sqrt(((x[nxt] - x) ** 2).sum(1))
    # the wall's chords are not sheets of the front, and a long segment is passed over so
    # that the bins stay a few gaps wide
    cap = SHEET_CAP * spacing
    skip = ((slide != 0) & (slide[nxt] != 0)) | (seg > cap)
    reach = SHEET_REACH * spacing
    size = 0.5 * (reach + 2 * cap)  # a ray's widened box spans 2 or 3 bins a side
    o = x.min(0).astype(np.float64) - size
    nb = np.ceil((x.max(0) - o) / size).astype(np.int64) + 2
    ij = np.floor((x - o) / size).astype(np.int64)
    flat = ij[:, 0] * nb[1] + ij[:, 1]
    order = np.argsort(flat, kind="stable").astype(np.int32)
    starts = np.concatenate([[0], np.cumsum(np.bincount(flat, minlength=nb[0] * nb[1]))])
    ask = np.ascontiguousarray(ask, np.int32)
    out = np.zeros(len(ask), np.int32)
    sheet_ahead(np.ascontiguousarray(x, np.float32), np.ascontiguousarray(p, np.float32),
                np.ascontiguousarray(link, np.int32), skip.astype(np.int32), order,
                starts.astype(np.int32), n, int(nb[0]), int(nb[1]), float(o[0]), float(o[1]),
                float(size), float(reach), float(cap), 0.01 * spacing, ask, len(ask), out)
    return (out != 0) & (slide[ask] == 0)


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


def _next(n: int) -> np.ndarray:
    """The row after each of n rows on the closed curve (np.roll(arange(n), -1), cheaper)."""
    nxt = np.arange(1, n + 1)
    if n:
        nxt[-1] = 0
    return nxt


def _unit(v, fallback):
    """Rows of v normalised; where v vanishes (opposite normals), the fallback's."""
    n = np.sqrt((v * v).sum(1, keepdims=True))
    return np.where(n > 1e-6, v / np.maximum(n, 1e-12), fallback).astype(np.float32)
