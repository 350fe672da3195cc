"""The forward limit by front tracking (taichinav.limit.front): a closed form in a uniform
current, a start inside the disk, a straining flow against a much finer solve, and flown
certificates that replay."""

import numpy as np
import pytest

from taichinav.limit import certificates as cert
from taichinav.limit import flights
from taichinav.limit.front import front_solver
from taichinav.limit.settings import LimitSettings, t_star_error
from taichinav.navigation.field import to_device
from taichinav.wake import analytic

from .test_hj import POINTS, RADIUS, box_time

DT = 0.05


@pytest.mark.vulkan  # the targets' sweep lost arrivals there (atomic_min's returned value)
@pytest.mark.parametrize("current", [pytest.param((0.0, 0.0), marks=pytest.mark.slow),
                                     (0.3, 0.1)])
def test_front_matches_the_closed_form_in_a_uniform_current(current):
    """In a uniform current the reached set is a box that grows at eta and drifts with the
    current (test_hj.box_time): the front's T* matches to 0.02 D/U at every target, 0 where
    the start lies in the disk."""
    wake = analytic.uniform(velocity=current, extent=((-3.0, 3.0), (-3.0, 3.0)), spacing=0.1)
    field = to_device(wake, "float32")
    fs = front_solver(field, (0.9, 0.2), LimitSettings(refine=1), RADIUS)
    t_max = 4.0
    fa = fs.from_start((0.0, 0.0), 0.0, t_max, POINTS, (RADIUS,))
    exact = np.array([box_time(p, current, (0.9, 0.2), RADIUS) for p in POINTS])
    exact = np.where(exact <= t_max, exact, np.inf)
    got = fa.t_star[0]
    assert np.array_equal(np.isfinite(got), np.isfinite(exact))
    fin = np.isfinite(exact)
    np.testing.assert_allclose(got[fin], exact[fin], atol=0.02)
    inside = np.hypot(*POINTS.T) <= RADIUS
    assert inside.any() and np.all(got[inside] == 0.0)
    # the same kernels serve other targets, as many or fewer: the targets and bins are data
    for moved in (POINTS[::-1] * 0.7 + (0.4, -0.3), POINTS[: len(POINTS) // 3] * 1.2):
        again = fs.from_start((0.0, 0.0), 0.0, t_max, moved, (RADIUS,)).t_star[0]
        exact = np.array([box_time(p, current, (0.9, 0.2), RADIUS) for p in moved])
        exact = np.where(exact <= t_max, exact, np.inf)
        assert np.array_equal(np.isfinite(again), np.isfinite(exact))
        np.testing.assert_allclose(again[np.isfinite(exact)], exact[np.isfinite(exact)],
                                   atol=0.02)
    assert len(fs._targets) == 1


@pytest.fixture(scope="module")
def gyre():
    wake = analytic.double_gyre(amplitude=0.1, spacing=0.04, snapshots=40)
    return to_device(wake, "float32")


@pytest.mark.slow  # two minutes here: three fronts, the finest with thousands of points
def test_front_in_a_straining_flow_matches_a_much_finer_front(gyre):
    """The double gyre draws the reachable set of a slow swimmer into filaments thinner than
    its grid. The front at refine 2 agrees with one four times finer (refine 8) within the
    tolerance at 99% of the targets both reach, and on reachability at 99.5%; its measured
    error (refine 1) says so wherever it is within the tolerance."""
    bounds, radius, t_max = (0.03, 0.03), 0.06, 12.0
    start = (0.7, 0.45)
    X, Y = np.meshgrid(np.linspace(0.1, 1.9, 40), np.linspace(0.1, 0.9, 20), indexing="ij")
    targets = np.c_[X.ravel(), Y.ravel()]
    t = {k: front_solver(gyre, bounds, LimitSettings(refine=k), radius).from_start(
        start, 0.0, t_max, targets, (radius,)).t_star[0] for k in (1, 2, 8)}
    reach = {k: v <= t_max for k, v in t.items()}
    both = reach[2] & reach[8]
    assert both.mean() > 0.3
    assert np.mean(np.abs(t[2] - t[8])[both] <= 0.25) >= 0.99
    assert np.mean(reach[2] == reach[8]) >= 0.995
    err = t_star_error(t[2], t[1], t_max)
    ok = (err <= 0.25) & both
    assert np.all(np.abs(t[2] - t[8])[ok] <= 0.25 + err[ok])


@pytest.mark.slow  # three minutes here: the replay swarm and the front's kernels compile
def test_front_certificates_are_flown_paths_that_replay():
    """Followed back through the kept front from the extremal that touched each disk, to
    the start itself, and flown through the swimmers' plant, the optimal paths arrive for
    most targets, none before T* less a plant step, close to T* in the median; their
    controls lie in the bounds and replay to the stored time."""
    wake = analytic.karman(extent=((-2, 10), (-3.5, 3.5)), spacing=0.1)
    field = to_device(wake, "float32")
    bounds = (0.9, 0.2)
    fs = front_solver(field, bounds, LimitSettings(refine=1), RADIUS)
    start, release, t_max = np.array([4.0, -2.5]), 1.3, 14.0
    rng = np.random.default_rng(0)
    targets = np.c_[rng.uniform(0.5, 9.5, 60), rng.uniform(-3.0, 3.0, 60)]
    fa = fs.from_start(start, release, t_max, targets, (RADIUS, 0.7 * RADIUS, 0.4 * RADIUS),
                       keep_every=DT)
    t_star = fa.t_star[0]
    c = cert.certify_front(fs, fa, field, targets, bounds, RADIUS, DT)
    flown = np.isfinite(t_star) & (t_star > 0)
    assert flown.sum() >= 30
    arrived = flown & np.isfinite(c.nav_time)
    assert arrived.sum() >= 0.8 * flown.sum(), (arrived.sum(), flown.sum())
    assert np.all(c.start_gap[flown] < 1e-6)
    assert np.all(c.nav_time[arrived] >= t_star[arrived] - DT)
    assert np.median(c.nav_time[arrived] / t_star[arrived]) < 1.05
    assert np.all(np.abs(c.controls) <= np.array(bounds) + 1e-6)
    again = flights.fly(field, start, targets, release, c.controls, c.n_steps, bounds, RADIUS, DT)
    np.testing.assert_array_equal(again[arrived], c.nav_time[arrived])


@pytest.mark.vulkan  # the point once fell off the wall there (rounding on its contour)
def test_a_point_sliding_on_a_wall_stays_on_it_at_the_bounds_speed():
    """Pushed counterclockwise along a cylinder in still water, a wall point slides on the
    wall at the box's speed along it (eta / max(|cos phi|, |sin phi|) with eta on both
    axes): after 1.2 D/U its angle matches the quadrature of R dphi/dt = s(phi) to 1%, and
    it stays on the wall (the cylinder itself, within a hundredth of a grid step) instead of
    drifting off it by a step's sagitta each step; on a wall moved a quarter step out
    (FrontKernels.wall_offset), on that one."""
    from taichinav.limit.front import FrontSolver
    from taichinav.wake.file import Wake

    h, radius, eta = 0.02, 0.5, 0.5
    ax = np.arange(-1.0, 1.0 + h / 2, h)
    X, Y = np.meshgrid(ax, ax, indexing="ij")
    solid = (X**2 + Y**2 < radius**2).astype(np.uint8)
    wake = Wake(x=ax, y=ax, t=np.array([0.0, 10.0]),
                velocity=np.zeros((2, len(ax), len(ax), 2), np.float32), solid=solid)
    dt, n_steps = 0.02, 60
    kern = FrontSolver(to_device(wake, "float32"), (eta, eta), 0.01, dt).kernels()

    def off_wall(q, offset):  # how far from the wall (in grid steps) a point lies
        return abs(np.hypot(*q) - radius - offset) / h

    for offset in (0.0, 0.25 * h):  # the swimmers' wall, and one a quarter step further out
        kern.wall_offset[None] = offset
        _slide_along(kern, lambda q, o=offset: off_wall(q, o), radius, eta, dt, n_steps)


def _slide_along(kern, off_wall, radius, eta, dt, n_steps):
    from taichinav.limit.front_result import DELTA

    # off the bottom, sliding +x; all the steps in one launch, kept along the way
    xs = np.zeros((1, n_steps + 1, 2), np.float32)
    ps = np.zeros((1, n_steps + 1, 2), np.float32)
    xs[0, 0], ps[0, 0] = (0.0, -radius - 0.02), (0.0, -1.0)
    alive, slide = np.ones(1, np.int32), np.ones(1, np.int32)
    q = np.zeros((1, 2), np.float32)
    sides = np.zeros((1, n_steps + 1), np.int32)
    kern.advance(xs, ps, alive, slide, sides, q, 1, n_steps, 0.0, dt, eta, eta, DELTA)
    assert np.all(sides[0] == 1)
    assert alive[0] == 1 and slide[0] == 1
    phi = [np.arctan2(v[1], v[0]) for v in xs[0, 1:]]
    gaps = [off_wall(v.astype(float)) for v in xs[0, 1:]]
    assert max(gaps[1:]) < 0.01
    # the extremal that leaves the wall there swims along it, away from the body
    tang = np.array([-xs[0, -1, 1], xs[0, -1, 0]]) / np.hypot(*xs[0, -1])
    assert np.hypot(*q[0]) > 0.99 and q[0] @ tang > 0
    x = xs[:, -1]
    wall = np.hypot(*x[0])
    f = phi[0]  # the quadrature, from the first step's end
    for _ in range(int(round((n_steps - 1) * dt / 1e-4))):
        f += 1e-4 * eta / max(abs(np.cos(f)), abs(np.sin(f))) / wall
    assert abs(np.unwrap(phi)[-1] - f) < 0.01 * abs(f - phi[0])


@pytest.mark.parametrize("guarded", [True, False])
def test_a_certificate_along_the_wall_is_flown_without_touching_it(guarded, monkeypatch):
    """A path that slides along a cylinder's wall in still water (as a front's backtracked
    wall points do) is flown around it to a target beyond: the flight aims at the path's
    next point each step and its wall guard keeps it off the body, so it arrives; the same
    flight without the guard touches the body and is lost."""
    from taichinav.kernels import swarm as ksw

    from taichinav.wake.file import Wake

    h, radius, eta = 0.02, 0.5, (0.5, 0.5)
    ax = np.arange(-1.5, 1.5 + h / 2, h)
    X, Y = np.meshgrid(ax, ax, indexing="ij")
    solid = (X**2 + Y**2 < radius**2).astype(np.uint8)
    wake = Wake(x=ax, y=ax, t=np.array([0.0, 20.0]),
                velocity=np.zeros((2, len(ax), len(ax), 2), np.float32), solid=solid)
    field = to_device(wake, "float32")
    if not guarded:
        monkeypatch.setattr(flights, "GUARD", -1e6)  # no wall distance is that low: no guard
        monkeypatch.setattr(flights, "SLIDE_BAND", -1e6)  # and no slide
    # a quarter turn from below the body to its right, at 0.4 D/U, from a start a node off
    # it, a hair inside the wall (a 40th of a grid step: a path interpolated between a
    # front's stored wall points cuts inside a curved wall)
    wall = radius - 0.025 * h
    n = int(np.ceil(0.5 * np.pi * wall / (0.4 * DT)))
    phi = np.linspace(-0.5 * np.pi, 0.0, n + 1)
    path = (wall * np.c_[np.cos(phi), np.sin(phi)])[None]
    start, target = np.array([0.0, -wall - h]), np.array([[0.95, 0.3]])
    controls = np.zeros((1, n, 2), np.float32)
    nav = flights.fly(field, start, target, 0.0, controls, np.array([n]), eta, 0.2, DT,
                      path=path)
    status = flights._swarm(field, 1, DT, "rk4").status.to_numpy()[0]
    if guarded:
        assert status == ksw.REACHED and nav[0] < n * DT + 2.0, (status, nav)
    else:
        assert status == ksw.HIT_BODY, status


@pytest.mark.parametrize("sliding", [True, False])
def test_a_flight_slides_along_the_wall_against_a_boundary_layer(sliding, monkeypatch):
    """The crawl: a path along a cylinder's wall against a no-slip stream that grows off the
    wall as omega d (v = omega (r - R) e_theta, as fast as the swimmer 0.0125 D out), at a
    speed the bounds make only within 0.0025 D of it. A flight
    starting a little behind the path and a hair out slides along the wall (flights._slide)
    and arrives within a few steps of the path's time; tracking the path's points with only
    the guard, it is turned off the wall into the stream and arrives 0.7 D/U later (never,
    aiming at the timetable's next point: flights.CLOCK_LAG)."""
    from taichinav.kernels import swarm as ksw

    from taichinav.wake.file import Wake

    h, radius, eta, omega = 0.02, 0.5, (0.5, 0.5), 40.0
    ax = np.arange(-1.5, 1.5 + h / 2, h)
    X, Y = np.meshgrid(ax, ax, indexing="ij")
    R = np.hypot(X, Y)
    solid = (R < radius).astype(np.uint8)
    # the profile continued linearly inside the wall, so that the interpolant vanishes on it
    speed = omega * (R - radius)
    vel = np.stack([-speed * Y / R, speed * X / R], -1).astype(np.float32)
    wake = Wake(x=ax, y=ax, t=np.array([0.0, 40.0]), velocity=np.stack([vel, vel]),
                solid=solid)
    field = to_device(wake, "float32")
    if not sliding:
        monkeypatch.setattr(flights, "SLIDE_BAND", -1e6)
    # clockwise from the bottom to the far left, against the stream, at 0.4 D/U
    wall = radius + 0.001 * h
    n = int(np.ceil(0.5 * np.pi * wall / (0.4 * DT)))
    phi = np.linspace(-0.5 * np.pi, -np.pi, n + 1)
    path = (wall * np.c_[np.cos(phi), np.sin(phi)])[None]
    start = (radius + 0.5 * h) * np.array([np.cos(-0.45 * np.pi), np.sin(-0.45 * np.pi)])
    target = np.array([[-radius - 0.2, -0.25]])
    nav = flights.fly(field, start, target, 0.0, np.zeros((1, n, 2), np.float32),
                      np.array([n]), eta, 0.2, DT, path=path)
    status = flights._swarm(field, 1, DT, "rk4").status.to_numpy()[0]
    if sliding:
        assert status == ksw.REACHED and nav[0] < (n + 4) * DT, (status, nav, n * DT)
    else:
        assert nav[0] > (n + 10) * DT, (status, nav, n * DT)


@pytest.mark.parametrize("clock", [True, False])
def test_a_flight_that_lags_its_path_follows_its_way_round_a_corner(clock, monkeypatch):
    """In still water, a path east at twice what the bounds allow, then north round a
    corner: the flight falls 10 steps behind. Following the path's way (aiming at the point
    after its nearest, flights._PathClock), it passes the corner within a step's reach,
    10 steps late; aiming at the timetable's next point it cuts the corner (harmless in
    still water, fatal where the path crawls round a body against its boundary layer)."""
    from taichinav.wake.file import Wake

    ax = np.arange(-1.0, 3.0 + 0.05, 0.1)
    X, _ = np.meshgrid(ax, ax, indexing="ij")
    vel = np.zeros(X.shape + (2,), np.float32)
    field = to_device(Wake(x=ax, y=ax, t=np.array([0.0, 40.0]),
                           velocity=np.stack([vel, vel])), "float32")
    if not clock:
        monkeypatch.setattr(flights, "CLOCK_LAG", 10**6)
    eta = np.array([0.5, 0.5])
    east = np.c_[np.arange(0, 21) * 2 * eta[0] * DT, np.zeros(21)]  # 1 D in 20 steps
    north = np.c_[np.ones(30), np.arange(1, 31) * eta[1] * DT]  # 0.75 D in 30 steps
    path = np.concatenate([east, north])[None]
    n = path.shape[1] - 1
    target = path[:, -1]
    nav, applied = flights.fly(field, path[0, 0], target, 0.0, np.zeros((1, n, 2), np.float32),
                               np.array([n]), eta, 0.01, DT, path=path, record=True)
    x = path[0, 0] + np.cumsum(applied[0].astype(float) * DT, 0)  # still water: x' = u
    corner = np.sqrt(((x - east[-1]) ** 2).sum(1)).min()
    assert np.isfinite(nav[0])
    if clock:
        assert corner < 0.75 * eta[0] * DT, corner
        assert nav[0] > (n + 9) * DT  # it lagged: the path is twice too fast for 20 steps
    else:
        assert corner > 2 * eta[0] * DT, corner


def test_the_inner_layers_of_a_fold_are_found_at_any_separation():
    """An accordion: one closed curve folded into three horizontal layers facing down (-y),
    a tenth of a gap apart, far thinner than the raster of front_upkeep._behind. The upper
    two are behind the lowest (the reached set lies ahead of them too) and are found; the
    lowest, the boundary, is not. Nor is a sheet with an unreached channel ahead, whose far
    side faces it, nor a point on the wall."""
    from taichinav.limit.front_upkeep import sheets_ahead

    gap = 0.01
    xs = np.arange(0.0, 0.3, gap)
    sep = 0.1 * gap
    down = np.array([0.0, -1.0])
    # right along y = 2 sep, back along y = sep, right along y = 0: the cusps join them
    layers = [np.c_[xs, np.full_like(xs, 2 * sep)], np.c_[xs[::-1], np.full_like(xs, sep)],
              np.c_[xs, np.zeros_like(xs)]]
    # then the rest of the curve closes far above (a wide loop, facing up)
    top = np.c_[np.linspace(0.3, 0.0, 40), np.full(40, 1.0)]
    x = np.concatenate(layers + [top]).astype(np.float32)
    p = np.concatenate([np.tile(down, (len(v), 1)) for v in layers]
                       + [np.tile([0.0, 1.0], (len(top), 1))]).astype(np.float32)
    n = len(x)
    link = np.ones(n, bool)
    link[-1] = False  # the far loop's chord back to the start is open
    slide = np.zeros(n, np.int32)
    inner = sheets_ahead(x, p, link, slide, np.arange(n), gap)
    k = len(xs)
    interior = slice(2, k - 2)  # away from the cusps, where no layer lies ahead
    assert inner[:k][interior].all() and inner[k:2 * k][interior].all()
    assert not inner[2 * k:3 * k].any()  # the boundary layer
    assert not inner[3 * k:].any()  # the far side, 1 D away: beyond the reach
    # a channel: the lowest layer's far side turned to face it (up) across 2 gaps
    facing = np.concatenate([x, np.c_[xs, np.full_like(xs, -2 * gap)].astype(np.float32)])
    pf = np.concatenate([p, np.tile([0.0, 1.0], (k, 1)).astype(np.float32)])
    lf, sf = np.ones(len(facing), bool), np.zeros(len(facing), np.int32)
    lf[n - 1] = False
    out = sheets_ahead(facing, pf, lf, sf, np.arange(len(facing)), gap)
    assert not out[2 * k:3 * k].any()
    # a point on the wall is never an inner layer
    slide[k + 5] = 1
    assert not sheets_ahead(x, p, link, slide, np.array([k + 5]), gap)[0]


def test_a_smaller_body_never_delays_an_arrival():
    """The front walled a quarter grid step in, on the swimmers' wall and a quarter step out
    (a smaller body, the default, a larger one) round the street's cylinder from a start
    beside its upstream face: every target the larger body lets a swimmer reach, the smaller
    one does too, never later (to 0.05 D/U, a fifth of the tolerance), and the wall does
    move some arrivals; a map's measured error covers what it moves (LimitMap.walls)."""
    from taichinav.limit.api import solve

    wake = analytic.karman(extent=((-2.0, 5.0), (-2.5, 2.5)), spacing=0.1)
    field = to_device(wake)
    start = np.array([-0.75, -0.45])
    X, Y = np.meshgrid(np.linspace(-1.0, 3.0, 33), np.linspace(-1.5, 1.5, 25), indexing="ij")
    targets = np.c_[X.ravel(), Y.ravel()]
    t = {}
    h = wake.spacing[0]
    for shift in (-0.25, 0.0, 0.25):
        fs = front_solver(field, (0.9, 0.2), LimitSettings(refine=3), RADIUS, shift * h)
        t[shift] = fs.from_start(start, 0.0, 6.0, targets, (RADIUS,)).t_star[0]
    for small, large in ((-0.25, 0.0), (0.0, 0.25)):
        assert np.all(np.isfinite(t[small]) | ~np.isfinite(t[large]))
        both = np.isfinite(t[large])
        assert np.all(t[small][both] <= t[large][both] + 0.05)
    both = np.isfinite(t[0.25])
    assert (t[0.25][both] - t[-0.25][both]).max() > 0.5  # the wall matters here
    lm = solve(field, start=start, bounds=(0.9, 0.2), max_time=6.0, radius=RADIUS,
               settings=LimitSettings(refine=2, forward="front", certify=False,
                                      wall_check=True))
    assert len(lm.walls) == 2
    gap = np.abs(lm.t_star - lm._on_grid(lm.walls[1]))
    finite = np.isfinite(gap)
    assert np.all(lm.error[finite] >= gap[finite] - 1e-9)
