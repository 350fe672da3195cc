"""Results files: HDF5, schema version 1 (see docs/file-formats.md).

The run loop owns the file. Rows (one per scenario) start with status 0 (running, i.e. not
yet computed); after each finished batch the whole file is rewritten atomically (temporary
file, then rename), so a killed run keeps every finished batch and never leaves a torn file;
``--resume`` recomputes only the rows still at status 0.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from .. import dimscales
from ..paths import atomic_output

FORMAT = "taichinav.results"
VERSION = 1

STATUS_NAMES = {0: "running", 1: "reached", 2: "timed out", 3: "left the field", 4: "hit the body",
                5: "unreachable (certified)"}
RUNNING, REACHED, TIMED_OUT, LEFT_FIELD, HIT_BODY = 0, 1, 2, 3, 4
# not rolled out: the time-optimal limit puts the target beyond max_time + its error margin
CERTIFIED_UNREACHABLE = 5

ROW_DATASETS = ("start", "target", "release_time", "group", "pair", "status", "nav_time",
                "energy", "path_length", "final_position", "trajectory", "control")


class ResultsFormatError(ValueError):
    """A results file is missing, unreadable or breaks schema v1."""


@dataclass
class Results:
    """All rows of a run.

    Attributes (N rows, dim 2 or 3)
    ----------
    start, target : (N, dim) float32, D
    release_time : (N,) float64, D/U (wake time at which the swimmer starts)
    group : (N,) int32 (shedding-phase index)
    pair : (N,) int32 (start/target pair index, shared across phases and across 2D/3D)
    status : (N,) uint8: 0 running, 1 reached, 2 timed out, 3 left the field, 4 hit the body,
        5 unreachable as certified by the time-optimal limit (not rolled out)
    nav_time : (N,) float64, D/U (inf where not reached)
    energy : (N,) float64, integral of |u|^2 dt (U^2 D/U)
    path_length : (N,) float64, D
    end_time : (N,) float64, D/U since release at which the swimmer stopped, whatever its
        status (NaN while running, and in files written before it was recorded)
    final_position : (N, dim) float32, D
    trajectory, control : (N, n_saved, dim) float32, every `time` entry (NaN after the end)
    time : (n_saved,) float64, D/U since release
    t_star : (N,) float64 or None, D/U: the time-optimal limit of each row where the run
        solved it (controllers on the time to go), inf where out of reach, NaN where not solved
    attrs : dict of root attributes (config TOML, wake path and hash, versions, seed, arch)
    """

    start: np.ndarray
    target: np.ndarray
    release_time: np.ndarray
    group: np.ndarray
    pair: np.ndarray
    time: np.ndarray
    status: np.ndarray = None
    nav_time: np.ndarray = None
    energy: np.ndarray = None
    path_length: np.ndarray = None
    end_time: np.ndarray = None
    final_position: np.ndarray = None
    trajectory: np.ndarray = None
    control: np.ndarray = None
    t_star: np.ndarray = None
    attrs: dict = field(default_factory=dict)

    def __post_init__(self):
        n, dim = self.start.shape
        ns = len(self.time)
        if self.status is None:
            self.status = np.zeros(n, np.uint8)
        if self.nav_time is None:
            self.nav_time = np.full(n, np.inf)
        for name in ("energy", "path_length"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros(n))
        if self.end_time is None:
            self.end_time = np.full(n, np.nan)
        if self.final_position is None:
            self.final_position = np.full((n, dim), np.nan, np.float32)
        for name in ("trajectory", "control"):
            if getattr(self, name) is None:
                setattr(self, name, np.full((n, ns, dim), np.nan, np.float32))

    @property
    def n(self) -> int:
        return self.start.shape[0]

    @property
    def dim(self) -> int:
        return self.start.shape[1]

    def pending(self) -> np.ndarray:
        """Indices of rows not yet computed."""
        return np.flatnonzero(self.status == RUNNING)


def write_results(path: str | os.PathLike, res: Results) -> Path:
    """Write atomically: a crash leaves the previous file (or none), never a torn one."""
    path = Path(path)
    with atomic_output(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["version"] = VERSION
        for k, v in res.attrs.items():
            f.attrs[k] = v
        for name in ROW_DATASETS:
            arr = getattr(res, name)
            big = arr.ndim == 3
            f.create_dataset(name, data=arr, compression="gzip" if big else None,
                             compression_opts=1 if big else None)
        f.create_dataset("end_time", data=res.end_time)
        if res.t_star is not None:
            f.create_dataset("t_star", data=res.t_star)
        f.create_dataset("time", data=res.time)
        _name_dimensions(f, res)
    return path


# each dataset's dimensions by its number of axes (netCDF-4 dimension scales: xarray opens
# the file with them, docs/file-formats.md)
DIMENSIONS = {1: ("swimmer",), 2: ("swimmer", "axis"), 3: ("swimmer", "time", "axis")}


def _name_dimensions(f: h5py.File, res: Results) -> None:
    dimscales.dimension(f, "swimmer", res.n)
    dimscales.coordinate(f, "time")
    dimscales.axis_labels(f, res.dim)
    for name in (*ROW_DATASETS, "end_time", "t_star"):
        if name in f:
            dimscales.label(f, name, DIMENSIONS[f[name].ndim])
    dimscales.number(f, ("swimmer", "time", "axis"))


def to_xarray(res: Results):
    """The rows of `res` as an xarray.Dataset: dimensions swimmer (N), time (n_saved, D/U
    since release) and axis (dim: x, y[, z]); the variables and units of :class:`Results`,
    the file's root attributes as attributes. The same as opening the results file with
    ``xarray.open_dataset(path, engine="h5netcdf")``."""
    import xarray as xr

    data = {}
    for name in (*ROW_DATASETS, "end_time", "t_star"):
        arr = getattr(res, name)
        if arr is not None:
            data[name] = (DIMENSIONS[arr.ndim], arr)
    coords = {"time": ("time", res.time), "axis": ("axis", list("xyz"[:res.dim]))}
    return xr.Dataset(data, coords=coords, attrs={"format": FORMAT, "version": VERSION,
                                                  **res.attrs})


def read_results(path: str | os.PathLike) -> Results:
    path = Path(path)
    if not path.exists():
        raise ResultsFormatError(f"{path}: no such results file")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise ResultsFormatError(f"{path}: not a readable HDF5 file ({e})") from None
    with f:
        fmt = f.attrs.get("format")
        if fmt != FORMAT:
            raise ResultsFormatError(f"{path}: attribute 'format' is {fmt!r}, expected "
                                     f"'{FORMAT}' (is this a wake file?)")
        if int(f.attrs.get("version", -1)) != VERSION:
            raise ResultsFormatError(f"{path}: unknown results file version "
                                     f"{f.attrs.get('version')!r}")
        for name in (*ROW_DATASETS, "time"):
            if name not in f:
                raise ResultsFormatError(f"{path}: dataset '{name}' is missing")
        data = {name: f[name][()] for name in (*ROW_DATASETS, "time")}
        if "end_time" in f:  # optional: files before it have none
            data["end_time"] = f["end_time"][()]
        if "t_star" in f:  # optional: only runs whose controller solved the limit
            data["t_star"] = f["t_star"][()]
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()
                 if k not in ("format", "version")}
    _check_shapes(path, data)
    return Results(**data, attrs=attrs)


def _check_shapes(path: Path, data: dict) -> None:
    """One sentence naming the dataset whose shape breaks schema v1 (not an IndexError later)."""
    start = data["start"]
    if start.ndim != 2 or start.shape[1] not in (2, 3):
        raise ResultsFormatError(f"{path}: dataset 'start' has shape {start.shape}, expected "
                                 "(N, 2) or (N, 3)")
    n, dim = start.shape
    n_saved = data["time"].shape[0] if data["time"].ndim == 1 else -1
    if n_saved < 0:
        raise ResultsFormatError(f"{path}: dataset 'time' has shape {data['time'].shape}, "
                                 "expected (n_saved,)")
    want = {"target": (n, dim), "final_position": (n, dim), "trajectory": (n, n_saved, dim),
            "control": (n, n_saved, dim), "end_time": (n,), "t_star": (n,)}
    want.update({k: (n,) for k in ("release_time", "group", "pair", "status", "nav_time",
                                   "energy", "path_length")})
    for name, shape in want.items():
        if name in data and data[name].shape != shape:
            raise ResultsFormatError(f"{path}: dataset '{name}' has shape {data[name].shape}, "
                                     f"expected {shape} (N = {n} rows, dim {dim})")
