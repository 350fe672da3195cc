"""``taichinav view``: a finished (or partial) results file and its wake as a recording."""

from __future__ import annotations

import os
import time
import uuid
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..navigation.results import RUNNING, STATUS_NAMES, Results
from ..paths import new_part, publish
from ..wake.file import Wake
from .blueprint import build_blueprint
from .geometry import (
    APPLICATION_ID,
    end_index,
    pad3,
    release_groups,
    selected_rows,
    strided,
    swimmer_radius,
)
from .wake import WakeFrames
from .writer import RecordingOptions, ViewError, Writer


def log_results(rec, res: Results, wake: Wake | None, options: RecordingOptions | None = None,
                blueprint: bool = True) -> dict:
    """Log a whole results file into an open RecordingStream; return counts for reporting."""
    opt = options or RecordingOptions()
    if wake is None:
        opt = replace(opt, wake=False)
    t0 = float(np.min(res.release_time)) if res.n else 0.0
    dt = plant_dt(res)
    w = Writer(rec, wake, res.dim, opt, t0=t0, dt=dt)
    frames = WakeFrames(w)
    releases, group_of = release_groups(res.release_time)
    radius = float(res.attrs.get("success_radius", 1.0 / 3.0))
    rows = selected_rows(res, opt.max_swimmers)
    trail_rows = rows[strided(len(rows), opt.max_trails)]
    finals = {RUNNING, *np.unique(res.status[rows]).tolist()}
    w.radius = swimmer_radius(len(rows))
    # the starts and targets of the trailing swimmers (all of them when they all trail)
    w.log_static(res.start[trail_rows] if len(rows) else res.start, res.target[trail_rows]
                 if len(rows) else res.target, radius, statuses=finals)
    if blueprint:
        z = (wake.bounds()[2] if wake is not None and wake.dim == 3 else
             (float(res.start[:, 2].min()), float(res.start[:, 2].max())) if res.dim == 3
             else (0.0, 0.0))
        rec.send_blueprint(build_blueprint(res.dim, len(releases), with_wake=opt.wake,
                                           region=w.region, z_range=z, tail=opt.trail_time,
                                           dt=dt))
    tt = res.time.astype(np.float64)
    n_points = 0
    t_hi = t0
    for k, r in enumerate(releases):
        g = rows[group_of[rows] == k]
        if len(g) == 0:
            continue
        traj = pad3(res.trajectory[g])  # (n, S, 3)
        end = end_index(res.trajectory[g])
        keep = end >= 0
        g, traj, end = g[keep], traj[keep], end[keep]
        if len(g) == 0:
            continue
        s_max = int(end.max()) + 1
        j = np.minimum(np.arange(s_max)[:, None], end[None, :])  # (S, n)
        pos = traj[np.arange(len(g))[None, :], j]  # (S, n, 3)
        status = np.where(np.arange(s_max)[:, None] < end[None, :], RUNNING,
                          res.status[g][None, :]).astype(np.uint8)
        times = r + tt[:s_max]
        w.send_group(k, times, pos, status, g, np.isin(g, trail_rows), extra={
            "release_wake_time": res.release_time[g].astype(np.float64),
            "nav_time": res.nav_time[g].astype(np.float64),
            "energy": res.energy[g].astype(np.float64),
            "final_status": res.status[g].astype(np.int64),
            "final_status_name": [STATUS_NAMES.get(int(s), str(s)) for s in res.status[g]]})
        n_points += pos.shape[0] * pos.shape[1]
        t_hi = max(t_hi, float(times[-1]))
    w.log_plots(res)
    if opt.wake and len(rows):
        frames.log_until(float(np.min(res.release_time[rows])), t_hi)
    return {"swimmers": len(rows), "trails": len(trail_rows), "groups": len(releases),
            "points": n_points, "wake_frames": len(frames.frames_logged),
            "mesh_frames": frames.mesh_frames, "mesh_step": frames.mesh_step,
            "mesh_megabytes": round(frames.mesh_bytes / 1e6, 2)}


def plant_dt(res: Results) -> float | None:
    """The plant step (swimmer.dt, D/U) of the config in a results file (None: unknown)."""
    import tomllib

    try:
        dt = tomllib.loads(res.attrs.get("config", "")).get("swimmer", {}).get("dt")
    except tomllib.TOMLDecodeError:
        return None
    return float(dt) if dt else None


def record_results(results_path: str | Path, rrd: str | Path | None = None, spawn: bool = False,
                   wake_path: str | Path | None = None,
                   options: RecordingOptions | None = None) -> dict:
    """Make a recording of a results file (and its wake) for the Rerun viewer.

    A reachability map's results file (scenarios of kind ``reach_grid``) becomes a map view
    (:func:`taichinav.rerun.reach.log_reach`): N_T per release phase, the time-optimal
    limit's classes when ``limit_<dim>d.h5`` lies beside it, and a subset of trajectories.

    Parameters
    ----------
    results_path : a results file (schema v1)
    rrd : write the recording to this .rrd file (default: next to the results, same stem)
    spawn : open a viewer (with rrd given as well, also write the file)
    wake_path : the wake file, when it is no longer where the results file says
    options : RecordingOptions (decimation, Q levels, slice height, ...)

    Returns
    -------
    dict: "rrd" (path or None), "seconds" (logging wall time), "bytes" (file size), and counts.
    """
    from ..navigation.results import read_results
    from .reach import is_reach, log_reach

    opt = options or RecordingOptions()
    res = read_results(results_path)
    reach = is_reach(res)
    wake = (_load_wake(res, str(results_path), wake_path and str(wake_path))
            if opt.wake and not reach else None)
    if rrd is None and not spawn:
        rrd = Path(results_path).with_suffix(".rrd")
    t0 = time.perf_counter()
    part = new_part(rrd) if rrd is not None else None  # never a half recording under rrd
    try:
        rec = open_stream(part, spawn)
        try:
            info = (log_reach(rec, res, results_path, opt) if reach
                    else log_results(rec, res, wake, opt))
        finally:
            if wake is not None and isinstance(wake.velocity, LazySnapshots):
                wake.velocity.close()
        flush(rec, spawn)
        if part is not None:
            publish(part, rrd)
    finally:
        if part is not None and os.path.exists(part):
            os.unlink(part)
    info["seconds"] = time.perf_counter() - t0
    info["rrd"] = str(rrd) if rrd is not None else None
    info["bytes"] = Path(rrd).stat().st_size if rrd is not None else 0
    return info


def open_stream(target: str | Path | None, spawn: bool, recording_id: str | None = None):
    import rerun as rr

    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or str(uuid.uuid4()))
    rr.set_log_time_enabled(False, recording=rec)  # our two timelines only
    if target is not None:
        Path(target).parent.mkdir(parents=True, exist_ok=True)
    if spawn and target is not None:
        rec.spawn(connect=False)  # start a viewer, then stream to it and to the file
        rec.set_sinks(rr.GrpcSink(), rr.FileSink(str(target)))
    elif spawn:
        rec.spawn()
    elif target is not None:
        rec.save(target)
    else:
        raise ViewError("say where the recording goes: an .rrd path or spawn=True")
    return rec


def flush(rec, spawned: bool) -> None:
    try:
        rec.flush()
    except RuntimeError as e:
        if not spawned:
            raise
        raise ViewError("could not reach the spawned Rerun viewer (no display here?); write a "
                        f"file with --rrd FILE and open it elsewhere ({e})") from None
    finally:
        rec.disconnect()


def _load_wake(res: Results, results_path: str, wake_path: str | None) -> Wake:
    from ..wake.file import read_wake

    p = wake_path or res.attrs.get("wake_path")
    if not p:
        raise ViewError(f"{results_path} records no wake_path; pass --wake FILE")
    if wake_path and not Path(p).exists():
        raise ViewError(f"the wake file {p} does not exist")
    if not wake_path and not Path(p).is_absolute() and not Path(p).exists():
        beside = Path(results_path).parent / p  # a relative path, from another directory
        if beside.exists():
            p = str(beside)
    if not Path(p).exists():
        raise ViewError(f"the wake file {p} recorded in {results_path} does not exist (moved or "
                        "deleted?); pass --wake FILE, or --no-wake")
    if wake_path and res.attrs.get("wake_sha256"):
        import sys

        from ..wake.file import file_sha256

        if file_sha256(p) != res.attrs["wake_sha256"]:
            print(f"taichinav: warning: {p} is not the wake {results_path} was run with "
                  "(SHA-256 differs); drawing it anyway", file=sys.stderr)
    wake = read_wake(p, load_velocity=False)  # header only: snapshots are read when drawn
    if wake.dim != res.dim:
        raise ViewError(f"the wake {p} is {wake.dim}D but {results_path} is {res.dim}D")
    wake.velocity = LazySnapshots(p, wake.velocity.shape, wake.velocity.dtype)
    return wake


class LazySnapshots:
    """A wake file's velocity dataset read one snapshot at a time (multi-GB wakes are never
    loaded whole): ``snapshots[i]`` is the (nx, ny[, nz], dim) array of snapshot i."""

    def __init__(self, path, shape, dtype):
        self.path = str(path)
        self.shape = tuple(shape)
        self.dtype = np.dtype(dtype)
        self.ndim = len(self.shape)
        self._file = None

    def __getitem__(self, index):
        import h5py

        if not isinstance(index, (int, np.integer)):
            raise TypeError("LazySnapshots reads one snapshot at a time: snapshots[i]")
        if self._file is None:
            self._file = h5py.File(self.path, "r")
        out = np.asarray(self._file["velocity"][int(index)], dtype=np.float32)
        if not np.all(np.isfinite(out)):
            from ..wake.file import WakeFormatError

            raise WakeFormatError(f"{self.path}: dataset 'velocity' contains NaN or Inf "
                                  f"(snapshot {index})")
        return out

    def __len__(self):
        return self.shape[0]

    def close(self):
        if self._file is not None:
            self._file.close()
            self._file = None
