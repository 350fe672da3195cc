"""The time-optimal time to go tau(x, s) on the device, for controllers.

Slices of the backward HJ solve (taichinav.hj.Limit.to_target) at uniform departure times,
interpolated multilinearly in space and linearly in s (clamped to the saved window). Off the
grid tau is the cap: nothing arrives from there.
"""

import taichi as ti

from .chunked import Chunked


@ti.data_oriented
class TimeToGo:
    """tau (n_slices, nx, ny[, nz]) f32, D/U, on the grid (origin, spacing) of a GridField.

    s0, ds : first saved departure time and the interval, D/U; cap : the value meaning
    "not within the time allowed"; span_periodic : z wraps with nz * dz.
    """

    def __init__(self, dim, shape, origin, spacing, n_slices, span_periodic=False):
        self.dim = dim
        self.shape = tuple(int(n) for n in shape)
        self.origin = tuple(float(o) for o in origin)
        self.spacing = tuple(float(h) for h in spacing)
        self.inv_spacing = tuple(1.0 / h for h in self.spacing)
        self.n_slices = int(n_slices)
        self.periodic = bool(span_periodic) and dim == 3
        # (n_slices, *shape) f32, split into buffers the device binds (kernels.chunked)
        self.tau = Chunked(self.n_slices, self.shape, ti.f32, name="time to go W(x, s)")
        self.s0 = ti.field(ti.f32, ())
        self.inv_ds = ti.field(ti.f32, ())
        self.cap = ti.field(ti.f32, ())

    def load(self, tau, s0, ds, cap):
        """Copy (n_slices, *shape) slices saved from departure s0 every ds (D/U)."""
        import numpy as np

        tau = np.ascontiguousarray(tau, np.float32)
        assert tau.shape == (self.n_slices, *self.shape), (tau.shape, self.shape)
        self.tau.from_numpy(tau)
        self.s0[None] = float(s0)
        self.inv_ds[None] = 1.0 / float(ds)
        self.cap[None] = float(cap)

    @ti.func
    def _corners(self, tau: ti.template(), k: ti.i32, base, frac) -> ti.f32:
        v = 0.0
        for c in ti.static(range(1 << self.dim)):
            w = 1.0
            idx = ti.Vector([0] * self.dim, ti.i32)
            for d in ti.static(range(self.dim)):
                bit = (c >> d) & 1
                i = base[d] + bit
                if ti.static(d == 2 and self.periodic):
                    i = i % self.shape[2]
                idx[d] = i
                w *= frac[d] if bit else 1.0 - frac[d]
            if ti.static(self.dim == 2):
                v += w * tau[k, idx[0], idx[1]]
            else:
                v += w * tau[k, idx[0], idx[1], idx[2]]
        return v

    @ti.func
    def _slice(self, k: ti.i32, base, frac) -> ti.f32:
        v = 0.0
        if ti.static(self.tau.n_chunks == 1):
            v = self._corners(self.tau.chunks[0], k, base, frac)
        else:  # split: a runtime loop over the corners, one load per chunk (kernels.field)
            for c in range(1 << self.dim):
                w = 1.0
                idx = ti.Vector([0] * self.dim, ti.i32)
                for d in ti.static(range(self.dim)):
                    bit = (c >> d) & 1
                    i = base[d] + bit
                    if ti.static(d == 2 and self.periodic):
                        i = i % self.shape[2]
                    idx[d] = i
                    w *= ti.select(bit == 1, frac[d], 1.0 - frac[d])
                v += w * self.tau.get(k, idx)
        return v

    @ti.func
    def value(self, p, s: ti.f32) -> ti.f32:
        """tau at position p (D) leaving at wake time s (D/U); the cap off the grid."""
        base = ti.Vector([0] * self.dim, ti.i32)
        frac = ti.Vector([0.0] * self.dim, ti.f32)
        inside = 1
        for d in ti.static(range(self.dim)):
            x = (p[d] - self.origin[d]) * self.inv_spacing[d]
            n = self.shape[d]
            if ti.static(d == 2 and self.periodic):
                x = x - ti.floor(x / n) * n
                i = ti.min(ti.cast(ti.floor(x), ti.i32), n - 1)
                base[d] = i
                frac[d] = x - i
            else:
                if x < 0.0 or x > n - 1:
                    inside = 0
                x = ti.min(ti.max(x, 0.0), ti.cast(n - 1, ti.f32))
                i = ti.min(ti.cast(ti.floor(x), ti.i32), n - 2)
                base[d] = i
                frac[d] = x - i
        out = self.cap[None]
        if inside:
            q = (s - self.s0[None]) * self.inv_ds[None]
            q = ti.min(ti.max(q, 0.0), ti.cast(self.n_slices - 1, ti.f32))
            k = ti.min(ti.cast(ti.floor(q), ti.i32), ti.max(self.n_slices - 2, 0))
            w = q - k
            out = self._slice(k, base, frac)
            if ti.static(self.n_slices > 1):
                out = out * (1.0 - w) + self._slice(k + 1, base, frac) * w
        return out

    @ti.func
    def gradient(self, p, s: ti.f32):
        """Central differences of tau over one grid step per axis (D/U per D)."""
        g = ti.Vector([0.0] * self.dim, ti.f32)
        for d in ti.static(range(self.dim)):
            e = ti.Vector.unit(self.dim, d, ti.f32) * self.spacing[d]
            g[d] = (self.value(p + e, s) - self.value(p - e, s)) * 0.5 * self.inv_spacing[d]
        return g

    @ti.kernel
    def probe(self, pts: ti.types.ndarray(), times: ti.types.ndarray(),
              out: ti.types.ndarray()):
        """tau at (n, dim) points and (n,) departure times into (n,) out."""
        for n in range(pts.shape[0]):
            p = ti.Vector([0.0] * self.dim, ti.f32)
            for d in ti.static(range(self.dim)):
                p[d] = pts[n, d]
            out[n] = self.value(p, times[n])
