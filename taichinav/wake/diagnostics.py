"""Wake fidelity diagnostics (numpy only, no Taichi).

Units: D, U, D/U; so a frequency in U/D is the Strouhal number St = f D / U.

* :func:`strouhal` - St from the peak of the lift spectrum (Hann window, zero padding,
  parabolic peak interpolation).
* :func:`force_diagnostics` - St, mean Cd, Cl amplitude and rms over a time window.
* :func:`spanwise_wavelength` - dominant spanwise wavelength of streamwise vorticity in the
  near wake (3D).
* :func:`wake_diagnostics` - all of the above that a :class:`taichinav.wake.file.Wake` supports.
"""

from __future__ import annotations

import numpy as np

MODE_B_BAND = (0.7, 1.1)  # D, REFERENCE.md's band around Barkley & Henderson's 0.82 D
MODE_A_BAND = (3.0, 5.0)  # D, around mode A's 3.96 D
NEAR_WAKE = (1.0, 5.0, -1.5, 1.5)  # x0, x1, y0, y1 (D) where the spanwise structure is read


def _uniform(time: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    time = np.asarray(time, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    d = np.diff(time)
    if d.size and np.ptp(d) > 1e-6 * max(d.mean(), 1e-12):
        tu = np.linspace(time[0], time[-1], len(time))
        return tu, np.interp(tu, time, values)
    return time, values


def strouhal(time: np.ndarray, cl: np.ndarray) -> float:
    """Dominant frequency of cl(time) (U/D, i.e. St); nan when there is no oscillation.

    time : (n,) D/U, increasing; cl : (n,).
    """
    t, c = _uniform(time, cl)
    if len(t) < 16 or np.ptp(c) < 1e-6:
        return float("nan")
    c = c - c.mean()
    dt = (t[-1] - t[0]) / (len(t) - 1)
    n = len(c)
    pad = 1 << int(np.ceil(np.log2(8 * n)))
    spec = np.abs(np.fft.rfft(c * np.hanning(n), pad))
    freq = np.fft.rfftfreq(pad, dt)
    lo = max(1, int(np.searchsorted(freq, 1.5 / (t[-1] - t[0]))))  # at least 1.5 periods
    k = lo + int(np.argmax(spec[lo:]))
    if 0 < k < len(spec) - 1:
        a, b, g = np.log(spec[k - 1:k + 2] + 1e-300)
        den = a - 2 * b + g
        shift = 0.5 * (a - g) / den if den != 0 else 0.0
        return float(freq[k] + shift * (freq[1] - freq[0]))
    return float(freq[k])


def cl_amplitude(time: np.ndarray, cl: np.ndarray) -> float:
    """Half the mean peak-to-peak of cl: (mean of maxima - mean of minima) / 2."""
    c = np.asarray(cl, dtype=np.float64)
    if len(c) < 3:
        return float("nan")
    mx = np.nonzero((c[1:-1] > c[:-2]) & (c[1:-1] >= c[2:]))[0] + 1
    mn = np.nonzero((c[1:-1] < c[:-2]) & (c[1:-1] <= c[2:]))[0] + 1
    if len(mx) < 2 or len(mn) < 2:
        return float(0.5 * np.ptp(c))
    return float(0.5 * (c[mx].mean() - c[mn].mean()))


def force_diagnostics(time, cd, cl, t_start: float | None = None) -> dict:
    """St, mean Cd, Cl amplitude, Cl rms and the number of periods over time >= t_start.

    time, cd, cl : (n,) force-coefficient history (D/U).
    """
    time = np.asarray(time, dtype=np.float64)
    sel = np.ones(len(time), bool) if t_start is None else time >= t_start - 1e-9
    if sel.sum() < 16:
        return {}
    t, d, lft = time[sel], np.asarray(cd)[sel], np.asarray(cl)[sel]
    st = strouhal(t, lft)
    out = {"st": st, "cd_mean": float(np.mean(d)), "cd_amplitude": float(0.5 * np.ptp(d)),
           "cl_amplitude": cl_amplitude(t, lft), "cl_rms": float(np.std(lft)),
           "cl_mean": float(np.mean(lft)), "window": float(t[-1] - t[0])}
    if np.isfinite(st):
        out["periods"] = float(st * (t[-1] - t[0]))
    # a developed wake has the same mean drag in both halves of the window: a drift says the
    # spin-up was too short (3D wakes lose drag as their spanwise structure grows)
    half = t < 0.5 * (t[0] + t[-1])
    if half.sum() >= 8 and (~half).sum() >= 8:
        out["cd_mean_first_half"] = float(np.mean(d[half]))
        out["cd_mean_second_half"] = float(np.mean(d[~half]))
    return out


UNSETTLED = 0.01  # the halves' mean drag may differ by this fraction in a settled record


def unsettled(stats: dict, tolerance: float = UNSETTLED) -> str | None:
    """One sentence when a record's two halves disagree in mean drag by more than tolerance
    (force_diagnostics' cd_mean_first_half / _second_half): the wake was still changing
    while it was recorded, so its statistics mix two states. None when settled or unknown."""
    a, b = stats.get("cd_mean_first_half"), stats.get("cd_mean_second_half")
    if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)) or a + b == 0:
        return None
    rel = abs(a - b) / (0.5 * abs(a + b))
    if rel <= tolerance:
        return None
    return (f"the record's halves differ in mean Cd by {100 * rel:.1f}% ({a:.3f} and "
            f"{b:.3f}): the wake was still changing while it was recorded; record it again "
            "from its last state (wake generate --keep-work, then --initial-state)")


def streamwise_vorticity(velocity: np.ndarray, dy: float, dz: float) -> np.ndarray:
    """omega_x = dw/dy - dv/dz of (..., ny, nz, 3) velocity; z periodic, y one-sided at ends."""
    v, w = velocity[..., 1].astype(np.float64), velocity[..., 2].astype(np.float64)
    dwdy = np.gradient(w, dy, axis=-2)
    dvdz = (np.roll(v, -1, axis=-1) - np.roll(v, 1, axis=-1)) / (2 * dz)
    return dwdy - dvdz


def spanwise_spectrum(omega_x: np.ndarray, dz: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean power spectrum along the last axis: (wavelengths (nk,), power (nk,)), k >= 1."""
    nz = omega_x.shape[-1]
    p = np.abs(np.fft.rfft(omega_x, axis=-1)) ** 2
    p = p.reshape(-1, p.shape[-1]).mean(axis=0)
    k = np.arange(p.shape[0])
    lam = nz * dz / np.maximum(k, 1)
    return lam[1:], p[1:]


def spanwise_wavelength(velocity: np.ndarray, y: np.ndarray, z: np.ndarray,
                        span: float | None = None) -> dict:
    """Dominant spanwise wavelength (D) of streamwise vorticity.

    velocity : (nt, nx, ny, nz, 3) restricted to the near wake; y, z : node coordinates.
    Returns {"spanwise_wavelength": D, "spanwise_peak_ratio": peak / mean power,
    "omega_x_rms", "mode_b_power": share of the spectrum in the mode-B band (0.7-1.1 D),
    "mode_a_power": share at 3-5 D (mode A, 3.96 D)}: the shares say whether a wake is
    mode-B dominated or a mix.
    """
    dy = float(y[1] - y[0])
    dz = float(z[1] - z[0])
    om = streamwise_vorticity(velocity, dy, dz)
    lam, p = spanwise_spectrum(om, dz)
    if p.sum() <= 0:
        return {}
    i = int(np.argmax(p))
    share = lambda lo, hi: float(p[(lam >= lo) & (lam <= hi)].sum() / p.sum())  # noqa: E731
    return {"spanwise_wavelength": float(lam[i]),
            "spanwise_peak_ratio": float(p[i] / p.mean()),
            "omega_x_rms": float(np.sqrt(np.mean(om ** 2))),
            "mode_b_power": share(*MODE_B_BAND), "mode_a_power": share(*MODE_A_BAND)}


def _near_wake_slices(x, y, region=NEAR_WAKE):
    ix = np.nonzero((x >= region[0]) & (x <= region[1]))[0]
    iy = np.nonzero((y >= region[2]) & (y <= region[3]))[0]
    if len(ix) == 0 or len(iy) < 3:
        return None
    return slice(ix[0], ix[-1] + 1), slice(iy[0], iy[-1] + 1)


def near_wake_spanwise(read, x, y, z, nt: int, span: float | None = None,
                       max_snapshots: int = 40) -> dict:
    """:func:`spanwise_wavelength` of the near wake (NEAR_WAKE) over up to max_snapshots
    evenly spaced snapshots; {} where the grid does not cover it.

    read(i, sx, sy) returns snapshot i's (nx', ny', nz, 3) block at x-slice sx, y-slice sy:
    from memory, a file, or a solver's record, so a multi-GB wake is never read whole."""
    sl = _near_wake_slices(x, y)
    if z is None or len(z) < 4 or sl is None or nt < 1:
        return {}
    idx = np.unique(np.linspace(0, nt - 1, min(max_snapshots, nt)).astype(int))
    vel = np.stack([np.asarray(read(int(i), *sl)) for i in idx])
    out = spanwise_wavelength(vel, y[sl[1]], z, span)
    if out and len(idx) >= 4:
        # each half of the record on its own: a spanwise structure still changing shows here
        h = len(idx) // 2
        for name, part in (("first_half", vel[:h]), ("second_half", vel[h:])):
            d = spanwise_wavelength(part, y[sl[1]], z, span)
            for k in ("spanwise_wavelength", "mode_b_power"):
                if k in d:
                    out[f"{k}_{name}"] = d[k]
    return out


def wake_diagnostics(wake, max_snapshots: int = 40) -> dict:
    """Fidelity figures that a wake supports.

    wake : taichinav.wake.file.Wake (velocity may be the zero-size placeholder of a header read).
    Returns a dict with, where available: st, cd_mean, cl_amplitude, cl_rms, periods (from
    ``diagnostics/``, over t >= wake.t[0]); spanwise_wavelength (3D, from the velocity).
    """
    out: dict = {}
    dg = wake.diagnostics or {}
    if "time" in dg and "cl" in dg:
        cd = dg.get("cd", np.zeros_like(dg["cl"]))
        t0 = float(wake.t[0]) if len(wake.t) else None
        if t0 is not None and np.sum(np.asarray(dg["time"]) >= t0) < 16:
            t0 = None
        out.update(force_diagnostics(dg["time"], cd, dg["cl"], t_start=t0))
    if wake.velocity.size:
        out.update(near_wake_spanwise(lambda i, sx, sy: wake.velocity[i, sx, sy], wake.x,
                                      wake.y, wake.z, len(wake.t), wake.span, max_snapshots))
    return out


def file_diagnostics(path, max_snapshots: int = 40) -> dict:
    """:func:`wake_diagnostics` of a wake file, reading only the near-wake snapshots it needs."""
    import h5py

    from .file import read_wake

    wake = read_wake(path, load_velocity=False)
    out = wake_diagnostics(wake)
    with h5py.File(path, "r") as f:
        ds = f["velocity"]
        out.update(near_wake_spanwise(lambda i, sx, sy: ds[i, sx, sy], wake.x, wake.y, wake.z,
                                      len(wake.t), wake.span, max_snapshots))
    return out
