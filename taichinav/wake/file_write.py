"""Writing wake files (schema version 1, docs/file-formats.md): a whole wake at once
(write_wake) or streamed snapshot by snapshot (WakeWriter), atomically either way; the
reading side and the Wake itself are taichinav.wake.file."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

from .. import dimscales
from ..paths import atomic_output, new_part, publish
from .schema import AXES, FORMAT, VERSION, check_finite
from .schema import format_error as _err

if TYPE_CHECKING:
    from .file import Wake


def write_wake(path: str | os.PathLike, wake: Wake, compression: str | None = None) -> Path:
    """Validate and write a wake atomically (temporary file, then rename).

    Returns the path written. A crash leaves no half-written file at ``path``.
    """
    path = Path(path)
    wake.validate(str(path))
    check_finite(str(path), wake.velocity)
    with atomic_output(path) as tmp, h5py.File(tmp, "w") as f:
        _write_header(f, wake)
        snap = (1, *wake.velocity.shape[1:])
        f.create_dataset("velocity", data=wake.velocity, chunks=snap, compression=compression)
        _name_dimensions(f, wake.dim)
    return path


def _name_dimensions(f: h5py.File, dim: int) -> None:
    """netCDF-4 dimension scales (xarray opens the file with named dimensions): t, x, y[, z],
    axis; attributes only, the velocity is not rewritten."""
    for label in ("t", *AXES[:dim]):
        dimscales.coordinate(f, label)
    dimscales.axis_labels(f, dim)
    grid = AXES[:dim]
    dimscales.label(f, "velocity", ("t", *grid, "axis"))
    for name in ("solid", "wall_distance"):
        if name in f:
            dimscales.label(f, name, grid)
    dimscales.number(f, ("t", *grid, "axis"))
    g = f.get("diagnostics")
    if g is None:
        return
    n_time = len(g["time"]) if "time" in g and g["time"].ndim == 1 else None
    if n_time is not None:
        dimscales.coordinate(g, "time")
    for name, ds in list(g.items()):
        if name == "time" or ds.ndim != 1:
            continue
        if len(ds) == n_time:
            dimscales.label(g, name, ("time",))
        else:
            dimscales.dimension(g, f"{name}_index", len(ds))
            dimscales.label(g, name, (f"{name}_index",))


def _write_header(f: h5py.File, wake: Wake) -> None:
    f.attrs["format"] = FORMAT
    f.attrs["version"] = VERSION
    f.attrs["dim"] = wake.dim
    f.attrs["reynolds"] = float(wake.reynolds)
    f.attrs["time_periodic"] = bool(wake.time_periodic)
    if wake.time_periodic:
        f.attrs["period"] = float(wake.period)
    f.attrs["span_periodic"] = bool(wake.span_periodic)
    f.attrs["source"] = str(wake.source)
    for k, v in wake.attrs.items():
        f.attrs[k] = v
    for label, a in zip(AXES, wake.axes):
        f.create_dataset(label, data=np.asarray(a, dtype=np.float64))
    f.create_dataset("t", data=np.asarray(wake.t, dtype=np.float64))
    if wake.solid is not None:
        f.create_dataset("solid", data=np.asarray(wake.solid, dtype=np.uint8))
    if wake.wall_distance is not None:
        f.create_dataset("wall_distance", data=np.asarray(wake.wall_distance, np.float32))
    if wake.diagnostics:
        g = f.create_group("diagnostics")
        for k, v in wake.diagnostics.items():
            g.create_dataset(k, data=np.asarray(v))


class WakeWriter:
    """Stream snapshots into a wake file (for solvers whose output does not fit in memory).

    Usage::

        with WakeWriter(path, header_wake, nt) as w:   # header_wake.velocity may be empty
            for snap in ...: w.append(snap)            # (nx, ny[, nz], dim)

    The file appears at ``path`` only when the context exits cleanly with all nt snapshots.
    """

    def __init__(self, path, header: Wake, nt: int, dtype=np.float32, compression=None):
        self.path = Path(path)
        self.header = header
        self.nt = nt
        self.dtype = np.dtype(dtype)
        self.compression = compression
        self.count = 0

    def __enter__(self):
        self.tmp = new_part(self.path)
        self.f = h5py.File(self.tmp, "w")
        _write_header(self.f, self.header)
        shape = (self.nt, *(len(a) for a in self.header.axes), self.header.dim)
        self.ds = self.f.create_dataset("velocity", shape=shape, dtype=self.dtype,
                                        chunks=(1, *shape[1:]), compression=self.compression)
        _name_dimensions(self.f, self.header.dim)
        return self

    def append(self, snapshot: np.ndarray) -> None:
        if not np.all(np.isfinite(snapshot)):
            raise _err(str(self.path), "velocity", f"contains NaN or Inf (snapshot {self.count})")
        self.ds[self.count] = snapshot.astype(self.dtype)
        self.count += 1

    def __exit__(self, exc_type, exc, tb):
        self.f.close()
        if exc_type is None and self.count != self.nt:
            os.unlink(self.tmp)
            raise _err(str(self.path), "velocity",
                       f"got {self.count} snapshots, expected {self.nt}")
        if exc_type is not None:
            os.unlink(self.tmp)
            return False
        # validate the header against the streamed data before publishing
        from .file import read_wake

        read_wake(self.tmp, load_velocity=False, display_name=str(self.path))
        publish(self.tmp, self.path)
        return False
