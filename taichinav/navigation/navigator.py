"""Kernels for one (wake, config) pair, and one batch of swimmers through them.

A Navigator holds the wake on the device, the swarm and its controller, compiled once and
reused over batches; `compute_batch` is the unit of work that one process (run_experiment) or
one Ray worker (taichinav.navigation.cluster) runs. Random numbers are keyed by (seed,
scenario row, step, sample): a batch's outcome does not depend on which batch, process or
machine ran it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import ExperimentConfig
from ..wake.file import Wake, file_sha256, read_wake
from . import scenarios as scen
from .field import to_device
from .results import Results


def _n_saved(cfg: ExperimentConfig) -> int:
    return cfg.swimmer.max_steps // cfg.swimmer.save_every + 2


# One process often runs many configs on one wake (a study's sweep): keep the wake, its hash
# and its device field, so a multi-GB 3D wake is read, hashed and uploaded once, not per run
# (Taichi fields are never freed before ti.reset).
# Two entries: a study alternating between its 2D and its 3D wake keeps both.
_WAKE_CACHE: dict = {}
_WAKE_CACHE_SIZE = 2


def load_wake_cached(path: Path, loaded: Wake | None = None,
                     no_slip: bool = False) -> tuple[Wake, str]:
    """(wake, sha256) of a wake file, cached per process while the file is unchanged.

    loaded : the Wake already read from `path` (the library's), kept instead of reading the
    file again when the cache has none (while it has one, the cached wake of the same file
    is returned: one copy on the device).
    no_slip : the wake with its no-slip ghosts inside the wall (Wake.no_slip; `[wake]
    no_slip`), cached apart from the file's own; the sha256 is the file's."""
    st = Path(path).stat()
    key = str(Path(path).resolve()) + ("#no_slip" if no_slip else "")
    hit = _WAKE_CACHE.get(key)
    if hit is None or hit["stamp"] != (st.st_mtime_ns, st.st_size):
        wake = loaded if loaded is not None and loaded.velocity.size else read_wake(path)
        if no_slip:
            wake = wake.no_slip()
        hit = {"stamp": (st.st_mtime_ns, st.st_size), "wake": wake,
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
_TIME_TO_GO_FIELDS: dict = {}  # the device copies of tau, one per (field, grid, slice count)


class Navigator:
    """Kernels for one (wake, config) pair, compiled once and reused over batches."""

    def __init__(self, cfg: ExperimentConfig, wake: Wake, batch_size: int | None = None,
                 window: tuple[float, float] | None = None):
        """window : (first, last) release time of the scenarios (the time to go is solved
        for departures from the first release to the last one plus max_time)."""
        from ..backend import runtime
        from ..kernels import swarm as ksw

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
        self.needs_time_to_go = needs_time_to_go(cfg)
        self.time_to_go = None
        self._loaded = None  # the key of the time to go on the device
        self.window = window
        if self.needs_time_to_go:
            from ..kernels.timetogo import TimeToGo
            from ..limit.hj import limit_for

            if window is None:
                raise ValueError("a controller on the time to go needs the release window")
            self.limit = limit_for(self.field, c.bounds[:self.dim],
                                   cfg.limit.settings(self.dim, maps=False))
            probe = self._solve_time_to_go(np.zeros(self.dim), dry=True)
            # tau lies on the limit's grid (finer than the wake's with [limit] refine); fields
            # are never freed: one per field, grid and size
            lim = self.limit
            key = (id(self.field), lim.shape, lim.spacing, probe)
            if key not in _TIME_TO_GO_FIELDS:
                _TIME_TO_GO_FIELDS[key] = TimeToGo(
                    self.dim, lim.shape, lim.origin, lim.spacing, probe,
                    span_periodic=self.field.span_periodic)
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
            from ..kernels.gradient_mpc import GradientMPC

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

    def t_star(self, start, release) -> np.ndarray:
        """The loaded time to go's T* (D/U, inf: out of reach) from starts released at
        `release`."""
        ttg = next(iter(_TIME_TO_GO_CACHE.values()))
        return ttg.at(np.asarray(start, float), np.asarray(release))

    def load_time_to_go(self, target, progress=False) -> float:
        """Solve and load the time to go to `target` for the next batches; its wall time.
        The last solve is kept per process: a sweep (horizons, weights) on one target and
        wake solves once."""
        c = self.cfg
        key = (id(self.field), tuple(np.round(np.asarray(target, float)[:self.dim], 6)),
               self.window, c.swimmer.max_time, c.swimmer.success_radius,
               tuple(c.controller.bounds[:self.dim]), self.limit.settings)
        ttg = _TIME_TO_GO_CACHE.get(key)
        if ttg is None:
            ttg = self._solve_time_to_go(target, progress=progress)
            _TIME_TO_GO_CACHE.clear()
            _TIME_TO_GO_CACHE[key] = ttg
        if self._loaded != key:  # batches of one target share the upload too
            self.time_to_go.load(ttg.tau, ttg.s[0], ttg.s[1] - ttg.s[0], ttg.cap)
            self._loaded = key
        return ttg.wall_seconds

    def run_batch(self, rows: np.ndarray, sc: scen.Scenarios | Results, progress=None,
                  on_step=None) -> dict:
        """Navigate scenario rows (at most batch_size) to the end; return their outcomes."""
        return self.run_rows(rows, sc.start[rows], sc.target[rows], sc.release_time[rows],
                             progress=progress, on_step=on_step)

    def run_rows(self, rows, starts, targets, releases, progress=None, on_step=None) -> dict:
        """Navigate the swimmers of scenario rows `rows` (their random streams) from `starts`
        released at `releases` to `targets`; return their outcomes."""
        sw = self.swarm
        m = len(rows)
        assert m <= self.batch
        start = np.zeros((self.batch, self.dim), np.float32)
        target = np.zeros((self.batch, self.dim), np.float32)
        release = np.zeros(self.batch, np.float32)
        ids = np.zeros(self.batch, np.int32)
        start[:m] = starts
        target[:m] = targets
        release[:m] = releases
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




def needs_time_to_go(cfg: ExperimentConfig) -> bool:
    """Whether a config's controller descends the time to go (one backward solve per target):
    the time-optimal feedback, or MPC with it as its terminal cost."""
    return cfg.controller.kind == "time_optimal" or cfg.controller.terminal == "time_to_go"


@dataclass
class Batch:
    """One unit of work: scenario rows and what their swimmers need (no reference to the
    whole scenario set, so that it travels to a worker in a few kB)."""

    rows: np.ndarray  # (m,) scenario rows (they key the random numbers)
    start: np.ndarray  # (m, dim) D
    target: np.ndarray  # (m, dim) D, one target per batch when a time to go is used
    release_time: np.ndarray  # (m,) D/U

    @classmethod
    def of(cls, rows, sc) -> Batch:
        rows = np.asarray(rows)
        return cls(rows=rows, start=np.asarray(sc.start[rows]),
                   target=np.asarray(sc.target[rows]),
                   release_time=np.asarray(sc.release_time[rows]))

    def __len__(self) -> int:
        return len(self.rows)


def plan_batches(sc, todo: np.ndarray, batch_size: int, by_target: bool) -> list[Batch]:
    """Rows `todo` in batches of at most batch_size; by_target: no batch mixes two targets
    (each target's time to go is solved once and shared by its batches, which come in a
    row)."""
    groups = [todo]
    if by_target:
        targets, which = np.unique(np.round(sc.target[todo], 6), axis=0, return_inverse=True)
        groups = [todo[which.ravel() == j] for j in range(len(targets))]
    return [Batch.of(g[k:k + batch_size], sc) for g in groups
            for k in range(0, len(g), batch_size)]


def compute_batch(nav: Navigator, batch: Batch, progress=None, on_step=None,
                  verbose=False) -> dict:
    """A batch's outcome: the arrays of Results rows, its T* where the run solves the time
    to go, and the plant steps its swimmers took. progress: a step bar; verbose: a bar for
    the backward solve too."""
    if nav.needs_time_to_go:
        nav.load_time_to_go(batch.target[0], progress=verbose)
    out = nav.run_rows(batch.rows, batch.start, batch.target, batch.release_time,
                       progress=progress, on_step=on_step)
    if nav.needs_time_to_go:  # the limit of these rows comes free with their time to go
        out["t_star"] = nav.t_star(batch.start, batch.release_time)
    out["swimmer_steps"] = active_steps(out, nav.cfg)
    return out
