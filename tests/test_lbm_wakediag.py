"""Wake diagnostics on synthetic signals with known answers."""

import numpy as np
import pytest

from taichinav.wake.diagnostics import (
    cl_amplitude,
    force_diagnostics,
    spanwise_wavelength,
    strouhal,
    unsettled,
    wake_diagnostics,
)
from taichinav.wake.file import Wake


def test_strouhal_of_a_sine_with_harmonic_and_noise():
    t = np.arange(0, 60, 0.05)
    rng = np.random.default_rng(0)
    cl = 0.7 * np.sin(2 * np.pi * 0.212 * t + 0.3) + 0.05 * np.sin(2 * np.pi * 0.636 * t)
    cl += 0.02 * rng.standard_normal(t.size)
    assert strouhal(t, cl) == pytest.approx(0.212, rel=0.005)
    assert cl_amplitude(t, 0.7 * np.sin(2 * np.pi * 0.212 * t)) == pytest.approx(0.7, rel=0.01)


def test_strouhal_is_nan_without_oscillation():
    t = np.arange(0, 30, 0.05)
    assert np.isnan(strouhal(t, np.full_like(t, 0.1)))


def test_force_diagnostics_uses_the_window():
    t = np.arange(0, 100, 0.05)
    cd = np.where(t < 40, 3.0, 1.3 + 0.01 * np.sin(4 * np.pi * 0.2 * t))
    cl = np.where(t < 40, 0.0, 0.33 * np.sin(2 * np.pi * 0.165 * t))
    d = force_diagnostics(t, cd, cl, t_start=40.0)
    assert d["cd_mean"] == pytest.approx(1.3, abs=1e-3)
    assert d["st"] == pytest.approx(0.165, rel=0.005)
    assert d["cl_amplitude"] == pytest.approx(0.33, rel=0.01)
    assert d["cl_rms"] == pytest.approx(0.33 / np.sqrt(2), rel=0.01)
    assert d["cd_mean_first_half"] == pytest.approx(d["cd_mean_second_half"], abs=1e-3)
    assert unsettled(d) is None
    # a drag that still falls through the window shows in its halves, and is flagged
    d = force_diagnostics(t, cd - 0.002 * (t - 40), cl, t_start=40.0)
    assert d["cd_mean_first_half"] - d["cd_mean_second_half"] == pytest.approx(0.06, abs=2e-3)
    warn = unsettled(d)
    assert warn is not None and "differ in mean Cd by 4.8% (1.270 and 1.210)" in warn
    assert unsettled(d, tolerance=0.05) is None and unsettled({}) is None


def _synthetic_3d(wavelength, nt=4):
    x = np.arange(-2, 6.01, 0.1)
    y = np.arange(-2, 2.01, 0.1)
    z = np.arange(40) * 0.1
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    vel = np.zeros((nt, *X.shape, 3), np.float32)
    for i in range(nt):
        # w = sin(2 pi z / lam) * g'(y): omega_x = dw/dy carries the spanwise wavelength
        vel[i, ..., 0] = 1.0
        vel[i, ..., 2] = 0.1 * np.sin(2 * np.pi * Z / wavelength + i) * np.exp(-Y ** 2) * Y
        vel[i, ..., 1] = 0.02 * np.cos(2 * np.pi * Z / 4.0)
    return x, y, z, vel


@pytest.mark.parametrize("lam", [0.8, 1.0, 4.0])
def test_spanwise_wavelength_of_a_known_mode(lam):
    _x, y, z, vel = _synthetic_3d(lam)
    d = spanwise_wavelength(vel, y, z)
    assert d["spanwise_wavelength"] == pytest.approx(lam, rel=1e-6)
    # a single mode puts all the power in its band (v's 4 D part adds dv/dz: drop it here)
    vel[..., 1] = 0.0
    d = spanwise_wavelength(vel, y, z)
    in_b = 0.7 <= lam <= 1.1
    assert d["mode_b_power"] == pytest.approx(1.0 if in_b else 0.0, abs=0.02)
    assert d["mode_a_power"] == pytest.approx(0.0 if in_b else 1.0, abs=0.02)


def test_mode_shares_of_a_mixed_wake():
    _x, y, z, vel = _synthetic_3d(0.8)
    _x, _y, _z, vel_a = _synthetic_3d(4.0)
    vel[..., 2] += vel_a[..., 2]  # equal amplitudes: equal shares
    vel[..., 1] = 0.0
    d = spanwise_wavelength(vel, y, z)
    assert d["mode_b_power"] == pytest.approx(0.5, abs=0.05)
    assert d["mode_a_power"] == pytest.approx(0.5, abs=0.05)


def test_wake_diagnostics_reports_only_what_the_wake_supports():
    x, y, z, vel = _synthetic_3d(0.8)
    t = 10 + 0.05 * np.arange(vel.shape[0])
    w3 = Wake(x=x, y=y, z=z, t=t, velocity=vel, span_periodic=True)
    d = wake_diagnostics(w3)
    assert d["spanwise_wavelength"] == pytest.approx(0.8)
    assert "st" not in d
    w2 = Wake(x=x, y=y, t=t, velocity=vel[:, :, :, 0, :2].copy())
    assert wake_diagnostics(w2) == {}
    tt = np.arange(0, 40, 0.05)
    w2.diagnostics = {"time": tt, "cd": np.full_like(tt, 1.4),
                      "cl": 0.6 * np.sin(2 * np.pi * 0.2 * tt)}
    w2.t = np.array([0.0, 0.05, 0.1, 0.15])
    w2.velocity = np.zeros((4, len(x), len(y), 2), np.float32)
    d = wake_diagnostics(w2)
    assert d["st"] == pytest.approx(0.2, rel=0.01) and d["cd_mean"] == pytest.approx(1.4)
    assert "spanwise_wavelength" not in d


def test_spanwise_halves_show_a_changing_structure():
    from taichinav.wake.diagnostics import near_wake_spanwise

    x, y, z, a = _synthetic_3d(4.0, nt=6)
    _x, _y, _z, b = _synthetic_3d(0.8, nt=6)
    vel = np.concatenate([a, b])  # mode A for the first half of the record, then mode B
    vel[..., 1] = 0.0
    d = near_wake_spanwise(lambda i, sx, sy: vel[i, sx, sy], x, y, z, len(vel))
    assert d["spanwise_wavelength_first_half"] == pytest.approx(4.0)
    assert d["spanwise_wavelength_second_half"] == pytest.approx(0.8)
    assert d["mode_b_power_first_half"] < 0.05 < 0.95 < d["mode_b_power_second_half"]
