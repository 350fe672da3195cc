"""Certificates of the time-optimal limit: the optimal path to each target, flown.

A forward solve (:meth:`taichinav.limit.hj.Limit.from_start` with a history) keeps the level
set phi(x, t) of the reached set. The time-optimal path to a target p ends at the node where
T*(p) is taken and runs backward along the characteristic of the front (Lolla, Lermusiaux et
al., Ocean Dynamics 2014):

    dx/dt = v(x, t) + u,   u_i = eta_i sgn(d_i phi(x, t)),

integrated from (x(T*), T*) back to the release. Its controls, held over each plant step,
are then flown forward from the start through the swimmers' own plant (their integrator and
field: :class:`taichinav.kernels.swarm.Swarm` with an external control sequence). Every
control lies inside the bounds, so the arrival time a flight achieves, N_cert, is a true
upper bound on T*: a certificate that arrives before T* minus its error shows a solve that is
wrong there. A flight that misses its target certifies nothing (the backtracked path is an
open-loop guess; small deviations grow in the wake's strain).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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


GUARD = 0.02  # wake grid steps: how near the body's wall a flight's next step may come (the
# guard steps as the plant does, in float64 against its float32)
_RIM = 24  # controls on the rim of the box of bounds the wall guard chooses from


def fly(field, start, targets, release: float, controls, n_steps, bounds, radius: float,
        dt: float, integrator: str = "rk4", extra_steps: int = 40, path=None,
        record: bool = False):
    """Fly each control sequence from `start` ((dim,) or per row (n, dim)) released at wake
    time `release` (a scalar; per row (n,) without a path) through the swimmers' plant
    (each control clipped to the bounds, as every controller's is); after its last step the
    last control is held for up to extra_steps more. Returns (n,) arrival times (D/U, inf
    where the swimmer did not come within `radius`).

    path : (n, n_steps + 1, dim) D, the backtracked positions: the flight then follows them,
        each step aiming at the path's next point (the control that carries the swimmer
        there in one step in the flow at the middle, clipped: deviations the wake's strain
        grows are taken back at once where the bounds allow), and after the path's end at
        the target itself; a step that would bring the swimmer against the body (within
        GUARD grid steps of its wall) takes the admissible control nearest the wanted one
        that keeps it off (a path that slides along the wall cannot be followed exactly,
        and touching the body ends a swimmer). record=True also returns the controls
        actually applied (n, total steps, dim), which replay open loop."""
    from ..kernels import swarm as ksw

    targets = np.asarray(targets, float)
    n, dim = len(targets), targets.shape[1]
    total = int(controls.shape[1]) + int(extra_steps)
    sw = _swarm(field, n, dt, integrator)
    bounds = [float(b) for b in np.asarray(bounds, float)[:dim]]
    sw.set_params([1.0] * dim, [0.0] * dim, bounds, [0.0] * dim, 1.0, radius, 0.0)
    starts = np.broadcast_to(np.asarray(start, np.float32)[..., :dim], (n, dim)).copy()
    sw.reset(starts, targets.astype(np.float32),
             np.broadcast_to(np.asarray(release, np.float32), (n,)).copy(),
             np.arange(n, dtype=np.int32), n)
    sw.check_start()
    n_steps = np.asarray(n_steps)
    last = np.maximum(n_steps - 1, 0)
    eta = np.asarray(bounds, float)[:dim]
    buf = np.zeros((n, 1, dim), np.float32)
    applied = np.zeros((n, total, dim), np.float32) if record else None
    rows = np.arange(n)
    if path is not None and dim == 2 and field.has_body:
        # how far a step can carry a swimmer: who is near enough to need the guard
        reach = dt * (float(np.sqrt((np.asarray(field.max_speed(), float) ** 2).sum()))
                      + float(np.sqrt((eta ** 2).sum())))
    for k in range(total):
        if path is None:
            u = controls[rows, np.minimum(k, last)].astype(float)
        else:
            x = sw.position.to_numpy().astype(float)
            aim = np.where((k < n_steps)[:, None], path[rows, np.minimum(k + 1, last + 1)],
                           targets)
            t = release + (k + 0.5) * dt
            u = np.clip((aim - x) / dt - _velocity(field, 0.5 * (x + aim), t), -eta, eta)
            if dim == 2 and field.has_body:
                _guard(field, x, u, t - 0.5 * dt, dt, eta, reach, integrator)
        buf[:, 0] = u
        if record:
            applied[:, k] = buf[:, 0]
        sw.nominal.from_numpy(buf)
        sw.control_step(k, total, 0)
        if k % 50 == 49 and sw.count_active() == 0:
            break
    status = sw.status.to_numpy()
    nav = sw.nav_time.to_numpy().astype(float)
    nav = np.where(status == ksw.REACHED, nav, np.inf)
    return (nav, applied) if record else nav


def _velocity(field, x, t) -> np.ndarray:
    """The flow at (n, dim) points at wake time t (the plant's own sampling)."""
    vel = np.zeros(x.shape, np.float32)
    flags = np.zeros(len(x), np.int32)
    field.probe(np.ascontiguousarray(x, np.float32), np.full(len(x), t, np.float32), vel,
                flags)
    return vel.astype(float)


def _land(field, x, u, t: float, dt: float, integrator: str) -> np.ndarray:
    """Where the plant's step (kernels.integrate, `integrator`) from wake time t takes
    swimmers at (n, dim) x holding controls u: the same stages, on the host."""
    k1 = _velocity(field, x, t) + u
    if integrator == "euler":
        return x + dt * k1
    k2 = _velocity(field, x + 0.5 * dt * k1, t + 0.5 * dt) + u
    if integrator == "rk2":
        return x + dt * k2
    k3 = _velocity(field, x + 0.5 * dt * k2, t + 0.5 * dt) + u
    k4 = _velocity(field, x + dt * k3, t + dt) + u
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _guard(field, x, u, t: float, dt: float, eta, reach: float, integrator: str):
    """Keep 2D swimmers at x off the body (in place on their controls u): where the plant's
    step would bring one within GUARD grid steps of the body's wall, the control among u
    and the box's rim nearest u whose step stays off it (u kept where none does). reach:
    D, the farthest a step goes (only swimmers that near the body's box are tested)."""
    box = np.asarray(field.body_box, float)
    near = np.flatnonzero((x[:, 0] > box[0, 0] - reach) & (x[:, 0] < box[0, 1] + reach)
                          & (x[:, 1] > box[1, 0] - reach) & (x[:, 1] < box[1, 1] + reach))
    if not len(near):
        return
    guard = GUARD * float(field.spacing[0])
    bad = _wall(field, _land(field, x[near], u[near], t, dt, integrator)) < guard
    if not bad.any():
        return
    b = near[bad]
    ang = np.linspace(0.0, 2 * np.pi, _RIM, endpoint=False)
    rim = np.clip(1.5 * np.stack([np.cos(ang), np.sin(ang)], 1), -1.0, 1.0) * eta
    cand = np.concatenate([u[b][:, None], np.broadcast_to(rim, (len(b),) + rim.shape)], 1)
    k = cand.shape[1]
    lands = _wall(field, _land(field, np.repeat(x[b], k, 0), cand.reshape(-1, 2), t, dt,
                               integrator))
    cost = (((cand - u[b][:, None]) ** 2).sum(2) + 1e3 * (lands.reshape(-1, k) < guard))
    u[b] = cand[np.arange(len(b)), cost.argmin(1)]


_SWARMS: dict = {}


def _swarm(field, n, dt, integrator):
    """One replay swarm per (field, size, step, integrator): kernels compile once."""
    from ..kernels import swarm as ksw

    key = (id(field), n, float(dt), integrator)
    if key not in _SWARMS:
        _SWARMS[key] = ksw.Swarm(field, n, horizon=1, samples=1, dt=dt, integrator=integrator,
                                 rollout_integrator=integrator,
                                 controller=ksw.CONTROLLER_EXTERNAL, save_every=1 << 20,
                                 n_saved=2)
    return _SWARMS[key]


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


def _wall(field, x) -> np.ndarray:
    """The plant's wall distance at (n, 2) points, D (kernels.field.probe_wall)."""
    out = np.zeros(len(x), np.float32)
    field.probe_wall(np.ascontiguousarray(x, np.float32), out)
    return out.astype(float)
