"""The studies of experiments/ as library calls (re-exported by ``taichinav.api``):
:func:`study`, :func:`reach` and :func:`reproduce`, each a run of the configs' runs, figures
and summaries, on this process or a Ray pool.
"""

from __future__ import annotations

from pathlib import Path

from .config import ExperimentConfig


def ray_pool(ray, workers, threads, arch, ship_wake, progress, ray_timeout=None):
    """The Ray pool that --ray ADDRESS asks for, or None to run on this process."""
    from .navigation.cluster import RayPool
    from .navigation.run_loop import RunError

    if ray is None:
        if workers is not None or ship_wake:
            raise RunError("--workers and --ship-wake go with --ray")
        if ray_timeout is not None:
            raise RunError("--ray-timeout goes with --ray ADDRESS")
        return None
    return RayPool(ray, workers=workers, threads=threads, arch=arch or "auto",
                   ship_wake=ship_wake, progress=progress, connect_timeout=ray_timeout)


def study(config: str | Path | ExperimentConfig, out: str | Path = "results", *,
          quick: bool = False, dims: list[int] | None = None, phases: int | None = None,
          batch_size: int | None = None, limit: bool = True, prune: bool = True,
          limit_only: bool = False, kind: str | None = None, progress: bool = True,
          arch: str | None = None, threads: int | None = None, ray: str | None = None,
          workers: int | None = None, ship_wake: bool = False,
          ray_timeout: float | None = None) -> dict:
    """One study of experiments/ (a config with a [study] section): its runs, figures and
    summary into out/<name>/ (summary.json); returns the summary (what ``taichinav study``
    prints). quick: fewer scenarios, into <name>-quick/. dims: [2], [3] or [2, 3].
    phases: release at that many shedding phases (results in <name>-<N>phases/).
    limit, prune, limit_only: reachability maps' time-optimal limit (see :func:`reach`).
    kind: override study.kind. arch, threads, ray, ...: as for :func:`run`."""
    from . import config as _config
    from .analysis.studies import run_study
    from .backend import runtime

    cfg = config if isinstance(config, ExperimentConfig) else _config.load(config)
    if kind is not None and cfg.study.kind != kind:
        cfg = cfg.replace(study={"kind": kind})  # Study.reach() lays out the start grid
    cfg = _with_phases(cfg, phases)
    if batch_size is not None:
        cfg = cfg.replace(run={"batch_size": batch_size})
    runtime.init(arch or "auto", threads=threads)
    pool = ray_pool(ray, workers, threads, arch, ship_wake, progress, ray_timeout)
    try:
        return run_study(cfg, out, quick=quick, progress=progress, arch=arch or "auto",
                         dims=dims, phases=phases, limit=limit, prune=prune,
                         limit_only=limit_only, pool=pool)
    finally:
        if pool is not None:
            pool.close()


def _with_phases(cfg: ExperimentConfig, phases: int | None) -> ExperimentConfig:
    """--phases N: release at N shedding phases instead of the config's; the results go to
    their own folder (<name>-<N>phases) so they never collide with the config's own run."""
    if phases is None or phases == cfg.scenarios.phases:
        return cfg
    if phases < 1:
        from .config import ConfigError

        raise ConfigError(f"--phases must be at least 1, got {phases}")
    return cfg.replace(name=f"{cfg.name}-{phases}phases", scenarios={"phases": phases})


def reach(config: str | Path | ExperimentConfig, out: str | Path = "results", *,
          quick: bool = False, phases: int | None = None, limit: bool = True,
          prune: bool = True, limit_only: bool = False, **options) -> dict:
    """Reachability maps of a reach_grid config (experiments/reach_start.toml,
    reach_target.toml): N_T over a grid of starts (or targets) per shedding phase, 3D minus
    2D, the time-optimal limit T* beside them (limit=False skips it; limit_only=True solves
    only it); nodes the limit certifies unreachable are not rolled out unless prune=False.
    Returns the study's summary; `options` as for :func:`study`."""
    return study(config, out, quick=quick, phases=phases, limit=limit, prune=prune,
                 limit_only=limit_only, kind="reach", **options)


def reproduce(experiments: str | Path = "experiments", out: str | Path = "results", *,
              quick: bool = False, only: list[str] | None = None,
              dims: list[int] | None = None, batch_size: int | None = None,
              progress: bool = True, arch: str | None = None, threads: int | None = None,
              ray: str | None = None, workers: int | None = None, ship_wake: bool = False,
              ray_timeout: float | None = None):
    """Every study of the folder `experiments` (or those named in `only`): yields each
    study's summary as it finishes."""
    from .analysis.studies import reproduce as _reproduce
    from .backend import runtime

    runtime.init(arch or "auto", threads=threads)
    pool = ray_pool(ray, workers, threads, arch, ship_wake, progress, ray_timeout)
    try:
        yield from _reproduce(experiments, out, quick=quick, only=only, progress=progress,
                              arch=arch or "auto", dims=dims, batch_size=batch_size,
                              pool=pool)
    finally:
        if pool is not None:
            pool.close()
