"""``taichinav run CONFIG --rerun [FILE.rrd]``: a recording logged while the run goes."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from ..navigation.results import RUNNING, Results
from ..paths import new_part, publish
from .blueprint import build_blueprint
from .geometry import end_index, group_name, release_groups, strided, swimmer_radius
from .record import flush, open_stream
from .wake import WakeFrames
from .writer import RecordingOptions, ViewError, Writer

#: Live logging decimation: Q meshes every 1 D/U with marching-cubes step 2.
LIVE_OPTIONS = RecordingOptions(mesh_every=1.0, mesh_step=2)


class LiveLogger:
    """Logs a run while it goes (``taichinav run CONFIG --rerun [FILE.rrd]``).

    The run loop calls ``hook = logger.step_hook(nav, rows)`` before each batch (the hook is
    called with the 1-based step number after every control step), ``logger.batch_done(res,
    rows)`` after it, and :meth:`close` at the end. Swimmers and their trail segments are
    logged every ``every`` steps (default: the results' trajectory cadence,
    swimmer.save_every) from a device-to-host copy of the positions and statuses of the
    batch; the wake (vorticity and Q iso-surfaces, independent of the swimmers) and the plots
    are logged after the last batch, so that the run itself is not slowed down by them.
    Batches past ``options.max_swimmers`` drawn swimmers are not drawn; of the drawn ones,
    every scenario row that :func:`.geometry.strided` picks out of ``options.max_trails``
    leaves a trail. A reachability config (scenarios of kind ``reach_grid``) gets its map
    view (:mod:`.reach`) after the last batch, with the time-optimal limit's classes when its
    file lies beside the results (``taichinav reach`` writes it before the MPC run).

    Parameters
    ----------
    cfg : ExperimentConfig
    target : "spawn" (open a viewer) or a path to an .rrd file
    options : RecordingOptions (default LIVE_OPTIONS: coarser Q meshes than ``view``, so the
        wake costs a few percent of a run; ``taichinav view`` remakes a finer recording)
    every : int, plant steps between logged swimmer positions
    results : the results file the run writes (default cfg.run.output): a reachability map
        gets the time-optimal limit's classes when ``limit_<dim>d.h5`` lies beside it
    """

    def __init__(self, cfg, target: str = "spawn", options: RecordingOptions | None = None,
                 every: int | None = None, results=None):
        self.cfg = cfg
        self.results_path = Path(results or cfg.run.output)
        self.opt = options or LIVE_OPTIONS
        self.every = int(every or cfg.swimmer.save_every)
        spawn = target == "spawn"
        self.path = None if spawn else Path(target)
        # the recording grows in a part file, renamed onto path by close(): an interrupted or
        # failed run leaves no half recording, and never clobbers an earlier one
        self._part = new_part(self.path) if self.path is not None else None
        self.rec = open_stream(self._part, spawn)
        self.writer: Writer | None = None
        self.frames: WakeFrames | None = None
        self.releases = None
        self.group_of = None
        self.res: Results | None = None
        self._plots_logged = False
        self._batches = 0
        self._drawn = 0
        self._names: list[str] = []
        self.seconds = 0.0  # wall time spent logging, in all
        self.seconds_after = 0.0  # of which after the last batch (plots, wake)

    def _setup(self, nav):
        from ..navigation import scenarios as scen

        wake = nav.wake
        sc = scen.build(self.cfg.scenarios, wake)
        self.releases, self.group_of = release_groups(sc.release_time)
        self.starts = sc.start
        n = len(sc.start)
        self.trail = np.zeros(n, bool)
        self.trail[strided(n, self.opt.max_trails)] = True
        self.writer = Writer(self.rec, wake, wake.dim, self.opt,
                             t0=float(np.min(sc.release_time)) if n else 0.0,
                             dt=float(self.cfg.swimmer.dt))
        self.frames = WakeFrames(self.writer)
        self.writer.radius = swimmer_radius(min(n, self.opt.max_swimmers))
        self.writer.log_static(sc.start[self.trail], sc.target[self.trail],
                               self.cfg.swimmer.success_radius)
        self.z_range = wake.bounds()[2] if wake.dim == 3 else (0.0, 0.0)

    def step_hook(self, nav, rows):
        t0 = time.perf_counter()
        if self.writer is None:
            self._setup(nav)
        rows = np.asarray(rows)
        m = len(rows)
        if self._drawn + m > self.opt.max_swimmers:
            return None  # enough swimmers drawn; the plots at the end still use every row
        self._drawn += m
        sw = nav.swarm
        dt = float(self.cfg.swimmer.dt)
        groups = self.group_of[rows]
        # later batches get entities of their own (the same times as the first batch)
        suffix = f"_batch{self._batches}" if self._batches else ""
        self._batches += 1
        members = [(group_name(k) + suffix, k, np.flatnonzero(groups == k))
                   for k in np.unique(groups)]
        self._names += [name for name, _, _ in members]
        self.rec.send_blueprint(build_blueprint(
            nav.wake.dim, self._names, with_wake=self.opt.wake, region=self.writer.region,
            z_range=self.z_range, tail=self.opt.trail_time, dt=self.writer.dt))
        for name, _, idx in members:
            self.writer.log_step_static(name, rows[idx])
        # the batch is not loaded on the device yet: step 0 is the scenarios' starts
        start = np.array(self.starts[rows], np.float32)
        w = nav.wake
        if w.span is not None:
            start[:, 2] = (start[:, 2] - w.z[0]) % w.span + w.z[0]
        trail = self.trail[rows]
        state = {"prev": start, "prev_status": np.zeros(m, np.uint8)}
        for name, k, idx in members:
            self.writer.log_step(name, float(self.releases[k]), start[idx],
                                 state["prev_status"][idx], None, None)
        self.seconds += time.perf_counter() - t0

        def hook(step: int):
            if step % self.every:
                return
            t1 = time.perf_counter()
            pos = sw.position.to_numpy()[:m]
            status = sw.status.to_numpy()[:m].astype(np.uint8)
            # a swimmer moved if it was still navigating at the previous logged step
            moved = state["prev_status"] == RUNNING
            for name, k, idx in members:
                self.writer.log_step(name, float(self.releases[k]) + step * dt, pos[idx],
                                     status[idx], state["prev"][idx], moved[idx], trail[idx])
            state["prev"], state["prev_status"] = pos, status
            self.seconds += time.perf_counter() - t1

        return hook

    def batch_done(self, res: Results, rows):
        self.res = res
        if len(res.pending()) == 0:
            self._finish()

    def _finish(self):
        if self._plots_logged or self.res is None or self.writer is None:
            return
        t0 = time.perf_counter()
        self._plots_logged = True
        res = self.res
        self.writer.log_plots(res)
        if self.opt.wake:
            done = np.flatnonzero(res.status != RUNNING)
            if len(done):
                end = end_index(res.trajectory[done])
                t_hi = float(np.max(res.release_time[done] + res.time[np.maximum(end, 0)]))
                self.frames.log_until(float(np.min(res.release_time[done])), t_hi)
        if self.cfg.scenarios.kind == "reach_grid":
            from .reach import log_reach

            log_reach(self.rec, res, self.results_path, self.opt, cfg=self.cfg)
        self.seconds_after = time.perf_counter() - t0
        self.seconds += self.seconds_after

    def close(self):
        """Log what is left (plots, wake), flush and close the sink.

        A spawned viewer that cannot be reached is reported on stderr, not raised: the
        results file is complete by now.
        """
        import sys

        if self.writer is None:
            # no batch ran (the file was already complete): keep any earlier recording
            self.abort()
            print("taichinav: note: nothing was left to run, so no recording was made; "
                  "`taichinav view RESULTS` records a finished file", file=sys.stderr)
            return
        self._finish()
        try:
            flush(self.rec, self.path is None)
        except ViewError as e:
            print(f"taichinav: warning: {e}", file=sys.stderr)
        if self._part is not None:
            publish(self._part, self.path)
            self._part = None

    def abort(self):
        """Drop the recording of a run that failed (its part file), keeping any old one."""
        try:
            self.rec.disconnect()
        finally:
            if self._part is not None and os.path.exists(self._part):
                os.unlink(self._part)
            self._part = None
