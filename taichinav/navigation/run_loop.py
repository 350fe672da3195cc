"""The run loop: wake -> field on device -> swarm + controller -> results file.

The run loop alone owns time, batches, output cadence and statuses. Random numbers are keyed
by (seed, scenario row, step, sample), so results do not depend on the batch size, the thread
count, or whether the run was resumed.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from ..config import ExperimentConfig
from ..provenance import code_version
from ..wake.file import Wake, file_sha256
from . import scenarios as scen
from .field import time_window
from .navigator import (  # noqa: F401 - Navigator and the caches are used through here
    Navigator,
    _device_field,
    _n_saved,
    compute_batch,
    load_wake_cached,
    needs_time_to_go,
    plan_batches,
)
from .results import CERTIFIED_UNREACHABLE, RUNNING, Results, read_results, write_results


class RunError(RuntimeError):
    """A run cannot proceed (one sentence: what and why)."""


def wake_of(wake, no_slip: bool = False) -> tuple[Path, Wake, str]:
    """(path, wake, sha256) of the resolved wake a run is given: a wake file's path, or a
    Wake read from (or saved to) one; a Wake only in memory is refused (results record the
    file's path and hash: save it first). no_slip: with its no-slip ghosts (`[wake]
    no_slip`)."""
    if isinstance(wake, Wake):
        if wake.path is None:
            raise RunError("the wake exists only in memory: save it to a wake file first "
                           "(Wake.save), a run records the file's path and SHA-256")
        path = Path(wake.path)
        if not path.exists():
            raise RunError(f"wake file {path} does not exist")
        loaded, sha = load_wake_cached(path, loaded=wake, no_slip=no_slip)
        return path, loaded, sha
    path = Path(wake)
    if not path.exists():
        raise RunError(f"wake file {path} does not exist")
    loaded, sha = load_wake_cached(path, no_slip=no_slip)
    return path, loaded, sha


def new_results(cfg: ExperimentConfig, sc: scen.Scenarios, wake_path: Path, wake: Wake,
                arch: str, wake_sha: str | None = None) -> Results:
    ns = _n_saved(cfg)
    attrs = {
        "config": cfg.to_toml(),
        "config_name": cfg.name,
        "wake_path": str(wake_path),
        "wake_sha256": wake_sha or file_sha256(wake_path),
        "wake_source": wake.source,
        "wake_dim": wake.dim,
        # periodic span (D) for minimum-image distances to targets; 0: not periodic
        "wake_span": float(wake.span or 0.0),
        "taichinav_version": code_version(),
        "seed": int(cfg.run.seed),
        "arch": arch,
        "dt": cfg.swimmer.dt,
        "success_radius": cfg.swimmer.success_radius,
        "horizon": cfg.controller.horizon,
        "controller": cfg.controller.kind,
    }
    return Results(start=sc.start, target=sc.target, release_time=sc.release_time,
                   group=sc.group, pair=sc.pair,
                   time=np.arange(ns) * cfg.swimmer.save_every * cfg.swimmer.dt, attrs=attrs)


def check_time_window(wake: Wake, sc: scen.Scenarios, cfg: ExperimentConfig, name: str) -> None:
    """Refuse scenarios that would sample the wake outside its record: the last swimmer's
    release + max_time, plus the horizon that an exact forecast looks ahead from there (a
    rollout past the record would be charged the out-of-field penalty, biasing late plans)."""
    lo, hi = time_window(wake)
    first = float(np.min(sc.release_time))
    ahead = cfg.controller.horizon * cfg.swimmer.dt if cfg.controller.forecast == "exact" else 0
    last = float(np.max(sc.release_time)) + cfg.swimmer.max_time + ahead
    if first < lo - 1e-9 or last > hi + 1e-6:
        raise RunError(f"wake {name} records t in [{lo:.3f}, {hi:.3f}] D/U but the scenarios "
                       f"need [{first:.3f}, {last:.3f}] (release times + swimmer.max_time"
                       + (" + the planning horizon" if ahead else "") + "); shorten "
                       "swimmer.max_time or use a longer wake")


def same_results_config(stored: str | None, cfg: ExperimentConfig) -> bool:
    """Whether a results file's stored config makes the same results as cfg."""
    from ..config import ConfigError, loads

    if stored is None:
        return False
    try:
        old = loads(stored)
    except (ConfigError, ValueError):
        return False
    return old.results_identity().to_toml() == cfg.results_identity().to_toml()


def run_experiment(cfg: ExperimentConfig, output: str | Path | None = None,
                   resume: bool = False, progress: bool = True, arch: str | None = None,
                   threads: int | None = None, logger=None,
                   prune: np.ndarray | None = None, pool=None, *,
                   wake: str | Path | Wake) -> Path:
    """Run a whole experiment into a results file; return its path.

    wake : the resolved wake: a wake file's path or a Wake read from one (the library or
    the command line resolves cfg.wake first: taichinav.wake.resolve.wake_file).
    With resume=True an existing results file of the same config is completed (only rows
    still at status 0 are computed); without it an existing file is refused.
    prune : (N,) bool, rows the time-optimal limit certifies unreachable: they get status 5
    and are never rolled out. Without it (--no-prune) a resumed file's status-5 rows run.
    pool : a taichinav.navigation.cluster.RayPool: the batches run on its workers; this
    process alone writes the file, batch by batch, the same file as without it.
    """
    from ..backend import device, runtime

    out = Path(output or cfg.run.output)
    if out.exists() and not resume:
        raise RunError(f"{out} already exists; pass --resume to finish it or choose --out")
    arch_used = runtime.init(arch or "auto", threads=threads) if pool is None else pool.arch
    wake_path, wake, wake_sha = wake_of(wake, cfg.wake.no_slip)
    if wake.dim != cfg.wake.dim:
        if cfg.wake.source == "file" and "{dim}" not in cfg.wake.path:
            # one named file fixes the dimension: record the true one in the results
            cfg = cfg.replace(wake={"dim": wake.dim})
        else:
            raise RunError(f"wake {wake_path} is {wake.dim}D but the config asks for "
                           f"{cfg.wake.dim}D")
    sc = scen.build(cfg.scenarios, wake)
    check_time_window(wake, sc, cfg, str(wake_path))
    device.check_experiment(cfg, wake, sc.release_time)  # before the file is written
    if resume and out.exists():
        res = read_results(out)
        if not same_results_config(res.attrs.get("config"), cfg):
            raise RunError(f"{out} was made by a different config; resume it with the same "
                           "config or choose --out")
        if res.attrs.get("wake_sha256") != wake_sha:
            raise RunError(f"{out} was made with a different wake than {wake_path}; cannot "
                           "resume")
        made_by = f"{code_version()} on {arch_used}"
        if made_by != f"{res.attrs.get('taichinav_version')} on {res.attrs.get('arch')}":
            # same config and wake, other code or device: finish it, but say so in the file
            res.attrs["resumed_with"] = ", ".join(
                v for v in (res.attrs.get("resumed_with"), made_by) if v)
    else:
        res = new_results(cfg, sc, wake_path, wake, arch_used, wake_sha)
        write_results(out, res)
    if prune is not None:
        if len(prune) != res.n:
            raise RunError(f"prune mask has {len(prune)} rows, the scenarios {res.n}")
        res.status[np.asarray(prune, bool) & (res.status == RUNNING)] = CERTIFIED_UNREACHABLE
    else:
        res.status[res.status == CERTIFIED_UNREACHABLE] = RUNNING
    res.attrs["pruned"] = int((res.status == CERTIFIED_UNREACHABLE).sum())
    todo = res.pending()
    if len(todo) == 0:
        write_results(out, res)
        return out
    window = (float(np.min(sc.release_time)), float(np.max(sc.release_time)))
    by_target = needs_time_to_go(cfg)  # batches of one target share its time to go
    if pool is None:
        batch_size = min(int(cfg.run.batch_size), len(todo))
        batches = plan_batches(res, todo, batch_size, by_target)
        finished = _local_batches(cfg, wake, batch_size, window, batches, progress, logger)
    else:
        batch_size = pool.batch_size(int(cfg.run.batch_size), len(todo))
        batches = plan_batches(res, todo, batch_size, by_target)
        finished = pool.run(cfg, wake_path, wake, wake_sha, batch_size, window, batches,
                            progress=progress)
    t_start = time.perf_counter()
    for batch, outcome in finished:
        rows = batch.rows
        for k, v in outcome.items():
            if k == "t_star":
                if res.t_star is None:
                    res.t_star = np.full(res.n, np.nan)
                res.t_star[rows] = v
            elif k != "swimmer_steps":
                getattr(res, k)[rows] = v
        res.attrs["swimmer_steps"] = int(res.attrs.get("swimmer_steps", 0)
                                         + outcome["swimmer_steps"])
        res.attrs["wall_seconds"] = float(res.attrs.get("wall_seconds", 0.0)
                                          + time.perf_counter() - t_start)
        t_start = time.perf_counter()
        write_results(out, res)
        if logger is not None:
            logger.batch_done(res, rows)
    return out


def _local_batches(cfg, wake, batch_size, window, batches, progress, logger):
    """The batches run one after another in this process: (batch, outcome) as each ends."""
    from tqdm import tqdm

    nav = Navigator(cfg, wake, batch_size=batch_size, window=window)
    for b, batch in enumerate(batches):
        desc = f"{cfg.name} batch {b + 1}/{len(batches)} ({len(batch)} swimmers)"
        bar = tqdm(total=cfg.swimmer.max_steps, desc=desc, unit="step", disable=not progress,
                   file=sys.stderr, dynamic_ncols=True, leave=True)
        # an observer may watch only finished batches (batch_done), not steps
        hook = logger.step_hook(nav, batch.rows) if hasattr(logger, "step_hook") else None
        outcome = compute_batch(nav, batch, progress=bar, on_step=hook, verbose=progress)
        bar.close()
        yield batch, outcome
