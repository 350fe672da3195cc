"""The wake schema's checks (version 1, docs/file-formats.md): every violation raises
:class:`WakeFormatError` with one sentence that names the file, the dataset and what is
wrong. Used by the in-memory Wake, the file reader and writer, and the importers."""

from __future__ import annotations

import numpy as np

FORMAT = "taichinav.wake"  # the file attribute "format"
VERSION = 1  # and "version"
AXES = ("x", "y", "z")


class WakeFormatError(ValueError):
    """A wake file (or in-memory wake) breaks schema v1."""


def format_error(name: str, dataset: str, problem: str) -> WakeFormatError:
    """The one-sentence error of a dataset that breaks the schema."""
    return WakeFormatError(f"{name}: dataset '{dataset}' {problem}")


def _check_axis(name: str, label: str, a: np.ndarray, min_len: int = 2) -> None:
    if a.ndim != 1:
        raise format_error(name, label, f"must be 1-D, got shape {a.shape}")
    if a.size < min_len:
        raise format_error(name, label, f"needs at least {min_len} values, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise format_error(name, label, "contains NaN or Inf")
    d = np.diff(a.astype(np.float64))
    if np.any(d <= 0):
        raise format_error(name, label, "is not strictly increasing")
    if d.size and np.max(np.abs(d - d.mean())) > 1e-6 * max(abs(d.mean()), 1e-12) + 1e-9:
        raise format_error(name, label, f"is not uniform (spacing varies from {d.min():.6g} "
                           f"to {d.max():.6g})")


def validate_arrays(name, axes, t, velocity, solid, time_periodic, period,
                    wall_distance=None) -> None:
    """Raise WakeFormatError where the arrays of a wake break schema v1."""
    dim = len(axes)
    for label, a in zip(AXES, axes):
        _check_axis(name, label, np.asarray(a))
    _check_axis(name, "t", np.asarray(t), min_len=1)
    shape = (len(t), *(len(a) for a in axes), dim)
    if velocity.ndim != dim + 2 or tuple(velocity.shape) != shape:
        raise format_error(name, "velocity", f"has shape {tuple(velocity.shape)}, expected "
                           f"{shape} (nt, nx, ny{', nz' if dim == 3 else ''}, {dim})")
    if velocity.dtype not in (np.float32, np.float16):
        raise format_error(name, "velocity",
                           f"has dtype {velocity.dtype}, expected float32 or float16")
    if solid is not None and tuple(solid.shape) != shape[1:-1]:
        raise format_error(name, "solid",
                           f"has shape {tuple(solid.shape)}, expected {shape[1:-1]}")
    if wall_distance is not None:
        if solid is None:
            raise format_error(name, "wall_distance", "needs the dataset 'solid' beside it")
        if tuple(wall_distance.shape) != shape[1:-1]:
            raise format_error(name, "wall_distance", f"has shape {tuple(wall_distance.shape)}"
                               f", expected {shape[1:-1]}")
        if not np.all(np.isfinite(wall_distance)):
            raise format_error(name, "wall_distance", "contains NaN or Inf")
    if time_periodic:
        if period is None or not np.isfinite(period) or period <= 0:
            raise format_error(name, "period",
                               "must be a positive number when time_periodic is set")
        t = np.asarray(t, dtype=np.float64)
        covered = t[-1] - t[0]
        step = t[1] - t[0] if len(t) > 1 else period
        gap = period - covered
        if gap < -1e-6 * period or gap > step * (1 + 1e-6):
            raise format_error(name, "period", f"= {period:.6g} does not match the snapshots: "
                               f"they cover {covered:.6g}, so the period must lie in "
                               f"[{covered:.6g}, {covered + step:.6g}]")


def check_finite(name: str, velocity, chunk: int = 16, progress: bool = False) -> None:
    """Raise if any velocity value is NaN/Inf (checked snapshot-chunk by chunk; a progress
    bar on stderr with `progress`: a 3D wake file is gigabytes)."""
    starts = range(0, velocity.shape[0], chunk)
    if progress:
        import sys

        from tqdm import tqdm

        starts = tqdm(starts, desc="checking the velocity", unit="chunk", file=sys.stderr,
                      leave=False)
    for i in starts:
        block = np.asarray(velocity[i:i + chunk])
        if not np.all(np.isfinite(block)):
            bad = i + int(np.argmax(~np.isfinite(block).reshape(block.shape[0], -1).all(axis=1)))
            raise format_error(name, "velocity", f"contains NaN or Inf (first in snapshot {bad})")
