"""MPPI (model-predictive path integral) shooting for the whole swarm, as Taichi functions.

Per swimmer i and sample k, a perturbed copy of the nominal control sequence is rolled out
through the same wake and integrator as the plant, and scored with the paper's cost

    S_k = sum_h (e_h^T Q e_h + u_h^T R u_h) dt,    e_h = x_h - x_target,   |u_i| <= eta_i.

The nominal sequence lives in an *unclipped* space v; the rollouts apply u = clip(v, -eta, eta).
Averaging unclipped samples lets the nominal sit at or beyond a bound, so the applied control
reaches the bound exactly (the optimum here is often bang-bang); averaging clipped samples
would pull it inward. The nominal is held within one noise standard deviation of the bounds
to stop wind-up. Sample 0 is the nominal itself, so the current plan is always scored.
"""

import taichi as ti

from . import integrate, rng


@ti.func
def held_noise(sw: ti.template(), kk: ti.u32):
    """The part of sample kk's noise held over the whole horizon (standard normal)."""
    n = ti.Vector([0.0] * sw.dim, ti.f32)
    for d in ti.static(range(sw.dim)):
        n[d] = rng.normal_fast(kk, 3 * sw.horizon + d)
    return n


@ti.func
def perturbed(sw: ti.template(), i: ti.i32, k: ti.i32, h: ti.i32, kk: ti.u32, held):
    """Unclipped control v of sample k at horizon step h (sample 0: the nominal).

    The noise is correlated in h: `held` (from held_noise) is shared by all h, plus white
    noise, so samples explore consistent plans (the optimum over a short horizon is nearly
    constant); noise_correlation sets the share."""
    v = sw.nominal[i, h]
    if k > 0:
        rho = sw.noise_correlation[None]
        white = ti.sqrt(1.0 - rho * rho)
        noise = ti.Vector([0.0] * sw.dim, ti.f32)
        for d in ti.static(range(sw.dim)):
            noise[d] = rho * held[d] + white * rng.normal_fast(kk, 3 * h + d)
        v = v + sw.noise_std[None] * noise
    return v


@ti.func
def clip(v, bound):
    return ti.min(ti.max(v, -bound), bound)


@ti.func
def rollout_cost(sw: ti.template(), i: ti.i32, k: ti.i32, step: ti.i32, seed: ti.u32) -> ti.f32:
    """Cost S_k of sample k for swimmer i at control step `step`."""
    p = sw.position[i]
    goal = sw.target[i]
    t = sw.release_time[i] + step * sw.dt
    kk = rng.key(seed, sw.scenario_id[i], step, k)
    held = held_noise(sw, kk)
    q = sw.q_diag[None]
    r = sw.r_diag[None]
    eta = sw.bounds[None]
    s = 0.0
    alive = 1
    for h in range(sw.horizon):
        u = clip(perturbed(sw, i, k, h, kk, held), eta)
        p, flag, t = integrate.model_step(sw.field, p, t, u, sw.dt, sw.rollout_method,
                                          sw.forecast)
        if flag != 0 or sw.field.in_body(p) != 0:
            # leaving the field or hitting the body ends the plan: charge every remaining step
            s += sw.penalty[None] * (sw.horizon - h)
            alive = 0
            break
        e = sw.field.separation(p, goal)
        s += ((q * e * e).sum() + (r * u * u).sum()) * sw.dt
    if ti.static(sw.terminal):
        if alive:  # the cost to go from where the plan ends, at the wake time it ends
            t_end = sw.release_time[i] + (step + sw.horizon) * sw.dt
            s += sw.terminal_weight[None] * sw.time_to_go.value(p, t_end)
    return s


@ti.func
def update_nominal(sw: ti.template(), i: ti.i32, step: ti.i32, seed: ti.u32):
    """Softmin-weighted mean of the samples -> new nominal sequence of swimmer i."""
    smin = sw.costs[i, 0]
    ssum = 0.0
    for k in range(sw.samples):
        c = sw.costs[i, k]
        smin = ti.min(smin, c)
        ssum += c
    # temperature is relative to the spread of this swimmer's costs, so one setting works
    # whether the swimmer is 5 D or 0.5 D from its target
    lam = sw.temperature[None] * (ssum / sw.samples - smin) + 1e-20
    for h in range(sw.horizon):
        sw.accum[i, h] = ti.Vector([0.0] * sw.dim, ti.f32)
    wsum = 0.0
    for k in range(sw.samples):
        w = ti.exp(-(sw.costs[i, k] - smin) / lam)
        if w > 1e-12:
            wsum += w
            kk = rng.key(seed, sw.scenario_id[i], step, k)
            held = held_noise(sw, kk)
            for h in range(sw.horizon):
                sw.accum[i, h] += w * perturbed(sw, i, k, h, kk, held)
    limit = sw.bounds[None] + sw.noise_std[None]
    for h in range(sw.horizon):
        sw.nominal[i, h] = clip(sw.accum[i, h] / wsum, limit)


@ti.func
def shift_nominal(sw: ti.template(), i: ti.i32):
    """Warm start: drop the applied control, repeat the last one."""
    for h in range(sw.horizon - 1):
        sw.nominal[i, h] = sw.nominal[i, h + 1]
