"""Time integrators for the swimmer plant x' = v(x, t) + u, control u held over the step."""

import taichi as ti

EULER = 0
RK2 = 1  # explicit midpoint
RK4 = 2

NAMES = {"euler": EULER, "rk2": RK2, "rk4": RK4}


@ti.func
def step(field: ti.template(), p, t: ti.f32, u, dt: ti.f32, method: ti.template()):
    """One step of the chosen method; returns (new position, max out-of-field flag)."""
    p_new = p
    flag = 0
    if ti.static(method == EULER):
        v1, f1 = field.sample(p, t)
        p_new = p + dt * (v1 + u)
        flag = f1
    elif ti.static(method == RK2):
        v1, f1 = field.sample(p, t)
        v2, f2 = field.sample(p + 0.5 * dt * (v1 + u), t + 0.5 * dt)
        p_new = p + dt * (v2 + u)
        flag = ti.max(f1, f2)
    else:
        v1, f1 = field.sample(p, t)
        k1 = v1 + u
        v2, f2 = field.sample(p + 0.5 * dt * k1, t + 0.5 * dt)
        k2 = v2 + u
        v3, f3 = field.sample(p + 0.5 * dt * k2, t + 0.5 * dt)
        k3 = v3 + u
        v4, f4 = field.sample(p + dt * k3, t + dt)
        k4 = v4 + u
        p_new = p + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        flag = ti.max(ti.max(f1, f2), ti.max(f3, f4))
    return field.wrap(p_new), flag
