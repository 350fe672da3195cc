"""The time-optimal limit (HJ level sets) against closed forms, itself, and the swimmers."""

import numpy as np
import pytest

from taichinav.limit.hj import Limit
from taichinav.limit.settings import LimitSettings, error_margin
from taichinav.navigation.field import to_device
from taichinav.wake import analytic

RADIUS = 1.0 / 3.0


def box_time(d, current, eta, radius, t_max=60.0):
    """Closed form of the earliest arrival in a uniform current w with |u_i| <= eta_i.

    From a point, the positions reachable at time T fill the box x0 + w T + [-eta T, eta T]
    (every control held over [0, T] averages to a point of the box, and each point of the box
    is reached by a constant control). The target disk of radius R around x0 + d is reached
    at T iff the box meets it: dist(d - w T, box(eta T)) <= R, i.e.
        f(T) = sum_i max(|d_i - w_i T| - eta_i T, 0)^2 - R^2 <= 0.
    In still water f decreases, so T* is its root; piece by piece (the set A of axes not yet
    inside the slab) it is the smaller root of the quadratic
        (sum_A eta_i^2) T^2 - 2 (sum_A |d_i| eta_i) T + sum_A d_i^2 - R^2 = 0.
    In a current f need not be monotone: T* is its first root, bracketed on a fine scan and
    refined by bisection.
    """
    d, w, eta = (np.asarray(a, float) for a in (d, current, eta))

    def f(t):
        return np.sum(np.maximum(np.abs(d - w * t) - eta * t, 0.0) ** 2) - radius ** 2

    if not w.any():  # still water: the piecewise quadratic, exactly
        if f(0.0) <= 0:
            return 0.0
        for k in sorted(np.abs(d) / eta) + [np.inf]:
            a_set = np.abs(d) / eta > k - 1e-12
            a2 = np.sum(eta[a_set] ** 2)
            b = np.sum(np.abs(d[a_set]) * eta[a_set])
            c = np.sum(d[a_set] ** 2) - radius ** 2
            root = (b - np.sqrt(max(b * b - a2 * c, 0.0))) / a2
            if root <= k + 1e-12:
                return float(root)
    ts = np.linspace(0.0, t_max, 6001)
    vals = np.array([f(t) for t in ts])
    hit = np.nonzero(vals <= 0)[0]
    if len(hit) == 0:
        return np.inf
    if hit[0] == 0:
        return 0.0
    lo, hi = ts[hit[0] - 1], ts[hit[0]]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if f(mid) <= 0 else (mid, hi)
    return float(hi)


def uniform_limit(current, h, bounds=(0.9, 0.2), half=3.0, **settings):
    wake = analytic.uniform(velocity=tuple(current), extent=((-half, half), (-half, half)),
                            spacing=h)
    return Limit(to_device(wake, "float32"), bounds, LimitSettings(**settings))


POINTS = np.array([[x, y] for x in np.linspace(-2, 2, 9) for y in np.linspace(-1.5, 1.5, 7)])


def test_closed_form_still_water_matches_box_time():
    eta = (0.9, 0.2)
    assert box_time([1.8, 0.0], [0, 0], eta, RADIUS) == pytest.approx((1.8 - RADIUS) / 0.9)
    assert box_time([0.0, 1.0], [0, 0], eta, RADIUS) == pytest.approx((1 - RADIUS) / 0.2)
    # the closed form against the scan of f (the current branch) with a zero current
    for p in POINTS[::5]:
        exact = box_time(p, [0.0, 0.0], eta, RADIUS)
        scanned = box_time(p, [1e-12, 0.0], eta, RADIUS)
        assert exact == pytest.approx(scanned, abs=1e-6)


@pytest.mark.vulkan
@pytest.mark.parametrize("current", [(0.0, 0.0), (0.3, 0.1)])
def test_forward_and_backward_match_the_closed_form(current):
    h, t_max = 0.1, 4.0
    lim = uniform_limit(current, h)
    margin = error_margin((h, h), (0.9, 0.2))
    ref_fwd = np.array([box_time(p, current, (0.9, 0.2), RADIUS) for p in POINTS])
    ref_bwd = np.array([box_time(-p, current, (0.9, 0.2), RADIUS) for p in POINTS])
    fwd = lim.from_start([0.0, 0.0], 0.0, t_max, RADIUS).at(POINTS)
    bwd = lim.to_target([0.0, 0.0], 0.0, 0.0, t_max, RADIUS).at(POINTS, 0.0)
    for got, ref in ((fwd, ref_fwd), (bwd, ref_bwd)):
        inside = ref < t_max - margin
        assert inside.sum() >= 10
        err = np.abs(got[inside] - ref[inside])
        assert err.max() < margin, err.max()
        assert np.median(err) < 0.25 * margin
        # beyond the time allowed plus the margin, nothing is reported reachable
        assert not np.isfinite(got[ref > t_max + margin]).any()


def test_grid_convergence_at_the_rate_each_scheme_claims():
    """phi0 = x + y + 0.2 sin 3x + 0.1 sin 2y is smooth with both slopes positive, so in a
    uniform current w the level set is exactly phi0(x - (w + eta) t): errors must fall at the
    scheme's order (WENO5 in space with RK3 at a fixed Courant number: third order at least;
    first-order upwind: first)."""
    w = np.array([0.3, 0.1])
    c = w + np.array([0.9, 0.2])
    t_end = 0.5

    def phi0(X, Y):
        return X + Y + 0.2 * np.sin(3 * X) + 0.1 * np.sin(2 * Y)

    rates = {}
    for scheme in ("weno5", "upwind1"):
        errs = []
        for h in (0.2, 0.1, 0.05):  # (finer grids reach the float32 round-off, ~5e-6)
            lim = uniform_limit(w, h, half=2.0, scheme=scheme)
            ax = -2.0 + h * np.arange(int(round(4 / h)) + 1)
            X, Y = np.meshgrid(ax, ax, indexing="ij")
            phi = lim.evolve(phi0(X, Y), 0.0, t_end)
            exact = phi0(X - c[0] * t_end, Y - c[1] * t_end)
            inner = (X > -0.5) & (X < 1.2) & (Y > -0.5) & (Y < 1.2)  # no boundary influence
            errs.append(np.abs(phi - exact)[inner].max())
        rates[scheme] = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert min(rates["weno5"]) > 3.0, rates
    assert all(0.75 < r < 1.3 for r in rates["upwind1"]), rates


@pytest.fixture(scope="module")
def karman_limit():
    wake = analytic.karman(spacing=0.1)
    field = to_device(wake, "float32")
    return wake, field, Limit(field, (0.9, 0.2))


def test_forward_and_backward_agree_in_an_unsteady_wake(karman_limit):
    """T* from start a to target b by one forward solve from a and by backward solves to b.

    Where the swimmer cannot out-run the flow, the backward time to go is discontinuous (a
    departure a moment later misses a current) and the scheme smears the jumps: the backward
    T* then lies above the forward one, by up to 15% here (docs/reachability.md)."""
    wake, field, lim = karman_limit
    start = np.array([4.0, -2.5])
    release = 1.3
    t_max = 16.0
    targets = np.array([[3.4, 0.3], [7.0, 1.5], [9.1, 0.25], [6.1, -1.2], [5.4, -2.8],
                        [9.0, -2.0], [0.2, -2.0]])
    fwd = lim.from_start(start, release, t_max, RADIUS).at(targets)
    bwd = np.array([lim.to_target(p, release, release, t_max, RADIUS).at(start[None], release)[0]
                    for p in targets])
    both = np.isfinite(fwd) & np.isfinite(bwd)
    assert both.sum() >= 5, (fwd, bwd)
    assert np.all(bwd[both] > fwd[both] - lim.margin), (fwd, bwd)
    assert np.all(bwd[both] < 1.15 * fwd[both] + lim.margin), (fwd, bwd)
    # the same targets are reachable, but for those within the margins of the time allowed
    differ = np.isfinite(fwd) != np.isfinite(bwd)
    near_limit = np.minimum(np.where(np.isfinite(fwd), fwd, t_max),
                            np.where(np.isfinite(bwd), bwd, t_max)) > t_max / 1.15 - lim.margin
    assert not np.any(differ & ~near_limit), (fwd, bwd)


@pytest.mark.vulkan
def test_the_body_blocks_paths_through_it():
    """Still water, a wall of solid nodes between start and target: the limit goes around."""
    wake = analytic.uniform(velocity=(0.0, 0.0), extent=((-3, 3), (-3, 3)), spacing=0.1)
    X, Y = np.meshgrid(wake.x, wake.y, indexing="ij")
    wake.solid = ((np.abs(X) < 0.15) & (np.abs(Y) < 1.5)).astype(np.uint8)
    lim = Limit(to_device(wake, "float32"), (0.9, 0.2))
    t = lim.from_start([-1.0, 0.0], 0.0, 30.0, RADIUS).at(np.array([[1.0, 0.0]]))[0]
    straight = (2.0 - RADIUS) / 0.9
    around = 2 * (1.5 - RADIUS / 2) / 0.2  # up past the wall's end and back down, at least
    assert t > around - lim.margin, (t, straight)
    tb = lim.to_target([1.0, 0.0], 0.0, 0.0, 30.0, RADIUS).at(np.array([[-1.0, 0.0]]), 0.0)[0]
    assert tb > around - lim.margin


def test_no_mpc_beats_the_limit(karman_limit, tmp_path):
    """The lower-bound property: every N_T that MPPI reaches is >= T* - margin."""
    from taichinav.navigation.run_loop import Navigator
    from taichinav.navigation.scenarios import Scenarios

    from .helpers import paper_config

    wake, field, lim = karman_limit
    cfg = paper_config(swimmer={"max_time": 16.0}, run={"batch_size": 64})
    rng = np.random.default_rng(3)
    n = 48
    start = np.c_[rng.uniform(2.0, 9.0, n), rng.uniform(-2.7, 0.5, n)].astype(np.float32)
    target = np.array([6.0, -0.5], np.float32)
    sc = Scenarios(start=start, target=np.tile(target, (n, 1)),
                   release_time=np.full(n, 0.7), group=np.zeros(n, np.int32),
                   pair=np.arange(n, dtype=np.int32))
    nav = Navigator(cfg, wake)
    out = nav.run_batch(np.arange(n), sc)
    t_star = lim.to_target(target, 0.7, 0.7, 16.0, RADIUS).at(start, 0.7)
    reached = out["status"] == 1
    assert reached.sum() >= 5
    assert np.all(out["nav_time"][reached] >= t_star[reached] - lim.margin_at(t_star[reached]))
    # and the limit is not vacuous: where MPPI arrives, T* is finite and not far below
    assert np.isfinite(t_star[reached]).all()
    moved = reached & (t_star > 0)
    assert np.median(out["nav_time"][moved] / t_star[moved]) < 3.0


def test_resetting_the_reached_interior_keeps_the_arrival_times(karman_limit):
    """The forward solve resets the reached set far from its front to the clamp: the same
    arrival times (within a tenth of the stated error's floor at 99% of the nodes) and under
    half as many nodes left to update inside the set."""
    wake, field, lim = karman_limit
    full = Limit(field, (0.9, 0.2), LimitSettings(reset_interior=False))
    start, release, t_max = np.array([4.0, -2.5]), 1.3, 16.0
    a = lim.from_start(start, release, t_max, RADIUS).arrival
    inside_reset = np.sum((lim.last_value() < 0) & (lim.last_value() > -lim_cap(lim)))
    b = full.from_start(start, release, t_max, RADIUS).arrival
    inside_full = np.sum((full.last_value() < 0) & (full.last_value() > -lim_cap(full)))
    # the reached sets differ only at nodes reached in the last moments of the time allowed
    differ = np.isfinite(a) != np.isfinite(b)
    assert np.all(np.where(np.isfinite(a), a, b)[differ] > t_max - 0.1)
    both = np.isfinite(a) & np.isfinite(b)
    assert np.percentile(np.abs(a - b)[both], 99) < 0.1 * lim.margin
    assert np.abs(a - b)[both].max() < 0.2 * lim.margin
    assert inside_reset < 0.5 * inside_full, (inside_reset, inside_full)


def lim_cap(lim):
    """The forward level set's clamp (LimitSettings.band_cells grid steps)."""
    return lim.settings.band_cells * max(lim.spacing) * (1 - 1e-6)


def test_no_time_to_go_beats_the_fastest_straight_line():
    """Nowhere is the backward time to go below the time of a straight line at the largest
    flow speed plus the largest swimmer speed: a value below it would be a spurious target.
    (WENO's slopes beside the body, which holds the cap, once drove tau to 0 there in the LBM
    3D wake, at 0.4% of its nodes; this analytic street did not show it, so the check runs
    on the LBM wake too: docs/reachability.md, "How accurate it is".)"""
    wake = analytic.karman3d(extent=((-2, 6), (-3, 3)), span=2.0, spacing=0.15)
    bounds = (0.9, 0.2, 0.5)
    lim = Limit(to_device(wake, "float32"), bounds)
    target = np.array([1.2, 1.4, 0.7])
    ttg = lim.to_target(target, 0.0, 0.0, 12.0, RADIUS)
    X, Y, Z = np.meshgrid(wake.x, wake.y, wake.z, indexing="ij")
    dz = Z - target[2]
    dz -= np.round(dz / wake.span) * wake.span
    dist = np.sqrt((X - target[0]) ** 2 + (Y - target[1]) ** 2 + dz ** 2)
    speed = np.sqrt((np.asarray(wake.velocity) ** 2).sum(-1)).max() + np.linalg.norm(bounds)
    fluid = wake.solid == 0
    tau = ttg.tau[0]
    reached = fluid & (tau < ttg.cap)
    assert reached.mean() > 0.3  # the bound is checked over much of the grid
    assert np.all(tau[fluid] >= (dist[fluid] - RADIUS) / speed - 1e-3)
    # limit.below_speed_bound (what bench/hj.py reports on the LBM wakes) agrees, and finds a
    # spurious target planted far from the real one
    from dataclasses import replace

    from taichinav.limit.tstar import below_speed_bound

    check = below_speed_bound(ttg, wake, bounds)
    assert check["nodes_below_speed_bound"] == 0 and check["node_slices"] == fluid.sum()
    far = np.unravel_index(np.argmax(np.where(fluid, dist, 0.0)), dist.shape)
    planted = ttg.tau.copy()
    planted[(0, *far)] = 0.0
    check = below_speed_bound(replace(ttg, tau=planted), wake, bounds)
    assert check["nodes_below_speed_bound"] == 1
    assert check["worst_below"] == pytest.approx((dist[far] - RADIUS) / speed, rel=1e-5)


def test_reinitialisation_keeps_the_level_set_a_distance_without_moving_the_front(
        karman_limit):
    """reinit_every > 0 brings the forward level set back to a distance to its front: the
    wake's strain steepens and flattens it otherwise. Near the front |grad phi| then stays
    close to 1, where without it the gradients spread; the arrival times stay those of the
    solve without (the front is held where it is)."""
    wake, field, lim = karman_limit
    redone = Limit(field, (0.9, 0.2), LimitSettings(reinit_every=4))
    start, release, t_max = np.array([4.0, -2.5]), 1.3, 12.0
    spread = {}
    arrival = {}
    for name, solver in (("plain", lim), ("reinit", redone)):
        arrival[name] = solver.from_start(start, release, t_max, RADIUS).arrival
        phi = solver.last_value().astype(float)
        gx, gy = np.gradient(phi, *solver.spacing)
        g = np.hypot(gx, gy)
        near = np.abs(phi) < 2 * max(solver.spacing)
        near[[0, -1], :] = near[:, [0, -1]] = False
        lo, hi = np.percentile(g[near], [10, 90])
        spread[name] = (lo, hi)
    lo, hi = spread["reinit"]
    assert 0.9 < lo and hi < 1.1, spread
    assert spread["plain"][1] - spread["plain"][0] > 2 * (hi - lo), spread
    both = np.isfinite(arrival["plain"]) & np.isfinite(arrival["reinit"])
    d = np.abs(arrival["plain"][both] - arrival["reinit"][both])
    assert np.percentile(d, 99) < 0.5 * lim.margin, np.percentile(d, 99)
