"""Vorticity and Q-criterion of a velocity snapshot on a uniform wake grid.

The velocity gradient A_ij = du_i/dx_j is taken by second-order central differences inside the
grid, second-order one-sided differences on non-periodic faces, and wrapped central differences
along a periodic span. From A:

    omega = (A_zy - A_yz, A_xz - A_zx, A_yx - A_xy)      (2D: omega_z only)
    Q     = (|Omega|^2 - |S|^2) / 2 = -(1/2) sum_ij A_ij A_ji

Geometry (dim, grid shape, spacing, span periodicity) is compile-time: one
:class:`VorticalKernels` per wake grid, its kernels compiled once and reused for every snapshot.
"""

import taichi as ti


@ti.data_oriented
class VorticalKernels:
    """Device buffers and kernels for omega and Q on one grid.

    Parameters
    ----------
    dim : 2 or 3
    grid_shape : (nx, ny[, nz]) nodes
    spacing : (dx, dy[, dz]) node spacing, D
    span_periodic : bool
        3D: z wraps (node nz - 1 neighbours node 0).

    Fields (shapes)
    ---------------
    velocity : grid_shape of dim-vectors, U (the snapshot, loaded by :meth:`load`)
    omega : grid_shape of 3-vectors, U/D (2D: only the z component is non-zero)
    q : grid_shape scalars, (U/D)^2
    omega_z_plane : (nx, ny) scalars, U/D (:meth:`compute_plane`: omega_z on one z-plane)
    """

    def __init__(self, dim, grid_shape, spacing, span_periodic=False):
        assert dim in (2, 3) and len(grid_shape) == dim
        self.dim = int(dim)
        self.grid_shape = tuple(int(n) for n in grid_shape)
        assert all(n >= 3 for n in self.grid_shape), "need at least 3 nodes per axis"
        self.spacing = tuple(float(h) for h in spacing)
        self.span_periodic = bool(span_periodic) and dim == 3
        self.velocity = ti.Vector.field(self.dim, ti.f32, shape=self.grid_shape)
        self.omega = ti.Vector.field(3, ti.f32, shape=self.grid_shape)
        self.q = ti.field(ti.f32, shape=self.grid_shape)
        self.omega_z_plane = ti.field(ti.f32, shape=self.grid_shape[:2])

    def load(self, snapshot):
        """Copy one (nx, ny[, nz], dim) float32 snapshot to the device."""
        import numpy as np

        self.velocity.from_numpy(np.ascontiguousarray(snapshot, dtype=np.float32))

    @ti.func
    def derivative(self, idx, axis: ti.template()):
        """d(velocity)/dx_axis at node idx (a dim-vector of ints), U/D."""
        n = self.grid_shape[axis]
        h = self.spacing[axis]
        i = idx[axis]
        e = ti.Vector([0] * self.dim, ti.i32)
        e[axis] = 1
        out = ti.Vector([0.0] * self.dim, ti.f32)
        if ti.static(axis == 2 and self.span_periodic):
            ip = idx + e
            im = idx - e
            ip[axis] = (i + 1) % n
            im[axis] = (i + n - 1) % n
            out = (self.velocity[ip] - self.velocity[im]) / (2.0 * h)
        else:
            if i == 0:
                out = (-3.0 * self.velocity[idx] + 4.0 * self.velocity[idx + e]
                       - self.velocity[idx + 2 * e]) / (2.0 * h)
            elif i == n - 1:
                out = (3.0 * self.velocity[idx] - 4.0 * self.velocity[idx - e]
                       + self.velocity[idx - 2 * e]) / (2.0 * h)
            else:
                out = (self.velocity[idx + e] - self.velocity[idx - e]) / (2.0 * h)
        return out

    @ti.func
    def gradient(self, idx):
        """A[i, j] = du_i/dx_j at node idx, as a 3x3 matrix (2D: zero third row/column)."""
        a = ti.Matrix.zero(ti.f32, 3, 3)
        for j in ti.static(range(self.dim)):
            col = self.derivative(idx, j)
            for i in ti.static(range(self.dim)):
                a[i, j] = col[i]
        return a

    @ti.kernel
    def compute(self):
        """omega and Q at every node from the loaded snapshot."""
        for I in ti.grouped(self.velocity):
            a = self.gradient(I)
            self.omega[I] = ti.Vector([a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]])
            qsum = 0.0
            for i in ti.static(range(3)):
                for j in ti.static(range(3)):
                    qsum += a[i, j] * a[j, i]
            self.q[I] = -0.5 * qsum

    @ti.kernel
    def compute_plane(self, k: ti.i32):
        """omega_z on the z-plane of node index k (2D: the whole grid; k is ignored)."""
        for i, j in self.omega_z_plane:
            if ti.static(self.dim == 3):
                a = self.gradient(ti.Vector([i, j, k], ti.i32))
                self.omega_z_plane[i, j] = a[1, 0] - a[0, 1]
            else:
                a = self.gradient(ti.Vector([i, j], ti.i32))
                self.omega_z_plane[i, j] = a[1, 0] - a[0, 1]
