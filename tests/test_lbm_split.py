"""The LBM populations split by direction into device buffers step as one field does.

A tiny per-buffer limit forces the split on any backend (on Vulkan, lavapipe's real limit
splits the default 3D lattice: taichinav.backend.device.check_lbm, tests/test_runtime.py).
"""

import math

import numpy as np
import pytest
from taichinav.kernels.lbm.populations import direction_groups
from taichinav.kernels.lbm.solver import LBMSolver, SolverConfig

ROUNDING = 8 * float(np.finfo(np.float32).eps)
CASES = {
    # inflow, slip walls, the outlet sponge and the absorbing layers, a periodic span
    "3d_channel": (SolverConfig(shape=(16, 10, 4), lattice="D3Q19", sponge_start=11,
                                inlet_layer=2, lateral_layer=2, absorb=0.1, force_batch=8), 7),
    # the wake generator's case in 2D: the cylinder (interpolated bounce-back) besides
    "2d_cylinder": (SolverConfig(shape=(24, 16), cylinder=(7.0, 7.5, 3.0), sponge_start=18,
                                 inlet_layer=2, lateral_layer=2, absorb=0.1, force_batch=8), 2),
    # no-slip walls, a periodic x and a body force
    "2d_channel": (SolverConfig(shape=(10, 9), x_boundary="periodic", y_boundary="noslip",
                                body_force=(1e-4, 0.0), force_batch=8), 2),
}


def test_direction_groups_stay_under_the_limit_and_cover_every_direction():
    assert direction_groups(19, 100, None) is None
    for limit in (400, 1600, 2000, 7600, 10**9):
        groups = direction_groups(19, 100, limit)
        assert [k for g in groups for k in g] == list(range(19))
        assert all(len(g) * 4 * 100 <= max(limit, 400) for g in groups)
    assert len(direction_groups(19, 100, 1600)) == 5  # 4, 4, 4, 4, 3


def _steps(solver, seed, u0, steps=10):
    """Steps from a perturbed free stream, each followed by a checkpoint's round trip through
    the host (so that only the step from buffer 0 to buffer 1 is compiled: on lavapipe a 3D
    step kernel takes 10 s to compile)."""
    rng = np.random.default_rng(seed)
    v = (0.02 * rng.standard_normal((*solver.shape, solver.d))).astype(np.float32)
    v[..., 0] += u0
    solver.set_params(tau=0.56, u_inlet=u0, tau_sponge=0.8)
    solver.initialize(v)
    f0 = solver.populations()
    forces = []
    for _ in range(steps):
        forces.append(solver.advance(1))
        solver.load_populations(solver.populations(), solver.steps_done)
    f = solver.populations()
    assert np.abs(f - f0).max() > 1e-3  # the steps did something
    return np.concatenate(forces), f, solver.velocity(), solver.health()


@pytest.mark.vulkan
@pytest.mark.parametrize("case", list(CASES))
def test_a_split_lattice_steps_as_the_whole_one(case, taichi_arch):
    if case != "3d_channel" and taichi_arch != "cpu":
        pytest.skip("on Vulkan the 3D case alone keeps the subset short")
    cfg, per = CASES[case]
    cells = math.prod(cfg.shape)
    whole = LBMSolver(cfg, max_buffer=None)
    split = LBMSolver(cfg, max_buffer=per * 4 * cells)  # `per` directions per buffer
    assert not whole.f[0].split
    assert split.f[0].split and split.f[0].buffers == math.ceil(whole.q / per) > 1
    (fa, pa, va, ha), (fb, pb, vb, hb) = _steps(whole, 3, 0.05), _steps(split, 3, 0.05)
    assert np.all(np.isfinite(pa)) and np.abs(va).max() > 0.04
    # the same arithmetic on every cell, summed in another order by the compiler (fast math):
    # 1.5 float32 ulp of 1 at most after 10 steps, measured; a direction read from the wrong
    # buffer would be off by 1e-2
    np.testing.assert_allclose(pa, pb, rtol=0, atol=ROUNDING)
    np.testing.assert_allclose(va, vb, rtol=0, atol=ROUNDING)
    # the force and the mass are atomic sums over the cells, in the threads' order
    np.testing.assert_allclose(fa, fb, rtol=0, atol=1e-5 * max(np.abs(fa).max(), 1e-3))
    assert ha[0] == hb[0] == 0
    assert ha[1:] == pytest.approx(hb[1:], rel=1e-5)
    # a checkpoint written by one layout resumes in the other
    split.load_populations(pa, whole.steps_done)
    whole.load_populations(pa, whole.steps_done)
    np.testing.assert_array_equal(split.populations(), pa)
    whole.advance(1)
    split.advance(1)
    np.testing.assert_allclose(whole.populations(), split.populations(), rtol=0, atol=ROUNDING)
