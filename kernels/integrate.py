"""Time integrators for the swimmer plant x' = v(x, t) + u, control u held over the step."""

import taichi as ti

EULER = 0
RK2 = 1  # explicit midpoint
RK4 = 2

NAMES = {"euler": EULER, "rk2": RK2, "rk4": RK4}

# the planner's model of the flow over its horizon (controller.forecast)
EXACT = 0  # the wake as it will be (the paper's assumption)
FROZEN = 1  # the flow of the current instant, held
STILL = 2  # no flow; the planner still knows the body and the field's edges
FORECASTS = {"exact": EXACT, "frozen": FROZEN, "still": STILL}


@ti.func
def step(field: ti.template(), p, t: ti.f32, u, dt: ti.f32, method: ti.template()):
    """One step of the chosen method; returns (new position, max out-of-field flag)."""
    return _step(field, p, t, u, dt, method, False)


@ti.func
def model_step(field: ti.template(), p, t: ti.f32, u, dt: ti.f32, method: ti.template(),
               forecast: ti.template()):
    """One rollout step in the planner's model of the flow (forecast: EXACT, FROZEN, STILL);
    returns (new position, out-of-field flag, the model's time after the step). FROZEN
    samples every stage at t and keeps t: the model holds the current instant."""
    p_new = p
    flag = 0
    t_next = t
    if ti.static(forecast == EXACT):
        t_next = t + dt
    if ti.static(forecast == STILL):
        p_new = field.wrap(p + dt * u)
        base, frac, f_space = field.cell(p_new)  # only the flag: no flow is sampled
        flag = f_space
    elif ti.static(forecast == FROZEN):
        p_new, flag = _step(field, p, t, u, dt, method, True)
    else:
        p_new, flag = _step(field, p, t, u, dt, method, False)
    return p_new, flag, t_next


@ti.func
def _step(field: ti.template(), p, t: ti.f32, u, dt: ti.f32, method: ti.template(),
          frozen: ti.template()):
    p_new = p
    flag = 0
    t_half = t
    t_end = t
    if ti.static(not frozen):
        t_half = t + 0.5 * dt
        t_end = t + dt
    if ti.static(method == EULER):
        v1, f1 = field.sample(p, t)
        p_new = p + dt * (v1 + u)
        flag = f1
    elif ti.static(method == RK2):
        v1, f1 = field.sample(p, t)
        v2, f2 = field.sample(p + 0.5 * dt * (v1 + u), t_half)
        p_new = p + dt * (v2 + u)
        flag = ti.max(f1, f2)
    else:
        v1, f1 = field.sample(p, t)
        k1 = v1 + u
        v2, f2 = field.sample(p + 0.5 * dt * k1, t_half)
        k2 = v2 + u
        v3, f3 = field.sample(p + 0.5 * dt * k2, t_half)
        k3 = v3 + u
        v4, f4 = field.sample(p + dt * k3, t_end)
        k4 = v4 + u
        p_new = p + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        flag = ti.max(ti.max(f1, f2), ti.max(f3, f4))
    return field.wrap(p_new), flag
