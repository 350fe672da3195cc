"""Flights through the swimmers' own plant: a control sequence, or a backtracked optimal
path tracked step by step, flown from the start (taichinav.limit.certificates).

A path is tracked by aiming each plant step at its next point; a flight that lags it by
CLOCK_LAG steps or more (every control of a time-optimal path is on its bounds: a lag is
never made up) aims at the point after the one it is nearest, following the path's way
rather than its timetable into a corner it has not reached. Near the body two rules keep
the flight alive where a bang-bang path leaves no control to spare: where the path slides
along the wall and the flight is near it, the flight slides too (the control that goes
furthest along the wall towards the path while landing a hair off it, as the front's wall
points do); elsewhere a step that would touch the body takes the admissible control nearest
the wanted one that keeps it off.
"""

from __future__ import annotations

import numpy as np

GUARD = 0.02  # wake grid steps: how near the body's wall a flight's next step may come (the
# guard steps as the plant does, in float64 against its float32)
_RIM = 24  # controls on the rim of the box of bounds the wall guard chooses from
# The slide along the wall (grid steps of the wake): a flight slides where its path's next
# point lies within SLIDE_BAND of the wall and the flight within SLIDE_NEAR, aiming to land
# SLIDE_GOAL beyond the guard. On the default map's crawl (the targets reached only along
# the wall) goals of 0.005-0.02 steps certify 42-47% of the paths flown, 0 (the guard
# itself) 9%, and without the slide 2% (scratch runs, docs/reachability.md).
SLIDE_BAND = 0.1
SLIDE_NEAR = 1.0
SLIDE_GOAL = 0.005
# How far along its path (plant steps) a flight's nearest point is looked for, from the last
# one: a lag of up to 2 D/U at dt = 0.05, and never a jump to a later pass of a path that
# loops back past itself.
CLOCK_WINDOW = 40
# From how many steps behind its nearest point a flight aims at the point after it rather
# than the timetable's. On the default map's crawl round the body (one flight each): 2
# steps certify 90% of the paths, 4 steps 77%, always (the point after the nearest, which
# a flight a fraction of a step behind reaches short of a full step: it slows) 88% but half
# of the other targets 0.1 D/U later, never (the timetable) 47% (scratch runs).
CLOCK_LAG = 2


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
        grows are taken back at once where the bounds allow), the point after the one it
        is nearest where it lags (_PathClock), and after the path's end at the target; a
        step that would bring the swimmer against the body (within GUARD grid steps of its
        wall) takes the admissible control nearest the wanted one that keeps it off
        (touching the body ends a swimmer), and where the path slides along the wall the
        flight near it slides too (_slide). record=True also returns the controls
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
    if path is not None:
        clock = _PathClock(path, n_steps)
    if path is not None and dim == 2 and field.has_body:
        # how far a step can carry a swimmer: who is near enough to need the guard
        reach = dt * (float(np.sqrt((np.asarray(field.max_speed(), float) ** 2).sum()))
                      + float(np.sqrt((eta ** 2).sum())))
    for k in range(total):
        if path is None:
            u = controls[rows, np.minimum(k, last)].astype(float)
        else:
            x = sw.position.to_numpy().astype(float)
            now = clock.update(x, np.flatnonzero(sw.status.to_numpy() == ksw.ACTIVE))
            nxt = np.where(k - now >= CLOCK_LAG, now + 1, k + 1)
            aim = np.where((nxt <= n_steps)[:, None], path[rows, np.minimum(nxt, last + 1)],
                           targets)
            t = release + (k + 0.5) * dt
            u = np.clip((aim - x) / dt - _velocity(field, 0.5 * (x + aim), t), -eta, eta)
            if dim == 2 and field.has_body:
                free = _slide(field, x, u, aim, t - 0.5 * dt, dt, eta, reach, integrator)
                _guard(field, x, u, t - 0.5 * dt, dt, eta, reach, integrator, free)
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


class _PathClock:
    """Where along its path (n, steps + 1, dim) each flight is: the path's point nearest it,
    looked for among the CLOCK_WINDOW points from the last one on (each coordinate held flat
    in float32 once, so that a step's search is one gather). A flight lagging its sliding
    path that aims at the timetable's point instead aims round the wall's curve or already
    off it, leaves the wall early and is carried away by the boundary layer's stream."""

    def __init__(self, path, n_steps):
        n, self.points = path.shape[0], path.shape[1]
        self.axes = [np.ascontiguousarray(path[..., i], np.float32).ravel()
                     for i in range(path.shape[2])]
        self.n_steps = np.asarray(n_steps)
        self.base = np.arange(n) * self.points
        self.now = np.zeros(n, np.int64)
        self.window = np.arange(CLOCK_WINDOW)

    def update(self, x, rows) -> np.ndarray:
        """Advance the rows' clocks to their flights at x (n, dim); returns all clocks."""
        idx = np.minimum(self.now[rows, None] + self.window[None], self.n_steps[rows, None])
        flat = self.base[rows, None] + idx
        gap = np.zeros(idx.shape, np.float32)
        for i, ax in enumerate(self.axes):
            gap += (np.take(ax, flat) - x[rows, i, None].astype(np.float32)) ** 2
        self.now[rows] = idx[np.arange(len(rows)), gap.argmin(1)]
        return self.now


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


def _near_body(field, x, reach: float) -> np.ndarray:
    """Rows of (n, 2) x within `reach` (D) of the body's bounding box."""
    box = np.asarray(field.body_box, float)
    return np.flatnonzero((x[:, 0] > box[0, 0] - reach) & (x[:, 0] < box[0, 1] + reach)
                          & (x[:, 1] > box[1, 0] - reach) & (x[:, 1] < box[1, 1] + reach))


def _slide(field, x, u, aim, t: float, dt: float, eta, reach: float, integrator: str):
    """Slide 2D flights along the wall where their path does (in place on their controls
    u): where the aim lies within SLIDE_BAND grid steps of the wall and the flight within
    SLIDE_NEAR, the end of the box's chord n.u = c that goes furthest along the wall
    towards the aim, c set so that the plant's step lands SLIDE_GOAL grid steps beyond the
    guard (the flow's normal component taken out, then corrected twice by where the step
    lands). Tracking the path's next point instead, a flight that lags it presses into the
    wall, is turned off it by the guard into the faster flow a hair out, and falls behind
    for good: a crawl against the boundary layer's stream keeps within a hundredth of a D.
    Returns the rows not sliding (the guard's to check)."""
    near = _near_body(field, x, reach)
    h = float(field.spacing[0])
    if len(near):
        near = near[(_wall(field, aim[near]) < SLIDE_BAND * h)
                    & (_wall(field, x[near]) < SLIDE_NEAR * h)]
    if not len(near):
        return np.arange(len(x))
    xs = x[near]
    normal = _wall_normal(field, xs)
    tangent = np.c_[-normal[:, 1], normal[:, 0]]
    way = np.sign(((aim[near] - xs) * tangent).sum(1))
    tangent *= np.where(way == 0.0, 1.0, way)[:, None]
    goal = (GUARD + SLIDE_GOAL) * h
    c = (goal - _wall(field, xs)) / dt - (normal * _velocity(field, xs, t + 0.5 * dt)).sum(1)
    q = _chord_end(eta, normal, c, tangent)
    landed = _wall(field, _land(field, xs, np.nan_to_num(q), t, dt, integrator))
    for _ in range(2):
        c = c + (goal - landed) / dt
        q = _chord_end(eta, normal, c, tangent)
        landed = _wall(field, _land(field, xs, np.nan_to_num(q), t, dt, integrator))
    ok = np.isfinite(q[:, 0]) & (landed >= GUARD * h)
    u[near[ok]] = q[ok]
    keep = np.ones(len(x), bool)
    keep[near[ok]] = False
    return np.flatnonzero(keep)


def _chord_end(eta, normal, c, tangent) -> np.ndarray:
    """(m, 2) the end of the chord that the line normal.u = c cuts from the box |u_i| <=
    eta_i furthest along `tangent`; NaN where the line misses the box."""
    m = len(normal)
    best, val = np.full((m, 2), np.nan), np.full(m, -np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for a in (0, 1):
            o = 1 - a
            for sign in (-1.0, 1.0):
                q = np.zeros((m, 2))
                q[:, a] = sign * eta[a]
                q[:, o] = (c - normal[:, a] * q[:, a]) / normal[:, o]
                along = (q * tangent).sum(1)
                ok = np.isfinite(q[:, o]) & (np.abs(q[:, o]) <= eta[o] * 1.0001) & (along > val)
                best[ok], val[ok] = q[ok], along[ok]
    return best


def _wall_normal(field, x) -> np.ndarray:
    """(n, 2) the unit normal out of the body at x: the wall distance's gradient, by central
    differences a quarter grid step either side."""
    e = 0.25 * float(field.spacing[0])
    grad = np.stack([_wall(field, x + [e, 0.0]) - _wall(field, x - [e, 0.0]),
                     _wall(field, x + [0.0, e]) - _wall(field, x - [0.0, e])], 1)
    return grad / (np.sqrt((grad * grad).sum(1, keepdims=True)) + 1e-12)


def _guard(field, x, u, t: float, dt: float, eta, reach: float, integrator: str,
           rows=None):
    """Keep 2D swimmers at x off the body (in place on their controls u): where the plant's
    step would bring one within GUARD grid steps of the body's wall, the control among u
    and the box's rim nearest u whose step stays off it (u kept where none does). reach:
    D, the farthest a step goes (only swimmers that near the body's box are tested); rows:
    only these (default all)."""
    near = _near_body(field, x, reach)
    if rows is not None:
        near = np.intersect1d(near, rows)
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


def _wall(field, x) -> np.ndarray:
    """The plant's wall distance at (n, 2) points, D (kernels.field.probe_wall)."""
    out = np.zeros(len(x), np.float32)
    field.probe_wall(np.ascontiguousarray(x, np.float32), out)
    return out.astype(float)
