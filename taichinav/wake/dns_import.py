"""Import a user's DNS on a uniform grid (HDF5 or .npz with named arrays) as a wake file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..provenance import code_version
from .file import Wake, WakeFormatError, write_wake


@dataclass
class ImportMapping:
    """Which arrays of the input hold what, and how the velocity arrays are laid out.

    layout: the axis order of each velocity component array, a permutation of "txy" (2D) or
    "txyz" (3D), e.g. "tzyx" for C-ordered solver output. Either `velocity` names one array
    with a trailing component axis, or u, v (and w) name one array each.
    """

    x: str = "x"
    y: str = "y"
    z: str | None = None
    t: str = "t"
    u: str | None = "u"
    v: str | None = "v"
    w: str | None = None
    velocity: str | None = None
    solid: str | None = None
    wall_distance: str | None = None  # signed distance to the body's surface (length unit)
    layout: str = ""
    length_scale: float = 1.0  # input length unit in D
    velocity_scale: float = 1.0  # input velocity unit in U


class _Source:
    def __init__(self, path: Path):
        self.path = path
        if path.suffix == ".npz":
            self.kind = "npz"
            self.store = np.load(path)
            self.names = list(self.store.files)
        else:
            import h5py

            try:
                self.store = h5py.File(path, "r")
            except OSError as e:
                raise WakeFormatError(f"{path}: neither .npz nor a readable HDF5 file ({e})") \
                    from None
            self.kind = "h5"
            self.names = []
            self.store.visit(lambda n: self.names.append(n))

    def get(self, name: str) -> np.ndarray:
        if name not in self.names:
            raise WakeFormatError(f"{self.path}: array '{name}' not found (it has: "
                                  f"{', '.join(self.names[:20])})")
        return np.asarray(self.store[name][()] if self.kind == "h5" else self.store[name])

    def close(self):
        if self.kind == "h5":
            self.store.close()


def import_wake(src: str | Path, out: str | Path, m: ImportMapping, reynolds: float,
                time_periodic: bool = False, period: float | None = None,
                span_periodic: bool = False, dtype: str = "float32") -> Path:
    """Read, convert and validate a DNS; write a wake file atomically. Returns the path."""
    src = Path(src)
    if not src.exists():
        raise WakeFormatError(f"{src}: no such file")
    s = _Source(src)
    try:
        dim = 3 if (m.z or m.w) else 2
        axes = [s.get(m.x).astype(np.float64).ravel() * m.length_scale,
                s.get(m.y).astype(np.float64).ravel() * m.length_scale]
        if dim == 3:
            if not m.z:
                raise WakeFormatError(f"{src}: a w component was given but no z axis (--z)")
            axes.append(s.get(m.z).astype(np.float64).ravel() * m.length_scale)
        t = s.get(m.t).astype(np.float64).ravel() * (m.length_scale / m.velocity_scale)
        layout = m.layout or ("txy" if dim == 2 else "txyz")
        if sorted(layout) != sorted("txy" if dim == 2 else "txyz"):
            raise WakeFormatError(f"layout {layout!r} must be a permutation of "
                                  f"{'txy' if dim == 2 else 'txyz'}")
        perm = [layout.index(c) for c in ("txy" if dim == 2 else "txyz")]
        if m.velocity:
            vel = s.get(m.velocity)
            if vel.ndim != dim + 2 or vel.shape[-1] != dim:
                raise WakeFormatError(f"{src}: array '{m.velocity}' has shape {vel.shape}; "
                                      f"expected {dim + 1} axes ({layout}) and {dim} components")
            vel = np.transpose(vel, perm + [dim + 1])
        else:
            names = [m.u, m.v] + ([m.w] if dim == 3 else [])
            if any(n is None for n in names):
                raise WakeFormatError("name every velocity component (--u, --v and, in 3D, "
                                      "--w) or one --velocity array")
            comps = []
            for n in names:
                a = s.get(n)
                if a.ndim == dim:  # a single snapshot without a time axis
                    a = a[None]
                    if layout[0] != "t":
                        raise WakeFormatError(f"{src}: array '{n}' has no time axis")
                    pl = [layout.index(c) for c in ("txy" if dim == 2 else "txyz")]
                    perm_ = pl
                else:
                    perm_ = perm
                if a.ndim != dim + 1:
                    raise WakeFormatError(f"{src}: array '{n}' has {a.ndim} axes, expected "
                                          f"{dim + 1} ({layout})")
                comps.append(np.transpose(a, perm_))
            vel = np.stack(comps, axis=-1)
        vel = (vel * m.velocity_scale).astype(np.float16 if dtype == "float16" else np.float32)
        order = [c for c in layout if c != "t"]
        on_grid = [order.index(c) for c in "xyz"[:dim]]  # a (grid) array's axes as x, y[, z]
        solid = None
        if m.solid:
            solid = np.transpose(s.get(m.solid), on_grid).astype(np.uint8)
        wall = None
        if m.wall_distance:
            wall = (np.transpose(s.get(m.wall_distance), on_grid)
                    * m.length_scale).astype(np.float32)
        wake = Wake(x=axes[0], y=axes[1], z=axes[2] if dim == 3 else None, t=t, velocity=vel,
                    reynolds=float(reynolds), time_periodic=time_periodic,
                    period=None if period is None
                    else float(period) * m.length_scale / m.velocity_scale,
                    span_periodic=span_periodic, solid=solid, wall_distance=wall,
                    source=f"imported from {src.name} by taichinav {code_version()} "
                           f"(layout {layout}, length scale {m.length_scale}, velocity scale "
                           f"{m.velocity_scale})")
    finally:
        s.close()
    wake.validate(str(src))
    from .file import check_finite

    check_finite(str(src), wake.velocity)
    return write_wake(out, wake)
