"""Certificates of the time-optimal limit: the optimal path to each target, flown.

A forward solve (:meth:`taichinav.limit.hj.Limit.from_start` with a history) keeps the level
set phi(x, t) of the reached set. The time-optimal path to a target p ends at the node where
T*(p) is taken and runs backward along the characteristic of the front (Lolla, Lermusiaux et
al., Ocean Dynamics 2014):

    dx/dt = v(x, t) + u,   u_i = eta_i sgn(d_i phi(x, t)),

integrated from (x(T*), T*) back to the release. Its controls, held over each plant step,
are then flown forward from the start through the swimmers' own plant (their integrator and
field: :class:`taichinav.kernels.swarm.Swarm` with an external control sequence), tracking
the path step by step and sliding along the wall where it does (taichinav.limit.flights).
Every control lies inside the bounds, so the arrival time a flight achieves, N_cert, is a
true upper bound on T*: a certificate that arrives before T* minus its error shows a solve
that is wrong there. A flight that misses its target certifies nothing (a bang-bang path
leaves no control to spare: small deviations grow in the wake's strain).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .flights import fly
from .maps import disk_argmin, disk_min


@dataclass
class Certificates:
    """Flown optimal paths, one per target row.

    nav_time : (n,) D/U, the flight's arrival (first plant step within the success radius);
        inf where it missed or none was flown (T* inf)
    controls : (n, n_steps, dim) float32, U: the control of each plant step (zero padded)
    n_steps : (n,) int, plant steps of each sequence
    start_gap : (n,) D, how far the backtracked path starts from the start (the start disk)
    path : (n, n_steps_max + 1, dim) D, the flown positions at every plant step (NaN after
        a flight's end), where the flights were asked to keep them; else None
    """

    nav_time: np.ndarray
    controls: np.ndarray
    n_steps: np.ndarray
    start_gap: np.ndarray
    dt: float
    path: np.ndarray | None = None

    def summary(self, t_star, t_star_error) -> dict:
        """How the certificates compare with T* (summarise), every reached target flown."""
        t_star = np.asarray(t_star, float)
        return summarise(self.nav_time, t_star, t_star_error, np.isfinite(t_star) & (t_star > 0))


def summarise(nav_time, t_star, t_star_error, flown) -> dict:
    """Certificates against T* at the rows flown: how many flew and arrived, how many arrive
    before T* minus its error (must be 0: the solve is wrong there), and N_cert / T* (median,
    worst, best) where both arrive."""
    c, t = np.asarray(nav_time, float), np.asarray(t_star, float)
    arrived = np.asarray(flown, bool) & np.isfinite(c)
    with np.errstate(invalid="ignore"):
        beat = arrived & (c < t - np.asarray(t_star_error, float))
    out = {"flown": int(np.sum(flown)), "arrived": int(arrived.sum()),
           "beat_t_star_beyond_error": int(beat.sum())}
    if arrived.any():
        ratio = c[arrived] / t[arrived]
        out.update(ratio_median=float(np.median(ratio)), ratio_worst=float(ratio.max()),
                   ratio_best=float(ratio.min()))
    return out


def _multilinear(values, slab, origin, spacing, points, span=0.0):
    """Multilinear interpolation of (n_s, nx, ny[, nz]) values, slice slab[j] for point j, at
    (n, dim) points (clamped to the grid; z wraps when span > 0)."""
    dim = values.ndim - 1
    shape = np.asarray(values.shape[1:])
    rel = (points[:, :dim] - np.asarray(origin)) / np.asarray(spacing)
    base = np.floor(rel).astype(np.int64)
    frac = rel - base
    for a in range(dim):
        if a == 2 and span > 0:
            base[:, a] %= shape[a]
        else:
            base[:, a] = np.clip(base[:, a], 0, shape[a] - 2)
            frac[:, a] = np.clip(rel[:, a] - base[:, a], 0.0, 1.0)
    out = np.zeros(len(points))
    for corner in range(1 << dim):
        idx, w = [], np.ones(len(points))
        for a in range(dim):
            bit = (corner >> a) & 1
            i = base[:, a] + bit
            i = i % shape[a] if (a == 2 and span > 0) else np.minimum(i, shape[a] - 1)
            idx.append(i)
            w *= frac[:, a] if bit else 1.0 - frac[:, a]
        out += w * values[(slab, *idx)]
    return out


def _front_normal_sign(am, points, times, smooth=0.02):
    """sgn(d_i phi) at (n, dim) points and (n,) times after release, from the kept level set
    nearest each time, by central differences over one grid step; an axis whose slope is
    below `smooth` of the gradient's norm gets a proportional value (the singular case)."""
    hist, ht = am.history, am.history_times
    k = np.clip(np.searchsorted(ht, times), 0, len(ht) - 1)
    km = np.clip(k - 1, 0, len(ht) - 1)
    k = np.where(np.abs(ht[km] - times) < np.abs(ht[k] - times), km, k)
    dim = points.shape[1]
    grad = np.zeros_like(points)
    for a in range(dim):
        h = am.spacing[a]
        e = np.zeros(dim)
        e[a] = h
        hi = _multilinear(hist, k, am.origin, am.spacing, points + e, am.periodic_span)
        lo = _multilinear(hist, k, am.origin, am.spacing, points - e, am.periodic_span)
        grad[:, a] = (hi.astype(float) - lo) / (2 * h)
    norm = np.sqrt((grad * grad).sum(1, keepdims=True)) + 1e-12
    return np.clip(grad / (smooth * norm), -1.0, 1.0)


def backtrack(am, field, targets, bounds, dt: float, t_star=None, end=None):
    """The optimal path's controls to each target, backtracked on a forward solve's history.

    am : ArrivalMap with a history (Limit.from_start(..., history_interval=dt))
    field : the GridField the solve ran on (its velocity is sampled with field.probe)
    targets : (n, dim) D; bounds : (dim,) eta, U; dt : plant step, D/U
    t_star, end : (n,) D/U and (n, dim) D, where and when each path ends (default: T* and
        the node of the success disk where it is taken)
    Returns (controls (n, n_steps_max, dim) float32, n_steps (n,), start_gap (n,) D,
    path (n, n_steps_max + 1, dim) D: the backtracked positions at the plant steps' ends).
    """
    if am.history is None:
        raise ValueError("backtracking needs a forward solve with a history "
                         "(Limit.from_start(..., history_interval=...))")
    targets = np.asarray(targets, float)
    dim = am.arrival.ndim
    eta = np.asarray(bounds, float)[:dim]
    t_star = am.at(targets) if t_star is None else np.asarray(t_star, float)
    ok = np.isfinite(t_star) & (t_star > 0)
    n = len(targets)
    n_steps = np.where(ok, np.ceil(np.where(ok, t_star, 0.0) / dt - 1e-6), 0).astype(int)
    n_max = int(n_steps.max()) if n else 0
    controls = np.zeros((n, max(n_max, 1), dim), np.float32)
    path = np.zeros((n, max(n_max, 1) + 1, dim))
    x = am.arrival_node(targets) if end is None else np.asarray(end, float)
    x = np.where(np.isfinite(x), x, 0.0)
    path[np.arange(n), n_steps] = x
    tau = np.where(ok, t_star, 0.0)  # time after release of the path's current point
    vel = np.zeros((n, dim), np.float32)
    flags = np.zeros(n, np.int32)

    def v_at(p, t):
        field.probe(np.ascontiguousarray(p, np.float32),
                    np.ascontiguousarray(am.release + t, np.float32), vel, flags)
        return vel.astype(float)

    for j in range(n_max):
        k = n_steps - 1 - j  # the plant step this backward step undoes
        act = ok & (k >= 0)
        if not act.any():
            break
        t_lo = np.maximum(k, 0) * dt
        h = np.where(act, tau - t_lo, 0.0)  # the first step is partial
        u = eta * _front_normal_sign(am, x, tau)
        u[~act] = 0.0
        # RK4 backward in time with u held: dx/dt = v(x, t) + u, from tau down to t_lo
        k1 = v_at(x, tau) + u
        k2 = v_at(x - 0.5 * h[:, None] * k1, tau - 0.5 * h) + u
        k3 = v_at(x - 0.5 * h[:, None] * k2, tau - 0.5 * h) + u
        k4 = v_at(x - h[:, None] * k3, tau - h) + u
        x = x - (h[:, None] / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        rows = np.flatnonzero(act)
        controls[rows, k[rows]] = u[rows]
        path[rows, k[rows]] = x[rows]
        tau = np.where(act, t_lo, tau)
    gap = np.where(ok, np.sqrt(((x - np.asarray(am.start, float)[:dim]) ** 2).sum(1)), np.nan)
    return controls, n_steps, gap, path


def certify(am, field, targets, bounds, radius: float, dt: float = 0.05,
            integrator: str = "rk4", t_star=None, insets=(0.0, 0.3, 0.6)) -> Certificates:
    """Backtrack the optimal path to every target of a forward solve and fly it, tracking
    the backtracked positions (the module docstring). Each inset (a share of the success
    radius) ends a path that far inside the target's disk, at the node of the smaller disk
    where the arrival is earliest: a later but more forgiving path. The certificate is the
    earliest arrival of those flights, with the controls it applied (they replay open loop).
    am must carry a history kept every plant step or finer."""
    targets = np.asarray(targets, float)
    best = _Earliest(len(targets), dt)
    for inset in insets:
        end = t_end = None  # the full disk: T* and its node (backtrack's default)
        if inset:
            r = radius * (1.0 - inset)
            t_end = disk_min(am.arrival, am.origin, am.spacing, targets, r, am.periodic_span)
            end = disk_argmin(am.arrival, am.origin, am.spacing, targets, r,
                              am.periodic_span)
        if t_star is not None:  # rows the caller leaves out are not flown
            t_end = np.where(np.isfinite(t_star), am.at(targets) if t_end is None else t_end,
                             np.inf)
        controls, n_steps, gap, path = backtrack(am, field, targets, bounds, dt, t_end, end)
        nav, applied = fly(field, am.start, targets, am.release, controls, n_steps, bounds,
                           radius, dt, integrator, path=path, record=True)
        best.add(np.where(n_steps > 0, nav, np.inf), applied, gap)  # no path: none
    return best.certificates()


class _Earliest:
    """The earliest of several flights per target, with the controls it applied; the start
    gap is the first flight's."""

    def __init__(self, n: int, dt: float):
        self.n, self.dt = n, dt
        self.nav = np.full(n, np.inf)
        self.controls, self.steps, self.gap = None, np.zeros(n, int), None

    def add(self, nav, applied, gap):
        if self.gap is None:
            self.gap = gap
            self.controls = np.zeros_like(applied)
        if applied.shape[1] > self.controls.shape[1]:
            pad = np.zeros((self.n, applied.shape[1] - self.controls.shape[1],
                            applied.shape[2]), np.float32)
            self.controls = np.concatenate([self.controls, pad], 1)
        better = nav < self.nav
        self.nav[better] = nav[better]
        self.controls[better] = 0.0
        self.controls[better, : applied.shape[1]] = applied[better]
        self.steps[better] = np.round(nav[better] / self.dt).astype(int)

    def certificates(self) -> Certificates:
        return Certificates(nav_time=self.nav, controls=self.controls, n_steps=self.steps,
                            start_gap=self.gap, dt=self.dt)


def certify_front(solver, fa, field, targets, bounds, radius: float, dt: float = 0.05,
                  integrator: str = "rk4", t_star=None) -> Certificates:
    """A flown certificate per target of a front solve kept every plant step
    (FrontSolver.from_start(..., keep_every=dt)): for each of its radii (the success radius,
    then smaller disks: later but more forgiving ends), the extremal that touched the disk,
    followed back through the front's history (FrontArrivals.paths), is flown through the
    swimmers' plant tracking its positions; the earliest arrival is kept with the controls
    it applied."""
    targets = np.asarray(targets, float)
    best = _Earliest(len(targets), dt)
    for layer in range(len(fa.radii)):
        controls, n_steps, path = fa.paths(layer, dt, solver.eta)
        gap = np.where(n_steps > 0, np.sqrt(((path[:, 0] - fa.start[:2]) ** 2).sum(1)), np.nan)
        if t_star is not None:  # rows the caller leaves out are not flown
            n_steps = np.where(np.isfinite(t_star), n_steps, 0)
        nav, applied = fly(field, fa.start, targets, fa.release, controls, n_steps, bounds,
                           radius, dt, integrator, path=path, record=True)
        best.add(np.where(n_steps > 0, nav, np.inf), applied, gap)
    return best.certificates()
