"""Solving the time-optimal limit of a reachability config's rows: one backward solve to the
shared target (``to_target``) or one forward solve per release from the shared start
(``from_start``: the front in 2D by default, else the level set), the error check's second
solve at half the resolution, and a flown certificate per reached row. The result is a
:class:`taichinav.limit.tstar.LimitResult`; :func:`identity` says what it depends on, so a
stored one is reused only while that is unchanged."""

from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np

from ..provenance import code_version
from .hj import limit_for
from .settings import (
    SOLVER_REVISION,
    LimitSettings,
    companion,
    error_margin,
    t_star_error,
    wall_companion,
    wall_offsets,
)
from .tstar import LimitError, LimitResult


def identity(cfg, wake_sha: str, settings: LimitSettings) -> str:
    """What the limit of a config depends on (a stored limit with another one is recomputed)."""
    sc = cfg.scenarios
    return json.dumps({
        "wake_sha256": wake_sha, "mode": sc.mode, "anchor": list(map(float, sc.anchor)),
        "grid_shape": list(map(int, sc.grid_shape)), "grid_x": list(map(float, sc.grid_x)),
        "grid_y": list(map(float, sc.grid_y)), "phases": int(sc.phases),
        "release_offset": float(sc.release_offset), "bounds": list(map(float,
                                                                       cfg.controller.bounds)),
        "max_time": float(cfg.swimmer.max_time),
        "success_radius": float(cfg.swimmer.success_radius), "settings": asdict(settings),
        "solver_revision": SOLVER_REVISION,
        # maps to a target carry the feedback's certificates (certificates_feedback): a
        # stored one without them is solved again, a map from a start is not
        **({"certificates": "feedback"} if sc.mode == "to_target" and settings.certify
           else {}),
        **({"no_slip": True} if cfg.wake.no_slip else {}),  # another field near the wall
    }, sort_keys=True)


def compute(cfg, sc, field, wake, wake_sha: str, settings: LimitSettings | None = None,
            progress: bool = True) -> LimitResult:
    """T* of every row of reach_grid scenarios `sc` (one anchor) in the wake on `field`, its
    measured error (a second solve at half the resolution) and a certificate per reached row
    (from a start the optimal path backtracked, to a target the time-optimal feedback; both
    flown through the plant)."""
    from .certificates import certify
    from .certificates_feedback import certify_to_target

    settings = settings or LimitSettings()
    mode = cfg.scenarios.mode
    dim = wake.dim
    bounds = tuple(cfg.controller.bounds[:dim])
    margin = error_margin(wake.spacing, bounds, float(cfg.swimmer.max_time))
    max_time = float(cfg.swimmer.max_time)
    radius = float(cfg.swimmer.success_radius)
    rel = np.asarray(sc.release_time, float)
    horizon = max_time + margin
    if not (wake.time_periodic or len(wake.t) == 1):
        # a swimmer cannot outlive the record (it leaves the field there): neither can a path
        horizon = min(horizon, float(wake.t[-1]) - rel.max())
    solves = [settings] + ([companion(settings)] if settings.error_check else [])
    results, seconds = [], 0.0
    cert = []  # (rows, Certificates) per release
    front = mode == "from_start" and dim == 2 and settings.forward == "front"
    for k, st in enumerate(solves):
        t_star = np.full(sc.n, np.inf)
        if front:
            seconds += _front_solves(cfg, sc, field, st, bounds, radius, horizon, t_star,
                                     cert if (st.certify and k == 0) else None, progress)
            results.append(np.where(t_star <= horizon, t_star, np.inf))
            continue
        lim = limit_for(field, bounds, st)
        if mode == "to_target":
            target = np.asarray(sc.target[0], float)
            if not np.allclose(sc.target, target):
                raise LimitError("a to_target limit needs every row to share one target")
            keep = st.certify and k == 0  # the feedback flies on tau all along its flights
            ttg = lim.to_target(target, rel.min(), rel.max(), horizon, radius,
                                keep_until=rel.max() + horizon if keep else None,
                                progress=progress)
            starts = np.asarray(sc.start, float)
            t_star = ttg.at(starts, rel)
            seconds += ttg.wall_seconds
            if keep:
                within = np.where(t_star <= horizon, t_star, np.inf)
                cert.append((np.arange(sc.n), certify_to_target(
                    ttg, field, starts, rel, bounds, radius, horizon, float(cfg.swimmer.dt),
                    cfg.swimmer.integrator, t_star=within, progress=progress)))
            del ttg
        else:
            start = np.asarray(sc.start[0], float)
            if not np.allclose(sc.start, start):
                raise LimitError("a from_start limit needs every row to share one start")
            keep = st.certify and k == 0
            dt = float(cfg.swimmer.dt)
            for r in np.unique(rel):
                rows = np.flatnonzero(rel == r)
                am = lim.from_start(start, float(r), horizon, radius, progress=progress,
                                    history_interval=dt if keep else None)
                targets = np.asarray(sc.target, float)[rows]
                t_star[rows] = am.at(targets)
                seconds += am.wall_seconds
                if keep:
                    within = np.where(t_star[rows] <= horizon, t_star[rows], np.inf)
                    c = certify(am, field, targets, bounds, radius, dt,
                                cfg.swimmer.integrator, t_star=within)
                    cert.append((rows, c))
                    am.history = None
        results.append(np.where(t_star <= horizon, t_star, np.inf))
    t_star = results[0]
    err = (t_star_error(results[0], results[1], max_time) if len(results) > 1 else None)
    walled = front and settings.error_check and settings.wall_check and field.has_body
    if walled:  # the same front with the body a little larger and smaller
        for offset in wall_offsets(field):
            t_wall = np.full(sc.n, np.inf)
            seconds += _front_solves(cfg, sc, field, wall_companion(settings), bounds,
                                     radius, horizon, t_wall, None, progress,
                                     wall_offset=offset)
            gap = t_star_error(t_star, np.where(t_wall <= horizon, t_wall, np.inf), max_time)
            err = np.maximum(err, gap)
    out = LimitResult(
        t_star=t_star, group=np.asarray(sc.group, np.int32), mode=mode,
        anchor=np.asarray(cfg.scenarios.anchor, float), max_time=max_time, margin=margin,
        solve_horizon=horizon, identity=identity(cfg, wake_sha, settings),
        attrs={"wall_seconds": seconds, "scheme": settings.scheme, "cfl": settings.cfl,
               "forward": "front" if front else "level_set",
               "refine": float(settings.refine), "tolerance": float(settings.tolerance),
               "error_check": bool(settings.error_check), "wall_check": bool(walled),
               "bounds": list(bounds), "success_radius": radius,
               "taichinav_version": code_version(), "wake_sha256": wake_sha,
               "grid_spacing": list(wake.spacing),
               "hj_spacing": [h / float(settings.refine) for h in wake.spacing]},
        t_star_error=err)
    if cert:
        n_max = max(c.controls.shape[1] for _, c in cert)
        out.certificate_time = np.full(sc.n, np.inf)
        out.certificate_controls = np.zeros((sc.n, n_max, dim), np.float32)
        out.certificate_steps = np.zeros(sc.n, np.int32)
        for rows, c in cert:
            out.certificate_time[rows] = c.nav_time
            out.certificate_controls[rows, : c.controls.shape[1]] = c.controls
            out.certificate_steps[rows] = c.n_steps
        out.attrs["certificate_dt"] = float(cfg.swimmer.dt)
        out.attrs["certificate_integrator"] = str(cfg.swimmer.integrator)
        out.take_certificates()  # T* never later than a flown arrival
    return out


def _front_solves(cfg, sc, field, st, bounds, radius, horizon, t_star, cert, progress,
                  wall_offset: float = 0.0):
    """A from_start map by front tracking (taichinav.limit.front), one solve per release,
    into t_star, the front's wall at wall distance `wall_offset`; with `cert` a list,
    each release's certificates are appended to it. Returns the solves' wall time (s)."""
    from .certificates import certify_front
    from .front import front_solver

    fs = front_solver(field, bounds, st, radius, wall_offset)
    start = np.asarray(sc.start[0], float)
    if not np.allclose(sc.start, start):
        raise LimitError("a from_start limit needs every row to share one start")
    rel = np.asarray(sc.release_time, float)
    radii = (radius, 0.7 * radius, 0.4 * radius) if cert is not None else (radius,)
    wall = 0.0
    for r in np.unique(rel):
        rows = np.flatnonzero(rel == r)
        targets = np.asarray(sc.target, float)[rows]
        fa = fs.from_start(start, float(r), horizon, targets, radii, progress=progress,
                           keep_every=float(cfg.swimmer.dt) if cert is not None else None)
        t_star[rows] = fa.t_star[0]
        wall += fa.wall_seconds
        if cert is not None:
            within = np.where(fa.t_star[0] <= horizon, fa.t_star[0], np.inf)
            cert.append((rows, certify_front(fs, fa, field, targets, bounds, radius,
                                             float(cfg.swimmer.dt), cfg.swimmer.integrator,
                                             t_star=within)))
    return wall
