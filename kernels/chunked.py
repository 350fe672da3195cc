"""Large device arrays split along their leading axis into buffers a device can bind.

On Vulkan every SNode tree is one storage buffer, and a buffer a kernel binds may not pass
the device's ``maxStorageBufferRange`` (128 MiB on Mesa's lavapipe, 1-4 GiB on GPUs); a
dispatch over a field with a constant bound may not pass ``maxComputeWorkGroupCount`` groups
(65535 on lavapipe and Intel), which Taichi's own ``from_numpy``/``to_numpy``/``fill`` hit on
any field of more than 65535 x 128 cells. A :class:`Chunked` array of shape (n, *shape) keeps
rows [c * per, (c + 1) * per) in chunk c, each its own SNode tree, and copies to and from the
host with kernels over the numpy array's (runtime) shape, which Taichi runs as grid-stride
loops of any length.

The policy comes from :func:`configure` (``taichinav.runtime.init`` calls it for Vulkan);
unconfigured (CPU, CUDA) an array is one ordinary field, exactly as before.
"""

import math

import taichi as ti

_POLICY = {"max_bytes": None}


class DeviceLimitError(ValueError):
    """An array cannot be laid out within the device's limits (one sentence)."""


def configure(max_bytes=None):
    """Split arrays into chunks of at most max_bytes (None: one ordinary field each)."""
    _POLICY["max_bytes"] = None if max_bytes is None else int(max_bytes)


def max_bytes():
    return _POLICY["max_bytes"]


def rows_per_chunk(n, row_bytes, limit=None):
    """Rows of row_bytes each that one chunk of at most `limit` bytes holds (n: no limit)."""
    limit = _POLICY["max_bytes"] if limit is None else limit
    if limit is None:
        return max(int(n), 1)
    return max(1, min(int(n), int(limit) // max(int(row_bytes), 1)))


_SIZES = {ti.f32: 4, ti.f16: 2, ti.i32: 4, ti.u8: 1}


@ti.data_oriented
class Chunked:
    """(n, *shape) scalars (vector=0) or vector-of-`vector` elements of dtype, on the device.

    Attributes
    ----------
    chunks : list of fields, chunk c of shape (min(per, n - c * per), *shape)
    per : rows per chunk; n_chunks : len(chunks)
    split : False when the array is one ordinary field (host copies by Taichi's own)
    """

    def __init__(self, n, shape, dtype=ti.f32, vector=0, name="array"):
        self.n = int(n)
        self.shape = tuple(int(s) for s in shape)
        self.rank = len(self.shape)
        assert 1 <= self.rank <= 3
        self.dtype = dtype
        self.vector = int(vector)
        self.name = name
        row_bytes = math.prod(self.shape) * max(self.vector, 1) * _SIZES[dtype]
        limit = _POLICY["max_bytes"]
        self.split = limit is not None
        if self.split and row_bytes > limit:
            raise DeviceLimitError(
                f"one row of the {name} ({row_bytes / 2**20:.0f} MiB, {self.shape}) passes this "
                f"device's {limit / 2**20:.0f} MiB storage-buffer limit")
        self.per = rows_per_chunk(self.n, row_bytes)
        self.n_chunks = math.ceil(self.n / self.per)
        self.chunks = []
        if not self.split:
            self.chunks.append(self._make((self.n, *self.shape), None))
        else:
            for c in range(self.n_chunks):
                m = min(self.per, self.n - c * self.per)
                fb = ti.FieldsBuilder()
                self.chunks.append(self._make((m, *self.shape), fb))
                fb.finalize()  # its own SNode tree: its own device buffer

    def _make(self, shape, fb):
        if fb is None:
            if self.vector:
                return ti.Vector.field(self.vector, self.dtype, shape=shape)
            return ti.field(self.dtype, shape=shape)
        f = ti.Vector.field(self.vector, self.dtype) if self.vector else ti.field(self.dtype)
        fb.dense(ti.axes(*range(len(shape))), shape).place(f)
        return f

    # ---- device access ------------------------------------------------------------------
    @ti.func
    def at(self, f: ti.template(), k, I):
        """f[k, I] (I an index vector over shape), as stored."""
        if ti.static(self.rank == 1):
            return f[k, I[0]]
        elif ti.static(self.rank == 2):
            return f[k, I[0], I[1]]
        else:
            return f[k, I[0], I[1], I[2]]

    @ti.func
    def zero(self):
        if ti.static(self.vector):
            return ti.Vector([0.0] * self.vector, ti.f32)
        else:
            return 0.0

    @ti.func
    def get(self, k, I):
        """Element (k, I) as f32 (a vector when vector > 0)."""
        v = self.zero()
        if ti.static(self.n_chunks == 1):
            v = ti.cast(self.at(self.chunks[0], k, I), ti.f32)
        else:
            c = k // self.per
            local = k - c * self.per
            for q in ti.static(range(self.n_chunks)):
                if c == q:
                    v = ti.cast(self.at(self.chunks[q], local, I), ti.f32)
        return v

    @ti.func
    def _put(self, f: ti.template(), k, I, value):
        if ti.static(self.rank == 1):
            f[k, I[0]] = value
        elif ti.static(self.rank == 2):
            f[k, I[0], I[1]] = value
        else:
            f[k, I[0], I[1], I[2]] = value

    @ti.func
    def set(self, k, I, value):
        """Element (k, I) = value (cast to the storage type)."""
        if ti.static(self.n_chunks == 1):
            self._put(self.chunks[0], k, I, value)
        else:
            c = k // self.per
            local = k - c * self.per
            for q in ti.static(range(self.n_chunks)):
                if c == q:
                    self._put(self.chunks[q], local, I, value)

    # ---- host copies ------------------------------------------------------------------
    # the loops' bounds are the numpy array's shape, known only at launch: grid-stride loops,
    # whatever their length
    @ti.func
    def _copy(self, f: ti.template(), a: ti.template(), J, up: ti.template()):
        if ti.static(self.vector):
            for c in ti.static(range(self.vector)):
                if ti.static(self.rank == 1):
                    if ti.static(up):
                        f[J][c] = ti.cast(a[J[0], J[1], c], self.dtype)
                    else:
                        a[J[0], J[1], c] = f[J][c]
                elif ti.static(self.rank == 2):
                    if ti.static(up):
                        f[J][c] = ti.cast(a[J[0], J[1], J[2], c], self.dtype)
                    else:
                        a[J[0], J[1], J[2], c] = f[J][c]
                else:
                    if ti.static(up):
                        f[J][c] = ti.cast(a[J[0], J[1], J[2], J[3], c], self.dtype)
                    else:
                        a[J[0], J[1], J[2], J[3], c] = f[J][c]
        else:
            if ti.static(up):
                f[J] = ti.cast(a[J], self.dtype)
            else:
                a[J] = f[J]

    @ti.kernel
    def _transfer(self, f: ti.template(), a: ti.types.ndarray(), up: ti.template()):
        if ti.static(self.rank == 1):
            for J in ti.grouped(ti.ndrange(a.shape[0], a.shape[1])):
                self._copy(f, a, J, up)
        elif ti.static(self.rank == 2):
            for J in ti.grouped(ti.ndrange(a.shape[0], a.shape[1], a.shape[2])):
                self._copy(f, a, J, up)
        else:
            for J in ti.grouped(ti.ndrange(a.shape[0], a.shape[1], a.shape[2], a.shape[3])):
                self._copy(f, a, J, up)

    def np_dtype(self):
        import numpy as np

        return {ti.f32: np.float32, ti.f16: np.float16, ti.i32: np.int32,
                ti.u8: np.uint8}[self.dtype]

    def from_numpy(self, array):
        """Copy a (n, *shape[, vector]) array to the device (converted to the storage type)."""
        import numpy as np

        array = np.asarray(array)
        want = (self.n, *self.shape) + ((self.vector,) if self.vector else ())
        assert array.shape == want, (array.shape, want)
        if not self.split:
            self.chunks[0].from_numpy(np.ascontiguousarray(array, dtype=self.np_dtype()))
            return
        for c, f in enumerate(self.chunks):
            part = array[c * self.per:(c + 1) * self.per]
            self._transfer(f, np.ascontiguousarray(part, dtype=self.np_dtype()), True)

    def to_numpy(self):
        """The whole array on the host, (n, *shape[, vector]) in the storage type."""
        import numpy as np

        if not self.split:
            return self.chunks[0].to_numpy()
        tail = (self.vector,) if self.vector else ()
        out = np.empty((self.n, *self.shape) + tail, self.np_dtype())
        for c, f in enumerate(self.chunks):
            part = np.zeros((f.shape[0], *self.shape) + tail, self.np_dtype())
            self._transfer(f, part, False)
            out[c * self.per:c * self.per + len(part)] = part
        return out

    @ti.func
    def _fold_max(self, f: ti.template(), J, out: ti.template()):
        v = ti.cast(f[J], ti.f32)
        if ti.static(self.vector):
            for d in ti.static(range(self.vector)):
                ti.atomic_max(out[d], ti.abs(v[d]))
        else:
            ti.atomic_max(out[0], ti.abs(v))

    @ti.kernel
    def _max_abs_kernel(self, f: ti.template(), m: ti.i32, out: ti.template()):
        if ti.static(self.rank == 1):
            for J in ti.grouped(ti.ndrange(m, self.shape[0])):
                self._fold_max(f, J, out)
        elif ti.static(self.rank == 2):
            for J in ti.grouped(ti.ndrange(m, self.shape[0], self.shape[1])):
                self._fold_max(f, J, out)
        else:
            for J in ti.grouped(ti.ndrange(m, self.shape[0], self.shape[1], self.shape[2])):
                self._fold_max(f, J, out)

    def max_abs(self):
        """Per-component max |element| over the whole array, (max(vector, 1),) float64."""
        import numpy as np

        if not hasattr(self, "_max_out"):
            self._max_out = ti.field(ti.f32, max(self.vector, 1))
        self._max_out.fill(0.0)
        for f in self.chunks:
            self._max_abs_kernel(f, f.shape[0], self._max_out)
        return self._max_out.to_numpy().astype(np.float64)
