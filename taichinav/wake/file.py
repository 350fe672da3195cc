"""Wake files: HDF5, schema version 1 (see docs/file-formats.md).

A wake is a time series of velocity snapshots on a uniform grid, in units of D (lengths),
U (velocities) and D/U (time). This module writes and reads them; it never imports Taichi.
Every schema violation raises :class:`WakeFormatError` with one sentence that names the file,
the dataset and what is wrong (the checks: taichinav.wake.schema).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from .file_write import WakeWriter, write_wake  # noqa: F401  (public here, written there)
from .schema import AXES, FORMAT, VERSION, WakeFormatError, check_finite, validate_arrays
from .schema import format_error as _err


@dataclass
class Wake:
    """A wake in memory.

    Attributes
    ----------
    x, y : (nx,), (ny,) float64, D
        Uniform, strictly increasing node coordinates.
    z : (nz,) float64 or None
        Spanwise nodes (3D only).
    t : (nt,) float64, D/U
        Uniform, strictly increasing snapshot times.
    velocity : (nt, nx, ny[, nz], dim) float32 or float16, U
    reynolds : float
    time_periodic : bool
        Velocity at t equals velocity at t + period.
    period : float or None, D/U
        Required when time_periodic. The snapshots cover [t0, t0 + period]; the gap from the
        last snapshot to t0 + period is at most one snapshot interval.
    span_periodic : bool
        3D: z wraps with span nz * dz.
    source : str
        Provenance (solver, resolution, collision model, code version; or what was imported).
    solid : (nx, ny[, nz]) uint8 or None
        1 inside the body.
    wall_distance : (nx, ny[, nz]) float32 or None, D
        Signed distance to the body's surface, positive in the fluid: the wall below the grid
        step (taichinav.wake.wall; None: the unit cylinder at the origin where the solid
        mask is exactly its nodes, else the solid mask's staircase).
    diagnostics : dict of name -> 1D array
        Force history from a solver: "time", "cd", "cl" (and anything else, e.g. "cl_z").
    attrs : dict
        Extra root attributes (kept on write, e.g. St measured by the solver).
    path : Path or None
        The wake file it was read from or saved to (None: only in memory). A run records it
        with its SHA-256.

    Make one with :meth:`open`, :meth:`default`, :meth:`analytic` or :meth:`from_xarray`;
    :meth:`to_xarray` and :meth:`save` give it back.
    """

    x: np.ndarray
    y: np.ndarray
    t: np.ndarray
    velocity: np.ndarray
    z: np.ndarray | None = None
    reynolds: float = float("nan")
    time_periodic: bool = False
    period: float | None = None
    span_periodic: bool = False
    source: str = ""
    solid: np.ndarray | None = None
    wall_distance: np.ndarray | None = None
    diagnostics: dict = field(default_factory=dict)
    attrs: dict = field(default_factory=dict)
    path: Path | None = field(default=None, compare=False, repr=False)

    # ------------------------------------------------------------------ the library's ways in
    @classmethod
    def open(cls, path: str | os.PathLike, load_velocity: bool = True) -> Wake:
        """Read and validate a wake file (schema v1, docs/file-formats.md).

        load_velocity=False reads the header only (axes, times, attributes), fast on a
        multi-GB 3D wake; such a Wake describes a file but cannot be navigated.
        """
        return read_wake(path, load_velocity=load_velocity)

    @classmethod
    def default(cls, dim: int = 2, reynolds: float = 300.0, progress: bool = True) -> Wake:
        """The project's own LBM cylinder wake at Re = `reynolds` (the main job's), read from
        its cache under data/wakes/ ($TAICHINAV_DATA/wakes/), generated there first if it is
        missing (2D: minutes on a CPU; 3D: an hour or more, better on a GPU). The 2D wake:
        x in [-2, 12], y in [-4, 4] D at 0.05 D, snapshots every 0.05 D/U over t in [40, 100]
        D/U (the cylinder at the origin); the 3D one adds a periodic span of 4 D."""
        from .defaults import default_wake

        return read_wake(default_wake(dim, reynolds, progress=progress))

    @classmethod
    def generate(cls, dim: int = 2, reynolds: float = 300.0, out: str | os.PathLike | None = None,
                 resume: bool = False, progress: bool = True, **settings) -> Wake:
        """A cylinder wake from taichinav's LBM solver (``taichinav wake generate``), written
        to `out` (default: the default wake's cache path, or ..._n<N>.h5 for another
        resolution) and read back. `settings`: fields of taichinav.wake.generate's
        GenerateConfig (resolution in cells/D, span and domain in D, spinup and record in
        D/U, collision, dtype, ...). Checkpointed: resume=True continues an interrupted run;
        an existing wake or checkpoint is otherwise refused. The cost first:
        ``taichinav.wake.generate.estimate(default_config(dim, reynolds, **settings))``."""
        from ..backend import runtime
        from . import generate as g

        cfg = g.default_config(dim, reynolds, **settings)
        cfg.validate()
        path = Path(out) if out is not None else g.output_path(cfg)
        if not g.check_output(path, resume):
            if runtime.current_arch() is None:
                runtime.init()
            g.generate(cfg, path, resume=resume, progress=progress)
        return read_wake(path)

    def fidelity(self) -> dict:
        """The wake file's St, mean Cd, lift amplitude and rms, the mean Cd of each half of
        the record, and in 3D the spanwise wavelength (D) and the mode-A/B power shares:
        what ``taichinav wake info`` prints (reads only the snapshots it needs)."""
        from .diagnostics import file_diagnostics

        if self.path is None:
            raise WakeFormatError("the wake exists only in memory: save it first (Wake.save)")
        return file_diagnostics(self.path)

    def no_slip(self) -> Wake:
        """A copy whose solid nodes next to the wall hold ghost velocities that make the
        interpolated field vanish on the wall (taichinav.wake.wall.no_slip_ghosts): as
        stored, with 0 inside the body, the field slips on the wall, and the time-optimal
        limit's crawl along it rides on that slip (docs/reachability.md). The wake itself
        where it has no body; the copy has no path (save it to keep it)."""
        from .wall import no_slip_ghosts

        return no_slip_ghosts(self)

    @classmethod
    def analytic(cls, name: str, **parameters) -> Wake:
        """A closed-form wake sampled on a uniform grid: "uniform", "rotation",
        "double_gyre" (time periodic, on [0, 2] x [0, 1] D), "abc" (3D), "karman" (a
        kinematic street behind a cylinder, 2D) or "karman3d"; `parameters` go to the
        builder of taichinav.wake.analytic (e.g. spacing in D)."""
        from . import analytic

        return analytic.build(name, **parameters)

    @classmethod
    def from_xarray(cls, ds, reynolds: float = float("nan"), **options) -> Wake:
        """A wake from an xarray.Dataset of velocity components on a (CF-style) grid: a
        user's CFD or ocean-model output, or a flow built in a notebook.

        The axes are found by name (x/y/z/t and the usual CF names: lon, lat, depth, time,
        or the `axis` attribute), the components by name (u/v/w, CF standard names) or one
        variable with a component dimension. Options: see
        :func:`taichinav.wake.netcdf.wake_from_dataset` (variable names, length and velocity
        scales, time_periodic/period, span_periodic, solid, dtype, resampling of non-uniform
        axes). Refused with one sentence where the data cannot be a wake.
        """
        from .netcdf import wake_from_dataset

        return wake_from_dataset(ds, reynolds=reynolds, **options)

    def to_xarray(self):
        """This wake as an xarray.Dataset: `velocity` (t, x, y[, z], axis) in U, coordinates
        t (D/U), x, y[, z] (D) and axis ("x", "y"[, "z"]), `solid` (x, y[, z]) where there is
        a body, the file's attributes; the same as ``xarray.open_dataset(wake_file,
        engine="h5netcdf")`` on a file written by this version."""
        from .netcdf import wake_to_dataset

        return wake_to_dataset(self)

    def save(self, path: str | os.PathLike, compression: str | None = None) -> Path:
        """Validate and write this wake as a wake file (atomically); `path` is then its
        path."""
        self.path = write_wake(path, self, compression=compression)
        return self.path

    # ------------------------------------------------------------------------------ geometry
    @property
    def dim(self) -> int:
        return 2 if self.z is None else 3

    @property
    def axes(self) -> list[np.ndarray]:
        return [self.x, self.y] if self.z is None else [self.x, self.y, self.z]

    @property
    def spacing(self) -> tuple[float, ...]:
        return tuple(float(a[1] - a[0]) if len(a) > 1 else 1.0 for a in self.axes)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0

    @property
    def span(self) -> float | None:
        """Periodic span length Lz = nz * dz (3D, span-periodic), else None."""
        if self.z is None or not self.span_periodic:
            return None
        return len(self.z) * self.spacing[2]

    def bounds(self) -> list[tuple[float, float]]:
        """Per axis (lo, hi) of the sampled region, D."""
        out = [(float(a[0]), float(a[-1])) for a in self.axes]
        if self.span is not None:
            out[2] = (float(self.z[0]), float(self.z[0]) + self.span)
        return out

    def validate(self, name: str = "<memory>") -> None:
        """Raise WakeFormatError if this wake breaks schema v1."""
        validate_arrays(name, self.axes, self.t, self.velocity, self.solid,
                        self.time_periodic, self.period, self.wall_distance)


def read_wake(path: str | os.PathLike, load_velocity: bool = True,
              display_name: str | None = None, check_values: bool = True) -> Wake:
    """Read and validate a wake file.

    Parameters
    ----------
    load_velocity : bool
        If False, ``velocity`` is an open-free zero-size placeholder with the right dtype and
        the header alone is validated (fast ``wake info`` on multi-GB files).
    check_values : bool
        Scan the velocity for NaN/Inf (only when loading it).
    """
    path = Path(path)
    name = display_name or str(path)
    if not path.exists():
        raise WakeFormatError(f"{name}: no such file")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise WakeFormatError(f"{name}: not a readable HDF5 file ({e})") from None
    with f:
        fmt = f.attrs.get("format")
        if isinstance(fmt, bytes):
            fmt = fmt.decode()
        if fmt != FORMAT:
            raise WakeFormatError(f"{name}: attribute 'format' is {fmt!r}, expected '{FORMAT}'")
        version = f.attrs.get("version")
        if version is None or int(version) != VERSION:
            raise WakeFormatError(f"{name}: unknown wake file version {version!r} "
                                  f"(this taichinav reads version {VERSION})")
        dim = f.attrs.get("dim")
        if dim is None or int(dim) not in (2, 3):
            raise WakeFormatError(f"{name}: attribute 'dim' is {dim!r}, expected 2 or 3")
        dim = int(dim)
        labels = list(AXES[:dim]) + ["t", "velocity"]
        for lab in labels:
            if lab not in f:
                raise _err(name, lab, "is missing")
        if dim == 2 and "z" in f:
            raise _err(name, "z", "is present but attribute 'dim' is 2")
        axes = [np.asarray(f[lab][()], dtype=np.float64) for lab in AXES[:dim]]
        t = np.asarray(f["t"][()], dtype=np.float64)
        ds = f["velocity"]
        time_periodic = bool(f.attrs.get("time_periodic", False))
        period = f.attrs.get("period")
        period = float(period) if period is not None else None
        solid = np.asarray(f["solid"][()], dtype=np.uint8) if "solid" in f else None
        wall = (np.asarray(f["wall_distance"][()], dtype=np.float32)
                if "wall_distance" in f else None)
        placeholder = np.zeros((0,), dtype=ds.dtype)
        # Validate the shape without reading the data.
        shape_probe = np.lib.stride_tricks.as_strided(placeholder, shape=ds.shape,
                                                      strides=(0,) * len(ds.shape))
        validate_arrays(name, axes, t, shape_probe, solid, time_periodic, period, wall)
        if load_velocity:
            velocity = ds[()]
            if check_values:
                check_finite(name, velocity)
        else:
            velocity = shape_probe
        diagnostics = {}
        if "diagnostics" in f:
            for k, v in f["diagnostics"].items():
                diagnostics[k] = np.asarray(v[()])
        known = {"format", "version", "dim", "reynolds", "time_periodic", "period",
                 "span_periodic", "source"}
        attrs = {k: v for k, v in f.attrs.items() if k not in known}
        src = f.attrs.get("source", "")
        return Wake(x=axes[0], y=axes[1], z=axes[2] if dim == 3 else None, t=t,
                    velocity=velocity, reynolds=float(f.attrs.get("reynolds", np.nan)),
                    time_periodic=time_periodic, period=period,
                    span_periodic=bool(f.attrs.get("span_periodic", False)),
                    source=src.decode() if isinstance(src, bytes) else str(src),
                    solid=solid, wall_distance=wall, diagnostics=diagnostics, attrs=attrs,
                    path=path)


def file_sha256(path: str | os.PathLike, block: int = 1 << 22) -> str:
    """SHA-256 of a file, hex."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(block):
            h.update(chunk)
    return h.hexdigest()


def read_slice(path: str | os.PathLike, time: float, z: float | None = None):
    """One snapshot's in-plane velocity without loading the whole file.

    Returns (x, y, u, v, t_snap): (nx,), (ny,), (nx, ny) u and v at the snapshot nearest
    `time` (wrapped into the period of a periodic wake), at the z-node nearest `z` in 3D.
    """
    head = read_wake(path, load_velocity=False)
    t = np.asarray(head.t)
    tt = float(time)
    if head.time_periodic:
        tt = t[0] + (tt - t[0]) % head.period
    n = int(np.argmin(np.abs(t - tt)))
    with h5py.File(path, "r") as f:
        if head.dim == 2:
            snap = f["velocity"][n]
        else:
            k = int(np.argmin(np.abs(head.z - (z if z is not None else head.z.mean()))))
            snap = f["velocity"][n, :, :, k, :]
    snap = np.asarray(snap, np.float32)
    return head.x, head.y, snap[..., 0], snap[..., 1], float(t[n])
