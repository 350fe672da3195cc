"""The forward limit in 3D by front tracking (taichinav.limit.front3d): the closed form in a
uniform current across a periodic span, a start inside the ball, and the 2D front's times in
a wake that does not vary along the span."""

import numpy as np
import pytest

from taichinav.limit import front3d, front3d_mesh
from taichinav.limit.front import front_solver
from taichinav.limit.settings import LimitSettings
from taichinav.navigation.field import to_device
from taichinav.wake import analytic

from .test_hj import RADIUS, box_time


def test_icosphere_and_box_costates():
    """The icosphere is a closed surface (every edge shared by two triangles: V - E + F = 2)
    and the initial costates steer every vertex onto the box of controls' surface."""
    v, f = front3d_mesh.icosphere(2)
    edges, _ = front3d_mesh._edges(f, len(v))
    assert len(v) - len(edges) + len(f) == 2
    assert np.allclose(np.linalg.norm(v, axis=1), 1.0)
    p = front3d_mesh.box_costates(v)
    eta = np.array([0.9, 0.2, 0.5])
    u = eta * np.clip(p / (front3d_mesh.DELTA * np.linalg.norm(p, axis=1, keepdims=True)), -1, 1)
    on_face = np.isclose(np.abs(u) / eta, 1.0, atol=1e-3).any(1)
    assert on_face.all()  # a face of the box, none inside it


def test_front3d_matches_the_closed_form_in_a_uniform_current():
    """In a uniform current the reached set is a box that grows at eta and drifts with the
    current (test_hj.box_time); the targets' balls across the periodic span are met through
    its images. The front's T* is never earlier than the closed form (every vertex is a place a
    swimmer can be) and within 0.03 D/U of it at every target; 0 where the start lies in the
    ball."""
    current, eta, span = (0.3, 0.1, 0.05), (0.9, 0.2, 0.4), 4.0
    wake = analytic.uniform(velocity=current, extent=((-3.0, 3.0), (-3.0, 3.0)), spacing=0.1,
                            z_extent=(0.0, span))
    field = to_device(wake, "float32")
    fs = front3d.front3d_solver(field, eta, LimitSettings(refine=1), RADIUS)
    start = np.array([0.0, 0.0, 2.0])
    points = np.array([[x, y, z] for x in np.linspace(-2, 2, 9) for y in np.linspace(-1.5, 1.5, 7)
                       for z in (2.0, 2.7, 0.3, 3.9)])
    t_max = 4.0
    fa = fs.from_start(start, 0.0, t_max, points, RADIUS)
    d = points - start
    d[:, 2] -= np.round(d[:, 2] / span) * span  # the nearest image across the span
    exact = np.array([box_time(q, current, eta, RADIUS) for q in d])
    exact = np.where(exact <= t_max, exact, np.inf)
    assert np.array_equal(np.isfinite(fa.t_star), np.isfinite(exact))
    fin = np.isfinite(exact)
    err = fa.t_star[fin] - exact[fin]
    assert err.min() > -1e-3 and err.max() < 0.03
    assert np.all(fa.t_star[np.linalg.norm(d, axis=1) <= RADIUS] == 0.0)
    assert not fa.saturated


@pytest.fixture(scope="module")
def street():
    """The kinematic Karman street in 2D and extruded along a 2 D span unchanged (no
    spanwise modulation or flow), on the same 0.1 D grid and snapshots."""
    kw = dict(extent=((-2.0, 8.0), (-3.0, 3.0)), spacing=0.1, dt_snap=0.2)
    w2 = analytic.karman(strouhal=0.212, **kw)
    w3 = analytic.karman3d(strouhal=0.212, modulation=0.0, spanwise_speed=0.0, span=2.0, **kw)
    return to_device(w2, "float32"), to_device(w3, "float32")


def test_front3d_in_a_spanwise_uniform_wake_gives_the_2d_front(street):
    """Where the wake does not vary along the span, a path that swims along it gains
    nothing: from a start at mid-span, T* in the start's plane is the 2D limit's. The 3D front
    (on its own gaps, twice the 2D front's) meets the 2D front's times within 0.25 D/U at 99%
    of the targets both reach (measured: all, p99 0.1 D/U), agrees on reachability at 99%,
    and arrives earlier than it by more than 0.1 D/U nowhere (a 3D path projects onto an
    admissible 2D one). Refined every 4 steps instead of every step, it was 0.5 D/U late at
    the 99th percentile."""
    f2, f3 = street
    eta, t_max = (0.5, 0.5, 0.3), 6.0
    targets = np.array([[x, y] for x in np.linspace(-1.5, 7.5, 37)
                        for y in np.linspace(-2.5, 2.5, 21)])
    start = (2.5, -1.8)
    t2 = front_solver(f2, eta[:2], LimitSettings(refine=1, forward="front"), RADIUS
                      ).from_start(start, 0.0, t_max, targets, (RADIUS,)).t_star[0]
    fa = front3d.front3d_solver(f3, eta, LimitSettings(refine=1), RADIUS).from_start(
        (*start, 1.0), 0.0, t_max, np.c_[targets, np.ones(len(targets))], RADIUS)
    t3 = fa.t_star
    both = np.isfinite(t2) & np.isfinite(t3)
    assert both.sum() > 200
    d = t3[both] - t2[both]
    print(f"3D - 2D: median {np.median(d):+.3f}, p99 {np.percentile(d, 99):+.3f}, within "
          f"0.25 {np.mean(np.abs(d) <= 0.25):.3f}, agree "
          f"{np.mean(np.isfinite(t2) == np.isfinite(t3)):.3f}, {fa.vertices_max} vertices")
    assert np.mean(np.abs(d) <= 0.25) >= 0.99
    assert np.mean(np.isfinite(t2) == np.isfinite(t3)) >= 0.99
    assert d.min() > -0.1
