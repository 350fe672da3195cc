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
        self.n_real = len(targets)
        self.bin_open.fill(1)

    @ti.func
    def _visit(self, x0: ti.template(), x1: ti.template(), p0: ti.template(),
               p1: ti.template(), seg: ti.i32, a: ti.i32, b: ti.i32, t0: ti.f32,
               dt: ti.f32, record: ti.template()):
        """Targets near segment (a, b) over the step from t0, for every radius: the first
        arrival (record=False: an atomic min) or, record=True, where the segment that set
        it touched the disk and the front's normal there."""
        a0 = ti.Vector([x0[a, 0], x0[a, 1]], ti.f32)
        b0 = ti.Vector([x0[b, 0], x0[b, 1]], ti.f32)
        a1 = ti.Vector([x1[a, 0], x1[a, 1]], ti.f32)
        b1 = ti.Vector([x1[b, 0], x1[b, 1]], ti.f32)
        reach = self.radii[0]
        lo = ti.min(a1, b1) - reach
        hi = ti.max(a1, b1) + reach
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
                        k = self.bin_items[s]
                        q = self.target[k]
                        d1, _ = seg_distance(q, a1, b1)
                        if d1 <= reach:
                            d0, _ = seg_distance(q, a0, b0)
                            for layer in ti.static(range(self.n_layers)):
                                r = self.radii[layer]
                                if self.arrival[layer, k] >= t0 and d1 <= r:
                                    frac = 0.0
                                    if d0 > r:
                                        frac = (d0 - r) / ti.max(d0 - d1, 1e-12)
                                    frac = ti.min(ti.max(frac, 0.0), 1.0)
                                    tc = t0 + frac * dt
                                    if ti.static(not record):
                                        old = ti.atomic_min(self.arrival[layer, k], tc)
                                        if tc < old and old >= INF:
                                            self.n_new[None] += 1
                                    elif tc == self.arrival[layer, k]:
                                        self._touch(p0, p1, a, b, a0, b0, a1, b1, q, frac,
                                                    layer, k)
                                        self.hit_seg[layer, k] = seg

    @ti.func
    def _touch(self, p0: ti.template(), p1: ti.template(), a: ti.i32, b: ti.i32, a0, b0,
               a1, b1, q, frac: ti.f32, layer: ti.i32, k: ti.i32):
        """Record where segment (a, b), `frac` into the step, is nearest target k."""
        xa = a0 + frac * (a1 - a0)
        xb = b0 + frac * (b1 - b0)
        _, w = seg_distance(q, xa, xb)
        pa0 = ti.Vector([p0[a, 0], p0[a, 1]], ti.f32)
        pb0 = ti.Vector([p0[b, 0], p0[b, 1]], ti.f32)
        pa1 = ti.Vector([p1[a, 0], p1[a, 1]], ti.f32)
        pb1 = ti.Vector([p1[b, 0], p1[b, 1]], ti.f32)
        pn = (pa0 + frac * (pa1 - pa0)) * (1.0 - w) + (pb0 + frac * (pb1 - pb0)) * w
        self.hit_x[layer, k] = xa + w * (xb - xa)
        self.hit_p[layer, k] = pn / (ti.sqrt(pn.dot(pn)) + 1e-20)

    @ti.kernel
    def sweep(self, x0: ti.types.ndarray(), x1: ti.types.ndarray(), p0: ti.types.ndarray(),
              p1: ti.types.ndarray(), sa: ti.types.ndarray(), sb: ti.types.ndarray(),
              m: ti.i32, t0: ti.f32, dt: ti.f32):
        """First arrivals over one step at the targets near the m segments (sa[s], sb[s])."""
        for s in range(m):
            self._visit(x0, x1, p0, p1, s, sa[s], sb[s], t0, dt, False)

    @ti.kernel
    def record(self, x0: ti.types.ndarray(), x1: ti.types.ndarray(), p0: ti.types.ndarray(),
               p1: ti.types.ndarray(), sa: ti.types.ndarray(), sb: ti.types.ndarray(),
               m: ti.i32, t0: ti.f32, dt: ti.f32):
        """Where and with what normal the front first touched each target reached this
        step (run after sweep, with the same arguments)."""
        for s in range(m):
            self._visit(x0, x1, p0, p1, s, sa[s], sb[s], t0, dt, True)

    @ti.kernel
    def close_bins(self):
        """A bin whose targets are all reached is skipped from then on."""
        for bn in range(self.bins[None][0] * self.bins[None][1]):
            if self.bin_open[bn] != 0:
                still = 0
                for s in range(self.bin_start[bn], self.bin_start[bn + 1]):
                    for layer in ti.static(range(self.n_layers)):
                        if self.arrival[layer, self.bin_items[s]] >= INF:
                            still = 1
                self.bin_open[bn] = still
