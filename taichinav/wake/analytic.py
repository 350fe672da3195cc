"""Analytic wakes, written through the same Wake/wake-file path as solver output.

Each builder returns a :class:`taichinav.wake.file.Wake` sampled on a uniform grid, so the
navigator cannot tell an analytic field from a DNS: it is the closed-form reference for tests
and the stand-in default before a generated wake exists.
"""

from __future__ import annotations

import numpy as np

from .. import __version__
from .file import Wake

NAMES = ("uniform", "rotation", "double_gyre", "abc", "karman", "karman3d")


def _axis(lo, hi, h):
    n = int(round((hi - lo) / h)) + 1
    return lo + h * np.arange(n, dtype=np.float64)


def _sample(func, axes, times, dim) -> np.ndarray:
    grids = np.meshgrid(*axes, indexing="ij")
    out = np.empty((len(times), *grids[0].shape, dim), dtype=np.float32)
    for n, t in enumerate(times):
        comps = func(*grids, t)
        for d in range(dim):
            out[n, ..., d] = comps[d]
    return out


def uniform(velocity=(1.0, 0.0), extent=((-2.0, 12.0), (-4.0, 4.0)), spacing=0.25,
            z_extent=(0.0, 4.0)) -> Wake:
    """A steady uniform stream (2D, or 3D when `velocity` has three components)."""
    dim = len(velocity)
    axes = [_axis(*extent[0], spacing), _axis(*extent[1], spacing)]
    if dim == 3:
        axes.append(np.arange(0, int(round((z_extent[1] - z_extent[0]) / spacing)))
                    * spacing + z_extent[0])
    vel = np.empty((1, *(len(a) for a in axes), dim), np.float32)
    vel[...] = np.asarray(velocity, np.float32)
    return Wake(x=axes[0], y=axes[1], z=axes[2] if dim == 3 else None, t=np.zeros(1),
                velocity=vel, reynolds=np.inf, span_periodic=dim == 3,
                source=f"analytic uniform stream {tuple(velocity)} (taichinav {__version__})")


def rotation(omega=1.0, half_width=2.0, spacing=0.02) -> Wake:
    """Steady solid-body rotation u = (-omega y, omega x) on [-w, w]^2 (2D)."""
    ax = _axis(-half_width, half_width, spacing)
    vel = _sample(lambda x, y, t: (-omega * y, omega * x), [ax, ax], [0.0], 2)
    return Wake(x=ax, y=ax.copy(), t=np.zeros(1), velocity=vel, reynolds=np.inf,
                source=f"analytic solid-body rotation omega={omega} (taichinav {__version__})")


def double_gyre(amplitude=0.1, epsilon=0.25, omega=2 * np.pi / 10, spacing=0.02,
                snapshots=50) -> Wake:
    """The time-periodic double gyre on [0, 2] x [0, 1] (Shadden et al. 2005), 2D."""
    x = _axis(0.0, 2.0, spacing)
    y = _axis(0.0, 1.0, spacing)
    period = 2 * np.pi / omega
    t = np.arange(snapshots) * period / snapshots

    def f(X, Y, tt):
        a = epsilon * np.sin(omega * tt)
        b = 1 - 2 * a
        fx = a * X**2 + b * X
        dfx = 2 * a * X + b
        u = -np.pi * amplitude * np.sin(np.pi * fx) * np.cos(np.pi * Y)
        v = np.pi * amplitude * np.cos(np.pi * fx) * np.sin(np.pi * Y) * dfx
        return u, v

    vel = _sample(f, [x, y], t, 2)
    return Wake(x=x, y=y, t=t, velocity=vel, reynolds=np.inf, time_periodic=True,
                period=period, source=f"analytic double gyre A={amplitude} eps={epsilon} "
                f"omega={omega:.6g} (taichinav {__version__})")


def abc(a=np.sqrt(3.0), b=np.sqrt(2.0), c=1.0, n=32) -> Wake:
    """Steady Arnold-Beltrami-Childress flow on [0, 2 pi)^3 (periodic in z only here), 3D."""
    h = 2 * np.pi / n
    ax = np.arange(n + 1) * h  # x and y include the far edge (not periodic here)
    z = np.arange(n) * h

    def f(X, Y, Z, t):
        return (a * np.sin(Z) + c * np.cos(Y), b * np.sin(X) + a * np.cos(Z),
                c * np.sin(Y) + b * np.cos(X))

    vel = _sample(f, [ax, ax, z], [0.0], 3)
    return Wake(x=ax, y=ax.copy(), z=z, t=np.zeros(1), velocity=vel, reynolds=np.inf,
                span_periodic=True,
                source=f"analytic ABC flow A={a:.4g} B={b:.4g} C={c:.4g} (taichinav {__version__})")


def _karman_planar(X, Y, t, period, circulation, core, convect, rows, strength=None):
    """Kinematic von Karman street: potential flow past the cylinder, a decaying velocity
    deficit, and two staggered rows of Lamb-Oseen vortices born behind the body."""
    spacing = convect * period
    r2 = X**2 + Y**2
    r2s = np.maximum(r2, 0.25)
    # potential flow around a cylinder of radius 1/2
    u = 1.0 - 0.25 * (X**2 - Y**2) / r2s**2
    v = -0.25 * 2 * X * Y / r2s**2
    # mean deficit of the near wake, recovering downstream
    xs = np.maximum(X, 0.0)
    width = 0.6 + 0.08 * xs
    deficit = 0.6 * np.exp(-(xs / 6.0)) * np.exp(-(Y / width) ** 2) * (X > 0)
    u = u - deficit
    x_birth = 1.0
    s = 0.0 if strength is None else strength
    for row, sign in ((+1, -1.0), (-1, +1.0)):  # upper row clockwise, lower counter-clockwise
        phase = 0.0 if row > 0 else 0.5
        yk = row * rows / 2
        for k in range(-1, int(16 / spacing) + 3):
            xk = x_birth + ((t / period + phase) % 1.0 + k) * spacing
            if xk < x_birth:
                continue
            grow = 1.0 - np.exp(-((xk - x_birth) / 1.2) ** 2)
            gam = sign * circulation * grow * (1.0 + s)
            dx, dy = X - xk, Y - yk
            rr = dx**2 + dy**2 + 1e-12
            ut = gam / (2 * np.pi * rr) * (1 - np.exp(-rr / core**2))
            u = u - ut * dy
            v = v + ut * dx
    inside = r2 < 0.25
    u = np.where(inside, 0.0, u)
    v = np.where(inside, 0.0, v)
    return u, v


def karman(strouhal=0.212, circulation=2.2, core=0.35, convect=0.8, rows=1.05,
           extent=((-2.0, 12.0), (-4.0, 4.0)), spacing=0.05, dt_snap=0.05) -> Wake:
    """A kinematic 2D von Karman vortex street behind a cylinder of diameter 1 (time periodic,
    period 1/St). Not a Navier-Stokes solution: a stand-in with the right scales."""
    x = _axis(*extent[0], spacing)
    y = _axis(*extent[1], spacing)
    period = 1.0 / strouhal
    nt = max(2, int(round(period / dt_snap)))
    t = np.arange(nt) * period / nt
    vel = _sample(lambda X, Y, tt: _karman_planar(X, Y, tt, period, circulation, core, convect,
                                                  rows), [x, y], t, 2)
    X, Y = np.meshgrid(x, y, indexing="ij")
    solid = (X**2 + Y**2 < 0.25).astype(np.uint8)
    return Wake(x=x, y=y, t=t, velocity=vel, reynolds=300.0, time_periodic=True, period=period,
                solid=solid, source=f"analytic kinematic Karman street St={strouhal} "
                f"Gamma={circulation} core={core} Uc={convect} b={rows} (taichinav {__version__})",
                attrs={"strouhal": strouhal})


def karman3d(strouhal=0.202, circulation=2.2, core=0.35, convect=0.8, rows=1.05,
             wavelength=0.8, modulation=0.2, spanwise_speed=0.1,
             extent=((-2.0, 12.0), (-4.0, 4.0)), span=4.0, spacing=0.1, dt_snap=0.05) -> Wake:
    """The Karman street extruded along a periodic span, its circulation modulated along z with
    `wavelength` (mode-B-like) and a spanwise velocity of that wavelength in the braids."""
    x = _axis(*extent[0], spacing)
    y = _axis(*extent[1], spacing)
    nz = int(round(span / spacing))
    z = np.arange(nz) * spacing
    period = 1.0 / strouhal
    nt = max(2, int(round(period / dt_snap)))
    t = np.arange(nt) * period / nt
    lam = span / max(1, round(span / wavelength))  # wavelength that fits the periodic span

    def f(X, Y, Z, tt):
        mod = modulation * np.cos(2 * np.pi * Z / lam)
        u, v = _karman_planar(X[..., 0], Y[..., 0], tt, period, circulation, core, convect,
                              rows)
        u3 = np.repeat(u[..., None], Z.shape[2], axis=2)
        v3 = np.repeat(v[..., None], Z.shape[2], axis=2)
        ramp = 1.0 - np.exp(-(np.maximum(X - 1.0, 0.0) / 1.5) ** 2)
        spacing_x = convect * period
        braid = np.cos(2 * np.pi * (X - 1.0 - convect * tt) / spacing_x)
        u3 = u3 + mod * ramp * (u3 - 1.0) * 0.5
        v3 = v3 * (1.0 + mod * ramp)
        w = spanwise_speed * np.sin(2 * np.pi * Z / lam) * braid * np.exp(-(Y / 1.2) ** 2) * ramp
        inside = X**2 + Y**2 < 0.25
        return (np.where(inside, 0, u3), np.where(inside, 0, v3), np.where(inside, 0, w))

    vel = _sample(f, [x, y, z], t, 3)
    X, Y, _ = np.meshgrid(x, y, z, indexing="ij")
    solid = (X**2 + Y**2 < 0.25).astype(np.uint8)
    return Wake(x=x, y=y, z=z, t=t, velocity=vel, reynolds=300.0, time_periodic=True,
                period=period, span_periodic=True, solid=solid,
                source=f"analytic kinematic Karman street extruded, St={strouhal}, spanwise "
                f"wavelength {lam:.3g} (taichinav {__version__})",
                attrs={"strouhal": strouhal})


def build(name: str, **kwargs) -> Wake:
    """An analytic wake by name (see NAMES)."""
    table = {"uniform": uniform, "rotation": rotation, "double_gyre": double_gyre, "abc": abc,
             "karman": karman, "karman3d": karman3d}
    if name not in table:
        raise ValueError(f"unknown analytic wake {name!r}; choose one of {', '.join(NAMES)}")
    return table[name](**kwargs)
