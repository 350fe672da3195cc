"""Storage of the single in-place population copy: float32, or float16 of (f_i - w_i) scaled.

``f32``   each population as it is, 4 bytes.
``f16s``  FluidX3D's FP16S (Lehmann et al. 2022, "Accuracy and performance of the lattice
          Boltzmann method with 64-bit, 32-bit, and customized 16-bit number formats"): the
          deviation from the rest weight, f_i - w_i, as an IEEE half of (f_i - w_i) * 2^15, 2
          bytes. The deviations are of order w_i (u + rho - 1), far below one, so the shift
          keeps the half's 11 significant bits on the flow rather than on w_i, and the scale
          keeps them out of the subnormals; every operator computes in float32.

Whole (one ``ti.Vector.field(q)``, cells in row-major order, a cell's populations together:
array of structures, as :mod:`.populations`) or split by direction into buffers under a
device's limit (Vulkan), each group its own SNode tree. ``get``/``put`` decode and encode one
direction known at compile time.
"""

import enum

import taichi as ti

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
    :func:`.populations.direction_groups`; None stores them whole.
    """

    def __init__(self, shape, w, storage="f32", groups=None):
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
        if ti.static(self.split):
            return self.dirs[k][I]
        else:
            return self.v[I][k]

    @ti.func
    def get(self, I, k: ti.template()):
        """Population k at cell I, float32."""
        r = self._raw(I, k)
        val = 0.0
        if ti.static(self.half):
            val = ti.cast(r, ti.f32) * ti.static(1.0 / F16_SCALE) + ti.static(self.w[k])
        else:
            val = r
        return val

    @ti.func
    def put(self, I, k: ti.template(), val):
        if ti.static(self.half):
            enc = ti.cast((val - ti.static(self.w[k])) * ti.static(F16_SCALE), ti.f16)
            if ti.static(self.split):
                self.dirs[k][I] = enc
            else:
                self.v[I][k] = enc
        else:
            if ti.static(self.split):
                self.dirs[k][I] = val
            else:
                self.v[I][k] = val

    @ti.func
    def load(self, I):
        f = ti.Vector.zero(ti.f32, self.q)
        if ti.static(self.split or self.half):
            for k in ti.static(range(self.q)):
                f[k] = self.get(I, k)
        else:
            f = self.v[I]
        return f

    @ti.func
    def store(self, I, f):
        if ti.static(self.split or self.half):
            for k in ti.static(range(self.q)):
                self.put(I, k, f[k])
        else:
            self.v[I] = f
