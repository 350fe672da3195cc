"""Put a wake on the device: a :class:`taichinav.kernels.field.GridField` from a Wake."""

from __future__ import annotations

import numpy as np

from ..backend.device import device_dtype
from ..wake.file import Wake
from ..wake.wall import wall_distance

__all__ = ["device_dtype", "time_window", "to_device"]


def to_device(wake: Wake, dtype: str = "auto"):
    """Upload a wake's snapshots (float32, or float16 to halve memory; "auto": see
    :func:`device_dtype`), solid mask and wall distance.

    Returns a GridField whose kernels sample it bi/trilinearly in space and linearly in time.
    """
    import taichi as ti

    from ..backend import runtime
    from ..kernels.field import GridField

    runtime.require_init()
    dtype = device_dtype(wake, dtype, runtime.current_arch())
    axes = wake.axes
    f = GridField(
        dim=wake.dim,
        grid_shape=tuple(len(a) for a in axes),
        nt=len(wake.t),
        origin=tuple(float(a[0]) for a in axes),
        spacing=wake.spacing,
        t0=float(wake.t[0]),
        dt_snap=wake.dt,
        time_periodic=wake.time_periodic,
        period=wake.period or 0.0,
        span_periodic=wake.span_periodic,
        dtype=ti.f16 if dtype == "float16" else ti.f32,
    )
    f.load(np.asarray(wake.velocity), wake.solid, wall_distance(wake))
    return f


def time_window(wake: Wake) -> tuple[float, float]:
    """(first, last) wake time that can be sampled; infinite for periodic or steady wakes."""
    if wake.time_periodic or len(wake.t) == 1:
        return -np.inf, np.inf
    return float(wake.t[0]), float(wake.t[-1])
