"""The outlet sponge and the absorbing layers, per cell (``@ti.func`` built for a config).

The sponge raises the relaxation time from tau to tau_sponge across the outlet layer; the
absorbing layers (after the inlet, along the lateral boundaries, and the sponge) relax the
populations towards the free-stream equilibrium at rate ``absorb`` * s^2, s: 0 -> 1 across
the layer.
"""

import taichi as ti


def make_omega(cfg, shape, sponge: bool):
    """``omega(I, params) -> 1 / tau`` at cell I (params: omega, omega_sponge, u_inlet)."""
    i0 = cfg.sponge_start
    span = float(max(shape[0] - 1 - cfg.sponge_start, 1))

    @ti.func
    def omega(I, params: ti.template()):
        om = params[0]
        if ti.static(sponge):
            if I[0] > i0:
                s = ti.min((I[0] - i0) / span, 1.0)
                tau = 1.0 / params[0]
                tau_s = 1.0 / params[1]
                om = 1.0 / (tau + (tau_s - tau) * s * s)
        return om

    return omega


def make_absorb_rate(cfg, shape):
    """``absorb_rate(I) -> sigma``, the relaxation rate to the free stream at cell I."""
    nx, ny = shape[0], shape[1]
    i_s, n_in, n_lat = cfg.sponge_start, cfg.inlet_layer, cfg.lateral_layer
    span = float(max(nx - 1 - i_s, 1))
    absorb = float(cfg.absorb)

    @ti.func
    def absorb_rate(I):
        r = 0.0
        if ti.static(i_s >= 0):
            r = ti.max(r, (I[0] - i_s) / span)
        if ti.static(n_in > 0):
            r = ti.max(r, 1.0 - I[0] / ti.static(float(n_in)))
        if ti.static(n_lat > 0):
            w = ti.static(float(n_lat))
            r = ti.max(r, 1.0 - I[1] / w)
            r = ti.max(r, 1.0 - (ny - 1 - I[1]) / w)
        r = ti.min(r, 1.0)
        sig = 0.0
        if r > 0.0:
            sig = absorb * r * r
        return sig

    return absorb_rate
