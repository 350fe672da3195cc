"""Gradient MPC: autodiff gradient against finite differences, optimum against brute force."""

import itertools

import numpy as np
import pytest
from taichinav.kernels import swarm as ksw
from taichinav.kernels.gradient_mpc import GradientMPC

from taichinav.navigation.field import to_device
from taichinav.wake import analytic

from .helpers import paper_config

OMEGA = 0.8


@pytest.fixture(scope="module")
def rotation_gmpc():
    wake = analytic.rotation(omega=OMEGA, half_width=3.0, spacing=0.1)
    f = to_device(wake)
    sw = ksw.Swarm(f, 4, horizon=3, samples=2, dt=0.05, controller=ksw.CONTROLLER_EXTERNAL,
                   n_saved=2)
    sw.set_params((1, 1), (0.1, 10), (0.9, 0.2), (0.45, 0.1), 0.05, 1 / 3, 1000.0)
    starts = np.array([[1.0, 0.2], [-0.5, 1.0], [0.3, -1.2], [1.5, 1.5]], np.float32)
    targets = np.array([[1.6, 0.1], [-1.5, 1.0], [0.8, -0.8], [1.0, 2.0]], np.float32)
    sw.reset(starts, targets, np.zeros(4, np.float32), np.arange(4, dtype=np.int32), 4)
    return GradientMPC(sw, iterations=60), starts, targets


def numpy_cost(U, start, target, dt=0.05, q=(1, 1), r=(0.1, 10)):
    """J for a batch of control sequences U (m, H, 2) in solid-body rotation, by RK4."""
    def vel(p):
        return np.stack([-OMEGA * p[..., 1], OMEGA * p[..., 0]], -1)
    p = np.broadcast_to(start, U[:, 0].shape).astype(np.float64)
    J = np.zeros(len(U))
    for h in range(U.shape[1]):
        u = U[:, h]
        k1 = vel(p) + u
        k2 = vel(p + 0.5 * dt * k1) + u
        k3 = vel(p + 0.5 * dt * k2) + u
        k4 = vel(p + dt * k3) + u
        p = p + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        e = p - target
        J += ((np.asarray(q) * e * e).sum(-1) + (np.asarray(r) * u * u).sum(-1)) * dt
    return J


def test_autodiff_gradient_matches_finite_differences(rotation_gmpc):
    g, starts, targets = rotation_gmpc
    rng = np.random.default_rng(0)
    U = (rng.uniform(-1, 1, (4, 3, 2)) * [0.9, 0.2]).astype(np.float32)
    g.u.from_numpy(U)
    g.cost.fill(0.0)
    g.u.grad.fill(0.0)
    g.forward(0)
    g.cost.grad.fill(1.0)
    g.forward.grad(0)
    grad = g.u.grad.to_numpy()
    eps = 1e-4
    for i in range(4):
        for h, d in itertools.product(range(3), range(2)):
            up, um = U[i].astype(np.float64).copy(), U[i].astype(np.float64).copy()
            up[h, d] += eps
            um[h, d] -= eps
            fd = (numpy_cost(up[None], starts[i], targets[i])
                  - numpy_cost(um[None], starts[i], targets[i]))[0] / (2 * eps)
            assert abs(grad[i, h, d] - fd) < 2e-3 * max(1.0, abs(fd)), (i, h, d)


def test_optimum_matches_brute_force(rotation_gmpc):
    g, starts, targets = rotation_gmpc
    g.reset()
    g.optimize(0)
    g.evaluate(0)
    j_grad = g.cost.to_numpy()
    U = g.u.to_numpy()
    assert np.all(np.abs(U[..., 0]) <= 0.9 + 1e-6) and np.all(np.abs(U[..., 1]) <= 0.2 + 1e-6)
    # brute force over a 7-level grid per control component (7^6 sequences)
    ux = np.linspace(-0.9, 0.9, 7)
    uy = np.linspace(-0.2, 0.2, 7)
    grid = np.array(list(itertools.product(ux, uy, ux, uy, ux, uy))).reshape(-1, 3, 2)
    for i in range(4):
        j_brute = numpy_cost(grid, starts[i], targets[i])
        best = j_brute.min()
        # continuous optimum: no worse than the best grid point, and close to it
        assert j_grad[i] <= best + 1e-5, (i, j_grad[i], best)
        assert j_grad[i] >= best - 0.02 * best - 1e-4
        # and numpy agrees with the kernel's cost of the same sequence
        assert abs(numpy_cost(U[i][None].astype(np.float64), starts[i], targets[i])[0]
                   - j_grad[i]) < 1e-4 * max(1, j_grad[i])


def test_gradient_controller_reaches_in_bang_bang_time():
    from taichinav.navigation.run_loop import Navigator

    from .helpers import scenarios

    wake = analytic.uniform(velocity=(0.0, 0.0), extent=((-8, 8), (-8, 8)), spacing=1.0)
    cfg = paper_config(controller={"kind": "gradient", "iterations": 20},
                       swimmer={"max_time": 8.0})
    nav = Navigator(cfg, wake, batch_size=2)
    out = nav.run_batch(np.arange(2), scenarios([[0, 0], [1, -1]], [[5, 0], [6, -1]]))
    ideal = (5 - 1 / 3) / 0.9
    assert np.all(out["status"] == ksw.REACHED)
    assert np.all(out["nav_time"] <= ideal + 2 * 0.05 + 1e-6), out["nav_time"]


def test_gradient_rollouts_into_the_body_do_not_crash():
    """Rollouts that hit the body take a branch that once overflowed Taichi's AD stack."""
    from taichinav.navigation.run_loop import Navigator
    from taichinav.wake.file import Wake

    from .helpers import scenarios

    x = np.linspace(-2, 4, 61)
    y = np.linspace(-2, 2, 41)
    X, Y = np.meshgrid(x, y, indexing="ij")
    vel = np.zeros((2, 61, 41, 2), np.float32)
    vel[..., 0] = -0.8  # flow towards the body from behind
    solid = (X**2 + Y**2 < 0.25).astype(np.uint8)
    vel[:, solid.astype(bool)] = 0
    wake = Wake(x=x, y=y, t=np.array([0.0, 10.0]), velocity=vel, solid=solid)
    cfg = paper_config(controller={"kind": "gradient", "iterations": 5},
                       swimmer={"max_time": 2.0})
    nav = Navigator(cfg, wake, batch_size=16)
    starts = np.tile([[1.2, -0.4]], (16, 1)) + np.linspace(0, 0.3, 16)[:, None]
    out = nav.run_batch(np.arange(16), scenarios(starts, np.tile([[3.0, 1.3]], (16, 1))))
    assert np.all(out["status"] > 0)
