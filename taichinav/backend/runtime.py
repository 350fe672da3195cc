"""The one place where Taichi is initialised.

Entry points (the CLI, benchmarks) and the pytest session fixture call :func:`init`; no module
calls ``ti.init`` at import time. Kernels compile lazily on first use and are cached on disk by
Taichi's offline cache, so a second process starts fast.
"""

from __future__ import annotations

import os
import sys

from . import device
from .state import _STATE, BackendError, current_arch

__all__ = ["ARCH_CHOICES", "BackendError", "current_arch", "init", "require_init"]

ARCH_CHOICES = ("auto", "cpu", "cuda", "vulkan")


def init(arch: str = "auto", threads: int | None = None, debug: bool = False,
         announce: bool = True) -> str:
    """Initialise Taichi once per process and return the arch name actually used.

    Parameters
    ----------
    arch : {"auto", "cpu", "cuda", "vulkan"}
        "auto" takes CUDA, then a Vulkan GPU, then the CPU, whichever starts first; never a
        software Vulkan device (lavapipe, SwiftShader), which only "vulkan" uses.
    threads : int, optional
        CPU worker threads (default: all cores). Results do not depend on it.
    debug : bool
        Taichi debug mode (bounds checks); slow.
    announce : bool
        Print one line on stderr: the backend, the device and why it was chosen.
    """
    import taichi as ti

    if arch not in ARCH_CHOICES:
        raise ValueError(f"unknown arch {arch!r}; choose one of {', '.join(ARCH_CHOICES)}")
    if _STATE["arch"] is not None:
        if arch not in ("auto", _STATE["arch"]):
            raise BackendError(
                f"Taichi is already running on {_STATE['arch']}; cannot switch to {arch} "
                "in the same process"
            )
        return _STATE["arch"]
    # ad_stack_size: Taichi's adaptive autodiff-stack size undercounts the gradient-MPC
    # rollout when a branch (leaving the field, hitting the body) is taken, and the overflow is
    # unchecked (SIGBUS); 1024 entries cover horizons far beyond the 40 steps we sweep
    kwargs = dict(default_fp=ti.f32, default_ip=ti.i32, debug=debug, log_level=ti.WARN,
                  offline_cache=True, ad_stack_size=1024)
    if threads is not None:
        kwargs["cpu_max_num_threads"] = int(threads)
    why = f"--arch {arch}"
    # the device Taichi's Vulkan backend is to use, never a software one for auto (lavapipe,
    # SwiftShader run on the same cores as the CPU backend, 5 to 11 times slower); Taichi reads
    # TI_VISIBLE_DEVICE when its Vulkan loader starts, so it is set before any probe
    vk = device.pick_vulkan(allow_software=arch == "vulkan") if arch != "cpu" else None

    def use_vulkan_device():
        if vk is not None and not os.environ.get("TI_VISIBLE_DEVICE", "").strip():
            os.environ["TI_VISIBLE_DEVICE"] = str(vk.index)

    if arch == "auto":
        from taichi.lang.misc import is_arch_supported

        ti.set_logging_level(ti.ERROR)  # probing prints warnings for every missing driver
        try:
            if is_arch_supported(ti.cuda):
                wanted, why, vk = ti.cuda, "auto: CUDA found", None
            else:
                if vk is not None:
                    use_vulkan_device()
                if vk is not None and is_arch_supported(ti.vulkan):
                    wanted, why = ti.vulkan, "auto: no CUDA, a Vulkan GPU"
                else:
                    wanted, vk = ti.cpu, None
                    soft = [d for d in device.vulkan_devices() if d.software]
                    why = "auto: no CUDA, no Vulkan GPU" + (
                        f"; the software Vulkan device '{soft[0].name}' is never chosen "
                        "(slower than the CPU backend; --arch vulkan forces it)" if soft else "")
        finally:
            ti.set_logging_level(ti.WARN)
    else:
        wanted = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan}[arch]
        if arch == "vulkan":
            use_vulkan_device()
    try:
        ti.init(arch=wanted, **kwargs)
    except Exception as e:  # noqa: BLE001 - a broken driver raises various errors
        if arch != "auto":
            raise BackendError(f"Taichi backend {arch!r} failed to start: {e}") from None
        ti.reset()
        ti.init(arch=ti.cpu, **kwargs)
        why, vk = f"auto: {_arch_name(ti, wanted)} failed to start", None
    used = ti.lang.impl.current_cfg().arch
    if arch in ("cuda", "vulkan") and used != wanted:
        ti.reset()
        raise BackendError(f"Taichi backend {arch!r} is not available on this machine")
    name = _arch_name(ti, used)
    device._set_selected(vk if name == "vulkan" else None)
    if announce:
        if name == "vulkan":
            where = vk.describe() if vk is not None else "(device not known to the loader)"
            if vk is not None and vk.software:
                where += ", for testing only: slower than --arch cpu"
        elif name == "cpu":
            where = f"{threads or os.cpu_count()} threads"
        else:
            where = "GPU 0"
        print(f"taichinav: Taichi on {name}, {where} ({why})", file=sys.stderr)
    _STATE["arch"] = name
    _STATE["threads"] = threads
    if name == "vulkan":
        from ..kernels import chunked

        # large arrays (the wake, the time to go) in buffers the device can bind
        chunked.configure(device.limits().max_buffer)
    return name


def _arch_name(ti, arch) -> str:
    names = {ti.cuda: "cuda", ti.vulkan: "vulkan", ti.x64: "cpu", ti.arm64: "cpu"}
    return names.get(arch, str(arch))


def require_init() -> None:
    """Initialise with defaults when an API user forgot to (CPU-friendly 'auto')."""
    if _STATE["arch"] is None:
        init()
