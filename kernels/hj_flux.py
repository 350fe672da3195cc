"""The HJ scheme's pieces that know nothing of the grid: the fifth-order WENO one-sided
derivative (Jiang & Peng 2000) and the exact Godunov flux of one separable term of the
swimmer's Hamiltonian, h(p) = a p + eta |p|."""

import taichi as ti


@ti.func
def weno5(v1, v2, v3, v4, v5):
    """HJ-WENO5 one-sided derivative from five consecutive differences (upwind side first)."""
    p1 = v1 / 3.0 - 7.0 * v2 / 6.0 + 11.0 * v3 / 6.0
    p2 = -v2 / 6.0 + 5.0 * v3 / 6.0 + v4 / 3.0
    p3 = v3 / 3.0 + 5.0 * v4 / 6.0 - v5 / 6.0
    s1 = 13.0 / 12.0 * (v1 - 2.0 * v2 + v3) ** 2 + 0.25 * (v1 - 4.0 * v2 + 3.0 * v3) ** 2
    s2 = 13.0 / 12.0 * (v2 - 2.0 * v3 + v4) ** 2 + 0.25 * (v2 - v4) ** 2
    s3 = 13.0 / 12.0 * (v3 - 2.0 * v4 + v5) ** 2 + 0.25 * (3.0 * v3 - 4.0 * v4 + v5) ** 2
    vmax = ti.max(ti.max(ti.max(v1 * v1, v2 * v2), ti.max(v3 * v3, v4 * v4)), v5 * v5)
    eps = 1e-6 * vmax + 1e-10  # scale-aware (Fedkiw et al.); the floor keeps f32 finite
    a1 = 0.1 / (s1 + eps) ** 2
    a2 = 0.6 / (s2 + eps) ** 2
    a3 = 0.3 / (s3 + eps) ** 2
    return (a1 * p1 + a2 * p2 + a3 * p3) / (a1 + a2 + a3)


@ti.func
def godunov(a: ti.f32, eta: ti.f32, pm: ti.f32, pp: ti.f32) -> ti.f32:
    """Exact Godunov flux of h(p) = a p + eta |p| (convex) between the one-sided slopes.

    pm <= pp: the minimum of h over [pm, pp], at h's minimiser clamped into the interval;
    pm > pp: the maximum over [pp, pm], at an end (h is convex)."""
    out = ti.max(a * pm + eta * ti.abs(pm), a * pp + eta * ti.abs(pp))
    if pm <= pp:
        p = ti.min(ti.max(0.0, pm), pp)  # |a| <= eta: h is smallest at p = 0
        if a > eta:
            p = pm  # h increasing
        elif a < -eta:
            p = pp  # h decreasing
        out = a * p + eta * ti.abs(p)
    return out
