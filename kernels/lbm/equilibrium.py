"""Hermite equilibrium and population reconstruction, per cell (``@ti.func``).

Populations are built from Hermite coefficients up to the third order that the velocity set
supports (Malaspinas 2015):

    f_i = w_i [rho + c_i.j / c_s^2 + H2_i : A2 / (2 c_s^4) + sum_(a,b) H3_aab,i A3_ab / (2 c_s^6)]

with H2 = c c - c_s^2 I and H3_aab = (c_a^2 - c_s^2) c_b (on D3Q19 the third-order term is
projected with the inverse Gram matrix, see :func:`third_order_coefficients`).
The equilibrium has A2 = rho u u and A3_ab = rho u_a^2 u_b.
All lattice constants fold at compile time.
"""


import numpy as np
import taichi as ti

from .lattice import CS2, Lattice


def third_order_coefficients(lat: Lattice) -> tuple:
    """coef[i][m] such that f3_i = w_i sum_m coef[i][m] A3_m has sum_i f3_i H3_m,i = A3_m.

    The H3_aab are not mutually orthogonal on D3Q19 (H_xxy and H_zzy overlap on the axis
    velocities), so the coefficients come from the inverse Gram matrix; on D2Q9 this gives the
    textbook 1 / (2 c_s^6) = 13.5.
    """
    c = np.array(lat.c, dtype=np.float64)
    w = np.array(lat.w, dtype=np.float64)
    H = np.stack([(c[:, a] ** 2 - CS2) * c[:, b] for a, b in lat.third_order])  # (m, q)
    G = (H * w) @ H.T
    coef = np.linalg.solve(G, H).T  # (q, m); G symmetric
    coef[np.abs(coef) < 1e-12] = 0.0
    return tuple(tuple(float(v) for v in row) for row in coef)


def make_reconstruct(lat: Lattice):
    """Return ``reconstruct(rho, j, A2, A3) -> f``.

    rho : scalar, j : (d,) momentum, A2 : (d, d) symmetric, A3 : (len(lat.third_order),)
    returns (q,) populations, lattice units.
    """
    c, w, d, q = lat.c, lat.w, lat.d, lat.q
    pairs = lat.third_order
    npairs = len(pairs)
    coef3 = third_order_coefficients(lat)

    @ti.func
    def reconstruct(rho, j, A2, A3):
        f = ti.Vector.zero(ti.f32, q)
        for i in ti.static(range(q)):
            s1 = 0.0
            s2 = 0.0
            s3 = 0.0
            for a in ti.static(range(d)):
                if ti.static(c[i][a] != 0):
                    s1 += ti.static(float(c[i][a])) * j[a]
                s2 += ti.static(c[i][a] * c[i][a] - CS2) * A2[a, a]
                for b in ti.static(range(a + 1, d)):
                    if ti.static(c[i][a] * c[i][b] != 0):
                        s2 += ti.static(2.0 * c[i][a] * c[i][b]) * A2[a, b]
            for k in ti.static(range(npairs)):
                if ti.static(coef3[i][k] != 0.0):
                    s3 += ti.static(coef3[i][k]) * A3[k]
            f[i] = ti.static(w[i]) * (rho + 3.0 * s1 + 4.5 * s2 + s3)
        return f

    return reconstruct


def make_equilibrium(lat: Lattice, third_order: bool = True, by_pairs: bool = False):
    """Return ``equilibrium(rho, u) -> f`` (q,) for density rho and velocity u (d,).

    by_pairs : rebuild by pairs of opposite directions (:func:`make_reconstruct_pairs`)."""
    d = lat.d
    pairs = lat.third_order
    npairs = len(pairs)
    reconstruct = make_reconstruct_pairs(lat) if by_pairs else make_reconstruct(lat)

    @ti.func
    def equilibrium(rho, u):
        A2 = ti.Matrix.zero(ti.f32, d, d)
        for a in ti.static(range(d)):
            for b in ti.static(range(d)):
                A2[a, b] = rho * u[a] * u[b]
        A3 = ti.Vector.zero(ti.f32, npairs)
        if ti.static(third_order):
            for k in ti.static(range(npairs)):
                a, b = ti.static(pairs[k])
                A3[k] = rho * u[a] * u[a] * u[b]
        return reconstruct(rho, rho * u, A2, A3)

    return equilibrium


def make_moments(lat: Lattice):
    """Return ``moments(f) -> (rho, u, Pi)``: density, velocity (d,), sum_i f_i c_i c_i (d, d)."""
    c, d, q = lat.c, lat.d, lat.q

    @ti.func
    def moments(f):
        rho = 0.0
        j = ti.Vector.zero(ti.f32, d)
        P = ti.Matrix.zero(ti.f32, d, d)
        for i in ti.static(range(q)):
            rho += f[i]
            for a in ti.static(range(d)):
                if ti.static(c[i][a] != 0):
                    j[a] += ti.static(float(c[i][a])) * f[i]
                    for b in ti.static(range(a, d)):
                        if ti.static(c[i][a] * c[i][b] != 0):
                            P[a, b] += ti.static(float(c[i][a] * c[i][b])) * f[i]
        for a in ti.static(range(d)):
            for b in ti.static(range(a + 1, d)):
                P[b, a] = P[a, b]
        return rho, j / rho, P

    return moments


def opposite_pairs(lat: Lattice) -> tuple:
    """(i, opp[i]) for every moving direction with i < opp[i]: the q - 1 moving directions as
    (q - 1) / 2 pairs of opposite velocities."""
    opp = lat.opp
    return tuple((i, opp[i]) for i in range(1, lat.q) if i < opp[i])


def make_moments_pairs(lat: Lattice):
    """:func:`make_moments` summed over pairs of opposite directions: the even moments (rho,
    Pi) from f_i + f_opp, the momentum from f_i - f_opp; half the additions. The same
    moments to float32 rounding (other summation order)."""
    c, d = lat.c, lat.d
    pairs = opposite_pairs(lat)

    @ti.func
    def moments(f):
        rho = f[0]
        j = ti.Vector.zero(ti.f32, d)
        P = ti.Matrix.zero(ti.f32, d, d)
        for p in ti.static(range(len(pairs))):
            i, o = ti.static(pairs[p])
            s = f[i] + f[o]
            df = f[i] - f[o]
            rho += s
            for a in ti.static(range(d)):
                if ti.static(c[i][a] != 0):
                    j[a] += ti.static(float(c[i][a])) * df
                    for b in ti.static(range(a, d)):
                        if ti.static(c[i][a] * c[i][b] != 0):
                            P[a, b] += ti.static(float(c[i][a] * c[i][b])) * s
        for a in ti.static(range(d)):
            for b in ti.static(range(a + 1, d)):
                P[b, a] = P[a, b]
        return rho, j / rho, P

    return moments


def make_reconstruct_pairs(lat: Lattice):
    """:func:`make_reconstruct` by pairs of opposite directions: the even part (rho, A2) and
    the odd part (j, A3) of each pair are built once, f_i = w (E + O), f_opp = w (E - O)."""
    c, w, d, q = lat.c, lat.w, lat.d, lat.q
    pairs = opposite_pairs(lat)
    npairs3 = len(lat.third_order)
    coef3 = third_order_coefficients(lat)
    for i, o in pairs:  # the odd part flips sign with the velocity
        assert all(abs(coef3[i][k] + coef3[o][k]) < 1e-9 for k in range(npairs3))

    @ti.func
    def reconstruct(rho, j, A2, A3):
        f = ti.Vector.zero(ti.f32, q)
        tr = 0.0
        for a in ti.static(range(d)):
            tr += A2[a, a]
        base = rho - 1.5 * tr  # rho + 4.5 sum_a (-c_s^2) A2_aa
        f[0] = ti.static(w[0]) * base
        for p in ti.static(range(len(pairs))):
            i, o = ti.static(pairs[p])
            even = 0.0
            odd = 0.0
            for a in ti.static(range(d)):
                if ti.static(c[i][a] != 0):
                    even += A2[a, a]
                    odd += ti.static(float(c[i][a])) * j[a]
                for b in ti.static(range(a + 1, d)):
                    if ti.static(c[i][a] * c[i][b] != 0):
                        even += ti.static(2.0 * c[i][a] * c[i][b]) * A2[a, b]
            e = base + 4.5 * even
            od = 3.0 * odd
            for k in ti.static(range(npairs3)):
                if ti.static(coef3[i][k] != 0.0):
                    od += ti.static(coef3[i][k]) * A3[k]
            f[i] = ti.static(w[i]) * (e + od)
            f[o] = ti.static(w[i]) * (e - od)
        return f

    return reconstruct
