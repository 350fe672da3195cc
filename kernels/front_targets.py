"""First arrivals of a 2D front at its targets (kernels.front moves the front).

Each step the host hands over the front's segments at the step's start and end; a target is
reached when a segment first comes within the success radius of it (the disk meets the
reached set there first, and the front bounds the set), the time interpolated inside the
step. The targets sit in square bins (CSR lists) so that a segment visits only its own.
"""

import taichi as ti

INF = 1e30
MAX_BINS = 1 << 20  # target bins (the host caps them at 1024 a side)


@ti.func
def seg_distance(q, a, b):
    """(distance from q to segment [a, b], the parameter w in [0, 1] of its closest point)."""
    e = b - a
    ee = e.dot(e)
    w = 0.0
    if ee > 1e-24:
        w = ti.min(ti.max((q - a).dot(e) / ee, 0.0), 1.0)
    c = a + w * e
    return ti.sqrt((q - c).dot(q - c)), w


@ti.data_oriented
class FrontTargets:
    """Targets, radii and first arrivals of front solves, up to `capacity` targets: data, not
    constants, so one compile serves every target set up to it."""

    def __init__(self, capacity: int, n_layers: int):
        self.capacity = max(int(capacity), 1)
        # layer 0 is the success radius; smaller ones end the certificates' paths inside it
        self.n_layers = int(n_layers)
        self.radii = ti.field(ti.f32, self.n_layers)
        self.target = ti.Vector.field(2, ti.f32, self.capacity)
        shape = (self.n_layers, self.capacity)
        self.arrival = ti.field(ti.f32, shape)  # D/U after release; INF: not yet
        self.hit_x = ti.Vector.field(2, ti.f32, shape)  # where the front touched the disk
        self.hit_p = ti.Vector.field(2, ti.f32, shape)  # the front's normal there
        self.hit_seg = ti.field(ti.i32, shape)  # the segment (its index in sa) that did
        self.n_real = 0
        self.n_new = ti.field(ti.i32, ())
        # 1 once an arrival is counted as new (sweep): atomic_min's returned value is not
        # used, which Taichi's Vulkan backend gets wrong for floats (it loses updates)
        self.counted = ti.field(ti.i32, shape)
        self.bin_origin = ti.Vector.field(2, ti.f32, ())
        self.bin_size = ti.field(ti.f32, ())
        self.bins = ti.Vector.field(2, ti.i32, ())
        self.bin_start = ti.field(ti.i32, MAX_BINS + 1)
        self.bin_open = ti.field(ti.i32, MAX_BINS)
        self.bin_items = ti.field(ti.i32, self.capacity)

    def set_targets(self, targets, radii, origin, bin_size, bins, starts, items):
        """Targets (n, 2), the radii (n_layers,), the bin grid (origin, bin_size,
        (nbx, nby)) and its CSR lists."""
        import numpy as np

        assert len(targets) <= self.capacity and len(radii) == self.n_layers
        assert bins[0] * bins[1] <= MAX_BINS
        self.radii.from_numpy(np.asarray(radii, np.float32))
        self.bin_origin[None] = [float(origin[0]), float(origin[1])]
        self.bin_size[None] = float(bin_size)
        self.bins[None] = [int(bins[0]), int(bins[1])]
        pad = np.zeros((self.capacity, 2), np.float32)
        pad[: len(targets)] = targets
        self.target.from_numpy(pad)
        it = np.zeros(self.capacity, np.int32)
        it[: len(items)] = items
        self.bin_items.from_numpy(it)
        st = np.zeros(MAX_BINS + 1, np.int32)
        st[: len(starts)] = starts
        self.bin_start.from_numpy(st)
        self.arrival.fill(INF)
        self.hit_seg.fill(-1)
        self.counted.fill(0)
        self.n_real = len(targets)
        self.bin_open.fill(1)

    @ti.func
    def _visit(self, x: ti.template(), p: ti.template(), m: ti.i32, seg: ti.i32, a: ti.i32,
               b: ti.i32, t0: ti.f32, dt: ti.f32, hit: ti.template(), record: ti.template()):
        """Targets near segment (a, b) over its m steps (from x[:, k] at t0 + k dt to
        x[:, k + 1]), for every radius: the first arrival (record=False: an atomic min;
        hit[seg] = 1 where it may have lowered one) or, record=True, where the segment that
        set it touched the disk and the front's normal there. The bins are walked once for the m
        steps; a target whose every disk was reached before t0 is passed over before any
        distance is taken, and one too far from the round's end segment after one."""
        reach = self.radii[0]
        lo = ti.Vector([INF, INF], ti.f32)
        hi = ti.Vector([-INF, -INF], ti.f32)
        am = ti.Vector([x[a, m, 0], x[a, m, 1]], ti.f32)
        bm = ti.Vector([x[b, m, 0], x[b, m, 1]], ti.f32)
        move = 0.0  # how far a step's end strays from the round's end (either point)
        for k in range(1, m + 1):  # a step reaches a target only if its end is near
            ak = ti.Vector([x[a, k, 0], x[a, k, 1]], ti.f32)
            bk = ti.Vector([x[b, k, 0], x[b, k, 1]], ti.f32)
            move = ti.max(move, ti.max((ak - am).norm(), (bk - bm).norm()))
            lo = ti.min(lo, ti.min(ak, bk))
            hi = ti.max(hi, ti.max(ak, bk))
        lo -= reach
        hi += reach
        inv = 1.0 / self.bin_size[None]
        o = self.bin_origin[None]
        nb = self.bins[None]
        i_lo = ti.max(ti.cast(ti.floor((lo[0] - o[0]) * inv), ti.i32), 0)
        j_lo = ti.max(ti.cast(ti.floor((lo[1] - o[1]) * inv), ti.i32), 0)
        i_hi = ti.min(ti.cast(ti.floor((hi[0] - o[0]) * inv), ti.i32), nb[0] - 1)
        j_hi = ti.min(ti.cast(ti.floor((hi[1] - o[1]) * inv), ti.i32), nb[1] - 1)
        for bi in range(i_lo, i_hi + 1):
            for bj in range(j_lo, j_hi + 1):
                bn = bi * nb[1] + bj
                if self.bin_open[bn] != 0:
                    for s in range(self.bin_start[bn], self.bin_start[bn + 1]):
                        item = self.bin_items[s]
                        done = 1
                        for layer in ti.static(range(self.n_layers)):
                            if self.arrival[layer, item] >= t0:
                                done = 0
                        if done == 0:
                            # every step's end segment lies within `move` of the round's
                            # end segment: farther than reach + move from it, none reaches
                            d_end, _ = seg_distance(self.target[item], am, bm)
                            if d_end <= reach + move:
                                self._steps(x, p, m, seg, a, b, item, t0, dt, hit, record)

    @ti.func
    def _steps(self, x: ti.template(), p: ti.template(), m: ti.i32, seg: ti.i32, a: ti.i32,
               b: ti.i32, item: ti.i32, t0: ti.f32, dt: ti.f32, hit: ti.template(),
               record: ti.template()):
        """Target `item` against segment (a, b) over each of its m steps (_visit)."""
        q = self.target[item]
        reach = self.radii[0]
        for k in range(m):
            a1 = ti.Vector([x[a, k + 1, 0], x[a, k + 1, 1]], ti.f32)
            b1 = ti.Vector([x[b, k + 1, 0], x[b, k + 1, 1]], ti.f32)
            d1, _ = seg_distance(q, a1, b1)
            if d1 <= reach:
                a0 = ti.Vector([x[a, k, 0], x[a, k, 1]], ti.f32)
                b0 = ti.Vector([x[b, k, 0], x[b, k, 1]], ti.f32)
                d0, _ = seg_distance(q, a0, b0)
                tk = t0 + k * dt
                for layer in ti.static(range(self.n_layers)):
                    r = self.radii[layer]
                    if self.arrival[layer, item] >= tk and d1 <= r:
                        frac = 0.0
                        if d0 > r:
                            frac = (d0 - r) / ti.max(d0 - d1, 1e-12)
                        frac = ti.min(ti.max(frac, 0.0), 1.0)
                        tc = tk + frac * dt
                        if ti.static(not record):
                            if tc < self.arrival[layer, item]:
                                ti.atomic_min(self.arrival[layer, item], tc)
                                hit[seg] = 1
                        elif tc == self.arrival[layer, item]:
                            self._touch(p, k, a, b, a0, b0, a1, b1, q, frac, layer, item)
                            self.hit_seg[layer, item] = seg

    @ti.func
    def _touch(self, p: ti.template(), k: ti.i32, a: ti.i32, b: ti.i32, a0, b0, a1, b1, q,
               frac: ti.f32, layer: ti.i32, item: ti.i32):
        """Record where segment (a, b), `frac` into its step k, is nearest target item."""
        xa = a0 + frac * (a1 - a0)
        xb = b0 + frac * (b1 - b0)
        _, w = seg_distance(q, xa, xb)
        pa0 = ti.Vector([p[a, k, 0], p[a, k, 1]], ti.f32)
        pb0 = ti.Vector([p[b, k, 0], p[b, k, 1]], ti.f32)
        pa1 = ti.Vector([p[a, k + 1, 0], p[a, k + 1, 1]], ti.f32)
        pb1 = ti.Vector([p[b, k + 1, 0], p[b, k + 1, 1]], ti.f32)
        pn = (pa0 + frac * (pa1 - pa0)) * (1.0 - w) + (pb0 + frac * (pb1 - pb0)) * w
        self.hit_x[layer, item] = xa + w * (xb - xa)
        self.hit_p[layer, item] = pn / (ti.sqrt(pn.dot(pn)) + 1e-20)

    @ti.kernel
    def sweep(self, x: ti.types.ndarray(), p: ti.types.ndarray(), sa: ti.types.ndarray(),
              sb: ti.types.ndarray(), hit: ti.types.ndarray(), n_seg: ti.i32, m: ti.i32,
              t0: ti.f32, dt: ti.f32) -> ti.i32:
        """First arrivals over m steps at the targets near the n_seg segments (sa[s],
        sb[s]) of the front x (n, m + 1, 2), from t0, then where and with what normal (p)
        the front first touched each target reached, then the bins closed whose targets are
        all reached (skipped from then on): four passes in one launch (each waits for the
        one before; the second counts the arrivals new this launch). Returns the number of
        (radius, target) pairs reached for the first time; hit[s] = 1 for the segments that
        may have lowered an arrival (the host zeroes it), the only ones the record visits."""
        self.n_new[None] = 0
        for s in range(n_seg):
            self._visit(x, x, m, s, sa[s], sb[s], t0, dt, hit, False)
        for layer, item in self.counted:
            if self.counted[layer, item] == 0 and self.arrival[layer, item] < INF:
                self.counted[layer, item] = 1
                self.n_new[None] += 1
        for s in range(n_seg):
            if hit[s] != 0:
                self._visit(x, p, m, s, sa[s], sb[s], t0, dt, hit, True)
        for bn in range(self.bins[None][0] * self.bins[None][1]):
            if self.bin_open[bn] != 0:
                still = 0
                for s in range(self.bin_start[bn], self.bin_start[bn + 1]):
                    for layer in ti.static(range(self.n_layers)):
                        if self.arrival[layer, self.bin_items[s]] >= INF:
                            still = 1
                self.bin_open[bn] = still
        return self.n_new[None]
