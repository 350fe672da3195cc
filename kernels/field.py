"""The wake on the device: velocity snapshots in Taichi fields, sampled in space and time.

Sampling is bilinear (2D) or trilinear (3D) in space and linear in time; periodic in time when
the wake is, and in z when the span is. A sample outside the grid (or outside the recorded time
window of a non-periodic wake) is flagged, never clamped into a wrong velocity: the returned
flag tells the caller, which decides (a swimmer leaves the field; a rollout is penalised).
"""

import taichi as ti

from .chunked import Chunked

OUT_NONE = 0
OUT_SPACE = 1
OUT_TIME = 2


@ti.data_oriented
class GridField:
    """Velocity snapshots (nt, nx, ny[, nz]) of dim-vectors and an optional body: its solid
    nodes and the signed distance to its wall at every node (taichinav.wake.wall).

    Geometry is compile-time (baked into the kernels that use this field): one GridField per
    wake, its kernels compiled once.

    Parameters
    ----------
    dim : 2 or 3
    grid_shape : (nx, ny[, nz])
    nt : number of snapshots
    origin, spacing : per-axis first node and node spacing, D
    t0, dt_snap : first snapshot time and snapshot interval, D/U
    time_periodic, period : periodic wake and its period, D/U
    span_periodic : z wraps with span nz * dz
    dtype : ti.f32 or ti.f16 storage (arithmetic is always f32)

    The snapshots live in a :class:`kernels.chunked.Chunked` (``store``): one field
    (``velocity``) on the CPU and CUDA, split in time into buffers the device can bind on
    Vulkan (``velocity`` is then None; read through :meth:`node`).
    """

    def __init__(self, dim, grid_shape, nt, origin, spacing, t0, dt_snap, time_periodic=False,
                 period=0.0, span_periodic=False, dtype=ti.f32):
        assert dim in (2, 3) and len(grid_shape) == dim
        self.dim = dim
        self.grid_shape = tuple(int(n) for n in grid_shape)
        self.nt = int(nt)
        self.origin = tuple(float(o) for o in origin)
        self.spacing = tuple(float(h) for h in spacing)
        self.inv_spacing = tuple(1.0 / h for h in self.spacing)
        self.t0 = float(t0)
        self.dt_snap = float(dt_snap) if nt > 1 else 1.0
        self.inv_dt_snap = 1.0 / self.dt_snap
        self.time_periodic = bool(time_periodic) and nt > 1
        self.period = float(period) if self.time_periodic else 0.0
        # last interval (last snapshot -> first snapshot + period) may be shorter than dt_snap
        self.wrap_gap = self.period - (self.nt - 1) * self.dt_snap if self.time_periodic else 0.0
        self.inv_period = 1.0 / self.period if self.time_periodic else 0.0
        self.inv_wrap_gap = 1.0 / max(self.wrap_gap, 1e-12)
        self.span_periodic = bool(span_periodic) and dim == 3
        self.span = self.grid_shape[2] * self.spacing[2] if self.span_periodic else 0.0
        self.dtype = dtype
        self.store = Chunked(self.nt, self.grid_shape, dtype, vector=dim,
                             name="wake's velocity snapshots")
        self.velocity = self.store.chunks[0] if self.store.n_chunks == 1 else None
        self.solid = ti.field(ti.u8, shape=self.grid_shape)
        # D, positive in the fluid: its interpolant's zero contour is the body's wall, for the
        # plant (in_body) and the time-optimal front alike
        self.wall = ti.field(ti.f32, shape=self.grid_shape)
        self.body_box = ((0.0, 0.0), (0.0, 0.0))  # x-y box around the solid nodes (load())
        self.has_body = False

    def load(self, velocity, solid=None, wall_distance=None):
        """Copy (nt, nx, ny[, nz], dim) velocity, (nx, ny[, nz]) solid and wall-distance
        arrays (taichinav.wake.wall.wall_distance; required with a solid) to the device."""
        import numpy as np

        self.store.from_numpy(velocity)
        if solid is None or not np.any(solid):
            self.solid.fill(0)
            self.wall.fill(1e6)
            self.has_body = False
        else:
            assert wall_distance is not None, "a body needs its wall distance"
            self.solid.from_numpy(np.ascontiguousarray(solid, dtype=np.uint8))
            self.wall.from_numpy(np.ascontiguousarray(wall_distance, dtype=np.float32))
            # the x-y box around every node within a step of the wall's inside
            idx = np.nonzero((np.asarray(solid) != 0) | (np.asarray(wall_distance) < 0.0))
            box = []
            for d in range(2):
                lo = self.origin[d] + (idx[d].min() - 1) * self.spacing[d]
                hi = self.origin[d] + (idx[d].max() + 1) * self.spacing[d]
                box.append((float(lo), float(hi)))
            self.body_box = tuple(box)
            self.has_body = True

    # ---- time -------------------------------------------------------------------------
    @ti.func
    def time_weights(self, t: ti.f32):
        """(i0, i1, w, flag): snapshot indices bracketing t and the weight of i1."""
        i0 = 0
        i1 = 0
        w = 0.0
        flag = OUT_NONE
        if ti.static(self.nt == 1):
            pass
        elif ti.static(self.time_periodic):
            tau = t - self.t0
            tau = tau - ti.floor(tau * self.inv_period) * self.period
            s = tau * self.inv_dt_snap
            i0 = ti.min(ti.cast(ti.floor(s), ti.i32), self.nt - 1)
            if i0 >= self.nt - 1:
                i0 = self.nt - 1
                i1 = 0
                w = (tau - (self.nt - 1) * self.dt_snap) * self.inv_wrap_gap
                w = ti.min(ti.max(w, 0.0), 1.0)
            else:
                i1 = i0 + 1
                w = s - i0
        else:
            s = (t - self.t0) * self.inv_dt_snap
            if s < 0.0 or s > self.nt - 1:
                flag = OUT_TIME
            s = ti.min(ti.max(s, 0.0), ti.cast(self.nt - 1, ti.f32))
            i0 = ti.min(ti.cast(ti.floor(s), ti.i32), self.nt - 2)
            i1 = i0 + 1
            w = s - i0
        return i0, i1, w, flag

    # ---- space ------------------------------------------------------------------------
    @ti.func
    def cell(self, p):
        """(base index, fractional weights, flag) of the cell holding position p."""
        base = ti.Vector([0] * self.dim, ti.i32)
        frac = ti.Vector([0.0] * self.dim, ti.f32)
        flag = OUT_NONE
        for d in ti.static(range(self.dim)):
            s = (p[d] - self.origin[d]) * self.inv_spacing[d]
            n = self.grid_shape[d]
            if ti.static(d == 2 and self.span_periodic):
                s = s - ti.floor(s / n) * n
                i = ti.min(ti.cast(ti.floor(s), ti.i32), n - 1)
                base[d] = i
                frac[d] = s - i
            else:
                if s < 0.0 or s > n - 1:
                    flag = OUT_SPACE
                s = ti.min(ti.max(s, 0.0), ti.cast(n - 1, ti.f32))
                i = ti.min(ti.cast(ti.floor(s), ti.i32), n - 2)
                base[d] = i
                frac[d] = s - i
        return base, frac, flag

    @ti.func
    def _interp(self, vel: ti.template(), it: ti.i32, base, frac):
        """Bi/trilinear interpolation of snapshot it of the snapshots in vel."""
        v = ti.Vector([0.0] * self.dim, ti.f32)
        if ti.static(self.dim == 2):
            i, j = base[0], base[1]
            fx, fy = frac[0], frac[1]
            v00 = ti.cast(vel[it, i, j], ti.f32)
            v10 = ti.cast(vel[it, i + 1, j], ti.f32)
            v01 = ti.cast(vel[it, i, j + 1], ti.f32)
            v11 = ti.cast(vel[it, i + 1, j + 1], ti.f32)
            v = (v00 * (1 - fx) + v10 * fx) * (1 - fy) + (v01 * (1 - fx) + v11 * fx) * fy
        else:
            i, j, k = base[0], base[1], base[2]
            fx, fy, fz = frac[0], frac[1], frac[2]
            k1 = k + 1
            if ti.static(self.span_periodic):
                if k1 >= self.grid_shape[2]:
                    k1 = 0
            c00 = (ti.cast(vel[it, i, j, k], ti.f32) * (1 - fx)
                   + ti.cast(vel[it, i + 1, j, k], ti.f32) * fx)
            c10 = (ti.cast(vel[it, i, j + 1, k], ti.f32) * (1 - fx)
                   + ti.cast(vel[it, i + 1, j + 1, k], ti.f32) * fx)
            c01 = (ti.cast(vel[it, i, j, k1], ti.f32) * (1 - fx)
                   + ti.cast(vel[it, i + 1, j, k1], ti.f32) * fx)
            c11 = (ti.cast(vel[it, i, j + 1, k1], ti.f32) * (1 - fx)
                   + ti.cast(vel[it, i + 1, j + 1, k1], ti.f32) * fx)
            v = (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz
        return v

    @ti.func
    def spatial(self, it: ti.i32, base, frac):
        """Bi/trilinear interpolation of snapshot it (no bounds logic)."""
        v = ti.Vector([0.0] * self.dim, ti.f32)
        if ti.static(self.store.n_chunks == 1):
            v = self._interp(self.store.chunks[0], it, base, frac)
        else:
            c = it // self.store.per
            local = it - c * self.store.per
            for q in ti.static(range(self.store.n_chunks)):
                if c == q:
                    v = self._interp(self.store.chunks[q], local, base, frac)
        return v

    @ti.func
    def _blend_split(self, i0, i1, w, base, frac):
        """sample()'s blend when the snapshots are split into chunks: one runtime loop over
        the 2 x 2^dim corners in time and space, so each call site holds one load per chunk
        (a shader compiler's time grows fast with the chunks' branches)."""
        v = ti.Vector([0.0] * self.dim, ti.f32)
        n_space = 1 << self.dim
        n_time = 2 if ti.static(self.nt > 1) else 1
        for c in range(n_time * n_space):
            it = i0
            weight = 1.0 - w
            if c >= n_space:
                it = i1
                weight = w
            s = c % n_space
            idx = base
            for d in ti.static(range(self.dim)):
                bit = (s >> d) & 1
                idx[d] = base[d] + bit
                weight *= ti.select(bit == 1, frac[d], 1.0 - frac[d])
            if ti.static(self.span_periodic):
                if idx[2] >= self.grid_shape[2]:
                    idx[2] = 0
            v += weight * self.store.get(it, idx)
        return v

    @ti.func
    def node(self, it: ti.i32, I):
        """The velocity of snapshot it at grid node I (an index vector), f32."""
        return self.store.get(it, I)

    def max_speed(self):
        """Per-axis max |v| over every snapshot and node, (dim,) float64 (exact)."""
        return self.store.max_abs()

    @ti.func
    def sample(self, p, t: ti.f32):
        """Velocity at position p (D) and time t (D/U) and an out-of-field flag.

        Returns (v, flag): v a dim-vector (U), flag 0 inside, 1 outside the grid, 2 outside
        the recorded time window.
        """
        base, frac, fs = self.cell(p)
        i0, i1, w, ft = self.time_weights(t)
        v = ti.Vector([0.0] * self.dim, ti.f32)
        if ti.static(self.store.n_chunks == 1):
            v = self.spatial(i0, base, frac)
            if ti.static(self.nt > 1):
                v = v * (1.0 - w) + self.spatial(i1, base, frac) * w
        else:
            v = self._blend_split(i0, i1, w, base, frac)
        flag = fs
        if flag == OUT_NONE:
            flag = ft
        return v, flag

    @ti.func
    def sample_gradient(self, p, t: ti.f32):
        """2D: (v, dv/dx, dv/dy, flag) at position p and time t: the velocity as sample()
        gives it and the exact derivatives of the same bilinear interpolant (each constant
        across its cell along its own axis), from its four nodes at the two snapshots in
        one loop, so that each call site holds one load per chunk."""
        base, frac, fs = self.cell(p)
        i0, i1, w, ft = self.time_weights(t)
        v = ti.Vector([0.0, 0.0], ti.f32)
        gx = ti.Vector([0.0, 0.0], ti.f32)
        gy = ti.Vector([0.0, 0.0], ti.f32)
        n_time = 2 if ti.static(self.nt > 1) else 1
        for c in range(n_time * 4):
            it = i0
            wt = 1.0 - w
            if c >= 4:
                it = i1
                wt = w
            bx, by = c & 1, (c >> 1) & 1
            idx = base
            idx[0] = base[0] + bx
            idx[1] = base[1] + by
            ux = ti.select(bx == 1, frac[0], 1.0 - frac[0])
            uy = ti.select(by == 1, frac[1], 1.0 - frac[1])
            sx = ti.select(bx == 1, 1.0, -1.0) * self.inv_spacing[0]
            sy = ti.select(by == 1, 1.0, -1.0) * self.inv_spacing[1]
            vn = self.store.get(it, idx)
            v += (wt * ux * uy) * vn
            gx += (wt * sx * uy) * vn
            gy += (wt * ux * sy) * vn
        flag = fs
        if flag == OUT_NONE:
            flag = ft
        return v, gx, gy, flag

    @ti.func
    def sample_gradient3(self, p, t: ti.f32):
        """3D: (v, dv/dx, dv/dy, dv/dz, flag) at position p and time t: the velocity as
        sample() gives it and the exact derivatives of the same trilinear interpolant, from
        its eight nodes at the two snapshots in one loop (one load per chunk per call)."""
        base, frac, fs = self.cell(p)
        i0, i1, w, ft = self.time_weights(t)
        v = ti.Vector([0.0, 0.0, 0.0], ti.f32)
        gx = ti.Vector([0.0, 0.0, 0.0], ti.f32)
        gy = ti.Vector([0.0, 0.0, 0.0], ti.f32)
        gz = ti.Vector([0.0, 0.0, 0.0], ti.f32)
        n_time = 2 if ti.static(self.nt > 1) else 1
        for c in range(n_time * 8):
            it = i0
            wt = 1.0 - w
            if c >= 8:
                it = i1
                wt = w
            bx, by, bz = c & 1, (c >> 1) & 1, (c >> 2) & 1
            idx = base
            idx[0] = base[0] + bx
            idx[1] = base[1] + by
            idx[2] = base[2] + bz
            if ti.static(self.span_periodic):
                if idx[2] >= self.grid_shape[2]:
                    idx[2] = 0
            ux = ti.select(bx == 1, frac[0], 1.0 - frac[0])
            uy = ti.select(by == 1, frac[1], 1.0 - frac[1])
            uz = ti.select(bz == 1, frac[2], 1.0 - frac[2])
            sx = ti.select(bx == 1, 1.0, -1.0) * self.inv_spacing[0]
            sy = ti.select(by == 1, 1.0, -1.0) * self.inv_spacing[1]
            sz = ti.select(bz == 1, 1.0, -1.0) * self.inv_spacing[2]
            vn = self.store.get(it, idx)
            v += (wt * ux * uy * uz) * vn
            gx += (wt * sx * uy * uz) * vn
            gy += (wt * ux * sy * uz) * vn
            gz += (wt * ux * uy * sz) * vn
        flag = fs
        if flag == OUT_NONE:
            flag = ft
        return v, gx, gy, gz, flag

    @ti.func
    def wall_distance(self, p) -> ti.f32:
        """The signed distance to the body's wall at p (D, negative inside), interpolated as
        the velocity is: the wall is its zero contour."""
        base, frac, _ = self.cell(p)
        value = 0.0
        for c in ti.static(ti.grouped(ti.ndrange(*([2] * self.dim)))):
            w = 1.0
            idx = base + c
            for d in ti.static(range(self.dim)):
                w *= frac[d] * c[d] + (1.0 - frac[d]) * (1 - c[d])
                if ti.static(d == 2 and self.span_periodic):
                    idx[d] = idx[d] % self.grid_shape[d]
            value += w * self.wall[idx]
        return value

    @ti.func
    def in_body(self, p) -> ti.i32:
        """1 if p lies inside the body's wall (its interpolated wall distance is negative)."""
        hit = 0
        if ti.static(self.has_body):
            inside = 1
            for d in ti.static(range(2)):  # cheap x-y box test first: most points are far
                if p[d] < self.body_box[d][0] or p[d] > self.body_box[d][1]:
                    inside = 0
            if inside and self.wall_distance(p) < 0.0:
                hit = 1
        return hit

    @ti.func
    def wrap(self, p):
        """Map z into the periodic span [z0, z0 + Lz) (no-op otherwise)."""
        if ti.static(self.span_periodic):
            z = p[2] - self.origin[2]
            p[2] = self.origin[2] + z - ti.floor(z / self.span) * self.span
        return p

    @ti.func
    def separation(self, a, b):
        """a - b with the minimum-image convention along a periodic span."""
        e = a - b
        if ti.static(self.span_periodic):
            e[2] = e[2] - ti.floor(e[2] / self.span + 0.5) * self.span
        return e

    # ---- host probes (tests, diagnostics) ---------------------------------------------
    @ti.kernel
    def probe(self, pts: ti.types.ndarray(), times: ti.types.ndarray(),
              out: ti.types.ndarray(), flags: ti.types.ndarray()):
        """Sample at (n, dim) points and (n,) times into (n, dim) out and (n,) flags."""
        for n in range(pts.shape[0]):
            p = ti.Vector([0.0] * self.dim, ti.f32)
            for d in ti.static(range(self.dim)):
                p[d] = pts[n, d]
            v, f = self.sample(p, times[n])
            for d in ti.static(range(self.dim)):
                out[n, d] = v[d]
            flags[n] = f

    @ti.kernel
    def probe_gradient(self, pts: ti.types.ndarray(), times: ti.types.ndarray(),
                       out: ti.types.ndarray(), grad: ti.types.ndarray(),
                       flags: ti.types.ndarray()):
        """2D: sample_gradient at (n, 2) points and (n,) times: (n, 2) velocity, (n, 2, 2)
        grad[n, i, j] = d v_i / d x_j, (n,) flags."""
        for n in range(pts.shape[0]):
            p = ti.Vector([pts[n, 0], pts[n, 1]], ti.f32)
            v, gx, gy, f = self.sample_gradient(p, times[n])
            for d in ti.static(range(2)):
                out[n, d] = v[d]
                grad[n, d, 0] = gx[d]
                grad[n, d, 1] = gy[d]
            flags[n] = f

    @ti.kernel
    def probe_wall(self, pts: ti.types.ndarray(), out: ti.types.ndarray()):
        """The interpolated wall distance (GridField.wall_distance) at (n, dim) points."""
        for n in range(pts.shape[0]):
            p = ti.Vector([pts[n, d] for d in ti.static(range(self.dim))], ti.f32)
            out[n] = self.wall_distance(p)
