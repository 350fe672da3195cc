"""The one place where Taichi is initialised.

Entry points (the CLI, benchmarks) and the pytest session fixture call :func:`init`; no module
calls ``ti.init`` at import time. Kernels compile lazily on first use and are cached on disk by
Taichi's offline cache, so a second process starts fast.
"""

from __future__ import annotations

_STATE: dict = {"arch": None, "threads": None}

ARCH_CHOICES = ("auto", "cpu", "cuda", "vulkan")


class BackendError(RuntimeError):
    """Taichi could not be initialised as asked."""


def init(arch: str = "auto", threads: int | None = None, debug: bool = False) -> str:
    """Initialise Taichi once per process and return the arch name actually used.

    Parameters
    ----------
    arch : {"auto", "cpu", "cuda", "vulkan"}
        "auto" takes CUDA, then Vulkan, then the CPU, whichever starts first.
    threads : int, optional
        CPU worker threads (default: all cores). Results do not depend on it.
    debug : bool
        Taichi debug mode (bounds checks); slow.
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
    if arch == "auto":
        from taichi.lang.misc import is_arch_supported

        ti.set_logging_level(ti.ERROR)  # probing prints warnings for every missing driver
        try:
            wanted = next((a for a in (ti.cuda, ti.vulkan) if is_arch_supported(a)), ti.cpu)
        finally:
            ti.set_logging_level(ti.WARN)
    else:
        wanted = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan}[arch]
    try:
        ti.init(arch=wanted, **kwargs)
    except Exception as e:  # noqa: BLE001 - a broken driver raises various errors
        if arch != "auto":
            raise BackendError(f"Taichi backend {arch!r} failed to start: {e}") from None
        ti.reset()
        ti.init(arch=ti.cpu, **kwargs)
    used = ti.lang.impl.current_cfg().arch
    if arch in ("cuda", "vulkan") and used != wanted:
        ti.reset()
        raise BackendError(f"Taichi backend {arch!r} is not available on this machine")
    names = {ti.cuda: "cuda", ti.vulkan: "vulkan", ti.x64: "cpu", ti.arm64: "cpu"}
    name = names.get(used, str(used))
    _STATE["arch"] = name
    _STATE["threads"] = threads
    return name


def current_arch() -> str | None:
    """The arch Taichi runs on, or None before :func:`init`."""
    return _STATE["arch"]


def require_init() -> None:
    """Initialise with defaults when an API user forgot to (CPU-friendly 'auto')."""
    if _STATE["arch"] is None:
        init()
