"""Vorticity and Q-criterion kernels against closed forms; marching cubes against a sphere."""

import numpy as np
import pytest

from taichinav.wake import analytic
from taichinav.wake.file import Wake
from taichinav.wake.vortical import Vortical, isosurface, q_surfaces

pytestmark = pytest.mark.vulkan  # also in the Vulkan subset (tests/test_vulkan.py)


def _taylor_green_2d(n=65):
    """u = (sin x cos y, -cos x sin y) on [0, pi]^2."""
    ax = np.linspace(0.0, np.pi, n)
    X, Y = np.meshgrid(ax, ax, indexing="ij")
    vel = np.stack([np.sin(X) * np.cos(Y), -np.cos(X) * np.sin(Y)], -1)[None].astype(np.float32)
    return Wake(x=ax, y=ax.copy(), t=np.zeros(1), velocity=vel), X, Y


def test_vorticity_and_q_2d_taylor_green():
    wake, X, Y = _taylor_green_2d()
    out = Vortical(wake).snapshot(0)
    omega_exact = 2 * np.sin(X) * np.sin(Y)
    q_exact = np.sin(X) ** 2 * np.sin(Y) ** 2 - np.cos(X) ** 2 * np.cos(Y) ** 2
    h = wake.spacing[0]
    # second order everywhere, boundaries included (one-sided second-order stencils)
    assert np.max(np.abs(out["omega_z"] - omega_exact)) < 2 * h**2
    assert np.max(np.abs(out["q"] - q_exact)) < 4 * h**2
    assert np.all(out["omega"][..., :2] == 0)


def test_vorticity_3d_abc_is_beltrami():
    """The ABC flow is a Beltrami flow: curl u = u; z is periodic in this wake."""
    wake = analytic.abc(n=32)
    out = Vortical(wake).snapshot(0)
    u = wake.velocity[0].astype(np.float64)
    h = wake.spacing[0]
    # interior x, y: central differences, error ~ |u'''| h^2 / 6 with |u| <= sqrt(3) + ...
    inner = (slice(1, -1), slice(1, -1), slice(None))
    err = np.abs(out["omega"][inner] - u[inner])
    assert err.max() < 0.5 * h**2 * 3
    # Q of ABC: -(1/2) tr(A^2); check against the closed form at the interior nodes
    X, Y, Z = np.meshgrid(wake.x, wake.y, wake.z, indexing="ij")
    a, b, c = np.sqrt(3.0), np.sqrt(2.0), 1.0
    A = np.zeros(X.shape + (3, 3))
    A[..., 0, 1] = -c * np.sin(Y)
    A[..., 0, 2] = a * np.cos(Z)
    A[..., 1, 0] = b * np.cos(X)
    A[..., 1, 2] = -a * np.sin(Z)
    A[..., 2, 0] = -b * np.sin(X)
    A[..., 2, 1] = c * np.cos(Y)
    q_exact = -0.5 * np.einsum("...ij,...ji->...", A, A)
    assert np.max(np.abs(out["q"][inner] - q_exact[inner])) < 3 * h**2 * 3


def test_solid_body_rotation_q_equals_omega_squared():
    wake = analytic.rotation(omega=1.5, half_width=1.0, spacing=0.05)
    out = Vortical(wake).snapshot(0)
    np.testing.assert_allclose(out["omega_z"], 3.0, atol=1e-4)
    np.testing.assert_allclose(out["q"], 1.5**2, atol=1e-3)


def test_grid_shape_mismatch_is_refused():
    wake, _, _ = _taylor_green_2d(17)
    with pytest.raises(ValueError, match="shape"):
        Vortical(wake).of_velocity(np.zeros((5, 5, 2), np.float32))


@pytest.mark.parametrize("step", [1, 2])
def test_isosurface_of_a_sphere(step):
    h = 0.05
    ax = np.arange(-1.0, 1.0 + h / 2, h)
    X, Y, Z = np.meshgrid(ax, ax + 0.3, ax - 0.2, indexing="ij")
    center = np.array([0.1, 0.3 - 0.05, -0.2 + 0.1])
    r = np.sqrt((X - center[0]) ** 2 + (Y - center[1]) ** 2 + (Z - center[2]) ** 2)
    radius = 0.6
    surf = isosurface(r, radius, origin=(ax[0], ax[0] + 0.3, ax[0] - 0.2), spacing=(h, h, h),
                      step=step, color_field=Z)
    d = np.linalg.norm(surf.vertices - center, axis=1)
    assert surf.n_triangles > 100
    assert np.max(np.abs(d - radius)) < 0.02 * step
    assert surf.area() == pytest.approx(4 * np.pi * radius**2, rel=0.03 * step)
    # the colour field is sampled at the vertices (here: their own z)
    np.testing.assert_allclose(surf.values, surf.vertices[:, 2], atol=1e-4)
    assert surf.triangles.max() < len(surf.vertices)


def test_isosurface_level_not_crossed_is_empty():
    surf = isosurface(np.zeros((4, 4, 4)), 1.0, (0, 0, 0), (1, 1, 1))
    assert surf.n_triangles == 0 and surf.vertices.shape == (0, 3)


def test_q_surfaces_of_a_3d_vortex_tube_close_across_the_span():
    """A Lamb-Oseen vortex along z in a periodic span: Q > 0 in a tube, open only at the
    span ends without wrapping; the Q surface is coloured by omega_z > 0."""
    h = 0.1
    x = np.arange(-2, 2 + h / 2, h)
    z = np.arange(20) * h
    X, Y, _ = np.meshgrid(x, x, z, indexing="ij")
    rr = X**2 + Y**2 + 1e-12
    core = 0.5
    ut = 1.0 / (2 * np.pi * rr) * (1 - np.exp(-rr / core**2))
    vel = np.stack([-ut * Y, ut * X, np.zeros_like(X)], -1)[None].astype(np.float32)
    wake = Wake(x=x, y=x.copy(), z=z, t=np.zeros(1), velocity=vel, span_periodic=True)
    fields = Vortical(wake).snapshot(0)
    surfs = q_surfaces(fields, wake, levels=(0.1,))
    s = surfs[0.1]
    assert s.n_triangles > 50
    assert np.all(s.values > 0)
    zs = s.vertices[:, 2]
    assert zs.min() == pytest.approx(0.0, abs=1e-5)
    assert zs.max() == pytest.approx(len(z) * h, abs=1e-5)


def test_plane_vorticity_equals_the_full_field():
    wake = analytic.abc(n=16)
    v = Vortical(wake)
    full = v.snapshot(0)["omega_z"]
    for k in (0, 5, 15):
        np.testing.assert_allclose(v.omega_z_plane(0, k), full[:, :, k], rtol=0, atol=1e-6)
    wake2, _, _ = _taylor_green_2d(17)
    v2 = Vortical(wake2)
    np.testing.assert_allclose(v2.omega_z_plane(0), v2.snapshot(0)["omega_z"], atol=1e-6)


def test_a_header_only_wake_is_refused(tmp_path):
    from taichinav.wake.file import read_wake, write_wake

    p = write_wake(tmp_path / "w.h5", analytic.rotation(spacing=0.5))
    with pytest.raises(ValueError, match="velocity loaded"):
        Vortical(read_wake(p, load_velocity=False))
