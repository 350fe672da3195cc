"""Resampling of the lattice velocity onto a uniform output grid (multilinear interpolation)."""

import numpy as np
import taichi as ti


@ti.data_oriented
class GridSampler:
    """Interpolate a lattice vector field onto a uniform output grid.

    Parameters
    ----------
    source : ti.Vector.field(d, f32) of lattice shape (nx, ny[, nz])
    out_shape : (mx, my[, mz]) output nodes
    origin : (d,) lattice coordinates of output node 0 (lattice node i sits at i)
    spacing : (d,) output spacing in lattice cells
    scale : factor applied to the values (e.g. 1 / u_lattice to get units of U)
    periodic_z : wrap the last axis (3D span)
    """

    def __init__(self, source, out_shape, origin, spacing, scale=1.0, periodic_z=True):
        self.src = source
        self.d = len(out_shape)
        self.src_shape = tuple(source.shape)
        self.out_shape = tuple(int(s) for s in out_shape)
        self.origin = tuple(float(o) for o in origin)
        self.spacing = tuple(float(h) for h in spacing)
        self.scale = float(scale)
        self.periodic_z = bool(periodic_z) and self.d == 3
        for a in range(self.d):
            lo = self.origin[a]
            hi = lo + self.spacing[a] * (self.out_shape[a] - 1)
            if (a < 2 or not self.periodic_z) and (lo < 0 or hi > self.src_shape[a] - 1 + 1e-6):
                raise ValueError(f"output axis {a} spans lattice coordinates [{lo}, {hi}], "
                                 f"outside the lattice [0, {self.src_shape[a] - 1}]")
        self.out = ti.Vector.field(self.d, ti.f32, shape=self.out_shape)

    @ti.kernel
    def _sample(self):
        d = ti.static(self.d)
        n = ti.static(self.src_shape)
        for I in ti.grouped(self.out):
            base = ti.Vector.zero(ti.i32, d)
            frac = ti.Vector.zero(ti.f32, d)
            for a in ti.static(range(d)):
                p = ti.static(self.origin[a]) + ti.static(self.spacing[a]) * I[a]
                b = ti.cast(ti.floor(p), ti.i32)
                if ti.static(a < 2 or not self.periodic_z):
                    b = ti.min(ti.max(b, 0), n[a] - 2)
                base[a] = b
                frac[a] = p - b
            acc = ti.Vector.zero(ti.f32, d)
            for corner in ti.static(ti.grouped(ti.ndrange(*([2] * d)))):
                wgt = 1.0
                J = base + corner
                for a in ti.static(range(d)):
                    if ti.static(corner[a] == 1):
                        wgt *= frac[a]
                    else:
                        wgt *= 1.0 - frac[a]
                if ti.static(self.periodic_z):
                    J[2] = J[2] % n[2]
                acc += wgt * self.src[J]
            self.out[I] = acc * ti.static(self.scale)

    def sample(self) -> np.ndarray:
        """(mx, my[, mz], d) float32."""
        self._sample()
        return self.out.to_numpy()
