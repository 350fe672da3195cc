"""taichinav as a library: the few names a notebook needs, re-exported by ``import taichinav``.

Units: lengths in cylinder diameters D, velocities in free-stream speeds U, times in D/U.

    import taichinav as tn
    wake = tn.Wake.default(dim=2)                      # or Wake.open / analytic / from_xarray
    exp = tn.Experiment.from_toml("mine.toml")         # or tn.Experiment().replace(...)
    res = tn.run(exp, wake, out="mine.h5")             # a Results; resumable
    print(res.summary()); ds = res.to_xarray()
    lim = tn.solve_limit(wake, start=(4.34, -2.65), bounds=(0.9, 0.2))

The command line is a thin layer over these functions (taichinav.cli). Importing this module
does not start Taichi: the first run, limit or record does (or :func:`init`).
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np

from .config import ExperimentConfig, RunConfig
from .limit.api import LimitMap
from .limit.settings import LimitSettings
from .navigation import results as _results
from .studies_api import ray_pool, reach, reproduce, study
from .wake.file import Wake

__all__ = ["Experiment", "LimitMap", "LimitSettings", "Results", "Wake", "init", "reach",
           "record", "reproduce", "run", "solve_limit", "study"]


def init(arch: str = "auto", threads: int | None = None) -> str:
    """Start Taichi once for this process (optional: the first run does it) and return the
    arch used: "auto" takes CUDA, then a Vulkan GPU, then the CPU; or "cpu", "cuda",
    "vulkan". `threads`: CPU threads (results do not depend on it)."""
    from .backend import runtime

    return runtime.init(arch, threads=threads)


class Experiment(ExperimentConfig):
    """An experiment: the wake it names, the swimmer, the controller, the scenarios and the
    run settings (frozen; each section a dataclass of taichinav.config, every key as in the
    TOML files of docs/getting-started.md).

    Sections: ``wake`` (source default/analytic/file, dim), ``swimmer`` (dt and max_time in
    D/U, success_radius in D, integrator), ``controller`` (kind mppi/gradient/time_optimal/
    none, horizon in steps of dt, samples K, temperature, q, r, bounds eta in U, ...),
    ``scenarios`` (kind wake_crossing/list/reach_grid; starts and targets in D, phases),
    ``run`` (seed, batch_size, output).

    Build one with :meth:`default`, :meth:`from_toml` or :meth:`from_dict`, or change one
    with ``replace``: ``tn.Experiment().replace(controller={"samples": 64})``.
    """

    @classmethod
    def default(cls) -> Experiment:
        """The main job (``taichinav run`` without a config): the paper's controller, 60
        start/target pairs crossing the default 2D wake at 5 shedding phases."""
        return cls(name="default", run=RunConfig(output="results/default.h5")).validate()

    @classmethod
    def from_toml(cls, source: str | Path) -> Experiment:
        """From a TOML file (a path) or TOML text (a string with a newline or '='); unknown
        keys are refused (ConfigError)."""
        from . import config

        text = isinstance(source, str) and ("\n" in source or "=" in source)
        return cls._of(config.loads(source) if text else config.load(source))

    @classmethod
    def from_dict(cls, sections: dict) -> Experiment:
        """From nested dicts as TOML parses them: ``{"name": ..., "controller": {...}}``."""
        from . import config

        return cls._of(config.from_dict(sections))

    @classmethod
    def _of(cls, cfg: ExperimentConfig) -> Experiment:
        if isinstance(cfg, cls):
            return cfg
        return cls(**{f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)})


class Results(_results.Results):
    """The rows of a run (one per swimmer), as a results file holds them.

    Arrays (N swimmers, dim 2 or 3): start, target, final_position (N, dim) D; release_time
    (N,) D/U; group (N,) shedding phase; pair (N,) start/target pair; status (N,) 0 running,
    1 reached, 2 timed out, 3 left the field, 4 hit the body, 5 certified unreachable;
    nav_time (N,) D/U (inf where not reached); energy (N,) integral of |u|^2 dt; path_length
    (N,) D; trajectory, control (N, n_saved, dim) at `time` (n_saved,) D/U since release;
    t_star (N,) D/U or None; attrs (config TOML, wake path and hash, versions, seed, arch).
    `path`: the file.
    """

    path: Path | None = None

    @classmethod
    def open(cls, path: str | Path) -> Results:
        """Read a results file (ResultsFormatError, one sentence, if it is not one)."""
        res = cls._of(_results.read_results(path))
        res.path = Path(path)
        return res

    @classmethod
    def _of(cls, res: _results.Results) -> Results:
        if isinstance(res, cls):
            return res
        return cls(**{f.name: getattr(res, f.name) for f in dataclasses.fields(res)})

    def summary(self, title: str | None = None, limit_from: Results | None = None) -> str:
        """The table ``taichinav summary`` prints: success, N_T (D/U), energy and path
        length (D) per shedding phase with 95% intervals; against the time-optimal limit T*
        where this run, or `limit_from` (a run on the same scenarios), solved it."""
        from .analysis import metrics

        res = self if limit_from is None else metrics.with_limit_of(self, limit_from)
        return metrics.format_summary(res, title=str(self.path or "") if title is None
                                      else title)

    def stats(self) -> dict:
        """The numbers of :meth:`summary`: {"all": {...}, "groups": {phase: {...}}} with
        n, reached, success, nav_time_median (D/U), energy and their intervals."""
        from .analysis import metrics

        return metrics.summary(self)

    def to_xarray(self):
        """An xarray.Dataset with dimensions swimmer (N), time (n_saved) and axis ("x",
        "y"[, "z"]): every array above, the attributes of the file."""
        return _results.to_xarray(self)


def wake_convergence(wakes) -> dict:
    """How generated wakes of one flow at several resolutions converge: St, mean Cd, Cl rms,
    the spanwise wavelength and mode shares at each, the observed order and a Richardson
    estimate (taichinav.wake.convergence; its markdown() prints the table)."""
    from .wake.convergence import resolution_table

    return resolution_table(wakes)


def _wake_digest(wake: Wake) -> str:
    h = hashlib.sha256()
    for a in (*wake.axes, wake.t, wake.velocity, wake.solid, wake.wall_distance):
        if a is not None:
            a = np.ascontiguousarray(a)
            h.update(str((a.dtype, a.shape)).encode())
            h.update(a.tobytes())
    h.update(repr((wake.reynolds, wake.time_periodic, wake.period, wake.span_periodic,
                   wake.source)).encode())
    return h.hexdigest()[:16]


def _resolve(cfg: ExperimentConfig, wake, progress: bool):
    """(cfg, wake file or Wake) the run loop takes: the wake the experiment names (made and
    cached when needed), or the one given, saved first when only in memory (under
    data/wakes/memory_<digest>.h5: the same wake reuses the file, so runs resume)."""
    from .wake.resolve import wake_file

    if wake is None:
        return cfg, wake_file(cfg.wake, progress=progress)
    if isinstance(wake, Wake):
        if wake.path is None or not Path(wake.path).exists():
            from .paths import data_dir

            p = data_dir() / "wakes" / f"memory_{_wake_digest(wake)}.h5"
            if not p.exists():
                wake.save(p)
            wake.path = p
        path = Path(wake.path)
    else:
        path = wake = Path(wake)
    # the results record the wake run, not the one the experiment named
    return cfg.replace(wake={"source": "file", "path": str(path)}), wake


def run(experiment: Experiment | ExperimentConfig | str | Path, wake=None,
        out: str | Path | None = None, *, resume: bool = False, progress: bool = True,
        arch: str | None = None, threads: int | None = None, rerun: str | None = None,
        ray: str | None = None, workers: int | None = None, ship_wake: bool = False,
        ray_timeout: float | None = None,
        prune=None) -> Results:
    """Navigate the experiment's swimmers through a wake into a results file, batch by batch
    (written after each; a progress bar per batch on stderr).

    Parameters
    ----------
    experiment : an Experiment (or a TOML file's path)
    wake : a Wake, a wake file's path, or None: the wake the experiment's [wake] names (the
        default LBM wake is generated and cached on first use)
    out : the results file (default: the experiment's run.output)
    resume : finish an existing results file of the same experiment and wake (only its
        unfinished rows run; the file is the one an uninterrupted run writes); without it an
        existing file is refused
    arch, threads : where Taichi runs (see :func:`init`)
    rerun : log to Rerun while running: a .rrd path, or "spawn" a viewer
    ray, workers, ship_wake : run the batches on Ray workers ("local", "auto" or an
        address; docs/cluster.md); ray_timeout : seconds to wait for a cluster at an address
        (default $TAICHINAV_RAY_TIMEOUT, else 30)
    prune : (N,) bool, rows not to roll out (status 5)

    Returns the Results read back from `out`.
    """
    from .backend import runtime
    from .navigation.run_loop import RunError, run_experiment

    cfg = Experiment._of(experiment if isinstance(experiment, ExperimentConfig)
                         else Experiment.from_toml(experiment))
    out = Path(out or cfg.run.output)
    if out.exists() and not resume:  # before a recording is opened
        raise RunError(f"{out} already exists; pass --resume to finish it or choose --out")
    if rerun is not None and ray is not None:
        raise RunError("--rerun logs each step of a batch as it runs, which Ray workers do "
                       "not; run with --ray, then `taichinav view` the results file")
    logger = None
    if rerun is not None:
        from .rerun import LiveLogger

        logger = LiveLogger(cfg, target=rerun, results=out)
    try:
        pool = ray_pool(ray, workers, threads, arch, ship_wake, progress, ray_timeout)
        try:
            if pool is None:
                runtime.init(arch or "auto", threads=threads)
            cfg, resolved = _resolve(cfg, wake, progress)
            path = run_experiment(cfg, out, resume=resume, progress=progress, arch=arch,
                                  threads=threads, logger=logger, prune=prune, pool=pool,
                                  wake=resolved)
        finally:
            if pool is not None:
                pool.close()
    except BaseException:
        if logger is not None:
            logger.abort()
        raise
    if logger is not None:
        logger.close()
    return Results.open(path)


# Taichi fields are never freed before ti.reset: one device copy per (wake, dtype), of the
# last two wakes (held, so that an id is not reused)
_FIELDS: dict = {}


def solve_limit(wake: Wake, start=None, target=None, release=0.0, bounds=(0.9, 0.2, 0.5),
                max_time: float = 40.0, radius: float = 1.0 / 3.0,
                settings: LimitSettings | None = None, dtype: str = "auto",
                no_slip: bool = True, progress: bool = False) -> LimitMap:
    """The time-optimal limit T* of the swimmer x' = v(x, t) + u, |u_i| <= eta_i, in `wake`
    (a Hamilton-Jacobi solve on the field the swimmers sample, a level set or, in 2D from a
    start, the reached set's front: no controller beats it, up to its measured error).

    Parameters
    ----------
    wake : a Wake (its velocity loaded)
    start : (dim,) D: solve forward from it: T* of every target, or
    target : (dim,) D: solve backward to it: T* of every start
    release : wake time of release, D/U; with a target also (first, last): every departure
        time of that window at once (every settings.save_interval)
    bounds : eta per axis, U (the paper's 0.9, 0.2, 0.5; the first dim are used)
    max_time : how far the solve looks, D/U (T* beyond it is inf)
    radius : success radius, D (the paper's D/3)
    settings : LimitSettings: scheme, cfl, refine (accuracy and cost), error_check (the
        same solve at half the resolution: LimitMap.error), tolerance, certify (keep the
        forward solve so that LimitMap.certify(targets) can fly the optimal paths), forward;
        by default those of a config's [limit] section (config.LimitConfig): a 2D map from a
        start by front tracking at refine 3, the level set otherwise (refine 2 in 2D, 1 in 3D)
    dtype : the wake's storage on the device: "auto", "float32", "float16"
    no_slip : solve on the wake with its no-slip ghosts (Wake.no_slip), the field `run`
        flies its swimmers in by default ([wake] no_slip); False: the field as stored

    Returns a LimitMap: t_star (nx, ny[, nz]) D/U, or (n_release, nx, ny[, nz]) for a window
    to a target; error (measured, D/U); converged(); certify(targets); x, y[, z];
    at(points); to_xarray().
    """
    from .backend import runtime
    from .limit.api import solve
    from .navigation.field import to_device

    if runtime.current_arch() is None:
        runtime.init()
    key = (id(wake), dtype, bool(no_slip))
    if key not in _FIELDS:
        while len(_FIELDS) >= 2:
            _FIELDS.pop(next(iter(_FIELDS)))
        _FIELDS[key] = (wake, to_device(wake.no_slip() if no_slip else wake, dtype))
    if settings is None:
        mode = "from_start" if start is not None else "to_target"
        settings = ExperimentConfig().limit.settings(wake.dim, mode=mode, no_slip=no_slip)
    return solve(_FIELDS[key][1], start=start, target=target, release=release, bounds=bounds,
                 max_time=max_time, radius=radius, settings=settings, progress=progress)


def record(results: str | Path | Results, rrd: str | Path | None = None, *,
           spawn: bool = False, wake: str | Path | None = None, wake_frames: bool = True,
           arch: str | None = None, **options) -> dict:
    """A Rerun recording of a results file and its wake (``taichinav view``): a .rrd file
    (default: the results path with .rrd) or a spawned viewer. Its timeline is
    time_since_release in D/U. `wake`: the wake file if it moved; wake_frames=False: swimmers
    and plots only, no vorticity or Q frames. `options`: fields of
    taichinav.rerun.RecordingOptions (wake, wake_every and mesh_every in D/U, mesh_step,
    slice_z in D, max_swimmers, max_trails, trail_time in D/U). Returns what was written
    (path, bytes, frames)."""
    from .backend import runtime
    from .rerun import RecordingOptions, record_results

    runtime.init(arch or "auto")
    path = results.path if isinstance(results, Results) else results
    return record_results(path, rrd=rrd, spawn=spawn, wake_path=wake,
                          options=RecordingOptions(wake=wake_frames, **options))
