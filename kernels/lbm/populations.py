"""Storage of one copy of the lattice populations: whole, or split by direction into buffers.

Whole (the CPU, CUDA, and a Vulkan device whose buffer holds the lattice): one
``ti.Vector.field(q)`` per copy, cells in row-major order, each cell's q populations together,
in the default SNode tree, exactly as the solver always stored them.

Split (a Vulkan device whose ``maxStorageBufferRange`` the lattice passes: on lavapipe, 128 MiB,
the 3D default lattice's two copies take 572 MB): the q directions are grouped, and each group
is its own SNode tree, one device buffer, holding one scalar field per direction. A kernel
knows at compile time which direction it reads (the loops over q are unrolled), so a split
read is one load from the field of that direction: no run-time branch, whatever the number of
buffers. Host copies go direction by direction, each a loop over the cells only.
"""

import math

import numpy as np
import taichi as ti


def direction_groups(q: int, cells: int, max_bytes: "int | None") -> "tuple | None":
    """The directions of each buffer: None (one field, not split) when max_bytes is None,
    else contiguous groups as even as possible, each at most max_bytes of float32."""
    if max_bytes is None:
        return None
    per = max(1, int(max_bytes) // (4 * int(cells)))
    n = math.ceil(q / per)
    size = math.ceil(q / n)
    return tuple(tuple(range(g * size, min((g + 1) * size, q))) for g in range(n)
                 if g * size < q)


@ti.data_oriented
class Populations:
    """q float32 populations on a lattice of ``shape``.

    groups : from :func:`direction_groups`; None stores them whole.
    """

    def __init__(self, shape, q, groups=None):
        self.shape = tuple(int(s) for s in shape)
        self.q = int(q)
        self.d = len(self.shape)
        self.split = groups is not None
        self.groups = groups
        axes = ti.ijk if self.d == 3 else ti.ij
        if not self.split:
            self.v = ti.Vector.field(self.q, ti.f32)
            ti.root.dense(axes, self.shape).place(self.v)  # array of structures
            self.dirs = []
            return
        self.dirs = [None] * self.q
        for g in groups:
            fb = ti.FieldsBuilder()
            for k in g:
                self.dirs[k] = ti.field(ti.f32)
                fb.dense(axes, self.shape).place(self.dirs[k])
            fb.finalize()  # its own SNode tree: its own device buffer
        assert all(f is not None for f in self.dirs)

    @property
    def buffers(self) -> int:
        return len(self.groups) if self.split else 1

    # ---- device access (k: a direction known at compile time) -----------------------------
    @ti.func
    def get(self, I, k: ti.template()):
        """Population k at cell I."""
        if ti.static(self.split):
            return self.dirs[k][I]
        else:
            return self.v[I][k]

    @ti.func
    def load(self, I):
        """The q populations of cell I, a vector."""
        if ti.static(self.split):
            f = ti.Vector.zero(ti.f32, self.q)
            for k in ti.static(range(self.q)):
                f[k] = self.dirs[k][I]
            return f
        else:
            return self.v[I]

    @ti.func
    def store(self, I, f):
        if ti.static(self.split):
            for k in ti.static(range(self.q)):
                self.dirs[k][I] = f[k]
        else:
            self.v[I] = f

    # ---- host copies ----------------------------------------------------------------------
    # split: one kernel per buffer (not one per direction: fewer kernels to compile) over an
    # array of that buffer's directions only, so no array passes the buffer limit either
    @ti.kernel
    def _transfer(self, a: ti.types.ndarray(), g: ti.template(), up: ti.template()):
        for I in ti.grouped(self.dirs[self.groups[g][0]]):
            for j in ti.static(range(len(self.groups[g]))):
                k = ti.static(self.groups[g][j])
                if ti.static(self.d == 3):
                    if ti.static(up):
                        self.dirs[k][I] = a[I[0], I[1], I[2], j]
                    else:
                        a[I[0], I[1], I[2], j] = self.dirs[k][I]
                else:
                    if ti.static(up):
                        self.dirs[k][I] = a[I[0], I[1], j]
                    else:
                        a[I[0], I[1], j] = self.dirs[k][I]

    def to_numpy(self) -> np.ndarray:
        """(*shape, q) float32."""
        if not self.split:
            return self.v.to_numpy()
        out = np.empty((*self.shape, self.q), np.float32)
        for g, dirs in enumerate(self.groups):
            part = np.empty((*self.shape, len(dirs)), np.float32)
            self._transfer(part, g, False)
            out[..., dirs[0]:dirs[-1] + 1] = part
        return out

    def from_numpy(self, f: np.ndarray) -> None:
        if not self.split:
            self.v.from_numpy(np.ascontiguousarray(f, dtype=np.float32))
            return
        for g, dirs in enumerate(self.groups):
            self._transfer(np.ascontiguousarray(f[..., dirs[0]:dirs[-1] + 1], np.float32), g,
                           True)
