"""Importing a user's DNS (npz / HDF5, named arrays, any axis order) into a wake file."""

import subprocess
import sys

import h5py
import numpy as np
import pytest

from taichinav.wake.dns_import import ImportMapping, import_wake
from taichinav.wake.file import WakeFormatError, read_wake


def dns_arrays():
    x = np.linspace(-1, 3, 9)
    y = np.linspace(-1, 1, 5)
    z = np.arange(4) * 0.5
    t = np.arange(3) * 0.2
    T, X, Y, Z = np.meshgrid(t, x, y, z, indexing="ij")
    return x, y, z, t, 1 + 0 * X + 0.1 * T, X * Y, np.sin(Z) + 0 * T


def test_npz_2d_round_trip(tmp_path):
    x, y, z, t, u, v, w = dns_arrays()
    src = tmp_path / "dns.npz"
    # a solver's C-ordered output: (t, y, x) per component
    np.savez(src, xc=x, yc=y, time=t, U=u[..., 0].transpose(0, 2, 1),
             V=v[..., 0].transpose(0, 2, 1))
    m = ImportMapping(x="xc", y="yc", t="time", u="U", v="V", layout="tyx")
    out = import_wake(src, tmp_path / "w.h5", m, reynolds=300)
    wk = read_wake(out)
    assert wk.dim == 2 and wk.velocity.shape == (3, 9, 5, 2)
    np.testing.assert_allclose(wk.velocity[..., 1], v[..., 0], atol=1e-6)
    assert "dns.npz" in wk.source


def test_hdf5_3d_with_scales_and_solid(tmp_path):
    x, y, z, t, u, v, w = dns_arrays()
    src = tmp_path / "dns.h5"
    with h5py.File(src, "w") as f:
        for k, a in dict(x=x, y=y, z=z, t=t).items():
            f[k] = a
        f["flow/vel"] = np.stack([u, v, w], -1)
        f["mask"] = np.zeros((9, 5, 4), np.uint8)
    m = ImportMapping(z="z", velocity="flow/vel", solid="mask", length_scale=2.0,
                      velocity_scale=0.5, u=None, v=None)
    wk = read_wake(import_wake(src, tmp_path / "w.h5", m, reynolds=300, span_periodic=True))
    assert wk.dim == 3 and wk.span_periodic
    np.testing.assert_allclose(wk.x, 2 * x)
    np.testing.assert_allclose(wk.t, 4 * t)  # time unit D/U = length / velocity scale
    np.testing.assert_allclose(wk.velocity[..., 0], 0.5 * u, atol=1e-6)


def test_bad_imports_are_refused(tmp_path):
    x, y, z, t, u, v, w = dns_arrays()
    src = tmp_path / "dns.npz"
    np.savez(src, x=x, y=y, t=t, u=u[..., 0], v=v[..., 0])
    with pytest.raises(WakeFormatError, match="array 'vv' not found"):
        import_wake(src, tmp_path / "o.h5", ImportMapping(v="vv"), reynolds=1)
    xs = x.copy()
    xs[3] += 0.1
    np.savez(src, x=xs, y=y, t=t, u=u[..., 0], v=v[..., 0])
    with pytest.raises(WakeFormatError, match="not uniform"):
        import_wake(src, tmp_path / "o.h5", ImportMapping(), reynolds=1)
    assert not (tmp_path / "o.h5").exists()


def test_cli_import_exits_2_on_bad_layout(tmp_path):
    x, y, z, t, u, v, w = dns_arrays()
    src = tmp_path / "dns.npz"
    np.savez(src, x=x, y=y, t=t, u=u[..., 0], v=v[..., 0])
    r = subprocess.run([sys.executable, "-m", "taichinav", "wake", "import", str(src), "--out",
                        str(tmp_path / "o.h5"), "--re", "300", "--layout", "txq"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "layout" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, "-m", "taichinav", "wake", "import", str(src), "--out",
                        str(tmp_path / "o.h5"), "--re", "300"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert read_wake(tmp_path / "o.h5").velocity.shape == (3, 9, 5, 2)


def test_scaled_period_and_a_transposed_solid_mask(tmp_path):
    """--period is in the input's time unit like t; the mask follows --layout like velocity."""
    x, y, z, t, u, v, w = dns_arrays()
    src = tmp_path / "dns.h5"
    solid = np.zeros((9, 5, 4), np.uint8)
    solid[2, 1, 3] = 1  # one asymmetric node: a wrong transpose moves or loses it
    with h5py.File(src, "w") as f:
        for k, a in dict(x=x, y=y, z=z, t=t).items():
            f[k] = a
        f["vel"] = np.stack([u, v, w], -1).transpose(0, 3, 2, 1, 4)  # (t, z, y, x, 3)
        f["mask"] = solid.transpose(2, 1, 0)
    m = ImportMapping(z="z", velocity="vel", solid="mask", layout="tzyx", length_scale=2.0,
                      velocity_scale=0.5, u=None, v=None)
    wk = read_wake(import_wake(src, tmp_path / "w.h5", m, reynolds=300, time_periodic=True,
                               period=0.6))
    assert wk.time_periodic and wk.period == pytest.approx(0.6 * 2.0 / 0.5)
    np.testing.assert_array_equal(wk.solid, solid)
    np.testing.assert_allclose(wk.velocity[..., 1], 0.5 * v, atol=1e-6)
