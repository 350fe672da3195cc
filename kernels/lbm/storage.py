"""Storage of the single in-place population copy: float32, or float16 of (f_i - w_i) scaled.

``f32``   each population as it is, 4 bytes.
``f16s``  FluidX3D's FP16S (Lehmann et al. 2022, "Accuracy and performance of the lattice
          Boltzmann method with 64-bit, 32-bit, and customized 16-bit number formats"): the
          deviation from the rest weight, f_i - w_i, as an IEEE half of (f_i - w_i) * 2^15, 2
          bytes. The deviations are of order w_i (u + rho - 1), far below one, so the shift
          keeps the half's 11 significant bits on the flow rather than on w_i, and the scale
          keeps them out of the subnormals; every operator computes in float32.

Whole (one ``ti.Vector.field(q)``, cells in row-major order, a cell's populations together:
array of structures, as :mod:`.populations`), split by direction into buffers under a
device's limit (Vulkan), each group its own SNode tree, or in **lanes** (3D): blocks of L cells
along z, each block a (q, L) matrix, so that a direction's L values lie side by side (an array
of structures of arrays). The lanes step (:mod:`.lanes`) collides a block's L cells in one
thread, and the compiler packs the L identical computations into SIMD instructions; the
block's q x L values are one contiguous run of memory, as a cell's are in the whole layout.
``get``/``put`` decode and encode one direction known at compile time at one cell, in every
layout; ``get_block``, ``get_lane`` and ``put_lane`` a block's values of one direction (lanes).
"""

import enum

import taichi as ti

from .geometry import wrapped

F16_SCALE = 32768.0  # 2^15: (f - w) * 2^15 stays far inside the half's range (65504)


class Storage(enum.Enum):
    F32 = "f32"
    F16S = "f16s"

    @classmethod
    def parse(cls, name) -> "Storage":
        if isinstance(name, Storage):
            return name
        try:
            return cls(str(name).lower())
        except ValueError:
            raise ValueError(f"unknown population storage {name!r}; choose one of "
                             f"{', '.join(m.value for m in cls)}") from None

    @property
    def bytes(self) -> int:
        return 2 if self is Storage.F16S else 4


@ti.data_oriented
class Store:
    """q populations on a lattice of ``shape`` in the given :class:`Storage`.

    w : the lattice weights (the f16s shift). groups : from
    :func:`.populations.direction_groups`; None stores them whole. lanes : cells per block
    along z (3D, unsplit, dividing nz); 1 for the whole layout. cz : the z components of the
    lattice velocities (lanes only: the swapped phase's skew, see ``get_sw``).
    """

    def __init__(self, shape, w, storage="f32", groups=None, lanes: int = 1, cz=None):
        self.shape = tuple(int(s) for s in shape)
        self.w = tuple(float(x) for x in w)
        self.q = len(self.w)
        self.d = len(self.shape)
        self.storage = Storage.parse(storage)
        self.half = self.storage is Storage.F16S
        self.dtype = ti.f16 if self.half else ti.f32
        self.split = groups is not None
        self.groups = groups if groups is not None else (tuple(range(self.q)),)
        axes = ti.ijk if self.d == 3 else ti.ij
        self.lanes = int(lanes)
        self.cz = tuple(int(v) for v in cz) if cz is not None else (0,) * self.q
        if self.lanes > 1:
            if self.d != 3 or self.split or self.shape[2] % self.lanes:
                raise ValueError(f"lanes of {self.lanes} need an unsplit 3D lattice whose nz "
                                 f"divides by them, not {self.shape}")
            # a block's q x L values contiguous; the lanes step reads and writes them at
            # offsets known at compile time from one address, which the compiler vectorises.
            # A cell's lane is indexed at run time on the CPU; elsewhere (Vulkan does not
            # index a matrix element dynamically) by a static choice among the L
            self._dynamic = ti.lang.impl.current_cfg().arch in (ti.x64, ti.arm64)
            self.v = ti.Matrix.field(self.q, self.lanes, self.dtype)
            ti.root.dense(axes, (*self.shape[:2], self.shape[2] // self.lanes)).place(self.v)
            self.dirs = []
            return
        if not self.split:
            self.v = ti.Vector.field(self.q, self.dtype)
            ti.root.dense(axes, self.shape).place(self.v)
            self.dirs = []
            return
        self.dirs = [None] * self.q
        for g in groups:
            fb = ti.FieldsBuilder()
            for k in g:
                self.dirs[k] = ti.field(self.dtype)
                fb.dense(axes, self.shape).place(self.dirs[k])
            fb.finalize()
        assert all(f is not None for f in self.dirs)

    @property
    def buffers(self) -> int:
        return len(self.groups) if self.split else 1

    @ti.func
    def _raw(self, I, k: ti.template()):
        if ti.static(self.lanes > 1):
            return self._lane_of(I, k)
        elif ti.static(self.split):
            return self.dirs[k][I]
        else:
            return self.v[I][k]

    @ti.func
    def _lane_of(self, I, k: ti.template()):
        """The stored value of population k at cell I in the lanes layout."""
        B = ti.Vector([I[0], I[1], I[2] // self.lanes])
        lane = I[2] % self.lanes
        r = ti.cast(0, self.dtype)
        if ti.static(self._dynamic):
            r = self.v[B][k, lane]
        else:
            for m in ti.static(range(self.lanes)):
                if lane == m:
                    r = self.v[B][k, m]
        return r

    @ti.func
    def _decode(self, r, k: ti.template()):
        if ti.static(self.half):
            return ti.cast(r, ti.f32) * ti.static(1.0 / F16_SCALE) + ti.static(self.w[k])
        else:
            return r

    @ti.func
    def _encode(self, val, k: ti.template()):
        if ti.static(self.half):
            return ti.cast((val - ti.static(self.w[k])) * ti.static(F16_SCALE), ti.f16)
        else:
            return val

    @ti.func
    def get(self, I, k: ti.template()):
        """Population k at cell I, float32."""
        return self._decode(self._raw(I, k), k)

    @ti.func
    def put(self, I, k: ti.template(), val):
        enc = self._encode(val, k)
        if ti.static(self.lanes > 1):
            B = ti.Vector([I[0], I[1], I[2] // self.lanes])
            lane = I[2] % self.lanes
            if ti.static(self._dynamic):
                self.v[B][k, lane] = enc
            else:
                for m in ti.static(range(self.lanes)):
                    if lane == m:
                        self.v[B][k, m] = enc
        elif ti.static(self.split):
            self.dirs[k][I] = enc
        else:
            self.v[I][k] = enc

    @ti.func
    def _skew(self, I, k: ti.template()):
        """Where the swapped phase keeps population k of cell I in the lanes layout: c_z(k)
        cells along the (periodic) span, so that the in-place step's writes fill whole rows
        of lanes in both phases (:mod:`.lanes`). Identity in the other layouts."""
        J = I
        if ti.static(self.lanes > 1 and self.cz[k] != 0):
            z = wrapped(I[2] + ti.static(self.cz[k]), self.shape[2], ti.static(self.cz[k]))
            J = ti.Vector([I[0], I[1], z])
        return J

    @ti.func
    def get_sw(self, I, k: ti.template()):
        """Population k of cell I in the swapped phase of the in-place step, float32."""
        return self.get(self._skew(I, k), k)

    @ti.func
    def put_sw(self, I, k: ti.template(), val):
        self.put(self._skew(I, k), k, val)

    @ti.func
    def get_block(self, B, k: ti.template()):
        """The L values of population k in block B = (x, y, z // L), float32 (lanes only)."""
        out = ti.Vector.zero(ti.f32, self.lanes)
        for m in ti.static(range(self.lanes)):
            out[m] = self._decode(self.v[B][k, m], k)
        return out

    @ti.func
    def get_lane(self, B, k: ti.template(), m: ti.template()):
        return self._decode(self.v[B][k, m], k)

    @ti.func
    def put_lane(self, B, k: ti.template(), m: ti.template(), val):
        self.v[B][k, m] = self._encode(val, k)

    @ti.func
    def load(self, I):
        f = ti.Vector.zero(ti.f32, self.q)
        if ti.static(self.split or self.half or self.lanes > 1):
            for k in ti.static(range(self.q)):
                f[k] = self.get(I, k)
        else:
            f = self.v[I]
        return f

    @ti.func
    def store(self, I, f):
        if ti.static(self.split or self.half or self.lanes > 1):
            for k in ti.static(range(self.q)):
                self.put(I, k, f[k])
        else:
            self.v[I] = f
