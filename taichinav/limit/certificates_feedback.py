"""Certificates of a map to a target: the time-optimal feedback flown from every start.

A backward solve (:meth:`taichinav.limit.hj.Limit.to_target`) gives the time to go tau(x, s)
to one target. Its feedback, u_i = -eta_i sgn(d_i tau) (the ``time_optimal`` controller,
:class:`taichinav.kernels.swarm.Swarm`), is flown from each start at its release through the
swimmers' own plant (their integrator and field) on the map's own tau, kept all along the
swimmers' lives. Every control lies inside the bounds, so the arrival a flight achieves,
N_cert, is a true upper bound on T* (as a forward map's backtracked path is,
taichinav.limit.certificates); its controls are recorded every plant step and replay open
loop (certificates.fly with per-row starts and releases).
"""

from __future__ import annotations

import numpy as np

from .certificates import Certificates

BATCH = 4096  # swimmers flown per launch

# Taichi fields are never freed: one time-to-go field and one swarm per shape for the process
_FIELDS: dict = {}
_SWARMS: dict = {}


def _time_to_go_field(ttg, dim: int):
    from ..kernels.timetogo import TimeToGo

    key = (tuple(ttg.tau.shape), tuple(ttg.origin), tuple(ttg.spacing), ttg.periodic_span > 0)
    if key not in _FIELDS:
        _FIELDS[key] = TimeToGo(dim, ttg.tau.shape[1:], ttg.origin, ttg.spacing,
                                ttg.tau.shape[0], span_periodic=ttg.periodic_span > 0)
    return _FIELDS[key]


def _swarm(field, tau_field, n_steps: int, dt: float, integrator: str):
    from ..kernels import swarm as ksw

    key = (id(field), id(tau_field), n_steps, float(dt), integrator)
    if key not in _SWARMS:
        _SWARMS[key] = ksw.Swarm(field, BATCH, horizon=1, samples=1, dt=dt,
                                 integrator=integrator, rollout_integrator=integrator,
                                 controller=ksw.CONTROLLER_TIME_OPTIMAL, save_every=1,
                                 n_saved=n_steps + 1, time_to_go=tau_field)
    return _SWARMS[key]


def certify_to_target(ttg, field, starts, releases, bounds, radius: float, duration: float,
                      dt: float = 0.05, integrator: str = "rk4", t_star=None,
                      progress: bool = False, keep_paths: bool = False) -> Certificates:
    """Fly the time-optimal feedback on `ttg` (a TimeToGoMap whose slices cover every release
    plus `duration`) from (n, dim) starts released at (n,) wake times to its target, for up
    to `duration` D/U; rows whose t_star is not finite are not flown. Returns Certificates
    (nav_time inf where the flight did not arrive; start_gap 0: each flight leaves from its
    start; with keep_paths, path: every flight's positions, n x (steps + 1) x dim floats)."""
    from tqdm import tqdm

    from ..kernels import swarm as ksw

    starts = np.asarray(starts, float)
    n, dim = starts.shape
    releases = np.broadcast_to(np.asarray(releases, float), (n,))
    if releases.max(initial=-np.inf) + duration > ttg.s[-1] + 1e-6:
        raise ValueError(f"the time to go is kept to {ttg.s[-1]:.2f} D/U; flights to "
                         f"{releases.max() + duration:.2f} need it")
    n_steps = int(np.ceil(duration / dt - 1e-9))
    tau_field = _time_to_go_field(ttg, dim)
    tau_field.load(ttg.tau, ttg.s[0], ttg.s[1] - ttg.s[0], ttg.cap)
    sw = _swarm(field, tau_field, n_steps, dt, integrator)
    eta = [float(b) for b in np.asarray(bounds, float)[:dim]]
    sw.set_params([1.0] * dim, [0.0] * dim, eta, [0.0] * dim, 1.0, radius, 0.0)
    fly_rows = np.flatnonzero(np.isfinite(t_star) if t_star is not None else np.ones(n, bool))
    nav = np.full(n, np.inf)
    controls = np.zeros((n, n_steps, dim), np.float32)
    steps = np.zeros(n, np.int32)
    path = np.full((n, n_steps + 1, dim), np.nan, np.float32) if keep_paths else None
    target = np.broadcast_to(np.asarray(ttg.target, np.float32)[:dim], (BATCH, dim)).copy()
    bar = tqdm(total=len(fly_rows), desc="certificates (feedback)", unit="start",
               disable=not progress, leave=False)
    for lo in range(0, len(fly_rows), BATCH):
        rows = fly_rows[lo: lo + BATCH]
        m = len(rows)
        start = np.zeros((BATCH, dim), np.float32)
        release = np.zeros(BATCH, np.float32)
        start[:m], release[:m] = starts[rows], releases[rows]
        sw.reset(start, target, release, np.arange(BATCH, dtype=np.int32), m)
        sw.check_start()
        for k in range(n_steps):
            sw.control_step(k, n_steps, 0)
            if k % 20 == 19 and sw.count_active() == 0:
                break
        status = sw.status.to_numpy()[:m]
        arrived = status == ksw.REACHED
        nav[rows] = np.where(arrived, sw.nav_time.to_numpy()[:m].astype(float), np.inf)
        u = np.nan_to_num(sw.control.to_numpy()[:m, 1:], nan=0.0)  # slot k + 1: step k's
        steps[rows] = np.where(arrived, np.round(nav[rows] / dt), 0).astype(np.int32)
        u[np.arange(n_steps)[None, :] >= steps[rows][:, None]] = 0.0
        controls[rows] = u
        if keep_paths:
            path[rows] = sw.trajectory.to_numpy()[:m]
        bar.update(m)
    bar.close()
    return Certificates(nav_time=nav, controls=controls, n_steps=steps,
                        start_gap=np.zeros(n), dt=float(dt), path=path)
