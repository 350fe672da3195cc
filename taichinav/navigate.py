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

from . import scenarios as scen
from .config import ExperimentConfig
from .field import time_window, to_device
from .paths import data_dir
from .provenance import code_version
from .results import CERTIFIED_UNREACHABLE, RUNNING, Results, read_results, write_results
from .wakefile import Wake, file_sha256, read_wake, write_wake


class RunError(RuntimeError):
    """A run cannot proceed (one sentence: what and why)."""


def resolve_wake(cfg: ExperimentConfig, progress: bool = True) -> Path:
    """The wake file a config names, generating or writing it (cached) when needed."""
    w = cfg.wake
    if w.source == "file":
        # "{dim}" in the path lets one study config name its 2D and its 3D wake
        p = Path(w.path.replace("{dim}", str(w.dim)))
        if not p.exists():
            raise RunError(f"wake file {p} does not exist")
        return p
    if w.source == "analytic":
        from . import analytic

        name = w.analytic
        if w.dim == 3 and name == "karman":
            name = "karman3d"
        p = data_dir() / "wakes" / f"analytic_{name}.h5"
        if not p.exists():
            wake = analytic.build(name)
            write_wake(p, wake)
        return p
    # the project's own default wake
    from . import defaults

    return defaults.default_wake(w.dim, w.reynolds, progress=progress)


def _n_saved(cfg: ExperimentConfig) -> int:
    return cfg.swimmer.max_steps // cfg.swimmer.save_every + 2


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


# One process often runs many configs on one wake (a study's sweep): keep the wake, its hash
# and its device field, so a multi-GB 3D wake is read, hashed and uploaded once, not per run
# (Taichi fields are never freed before ti.reset).
# Two entries: a study alternating between its 2D and its 3D wake keeps both.
_WAKE_CACHE: dict = {}
_WAKE_CACHE_SIZE = 2


def load_wake_cached(path: Path) -> tuple[Wake, str]:
    """(wake, sha256) of a wake file, cached per process while the file is unchanged."""
    st = Path(path).stat()
    key = str(Path(path).resolve())
    hit = _WAKE_CACHE.get(key)
    if hit is None or hit["stamp"] != (st.st_mtime_ns, st.st_size):
        hit = {"stamp": (st.st_mtime_ns, st.st_size), "wake": read_wake(path),
               "sha": file_sha256(path), "fields": {}}
        _WAKE_CACHE.pop(key, None)
        while len(_WAKE_CACHE) >= _WAKE_CACHE_SIZE:  # bounded memory: drop the oldest wake
            _WAKE_CACHE.pop(next(iter(_WAKE_CACHE)))
        _WAKE_CACHE[key] = hit
    return hit["wake"], hit["sha"]


def _device_field(wake: Wake, dtype: str):
    for hit in _WAKE_CACHE.values():
        if hit["wake"] is wake:
            if dtype not in hit["fields"]:
                hit["fields"][dtype] = to_device(wake, dtype)
            return hit["fields"][dtype]
    return to_device(wake, dtype)


_TIME_TO_GO_CACHE: dict = {}  # the last backward solve (one target's tau, tens of MB)
_TIME_TO_GO_FIELDS: dict = {}  # the device copies of tau, one per (field, slice count)


class Navigator:
    """Kernels for one (wake, config) pair, compiled once and reused over batches."""

    def __init__(self, cfg: ExperimentConfig, wake: Wake, batch_size: int | None = None,
                 window: tuple[float, float] | None = None):
        """window : (first, last) release time of the scenarios (the time to go is solved
        for departures from the first release to the last one plus max_time)."""
        from . import runtime
        from .kernels import swarm as ksw

        runtime.require_init()
        self.cfg = cfg
        self.wake = wake
        self.dim = wake.dim
        c = cfg.controller
        kind = {"mppi": ksw.CONTROLLER_MPPI, "none": ksw.CONTROLLER_NONE,
                "gradient": ksw.CONTROLLER_EXTERNAL,
                "time_optimal": ksw.CONTROLLER_TIME_OPTIMAL}[c.kind]
        self.batch = int(batch_size or cfg.run.batch_size)
        self.field = _device_field(wake, cfg.wake.dtype)
        # the time-optimal controller and MPPI's terminal cost descend the time to go to
        # each batch's target (one backward HJ solve per target, load_time_to_go)
        self.needs_time_to_go = c.kind == "time_optimal" or c.terminal == "time_to_go"
        self.time_to_go = None
        self.window = window
        if self.needs_time_to_go:
            from .hj import limit_for
            from .kernels.timetogo import TimeToGo

            if window is None:
                raise ValueError("a controller on the time to go needs the release window")
            self.limit = limit_for(self.field, c.bounds[:self.dim])
            probe = self._solve_time_to_go(np.zeros(self.dim), dry=True)
            key = (id(self.field), probe)  # fields are never freed: one per field and size
            if key not in _TIME_TO_GO_FIELDS:
                _TIME_TO_GO_FIELDS[key] = TimeToGo(
                    self.dim, self.field.grid_shape, self.field.origin, self.field.spacing,
                    probe, span_periodic=self.field.span_periodic)
            self.time_to_go = _TIME_TO_GO_FIELDS[key]
        self.swarm = ksw.Swarm(self.field, self.batch, horizon=c.horizon, samples=c.samples,
                               dt=cfg.swimmer.dt, integrator=cfg.swimmer.integrator,
                               rollout_integrator=c.rollout_integrator, controller=kind,
                               save_every=cfg.swimmer.save_every, n_saved=_n_saved(cfg),
                               forecast=c.forecast, time_to_go=self.time_to_go,
                               terminal=c.terminal == "time_to_go")
        d = self.dim
        bounds = np.asarray(c.bounds[:d], np.float64)
        self.swarm.set_params(c.q[:d], c.r[:d], bounds, c.noise_scale * bounds, c.temperature,
                              cfg.swimmer.success_radius, c.penalty, c.noise_correlation,
                              c.terminal_weight)
        self.gradient = None
        if c.kind == "gradient":
            from .kernels.gradient_mpc import GradientMPC

            self.gradient = GradientMPC(self.swarm, iterations=c.iterations)

    def _solve_time_to_go(self, target, dry=False, progress=False):
        """The backward solve to `target` over the window (dry: only its slice count)."""
        lo, hi = self.window
        t_max = self.cfg.swimmer.max_time
        ds = self.limit.settings.save_interval
        if dry:
            n_total = int(np.ceil((hi + t_max - lo) / ds - 1e-9)) + 1
            return n_total
        return self.limit.to_target(np.asarray(target, float)[:self.dim], lo, hi, t_max,
                                    self.cfg.swimmer.success_radius, keep_until=hi + t_max,
                                    progress=progress)

    def t_star(self, rows, sc) -> np.ndarray:
        """The loaded time to go's T* (D/U, inf: out of reach) of scenario rows."""
        ttg = next(iter(_TIME_TO_GO_CACHE.values()))
        return ttg.at(np.asarray(sc.start[rows], float), np.asarray(sc.release_time[rows]))

    def load_time_to_go(self, target, progress=False) -> float:
        """Solve and load the time to go to `target` for the next batches; its wall time.
        The last solve is kept per process: a sweep (horizons, weights) on one target and
        wake solves once."""
        c = self.cfg
        key = (id(self.field), tuple(np.round(np.asarray(target, float)[:self.dim], 6)),
               self.window, c.swimmer.max_time, c.swimmer.success_radius,
               tuple(c.controller.bounds[:self.dim]))
        ttg = _TIME_TO_GO_CACHE.get(key)
        if ttg is None:
            ttg = self._solve_time_to_go(target, progress=progress)
            _TIME_TO_GO_CACHE.clear()
            _TIME_TO_GO_CACHE[key] = ttg
        self.time_to_go.load(ttg.tau, ttg.s[0], ttg.s[1] - ttg.s[0], ttg.cap)
        return ttg.wall_seconds

    def run_batch(self, rows: np.ndarray, sc: scen.Scenarios | Results, progress=None,
                  on_step=None) -> dict:
        """Navigate scenario rows (at most batch_size) to the end; return their outcomes."""
        sw = self.swarm
        m = len(rows)
        assert m <= self.batch
        start = np.zeros((self.batch, self.dim), np.float32)
        target = np.zeros((self.batch, self.dim), np.float32)
        release = np.zeros(self.batch, np.float32)
        ids = np.zeros(self.batch, np.int32)
        start[:m] = sc.start[rows]
        target[:m] = sc.target[rows]
        release[:m] = sc.release_time[rows]
        ids[:m] = rows
        sw.reset(start, target, release, ids, m)
        sw.check_start()
        if self.gradient is not None:
            self.gradient.reset()
        max_steps = self.cfg.swimmer.max_steps
        seed = int(self.cfg.run.seed) & 0xFFFFFFFF
        check_every = 10
        if self.cfg.controller.kind == "none":
            return self._drift_batch(m, max_steps, progress, on_step)
        for step in range(max_steps):
            if self.gradient is not None:
                self.gradient.optimize(step)
                self.gradient.publish_and_shift()
            sw.control_step(step, max_steps, seed)
            if on_step is not None:
                on_step(step + 1)
            if progress is not None:
                progress.update(1)
            if (step + 1) % check_every == 0 or step + 1 == max_steps:
                active = sw.count_active()
                if progress is not None:
                    progress.set_postfix(active=active, refresh=False)
                if active == 0:
                    if progress is not None:
                        progress.update(max_steps - step - 1)
                    break
        return self._outcome(m)

    def _drift_batch(self, m, max_steps, progress, on_step, chunk=10):
        """Passive drifters: many steps per launch."""
        sw = self.swarm
        step = 0
        while step < max_steps:
            n = min(chunk, max_steps - step)
            sw.drift(step, n, max_steps)
            step += n
            if on_step is not None:
                on_step(step)
            if progress is not None:
                progress.update(n)
            if sw.count_active() == 0:
                if progress is not None:
                    progress.update(max_steps - step)
                break
        return self._outcome(m)

    def _outcome(self, m) -> dict:
        sw = self.swarm
        sw.timeout_rest()
        out = {
            "status": sw.status.to_numpy()[:m].astype(np.uint8),
            "nav_time": sw.nav_time.to_numpy()[:m].astype(np.float64),
            "energy": sw.energy.to_numpy()[:m].astype(np.float64),
            "path_length": sw.path_length.to_numpy()[:m].astype(np.float64),
            "end_time": sw.end_step.to_numpy()[:m].astype(np.float64) * self.cfg.swimmer.dt,
            "final_position": sw.position.to_numpy()[:m],
            "trajectory": sw.trajectory.to_numpy()[:m],
            "control": sw.control.to_numpy()[:m],
        }
        return out


def active_steps(outcome: dict, cfg: ExperimentConfig) -> int:
    """Plant steps the swimmers of a batch took (for swimmer-steps/s reports)."""
    return int(np.round(np.nansum(outcome["end_time"]) / cfg.swimmer.dt))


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
    from .config import ConfigError, loads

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
                   prune: np.ndarray | None = None) -> Path:
    """Run a whole experiment into a results file; return its path.

    With resume=True an existing results file of the same config is completed (only rows
    still at status 0 are computed); without it an existing file is refused.
    prune : (N,) bool, rows the time-optimal limit certifies unreachable: they get status 5
    and are never rolled out. Without it (--no-prune) a resumed file's status-5 rows run.
    """
    from tqdm import tqdm

    from . import runtime

    out = Path(output or cfg.run.output)
    if out.exists() and not resume:
        raise RunError(f"{out} already exists; pass --resume to finish it or choose --out")
    arch_used = runtime.init(arch or "auto", threads=threads)
    wake_path = resolve_wake(cfg, progress=progress)
    wake, wake_sha = load_wake_cached(wake_path)
    if wake.dim != cfg.wake.dim:
        if cfg.wake.source == "file" and "{dim}" not in cfg.wake.path:
            # one named file fixes the dimension: record the true one in the results
            cfg = cfg.replace(wake={"dim": wake.dim})
        else:
            raise RunError(f"wake {wake_path} is {wake.dim}D but the config asks for "
                           f"{cfg.wake.dim}D")
    sc = scen.build(cfg.scenarios, wake)
    check_time_window(wake, sc, cfg, str(wake_path))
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
    nav = Navigator(cfg, wake, batch_size=min(int(cfg.run.batch_size), len(todo)),
                    window=window)
    batches = []  # (target to load the time to go of, or None; rows)
    if nav.needs_time_to_go:  # the batches of one target share its time to go
        targets, which = np.unique(np.round(res.target[todo], 6), axis=0, return_inverse=True)
        for j, tgt in enumerate(targets):
            rows_t = todo[which.ravel() == j]
            batches += [(tgt if k == 0 else None, rows_t[k:k + nav.batch])
                        for k in range(0, len(rows_t), nav.batch)]
    else:
        batches = [(None, todo[k:k + nav.batch]) for k in range(0, len(todo), nav.batch)]
    n_batches = len(batches)
    t_start = time.perf_counter()
    for b, (tgt, rows) in enumerate(batches):
        if tgt is not None:
            nav.load_time_to_go(tgt, progress=progress)
        if nav.needs_time_to_go:  # the limit of these rows comes free with their time to go
            if res.t_star is None:
                res.t_star = np.full(res.n, np.nan)
            res.t_star[rows] = nav.t_star(rows, res)
        desc = f"{cfg.name} batch {b + 1}/{n_batches} ({len(rows)} swimmers)"
        bar = tqdm(total=cfg.swimmer.max_steps, desc=desc, unit="step", disable=not progress,
                   file=sys.stderr, dynamic_ncols=True, leave=True)
        hook = logger.step_hook(nav, rows) if logger is not None else None
        outcome = nav.run_batch(rows, res, progress=bar, on_step=hook)
        bar.close()
        for k, v in outcome.items():
            getattr(res, k)[rows] = v
        res.attrs["swimmer_steps"] = int(res.attrs.get("swimmer_steps", 0)) + active_steps(
            outcome, cfg)
        res.attrs["wall_seconds"] = float(res.attrs.get("wall_seconds", 0.0)
                                          + time.perf_counter() - t_start)
        t_start = time.perf_counter()
        write_results(out, res)
        if logger is not None:
            logger.batch_done(res, rows)
    return out
