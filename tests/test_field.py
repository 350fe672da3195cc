"""The field on device: exact on multilinear fields, periodic wraps, flags outside."""

import dataclasses

import numpy as np
import pytest

from taichinav.navigation.field import to_device
from taichinav.wake.file import Wake

pytestmark = pytest.mark.vulkan  # also in the Vulkan subset (tests/test_vulkan.py)

SPAN_TENT = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 3.0, 2.0, 1.0])  # at z = 0, 0.25, ..., 1.75


def linear_wake(dim, time_periodic=False, span_periodic=False, nt=4):
    x = np.linspace(-1, 2, 13)
    y = np.linspace(0, 1.5, 7)
    z = np.arange(8) * 0.25 if dim == 3 else None
    t = np.arange(nt) * 0.5
    axes = [x, y] + ([z] if dim == 3 else [])
    grids = np.meshgrid(*axes, indexing="ij")
    vel = np.zeros((nt, *grids[0].shape, dim), np.float32)
    for n, tt in enumerate(t):
        vel[n, ..., 0] = 1 + 2 * grids[0] - 3 * grids[1] + 0.5 * tt
        vel[n, ..., 1] = grids[0] * grids[1] - tt * grids[1]  # multilinear: still exact
        if dim == 3:
            vel[n, ..., 1] += 0.0 if span_periodic else 4 * grids[2]
            # periodic in z: a tent over the nodes, so the wrap cell has a value of its own
            vel[n, ..., 2] = -grids[0] + (SPAN_TENT[None, None, :]
                                          if span_periodic else grids[2] * tt)
    period = nt * 0.5 if time_periodic else None
    return Wake(x=x, y=y, z=z, t=t, velocity=vel, time_periodic=time_periodic, period=period,
                span_periodic=span_periodic)


def probe(field, pts, times):
    pts = np.ascontiguousarray(pts, np.float32)
    out = np.zeros_like(pts)
    flags = np.zeros(len(pts), np.int32)
    field.probe(pts, np.ascontiguousarray(times, np.float32), out, flags)
    return out, flags


def exact(dim, p, t):
    """The velocity of linear_wake (not span-periodic) at points p and times t."""
    u = 1 + 2 * p[:, 0] - 3 * p[:, 1] + 0.5 * t
    v = p[:, 0] * p[:, 1] - t * p[:, 1]
    out = [u, v]
    if dim == 3:
        out[1] = v + 4 * p[:, 2]
        out.append(-p[:, 0] + p[:, 2] * t)
    return np.stack(out, 1)


@pytest.mark.parametrize("dim", [2, 3])
def test_interpolation_exact_on_linear_fields(dim):
    w = linear_wake(dim)
    f = to_device(w)
    rng = np.random.default_rng(1)
    n = 500
    pts = np.stack([rng.uniform(-1, 2, n), rng.uniform(0, 1.5, n)]
                   + ([rng.uniform(0, 1.75, n)] if dim == 3 else []), 1)
    t = rng.uniform(0, 1.5, n)
    out, flags = probe(f, pts, t)
    assert np.all(flags == 0)
    np.testing.assert_allclose(out, exact(dim, pts, t), atol=2e-5)


def test_gradient_is_the_interpolants_own_on_a_bilinear_field():
    """sample_gradient (the front's costate, kernels.front) gives the velocity sample()
    gives and the exact derivatives of the same interpolant: on a field bilinear in space and
    linear in time, d(1 + 2x - 3y + t/2)/dx = 2, /dy = -3; d(xy - ty)/dx = y, /dy = x - t."""
    f = to_device(linear_wake(2))
    rng = np.random.default_rng(2)
    n = 400
    pts = np.ascontiguousarray(np.c_[rng.uniform(-1, 2, n), rng.uniform(0, 1.5, n)],
                               np.float32)
    t = np.ascontiguousarray(rng.uniform(0, 1.5, n), np.float32)
    out, grad = np.zeros((n, 2), np.float32), np.zeros((n, 2, 2), np.float32)
    flags = np.zeros(n, np.int32)
    f.probe_gradient(pts, t, out, grad, flags)
    assert np.all(flags == 0)
    np.testing.assert_allclose(out, probe(f, pts, t)[0], atol=1e-5)
    want = np.zeros((n, 2, 2))
    want[:, 0, 0], want[:, 0, 1] = 2.0, -3.0
    want[:, 1, 0], want[:, 1, 1] = pts[:, 1], pts[:, 0] - t
    np.testing.assert_allclose(grad, want, atol=1e-4)


def test_outside_is_flagged_not_clamped():
    f = to_device(linear_wake(2))
    pts = np.array([[2.01, 0.5], [-1.2, 0.5], [0.5, 1.6], [0.5, -0.01], [0.5, 0.5], [0.5, 0.5]])
    t = np.array([0.1, 0.1, 0.1, 0.1, 1.51, -0.01])
    _, flags = probe(f, pts, t)
    np.testing.assert_array_equal(flags, [1, 1, 1, 1, 2, 2])
    _, flags = probe(f, np.array([[2.0, 1.5], [-1.0, 0.0]]), np.array([1.5, 0.0]))
    np.testing.assert_array_equal(flags, [0, 0])  # the edges themselves are inside


def test_periodic_time_wraps():
    w = linear_wake(2, time_periodic=True)
    f = to_device(w)
    p = np.array([[0.3, 0.7]] * 4)
    period = w.period
    out, flags = probe(f, p, np.array([0.25, 0.25 + period, 0.25 - 3 * period, 1.75]))
    assert np.all(flags == 0)
    np.testing.assert_allclose(out[0], out[1], atol=1e-5)
    np.testing.assert_allclose(out[0], out[2], atol=1e-4)
    # in the wrap gap (t = 1.75, between the last snapshot 1.5 and t0 + period = 2.0) the field
    # blends the last and the first snapshot halfway
    mid = 0.5 * (exact(2, p[:1], np.array([1.5])) + exact(2, p[:1], np.array([0.0])))
    np.testing.assert_allclose(out[3], mid[0], atol=1e-5)


def test_periodic_span_wraps():
    w = linear_wake(3, span_periodic=True)
    f = to_device(w)
    span = 8 * 0.25
    p = np.array([[0.3, 0.7, 0.6], [0.3, 0.7, 0.6 + span], [0.3, 0.7, 0.6 - 2 * span],
                  [0.3, 0.7, 1.9], [0.3, 0.7, -0.1], [0.3, 0.7, 1.9 + 3 * span]])
    out, flags = probe(f, p, np.zeros(len(p)))
    assert np.all(flags == 0)
    np.testing.assert_allclose(out[0], out[1], atol=1e-5)
    np.testing.assert_allclose(out[0], out[2], atol=1e-5)
    # w is the tent linearly interpolated, across the wrap cell (last node -> first node) too
    nodes = np.append(np.arange(8) * 0.25, span)
    tent = np.interp(p[:, 2] % span, nodes, np.append(SPAN_TENT, SPAN_TENT[0]))
    np.testing.assert_allclose(out[:, 2], -p[:, 0] + tent, atol=1e-5)
    assert out[3, 2] == pytest.approx(-0.3 + 0.4, abs=1e-5)  # 60% of the way from 1 to 0


def test_float16_storage():
    w = linear_wake(2)
    f32 = to_device(w)
    f16 = to_device(w, "float16")
    assert f16.velocity.dtype != f32.velocity.dtype
    rng = np.random.default_rng(2)
    pts = np.stack([rng.uniform(-1, 2, 100), rng.uniform(0, 1.5, 100)], 1)
    t = rng.uniform(0, 1.5, 100)
    a, _ = probe(f32, pts, t)
    b, _ = probe(f16, pts, t)
    np.testing.assert_allclose(a, b, atol=5e-3 * np.abs(a).max())


def test_auto_storage_upcasts_a_float16_wake_on_the_cpu_exactly(monkeypatch):
    from taichinav.backend import device as host_device
    from taichinav.navigation import field as host_field

    w = linear_wake(2)
    w16 = dataclasses.replace(w, velocity=w.velocity.astype(np.float16))
    big, small = 1e12, 1.0
    monkeypatch.setattr(host_device, "_free_memory_bytes", lambda: big)
    assert host_field.device_dtype(w, "auto", "cpu") == "float32"
    assert host_field.device_dtype(w16, "auto", "cpu") == "float32"
    assert host_field.device_dtype(w16, "auto", "cuda") == "float16"  # native half on a GPU
    assert host_field.device_dtype(w16, "float16", "cpu") == "float16"  # asked for: kept
    monkeypatch.setattr(host_device, "_free_memory_bytes", lambda: small)
    assert host_field.device_dtype(w16, "auto", "cpu") == "float16"  # no room to upcast
    with pytest.raises(ValueError, match="dtype"):
        host_field.device_dtype(w16, "float64", "cpu")
    # the upcast is exact: a float16 wake sampled from float32 storage gives the same numbers
    rng = np.random.default_rng(3)
    pts = np.stack([rng.uniform(-1, 2, 50), rng.uniform(0, 1.5, 50)], 1)
    t = rng.uniform(0, 1.5, 50)
    a, _ = probe(to_device(w16, "float16"), pts, t)
    b, _ = probe(to_device(w16, "float32"), pts, t)
    np.testing.assert_array_equal(a, b)
