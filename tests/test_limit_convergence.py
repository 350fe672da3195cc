"""The limit's measured error and its certificates: a start inside the success disk, flown
optimal paths that replay, the flown feedback to a target, and a straining flow whose
reachable set draws out filaments."""

import numpy as np
import pytest

from taichinav.limit import certificates as cert
from taichinav.limit import flights
from taichinav.limit.hj import Limit
from taichinav.limit.settings import LimitSettings, companion, t_star_error
from taichinav.navigation.field import to_device
from taichinav.wake import analytic

RADIUS = 1.0 / 3.0
DT = 0.05


@pytest.fixture(scope="module")
def karman():
    wake = analytic.karman(extent=((-2, 10), (-3.5, 3.5)), spacing=0.1)
    field = to_device(wake, "float32")
    return wake, field, Limit(field, (0.9, 0.2))


def test_a_start_inside_the_success_disk_has_arrived(karman):
    """T* = 0 forward and backward wherever the start lies within the success radius of the
    target (the default map once said 30.05 D/U at such a target)."""
    wake, field, lim = karman
    start = np.array([4.05, -2.79])
    near = start + RADIUS * np.array([[0.0, 0.0], [0.99, 0.0], [0.0, -0.99], [0.6, 0.6]])
    fwd = lim.from_start(start, 0.4, 3.0, RADIUS).at(near)
    np.testing.assert_array_equal(fwd, 0.0)
    for p in near:
        bwd = lim.to_target(p, 0.4, 0.4, 3.0, RADIUS).at(start[None], 0.4)
        assert bwd[0] == 0.0
    # beyond the disk (and the start disk of the solve) it takes time
    out = lim.from_start(start, 0.4, 3.0, RADIUS).at(start[None] + [[2 * RADIUS, 0.0]])
    assert 0.0 < out[0] < 3.0


def test_certificates_are_flown_admissible_paths_that_replay(karman):
    """Backtracked on the forward solve's history and flown through the swimmers' plant, the
    optimal paths arrive for most targets, none before T* minus its measured error, close to
    T* in the median; their stored controls lie inside the bounds and, replayed, arrive at the
    stored time."""
    wake, field, lim = karman
    start, release, t_max = np.array([4.0, -2.5]), 1.3, 14.0
    rng = np.random.default_rng(0)
    targets = np.c_[rng.uniform(0.5, 9.5, 60), rng.uniform(-3.0, 3.0, 60)]
    am = lim.from_start(start, release, t_max, RADIUS, history_interval=DT)
    t_star = am.at(targets)
    coarse = Limit(field, (0.9, 0.2), companion(lim.settings))
    err = t_star_error(t_star, coarse.from_start(start, release, t_max, RADIUS).at(targets),
                       t_max)
    c = cert.certify(am, field, targets, (0.9, 0.2), RADIUS, DT)
    flown = np.isfinite(t_star) & (t_star > 0)
    assert flown.sum() >= 30
    arrived = flown & np.isfinite(c.nav_time)
    assert arrived.sum() >= 0.7 * flown.sum(), (arrived.sum(), flown.sum())
    assert np.all(c.nav_time[arrived] >= t_star[arrived] - err[arrived] - DT)
    assert np.median(c.nav_time[arrived] / t_star[arrived]) < 1.2
    assert np.all(np.abs(c.controls) <= np.array([0.9, 0.2]) + 1e-6)
    again = flights.fly(field, start, targets, release, c.controls, c.n_steps, (0.9, 0.2),
                     RADIUS, DT)
    np.testing.assert_array_equal(again[arrived], c.nav_time[arrived])


def test_a_map_to_a_target_is_certified_by_the_flown_feedback(karman):
    """To a target, the time-optimal feedback on the backward solve's own time to go, flown
    from every start at its release through the plant, arrives for most reachable starts,
    close to T* in the median; its recorded controls lie inside the bounds and, replayed open
    loop from each start, arrive at the stored time. Where a flight beats the backward T* by
    more than its measured error (the backward solve smears the time to go's jumps and comes
    out late, on this 0.1 D grid by up to 0.6 D/U), it is still no earlier than the
    converged forward limit, the front from that start: the certificate is admissible and the
    backward T* was wrong there."""
    from taichinav.limit.api import solve
    from taichinav.limit.certificates_feedback import certify_to_target

    wake, field, lim = karman
    target, t_max = np.array([6.0, 1.0]), 12.0
    rng = np.random.default_rng(1)
    starts = np.c_[rng.uniform(0.5, 9.5, 60), rng.uniform(-3.0, 3.0, 60)]
    rel = rng.choice([0.4, 1.7], 60)
    ttg = lim.to_target(target, 0.4, 1.7, t_max, RADIUS, keep_until=1.7 + t_max)
    t_star = ttg.at(starts, rel)
    coarse = Limit(field, (0.9, 0.2), companion(lim.settings))
    err = t_star_error(t_star, coarse.to_target(target, 0.4, 1.7, t_max, RADIUS).at(
        starts, rel), t_max)
    c = certify_to_target(ttg, field, starts, rel, (0.9, 0.2), RADIUS, t_max, DT,
                          t_star=t_star)
    flown = np.isfinite(t_star) & (t_star > 0)
    assert flown.sum() >= 30
    arrived = flown & np.isfinite(c.nav_time)
    assert arrived.sum() >= 0.8 * flown.sum(), (arrived.sum(), flown.sum())
    assert np.median(c.nav_time[arrived] / t_star[arrived]) < 1.05
    assert np.all(np.isinf(c.nav_time[~np.isfinite(t_star)]))  # not flown
    beat = np.flatnonzero(arrived & (c.nav_time < t_star - err - DT))
    assert len(beat) >= 3  # the backward solve is late at 0.1 D (docs/reachability.md)
    front = LimitSettings(forward="front", refine=2, error_check=False, certify=False)
    for i in beat[:3]:
        m = solve(field, start=starts[i], release=float(rel[i]), bounds=(0.9, 0.2),
                  max_time=t_max, radius=RADIUS, settings=front)
        assert c.nav_time[i] >= m.at(target[None])[0] - 0.02, i
    assert np.all(np.abs(c.controls) <= np.array([0.9, 0.2]) + 1e-6)
    again = flights.fly(field, starts, np.broadcast_to(target, starts.shape), rel, c.controls,
                     c.n_steps, (0.9, 0.2), RADIUS, DT, extra_steps=0)
    np.testing.assert_allclose(again[arrived], c.nav_time[arrived], atol=1e-6)
    with pytest.raises(ValueError, match="kept to"):
        certify_to_target(lim.to_target(target, 0.4, 1.7, t_max, RADIUS), field, starts, rel,
                          (0.9, 0.2), RADIUS, t_max, DT)


def test_a_straining_flow_converges_to_a_much_finer_solve():
    """The double gyre stretches the reachable set of a slow swimmer into filaments thinner
    than the coarse grid. Where the measured error (the solve at half the resolution) is
    within the tolerance, T* agrees with a solve four times finer to that tolerance at 90% of
    the targets (measured: 96% at refine 2, 99% at refine 4, but 77% at refine 1: a filament
    that both grids of the check lose is not seen by it). A certificate arrives before T*
    minus its error at under 1% of the targets, and there the much finer solve sides with the
    certificate: the flown path exposes a late T*."""
    wake = analytic.double_gyre(amplitude=0.1, spacing=0.04, snapshots=40)
    field = to_device(wake, "float32")
    bounds = (0.03, 0.03)
    start, release, t_max, radius = np.array([0.7, 0.45]), 0.0, 12.0, 0.06
    X, Y = np.meshgrid(np.linspace(0.1, 1.9, 40), np.linspace(0.1, 0.9, 20), indexing="ij")
    targets = np.c_[X.ravel(), Y.ravel()]
    settings = LimitSettings(refine=2)
    fine = Limit(field, bounds, settings)
    am = fine.from_start(start, release, t_max, radius, history_interval=DT)
    t = am.at(targets)
    t2 = Limit(field, bounds, companion(settings)).from_start(start, release, t_max,
                                                              radius).at(targets)
    err = t_star_error(t, t2, t_max)
    ref = Limit(field, bounds, LimitSettings(refine=8)).from_start(
        start, release, t_max, radius).at(targets)
    tol = 0.25
    settled = err <= tol
    reach = np.isfinite(t) & (t <= t_max)
    assert reach.mean() > 0.2 and settled.mean() > 0.5
    both = settled & reach & np.isfinite(ref)
    assert np.mean(np.abs(t[both] - ref[both]) <= tol) >= 0.9, np.abs(t - ref)[both]
    # one level coarser the same check is fooled more often (the test can fail): refine 1
    # (t2 above, the companion of refine 2) checked against refine 0.5
    t05 = Limit(field, bounds, companion(LimitSettings(refine=1))).from_start(
        start, release, t_max, radius).at(targets)
    s1 = (t_star_error(t2, t05, t_max) <= tol) & np.isfinite(t2) & np.isfinite(ref)
    assert np.mean(np.abs(t2 - ref)[s1] <= tol) < 0.9
    c = cert.certify(am, field, targets, bounds, radius, DT)
    ok = reach & (t > 0) & np.isfinite(c.nav_time)
    assert ok.sum() > 0.9 * (reach & (t > 0)).sum()
    beat = ok & (c.nav_time < t - err - DT)
    assert beat.sum() <= 0.01 * ok.sum()
    assert np.all(np.abs(c.nav_time - ref)[beat] < np.abs(t - ref)[beat])
