"""What the Vulkan loader says about this machine's devices, and whether a job fits them.

Taichi's Vulkan backend runs on any Vulkan driver, software ones included (Mesa's lavapipe,
SwiftShader): those are CPU devices, 5 to 11 times slower than Taichi's own CPU backend on the
same cores, so ``--arch auto`` must never pick them. :func:`vulkan_devices` asks the loader
itself (``libvulkan.so.1`` through ctypes, :mod:`taichinav.backend.vulkan_loader`) for each device's
type, name, whether it has half precision (a float16 wake) and the limits that matter here:

- ``maxStorageBufferRange``: the largest array one kernel can address in one buffer (a Taichi
  field tree or an ndarray is one buffer): 128 MiB on lavapipe, 2-4 GiB on most GPUs;
- ``maxPerStageDescriptorStorageBuffers``: how many buffers one kernel may bind;
- ``maxComputeWorkGroupCount[0]``: Taichi launches a loop with a constant bound (over a
  field, or its own ``from_numpy``/``to_numpy``/``fill``) as that many groups of 128, so on
  lavapipe and Intel (65535) no such loop may pass 8,388,480 iterations;
- the device-local memory heap: everything on the device together.

No import of Taichi here: it is asked before ``ti.init``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from .state import BackendError, current_arch
from .vulkan_loader import TYPE_CPU, TYPE_NAMES, VulkanDevice, query_devices

__all__ = ["TYPE_CPU", "TYPE_NAMES", "VulkanDevice"]

_CACHE: dict = {}


def vulkan_devices() -> list[VulkanDevice]:
    """Every Vulkan physical device the loader reports; [] without a loader or a driver."""
    if "devices" not in _CACHE:
        try:
            _CACHE["devices"] = query_devices()
        except Exception:  # noqa: BLE001 - no loader, a broken driver: no Vulkan device
            _CACHE["devices"] = []
    return _CACHE["devices"]


def _rank(d: VulkanDevice) -> tuple:
    """Taichi's own preference (discrete over integrated, newer Vulkan), hardware first."""
    return (not d.software, d.type == 2, d.type == 1, d.api_version[1])


def pick_vulkan(allow_software: bool) -> VulkanDevice | None:
    """The device Taichi's Vulkan backend is to use: TI_VISIBLE_DEVICE when set, else the
    best hardware device, else (allow_software) the best software one, else None."""
    devices = vulkan_devices()
    chosen = os.environ.get("TI_VISIBLE_DEVICE", "").strip()
    if chosen.isdigit() and int(chosen) < len(devices):
        d = devices[int(chosen)]
        return d if (allow_software or not d.software) else None
    ranked = sorted(devices, key=_rank, reverse=True)
    if not ranked or (ranked[0].software and not allow_software):
        return None
    return ranked[0]


BLOCK_DIM = 128  # Taichi's default_gpu_block_dim: the group size of its Vulkan loops
SPEC_MIN_BUFFER = 1 << 27  # the Vulkan spec's least maxStorageBufferRange, 128 MiB


@dataclass(frozen=True)
class Limits:
    """What a job must fit on the Vulkan device Taichi runs on."""

    device: str
    max_buffer: int  # bytes in one buffer (one SNode tree, one ndarray)
    max_buffers: int  # buffers one kernel binds
    max_loop: int  # iterations of one loop with a constant bound
    memory: int | None  # bytes on the device (None: a software device, host memory)


def limits() -> Limits | None:
    """The limits of the Vulkan device Taichi runs on; None on the CPU and CUDA."""
    if current_arch() != "vulkan":
        return None
    d = selected()
    if d is None:  # the loader could not be asked: the least every Vulkan device offers
        return Limits("this Vulkan device", SPEC_MIN_BUFFER, 8, 65535 * BLOCK_DIM, None)
    return Limits(f"the Vulkan device '{d.name}'", d.max_storage_buffer_range,
                  d.max_storage_buffers, d.max_groups * BLOCK_DIM,
                  None if d.software else d.device_memory)


def selected() -> VulkanDevice | None:
    """The Vulkan device :func:`taichinav.backend.runtime.init` started Taichi on (None
    otherwise)."""
    return _CACHE.get("selected")


def _set_selected(d: VulkanDevice | None) -> None:
    _CACHE["selected"] = d


# ---- will a job fit? ------------------------------------------------------------------------
# Buffers a swarm kernel binds besides the wake's and the time to go's: the SNode trees of the
# swarm's state and of the solid mask, Taichi's global temporaries and arguments (measured on
# lavapipe, 32 per kernel: MPPI runs with the wake in 30 buffers, crashes with 33)
RESERVED_BUFFERS = 4


class DeviceLimitError(BackendError, ValueError):
    """A job the device cannot run (a limit, a missing feature): one sentence, exit 2."""


def _error(message: str) -> DeviceLimitError:
    return DeviceLimitError(message)


def _mib(n: float) -> str:
    return f"{n / 2**20:,.0f} MiB" if n < 2**30 else f"{n / 2**30:,.1f} GiB"


def _layout(rows: int, row_bytes: int, lim: Limits) -> int:
    """Chunks (buffers) of at most lim.max_buffer bytes that rows of row_bytes need."""
    per = max(1, lim.max_buffer // max(row_bytes, 1))
    return -(-rows // per)


def check_loop(what: str, n: int, hint: str) -> None:
    """Refuse a loop of n iterations with a constant bound that the device cannot launch."""
    lim = limits()
    if lim is not None and n > lim.max_loop:
        raise _error(f"{what} ({n:,}) is more than one loop may cover on {lim.device} "
                     f"({lim.max_loop:,}: maxComputeWorkGroupCount x {BLOCK_DIM}); {hint}")


def check_wake(wake, dtype: str, time_to_go_slices: int = 0) -> None:
    """Refuse a wake (and the time to go beside it) that the device cannot hold or bind.

    dtype : the device storage ("float32" or "float16"); time_to_go_slices : the slices of
    W(x, s) a controller on the time to go keeps on the device (0: none).
    """
    import numpy as np

    lim = limits()
    if lim is None:
        return
    nt = len(wake.t)
    grid = tuple(len(a) for a in wake.axes)
    nodes = int(np.prod(grid))
    row = nodes * wake.dim * (2 if dtype == "float16" else 4)
    fix = "run it with --arch cpu or cuda"
    this = "this wake"
    if dtype == "float32" and wake.velocity.dtype == np.float16 and not vulkan_half_precision():
        d = selected()
        this = (f"this float16 wake as float32 (the device{'' if d is None else ' ' + repr(d.name)}"
                " has no half precision)")
    if row > lim.max_buffer:
        raise _error(f"one snapshot of {this} takes {_mib(row)}, more than the "
                     f"{_mib(lim.max_buffer)} one buffer may hold on {lim.device} "
                     f"(maxStorageBufferRange); {fix}, or use a coarser grid")
    check_loop("the wake's grid nodes", nodes, fix)
    buffers = _layout(nt, row, lim)
    total = nt * row
    if time_to_go_slices:
        tau_row = nodes * 4
        buffers += _layout(time_to_go_slices, tau_row, lim)
        total += time_to_go_slices * tau_row
    if buffers + RESERVED_BUFFERS > lim.max_buffers:
        raise _error(f"{this}{' and its time to go' if time_to_go_slices else ''} need "
                     f"{buffers} buffers of at most {_mib(lim.max_buffer)}, and a kernel may "
                     f"bind only {lim.max_buffers} on {lim.device} "
                     f"(maxPerStageDescriptorStorageBuffers, {RESERVED_BUFFERS} taken by the "
                     f"swarm); {fix}, or use a wake with fewer snapshots")
    if lim.memory is not None and total > 0.9 * lim.memory:
        raise _error(f"{this} takes {_mib(total)} on the device, more than the "
                     f"{_mib(lim.memory)} of {lim.device}; {fix}"
                     + ("" if this != "this wake" else ", or store it as float16 (wake.dtype)"))


def vulkan_half_precision() -> bool:
    """Whether the Vulkan device Taichi runs on stores and computes float16 (shaderFloat16 and
    storageBuffer16BitAccess); False where the loader could not say."""
    d = selected()
    return d is not None and d.float16


def no_half_precision(name: str) -> DeviceLimitError:
    """The refusal of a float16 device storage on a Vulkan device without half precision."""
    d = selected()
    where = f"the Vulkan device '{d.name}'" if d is not None else "this Vulkan device"
    return _error(f"{name} = \"float16\" asks for half precision on the device, but {where} "
                  "has none (shaderFloat16 and storageBuffer16BitAccess); set it to \"auto\" "
                  "(a float16 wake is then uploaded as float32, exactly), or run it with --arch "
                  "cpu or cuda")


def check_controllers(cfg) -> None:
    """Refuse a config (or a study comparing controllers) that runs gradient MPC on a backend
    without Taichi's autodiff stack (Vulkan)."""
    kinds = {cfg.controller.kind}
    if cfg.study.kind == "controllers":
        kinds |= set(cfg.study.controllers)
    if "gradient" in kinds and limits() is not None:
        from ..kernels.gradient_mpc import NO_AUTODIFF, autodiff_supported

        if not autodiff_supported():
            raise _error(NO_AUTODIFF.format(arch="vulkan"))


def check_config(cfg) -> None:
    """Refuse, before any run, what a config asks of a Vulkan device that it lacks: gradient
    MPC (no autodiff stack), wake.dtype = "float16" without half precision."""
    if limits() is None:
        return
    check_controllers(cfg)
    if cfg.wake.dtype == "float16" and not vulkan_half_precision():
        raise no_half_precision("wake.dtype")


def check_experiment(cfg, wake, release_time=None) -> None:
    """Refuse, in one sentence and before any file is written, an experiment the Vulkan
    device cannot run (a no-op on the CPU and CUDA). release_time : (N,) the scenarios'."""
    lim = limits()
    if lim is None:
        return
    check_config(cfg)
    slices = 0
    if cfg.controller.kind == "time_optimal" or cfg.controller.terminal == "time_to_go":
        import numpy as np

        from ..limit.settings import LimitSettings

        ds = LimitSettings().save_interval
        if release_time is not None and len(release_time):  # as Navigator sizes it
            lo, hi = float(np.min(release_time)), float(np.max(release_time))
        else:
            lo, hi = float(wake.t[0]), float(wake.t[-1])
        slices = int(np.ceil((hi + cfg.swimmer.max_time - lo) / ds - 1e-9)) + 1
    check_wake(wake, device_dtype(wake, cfg.wake.dtype, "vulkan"), slices)
    n_saved = cfg.swimmer.max_steps // cfg.swimmer.save_every + 2
    batch = int(cfg.run.batch_size)
    if release_time is not None:
        batch = min(batch, len(release_time))
    check_loop("a batch's saved trajectory points (run.batch_size x saved steps)",
               batch * n_saved, "lower run.batch_size")


def check_lbm(cfg) -> None:
    """Refuse an LBM run (a wakegen.GenerateConfig) whose lattice the device cannot hold.

    kernels.lbm splits each population copy by direction into buffers under the device's
    limit when the lattice's fields pass it (one direction, the velocity: a buffer each at
    most), and loops over the lattice with a constant bound."""
    import math

    from ..kernels.lbm.populations import direction_groups
    from ..kernels.lbm.solver import lattice_bytes

    lim = limits()
    if lim is None:
        return
    cells = math.prod(cfg.shape)
    q, d = (9, 2) if cfg.dim == 2 else (19, 3)
    what = (f"the {cfg.dim}D LBM lattice at {cfg.resolution} cells/D "
            f"({cells / 1e6:.2f} M cells)")
    fix = "generate the wake with --arch cpu or cuda, or at a lower --resolution"
    check_loop(what, cells, fix)
    if lattice_bytes(cfg.shape, q, d) <= lim.max_buffer:
        return
    largest = cells * 4 * d  # the velocity, in its own buffer; one direction: cells * 4
    if largest > lim.max_buffer:
        raise _error(f"{what} needs buffers of {_mib(largest)} (its velocity field), more "
                     f"than the {_mib(lim.max_buffer)} one buffer may hold on {lim.device} "
                     f"(maxStorageBufferRange); {fix}")
    buffers = 2 * len(direction_groups(q, cells, lim.max_buffer)) + 2  # + velocity, flags
    if buffers + RESERVED_BUFFERS > lim.max_buffers:
        raise _error(f"{what} needs {buffers} buffers of at most {_mib(lim.max_buffer)}, and "
                     f"a kernel may bind only {lim.max_buffers} on {lim.device} "
                     f"(maxPerStageDescriptorStorageBuffers); {fix}")


# ---- the wake's storage on the device -----------------------------------------------------
def device_dtype(wake, dtype: str, arch: str | None) -> str:
    """The storage a wake gets on the device: float32 or float16.

    "auto" keeps float32 wakes float32. A float16 wake (the 3D LBM wake) is upcast to float32
    on a CPU when twice its float32 size fits in 70% of the free memory (the upload makes one
    transient copy): the upcast is exact, so results are the same bit for bit, and CPU MPPI
    runs 19-47% faster without the half-precision conversions (bench/swarm.py --wake).
    On a GPU it stays float16, where half-precision loads are native and memory is scarcer,
    except on a Vulkan device without half precision
    (:func:`vulkan_half_precision`):
    there "auto" is float32 and "float16" is refused in one sentence (DeviceLimitError).
    """
    if dtype not in ("auto", "float32", "float16"):
        raise ValueError(f"field dtype must be auto, float32 or float16, got {dtype!r}")
    if arch == "vulkan" and dtype != "float32":
        if not vulkan_half_precision():
            if dtype == "float16":
                raise no_half_precision("wake.dtype")
            return "float32"
    if dtype != "auto":
        return dtype
    import numpy as np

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
