"""In-place (AA) streaming and float16 storage against the two-buffer pull step.

The AA pattern updates one population copy in place, alternating a neighbour step and a local
step; the boundary rules read what they need from a side copy of the boundary cells. Both must
give the two-buffer solver's populations, forces and velocity after any number of steps (even
and odd, so both phases), to float32 rounding: the paired collision sums in another order.
"""

import dataclasses

import numpy as np
import pytest
from taichinav.kernels.lbm.collision import Collision, make_collision
from taichinav.kernels.lbm.inplace import InPlaceSolver, Streaming
from taichinav.kernels.lbm.lattice import D2Q9, D3Q19
from taichinav.kernels.lbm.solver import LBMSolver, SolverConfig, make_solver
from taichinav.kernels.lbm.storage import Storage

EPS = float(np.finfo(np.float32).eps)
CASES = {
    # the wake generator's case in 3D, small: cylinder (Bouzidi), inlet, outlet sponge,
    # absorbing layers, slip walls, a periodic span
    "3d_cylinder": SolverConfig(shape=(24, 16, 8), lattice="D3Q19", cylinder=(7.0, 7.5, 3.0),
                                sponge_start=18, inlet_layer=2, lateral_layer=2, absorb=0.1,
                                force_batch=16),
    "2d_cylinder": SolverConfig(shape=(24, 16), cylinder=(7.0, 7.5, 3.0), sponge_start=18,
                                inlet_layer=2, lateral_layer=2, absorb=0.1, force_batch=16),
    # no-slip walls, a periodic x and a body force
    "2d_channel": SolverConfig(shape=(10, 9), x_boundary="periodic", y_boundary="noslip",
                               body_force=(1e-4, 0.0), force_batch=16),
    # the lanes with a body force inside absorbing layers: the force comes after the layer
    # in every stepper
    "3d_forced_layers": SolverConfig(shape=(16, 14, 8), lattice="D3Q19", sponge_start=12,
                                     inlet_layer=3, lateral_layer=3, absorb=0.1,
                                     body_force=(1e-3, 0.0, 0.0), force_batch=16),
}
SLOW = ("3d_cylinder", "3d_forced_layers")


def _start(solver, u0, seed=3):
    rng = np.random.default_rng(seed)
    v = (0.02 * rng.standard_normal((*solver.shape, solver.d))).astype(np.float32)
    v[..., 0] += u0
    v[solver.solid_mask().astype(bool)] = 0.0
    solver.set_params(tau=0.56, u_inlet=u0, tau_sponge=0.8)
    solver.initialize(v)


def test_names_are_checked():
    assert Streaming.parse("AA") is Streaming.AA and Storage.parse("f16s") is Storage.F16S
    with pytest.raises(ValueError, match="unknown streaming scheme 'esoteric'"):
        SolverConfig(shape=(8, 8), streaming="esoteric")
    with pytest.raises(ValueError, match="unknown population storage 'f16c'"):
        SolverConfig(shape=(8, 8), streaming="aa", storage="f16c")
    with pytest.raises(ValueError, match="needs in-place streaming"):
        SolverConfig(shape=(8, 8), storage="f16s")
    with pytest.raises(ValueError, match="make_solver"):
        LBMSolver(SolverConfig(shape=(8, 8), streaming="aa"))


@pytest.mark.parametrize("model", list(Collision), ids=lambda m: m.value)
@pytest.mark.parametrize("lat", [D2Q9, D3Q19], ids=lambda lt: lt.name)
def test_paired_collision_is_the_same_operator(lat, model):
    import taichi as ti

    plain, paired = make_collision(lat, model), make_collision(lat, model, by_pairs=True)
    n = 64
    fin = ti.Vector.field(lat.q, ti.f32, shape=n)
    out = ti.Vector.field(lat.q, ti.f32, shape=(2, n))

    @ti.kernel
    def run():
        for i in fin:
            a, _, _ = plain(fin[i], 1.7)
            b, _, _ = paired(fin[i], 1.7)
            out[0, i] = a
            out[1, i] = b

    rng = np.random.default_rng(0)
    w = lat.w_array()
    fin.from_numpy((w * (1 + 0.3 * rng.standard_normal((n, lat.q)))).astype(np.float32))
    run()
    a, b = out.to_numpy()
    np.testing.assert_allclose(a, b, rtol=0, atol=4 * EPS)


# the 3D cylinder compiles both 3D steppers (90 s cold): a slow check; the 2D cylinder runs the
# same boundary rules in the fast suite and the D3Q19 shear wave the 3D in-place step
@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c in SLOW
                                  else c for c in CASES])
def test_aa_steps_as_the_two_buffer_pull(case):
    cfg = CASES[case]
    pull = make_solver(cfg, max_buffer=None)
    aa = make_solver(dataclasses.replace(cfg, streaming="aa"), max_buffer=None)
    assert isinstance(aa, InPlaceSolver) and isinstance(pull, LBMSolver)
    for s in (pull, aa):
        _start(s, 0.05)
    # the paired equilibrium: the same populations to rounding
    np.testing.assert_allclose(aa.populations(), pull.populations(), rtol=0, atol=2 * EPS)
    f0 = pull.populations()
    for steps in (1, 4, 7):  # odd and even counts: both phases, in and out
        fa, fb = pull.advance(steps), aa.advance(steps)
        pa, pb = pull.populations(), aa.populations()
        # 14 steps of float32 arithmetic summed in another order: a few ulp of 1
        np.testing.assert_allclose(pb, pa, rtol=0, atol=16 * EPS)
        np.testing.assert_allclose(aa.velocity(), pull.velocity(), rtol=0, atol=16 * EPS)
        np.testing.assert_allclose(fb, fa, rtol=0, atol=1e-5 * max(np.abs(fa).max(), 1e-3))
        assert aa.health()[0] == 0
        assert aa.health()[1:] == pytest.approx(pull.health()[1:], rel=1e-5)
    assert np.abs(pa - f0).max() > 1e-3  # the steps did something
    if cfg.cylinder is not None:
        assert np.abs(fa).max() > 1e-4  # and the body felt it
    # a checkpoint taken in phase 1 resumes in the other solver
    assert aa.phase == 0 and aa.steps_done == 12
    aa.advance(1)
    pull.advance(1)
    ck = aa.populations()
    pull.load_populations(ck, aa.steps_done)
    aa.load_populations(ck, aa.steps_done)
    assert aa.phase == 0
    np.testing.assert_array_equal(aa.populations(), ck)
    np.testing.assert_allclose(aa.advance(3), pull.advance(3), rtol=0,
                               atol=1e-5 * max(np.abs(fa).max(), 1e-3))
    np.testing.assert_allclose(aa.populations(), pull.populations(), rtol=0, atol=16 * EPS)


@pytest.mark.vulkan
def test_aa_conserves_mass_and_decays_a_shear_wave_d3q19(taichi_arch):
    """Periodic box: mass to float32 rounding; a shear wave u_x(y) decays as exp(-nu k^2 t).
    On a CPU the lanes step (4 cells along z per thread, two blocks on the period) does
    every cell, and gives the one-cell step's populations to float32 rounding, a wave along
    the span included (a slip of the lanes' z shift would move it). GPUs keep one cell per
    thread (auto_lanes): on Vulkan the one-cell step alone is checked (lavapipe compiles each
    3D stepper for about 50 s)."""
    shape = (4, 24, 8)
    tau = 0.6
    cfg = SolverConfig(shape=shape, lattice="D3Q19", x_boundary="periodic",
                       y_boundary="periodic", force_batch=100, streaming="aa")
    cpu = taichi_arch == "cpu"
    s = make_solver(cfg, lanes=4 if cpu else 1)
    one = make_solver(cfg, lanes=1) if cpu else s
    assert (s.lanes, one.lanes) == ((4, 1) if cpu else (1, 1))
    y = np.arange(shape[1])
    u = np.zeros((*shape, 3), np.float32)
    u[..., 0] = 0.05 * np.sin(2 * np.pi * y / shape[1])[None, :, None]
    for solver in (s, one):
        solver.set_params(tau=tau, u_inlet=0.0)
        solver.initialize(u)
    m0 = s.health()[2]
    s.advance(99)  # odd: ends in phase 1
    assert s.phase == 1
    assert abs(s.health()[2] - m0) / m0 < 1e-6
    nu, k = (tau - 0.5) / 3, 2 * np.pi / shape[1]
    amp = np.abs(np.fft.rfft(s.velocity()[..., 0].mean((0, 2)))[1]) * 2 / shape[1]
    assert amp == pytest.approx(0.05 * np.exp(-nu * k * k * 99), rel=0.01)

    z = np.arange(shape[2])
    u[..., 1] = 0.02 * np.sin(2 * np.pi * z / shape[2] + 0.3)[None, None, :]
    for solver in (s, one):
        solver.initialize(u)
    for steps in (1, 6):
        s.advance(steps)
        if one is not s:
            one.advance(steps)
        np.testing.assert_allclose(s.populations(), one.populations(), rtol=0, atol=16 * EPS)
    assert np.abs(s.velocity()[..., 1] - u[..., 1]).max() > 1e-4  # the wave moved on


@pytest.mark.slow  # FP16S is an option, not the default: its check compiles a third stepper
def test_f16s_storage_tracks_float32():
    """FP16S: (f - w) * 2^15 in half precision. On the small cylinder lattice the
    populations stay within 5e-5 of the float32 run after 40 steps (the half rounds (f - w)
    to 2^-12 of itself, and the deviations are below 0.05), the velocity within 2e-3 of u0,
    the drag within 0.2%, the mass within 1e-5."""
    cfg = dataclasses.replace(CASES["2d_cylinder"], streaming="aa", force_batch=40)
    a = make_solver(cfg, max_buffer=None)
    b = make_solver(dataclasses.replace(cfg, storage="f16s"), max_buffer=None)
    for s in (a, b):
        _start(s, 0.05)
    first = np.abs(a.populations() - b.populations()).max()
    fa, fb = a.advance(40), b.advance(40)
    after = np.abs(a.populations() - b.populations()).max()
    du = np.abs(b.velocity() - a.velocity()).max()
    drag = fb[-10:, 0].mean() / fa[-10:, 0].mean() - 1
    print(f"f16s: first rounding {first:.2e}, after 40 steps {after:.2e}, |du| {du:.2e}, "
          f"drag {drag:+.2e}, mass {b.health()[2] / a.health()[2] - 1:+.2e}")
    assert first < 1.6e-5  # half an ulp of a deviation below 2^-4, times 2^-15
    assert after < 5e-5
    assert du < 1e-4  # of u0 = 0.05
    assert abs(drag) < 2e-3
    assert b.health()[2] == pytest.approx(a.health()[2], rel=1e-5)
