"""LBM operators against closed forms: equilibrium moments, conservation, Poiseuille, rest."""

import numpy as np
import pytest
import taichi as ti
from taichinav.kernels.lbm.equilibrium import make_equilibrium
from taichinav.kernels.lbm.lattice import CS2, D2Q9, D3Q19, get_lattice
from taichinav.kernels.lbm.solver import LBMSolver, SolverConfig

_EQ_KERNELS = {}


def _equilibrium_numpy(lat, rho, u):
    """Closed-form third-order Hermite equilibrium, (n, q)."""
    c = lat.c_array().astype(float)
    w = lat.w_array()
    cu = u @ c.T
    uu = np.einsum("na,nb->nab", u, u)
    H2 = np.einsum("qa,qb->qab", c, c) - CS2 * np.eye(lat.d)
    feq = 1 + cu / CS2 + np.einsum("nab,qab->nq", uu, H2) / (2 * CS2 ** 2)
    H3 = np.stack([(c[:, a] ** 2 - CS2) * c[:, b] for a, b in lat.third_order])  # (m, q)
    a3 = np.stack([u[:, a] ** 2 * u[:, b] for a, b in lat.third_order], axis=1)  # (n, m)
    # Hermite coefficients a3 = G^-1 <H3, f>: solve with the lattice Gram matrix
    G = (H3 * w) @ H3.T
    feq += a3 @ np.linalg.solve(G, H3)
    return rho[:, None] * w[None, :] * feq


def _eval_equilibrium(lat, rho, u):
    n = len(rho)
    if lat.name not in _EQ_KERNELS:
        eq = make_equilibrium(lat)
        rf = ti.field(ti.f32, shape=64)
        uf = ti.Vector.field(lat.d, ti.f32, shape=64)
        ff = ti.Vector.field(lat.q, ti.f32, shape=64)

        @ti.kernel
        def k():
            for i in rf:
                ff[i] = eq(rf[i], uf[i])

        _EQ_KERNELS[lat.name] = (k, rf, uf, ff)
    k, rf, uf, ff = _EQ_KERNELS[lat.name]
    r = np.ones(64, np.float32)
    r[:n] = rho
    v = np.zeros((64, lat.d), np.float32)
    v[:n] = u
    rf.from_numpy(r)
    uf.from_numpy(v)
    k()
    return ff.to_numpy()[:n].astype(np.float64)


@pytest.mark.parametrize("name", ["D2Q9", "D3Q19"])
def test_lattice_constants(name):
    lat = get_lattice(name)
    c, w = lat.c_array(), lat.w_array()
    assert abs(w.sum() - 1) < 1e-12
    assert np.allclose(w @ c, 0)
    assert np.allclose(np.einsum("q,qa,qb->ab", w, c, c), CS2 * np.eye(lat.d))
    assert all(lat.c[lat.opp[i]] == tuple(-x for x in lat.c[i]) for i in range(lat.q))


@pytest.mark.vulkan
@pytest.mark.parametrize("lat", [D2Q9, D3Q19], ids=lambda lt: lt.name)
def test_equilibrium_moments(lat):
    rng = np.random.default_rng(1)
    n = 32
    rho = rng.uniform(0.8, 1.2, n)
    u = rng.uniform(-0.1, 0.1, (n, lat.d))
    f = _eval_equilibrium(lat, rho, u)
    assert np.allclose(f, _equilibrium_numpy(lat, rho, u), atol=2e-7)
    c = lat.c_array().astype(float)
    assert np.allclose(f.sum(1), rho, rtol=1e-6)
    assert np.allclose(f @ c, rho[:, None] * u, atol=1e-7)
    pi = np.einsum("nq,qa,qb->nab", f, c, c)
    expect = rho[:, None, None] * (np.einsum("na,nb->nab", u, u) + CS2 * np.eye(lat.d))
    assert np.allclose(pi, expect, atol=1e-6)
    for a, b in lat.third_order:  # supported third-order moments rho (u_a^2 u_b + cs2 u_b)
        m3 = f @ (c[:, a] ** 2 * c[:, b])
        assert np.allclose(m3, rho * (u[:, a] ** 2 * u[:, b] + CS2 * u[:, b]), atol=1e-6)


def _run(solver, steps, batch):
    forces = []
    while steps > 0:
        n = min(steps, batch)
        forces.append(solver.advance(n))
        steps -= n
    return np.concatenate(forces)


@pytest.mark.vulkan
@pytest.mark.parametrize("collision", ["rr", "bgk"])
def test_mass_and_momentum_conserved_in_periodic_box(collision):
    shape = (48, 40)
    cfg = SolverConfig(shape=shape, collision=collision, x_boundary="periodic",
                       y_boundary="periodic", force_batch=100)
    s = LBMSolver(cfg)
    s.set_params(tau=0.52, u_inlet=0.0)
    x, y = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    u = np.zeros((*shape, 2), np.float32)
    u[..., 0] = 0.05 * np.sin(2 * np.pi * y / shape[1])
    u[..., 1] = 0.05 * np.cos(2 * np.pi * x / shape[0])
    rho = 1 + 0.01 * np.sin(2 * np.pi * (x + y) / 8)
    s.initialize(u, rho)
    f0 = s.populations().astype(np.float64)
    c = s.lat.c_array()
    m0, p0 = f0.sum(), np.einsum("xyq,qa->a", f0, c)
    _run(s, 200, 100)
    f1 = s.populations().astype(np.float64)
    assert abs(f1.sum() - m0) / m0 < 1e-5
    assert np.allclose(np.einsum("xyq,qa->a", f1, c), p0, atol=1e-5 * m0)
    assert np.all(np.isfinite(f1))
    # a pure shear wave (an exact Navier-Stokes solution) decays as exp(-nu k^2 t)
    tau = 0.6
    s.set_params(tau=tau, u_inlet=0.0)
    u[..., 1] = 0.0
    s.initialize(u)
    _run(s, 300, 100)
    nu, k = (tau - 0.5) / 3, 2 * np.pi / shape[1]
    amp = np.abs(np.fft.rfft(s.velocity()[..., 0].mean(0))[1]) * 2 / shape[1]
    assert amp == pytest.approx(0.05 * np.exp(-nu * k * k * 300), rel=0.01)


def test_mass_conserved_d3q19_periodic_box():
    shape = (12, 10, 8)
    s = LBMSolver(SolverConfig(shape=shape, lattice="D3Q19", x_boundary="periodic",
                               y_boundary="periodic", force_batch=50))
    s.set_params(tau=0.51, u_inlet=0.0)
    rng = np.random.default_rng(0)
    s.initialize((0.03 * rng.standard_normal((*shape, 3))).astype(np.float32))
    m0 = s.populations().astype(np.float64).sum()
    _run(s, 100, 50)
    f1 = s.populations().astype(np.float64)
    assert np.all(np.isfinite(f1))
    assert abs(f1.sum() - m0) / m0 < 1e-5


@pytest.mark.vulkan
def test_poiseuille_channel_matches_parabola():
    ny, g, tau = 21, 2e-6, 0.8
    s = LBMSolver(SolverConfig(shape=(4, ny), x_boundary="periodic", y_boundary="noslip",
                               body_force=(g, 0.0), force_batch=1000))
    s.set_params(tau=tau, u_inlet=0.0)
    s.initialize(np.zeros((4, ny, 2), np.float32))
    _run(s, 6000, 1000)
    u = s.velocity()[..., 0].mean(0)
    nu = (tau - 0.5) / 3
    y = np.arange(ny)
    exact = g / (2 * nu) * (y + 0.5) * (ny - 0.5 - y)
    assert np.max(np.abs(u - exact)) < 0.01 * exact.max()
    # no cross flow, to the float32 rounding of momentum summed over populations of order 1
    # (a few ulp of 1 on Vulkan, whose compiler orders the sums differently from the CPU's)
    floor = 4 * float(np.finfo(np.float32).eps)
    assert np.max(np.abs(s.velocity()[..., 1])) < max(1e-4 * exact.max(), floor)


@pytest.fixture(scope="module")
def cylinder_box():
    n = 12
    shape = (6 * n, 4 * n)
    cfg = SolverConfig(shape=shape, cylinder=(2 * n, 2 * n - 0.5, n / 2), sponge_start=5 * n,
                       force_batch=100)
    return LBMSolver(cfg), n


def test_force_is_zero_on_a_body_at_rest_in_fluid_at_rest(cylinder_box):
    s, _n = cylinder_box
    s.set_params(tau=0.6, u_inlet=0.0)
    s.initialize(np.zeros((*s.shape, 2), np.float32))
    f = _run(s, 100, 100)
    assert np.max(np.abs(f)) < 1e-5
    assert np.max(np.abs(s.velocity())) < 1e-6


@pytest.mark.vulkan
def test_drag_points_downstream_and_lift_is_symmetric(cylinder_box):
    s, n = cylinder_box
    u0 = 0.05
    s.set_params(tau=0.8, u_inlet=u0)  # Re = u0 n / nu = 6
    v = np.zeros((*s.shape, 2), np.float32)
    v[..., 0] = u0
    s.initialize(v)
    f = _run(s, 600, 100)
    cd = f[-100:, 0].mean() / (0.5 * u0 ** 2 * n)
    cl = f[-100:, 1].mean() / (0.5 * u0 ** 2 * n)
    assert 2.0 < cd < 10.0  # creeping flow, strongly confined: Cd of a few
    assert abs(cl) < 1e-3
    assert s.health()[0] == 0


def test_vorticity_of_solid_body_rotation_and_shear():
    from taichinav.kernels.lbm.vorticity import vorticity_2d, vorticity_3d

    n, h, om = 16, 0.1, 0.7
    x = (np.arange(n) - n / 2) * h
    X, Y = np.meshgrid(x, x, indexing="ij")
    v2 = ti.Vector.field(2, ti.f32, shape=(n, n))
    w2 = ti.field(ti.f32, shape=(n, n))
    v2.from_numpy(np.stack([-om * Y, om * X], -1).astype(np.float32))
    vorticity_2d(v2, w2, h)
    assert np.allclose(w2.to_numpy()[1:-1, 1:-1], 2 * om, atol=1e-5)
    nz = 8
    z = np.arange(nz) * h
    _X3, _Y3, Z3 = np.meshgrid(x, x, z, indexing="ij")
    k = 2 * np.pi / (nz * h)
    u = np.zeros((n, n, nz, 3), np.float32)
    u[..., 1] = np.sin(k * Z3)  # omega_x = -dv/dz = -k cos(k z), to second order
    v3 = ti.Vector.field(3, ti.f32, shape=(n, n, nz))
    w3 = ti.Vector.field(3, ti.f32, shape=(n, n, nz))
    v3.from_numpy(u)
    vorticity_3d(v3, w3, h)
    expect = -np.sin(k * h) / h * np.cos(k * Z3)
    assert np.allclose(w3.to_numpy()[1:-1, 1:-1, :, 0], expect[1:-1, 1:-1], atol=1e-5)
