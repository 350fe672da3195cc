"""Put a wake on the device: a :class:`taichinav.kernels.field.GridField` from a Wake."""

from __future__ import annotations

import numpy as np

from ..wake.file import Wake


def to_device(wake: Wake, dtype: str = "auto"):
    """Upload a wake's snapshots (float32, or float16 to halve memory; "auto": see
    :func:`device_dtype`) and solid mask.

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
    f.load(np.asarray(wake.velocity), wake.solid)
    return f


def device_dtype(wake: Wake, dtype: str, arch: str | None) -> str:
    """The storage a wake gets on the device: float32 or float16.

    "auto" keeps float32 wakes float32. A float16 wake (the 3D LBM wake) is upcast to float32
    on a CPU when twice its float32 size fits in 70% of the free memory (the upload makes one
    transient copy): the upcast is exact, so results are the same bit for bit, and CPU MPPI
    runs 19-47% faster without the half-precision conversions (bench/swarm.py --wake).
    On a GPU it stays float16, where half-precision loads are native and memory is scarcer,
    except on a Vulkan device without half precision
    (taichinav.backend.device.vulkan_half_precision):
    there "auto" is float32 and "float16" is refused in one sentence (DeviceLimitError).
    """
    if dtype not in ("auto", "float32", "float16"):
        raise ValueError(f"field dtype must be auto, float32 or float16, got {dtype!r}")
    if arch == "vulkan" and dtype != "float32":
        from ..backend import device

        if not device.vulkan_half_precision():
            if dtype == "float16":
                raise device.no_half_precision("wake.dtype")
            return "float32"
    if dtype != "auto":
        return dtype
    if wake.velocity.dtype != np.float16:
        return "float32"
    if arch == "cpu" and 2 * 4 * wake.velocity.size <= 0.7 * _free_memory_bytes():
        return "float32"
    return "float16"


def _free_memory_bytes() -> float:
    """MemAvailable of /proc/meminfo (0 where it cannot be read: then nothing is upcast)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    return 0.0


def time_window(wake: Wake) -> tuple[float, float]:
    """(first, last) wake time that can be sampled; infinite for periodic or steady wakes."""
    if wake.time_periodic or len(wake.t) == 1:
        return -np.inf, np.inf
    return float(wake.t[0]), float(wake.t[-1])
